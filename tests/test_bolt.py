"""bolt.centre_disc: a bolt head on the side of the plate's level that sand cannot reach."""
from __future__ import annotations

import numpy as np
import pytest

from chladni_vision.bolt import centre_disc

R, C = 300.0, (400.0, 400.0)


def _top(*, disc=None, disc_level=175.0, lines=4, sand_level=60.0, blob=None, glare=None,
         turned=0.0, seed=0):
    """A 800 x 800 grey top view: plate at 130 with noise, ``lines`` dark sand diameters 0.03 a
    wide, optionally a disc (radius over a, centre offset in px), a dark sand heap at the centre
    (radius over a), a smooth glare spot (sigma over a) and turned-metal rings (amplitude)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:800, 0:800].astype(float)
    x, y = xx - C[0], yy - C[1]
    r, th = np.hypot(x, y) / R, np.arctan2(y, x)
    img = 130.0 + turned * np.sin(2 * np.pi * r / 0.012) + rng.normal(0, 4.0, r.shape)
    for k in range(lines):
        a = np.pi * k / lines + 0.3
        d = np.abs(-np.sin(a) * x + np.cos(a) * y) / R
        img = np.where(d < 0.015, sand_level + rng.normal(0, 6.0, r.shape), img)
    if blob is not None:
        img = np.where(r < blob, sand_level, img)
    if glare is not None:
        img += 60.0 * np.exp(-0.5 * (r / glare) ** 2)
    if disc is not None:
        b, off = disc
        img = np.where(np.hypot(x - off, y) / R < b, disc_level + rng.normal(0, 2.0, r.shape), img)
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("b", [0.04, 0.07, 0.1])
@pytest.mark.parametrize("lines", [0, 2, 6])
def test_a_bright_bolt_among_dark_sand_is_found_at_its_radius(b, lines):
    got = centre_disc(_top(disc=(b, 0.0), lines=lines), C, R, sand_brighter=False)
    assert got and got.radius_over_a == pytest.approx(b, abs=0.006)
    # a dark nut under white sand is the mirror image
    inv = 255 - _top(disc=(b, 0.0), lines=lines)
    assert centre_disc(inv, C, R, sand_brighter=True)


def test_a_disc_on_the_sands_side_is_left_to_geometry():
    """A bright disc with bright sand could be sand heaped at the centre: not this test's."""
    got = centre_disc(_top(disc=(0.06, 0.0)), C, R, sand_brighter=True)
    assert not got and got.details["reason"] == "on the sand's side"


@pytest.mark.parametrize("kw,reason", [(dict(), "on the sand's side"),           # the lines cross there
                                       (dict(blob=0.06), "on the sand's side"),
                                       (dict(lines=0), "no contrast"),
                                       (dict(lines=0, turned=6.0), "no contrast"),
                                       (dict(lines=0, glare=0.05), "soft edge"),
                                       (dict(lines=0, disc=(0.06, 12.0)), "not round"),
                                       (dict(lines=0, disc=(0.06, 0.0), disc_level=136.0), "no contrast")])
def test_no_bolt_where_there_is_none(kw, reason):
    """Lines crossing at a bare centre, a sand heap there, a bare centre, turned rings, smooth
    glare, a disc 0.04 a off the centre, one barely brighter than the plate: none is a bolt,
    each for its own reason."""
    got = centre_disc(_top(**kw), C, R, sand_brighter=False)
    assert not got and got.details["reason"] == reason


def test_turned_rings_do_not_hide_a_bolt():
    assert centre_disc(_top(disc=(0.06, 0.0), turned=6.0), C, R, sand_brighter=False)


def test_malformed_input_names_the_parameter():
    with pytest.raises(ValueError, match="radius_px"):
        centre_disc(np.zeros((50, 50), np.uint8), (25, 25), 0.0, False)
    with pytest.raises(ValueError, match="top_image"):
        centre_disc(np.zeros((5, 5, 5, 5)), (2, 2), 2.0, False)
    # a centre too near the border says so instead of guessing
    assert not centre_disc(np.zeros((100, 100), np.uint8), (5.0, 50.0), 80.0, False)


@pytest.mark.parametrize("b", [0.04, 0.07])
def test_either_side_finds_a_bolt_of_the_sands_brightness_and_no_heap(b):
    """The pipeline asks for a disc on either side (sand_brighter None): a bright bolt on a plate
    strewn with bright sand (none of it at the centre: the nodal circles lie farther out) is
    found; lines crossing at a bare centre and a sand heap with the lines leaving it are still
    no bolt (the lines break the plate's ring round them)."""
    bright = 255 - _top(disc=(b, 0.0), disc_level=60.0, lines=0)      # bright bolt, bright sand
    got = centre_disc(bright, C, R, None)
    assert got and got.radius_over_a == pytest.approx(b, abs=0.006)
    assert not centre_disc(bright, C, R, sand_brighter=True)           # the sandless side only
    for kw in (dict(), dict(blob=0.06), dict(lines=6)):
        got = centre_disc(_top(**kw), C, R, None)
        assert not got and got.details["reason"] in ("not round", "edge outside the bolt range")
