"""Light powder judged on its own map: verify.mound_scores (the density's ranks against each
mode's |w|) and identify's use of it to rank a powder reading's labels."""
from __future__ import annotations

import numpy as np
import pytest

from chladni_vision import physics
from chladni_vision.segment import plate_mask
from chladni_vision.verify import mound_scores, polar_evidence
from test_powder_rim import SIZE, C, R
from test_powder_rim import _powder as _mode_powder


def _powder(model, m, n, phi_deg=0.0, *, power=6, noise=0.0, seed=0, hub=None):
    """test_powder_rim's powder density of a mode, with grain noise added; and the plate."""
    d = _mode_powder(model, m, n, phi_deg, power, hub)
    if noise:
        d = d + noise * np.random.default_rng(seed).random(d.shape)
    plate = plate_mask((SIZE, SIZE), C, R)
    return np.clip(d, 0, 1).astype(np.float32) * plate, plate


def _scores(d, plate, hyps):
    return mound_scores(polar_evidence(d, plate, C, R), hyps)


@pytest.mark.parametrize("truth,other", [
    # the counts cannot tell these apart: a centre-held (0, n)'s rings and a free plate's (1, n)
    # share their radii within 0.01 a; a free (m, n) and a clamped (m, n - 1) their inner circles
    (("centre-held-plate", 0, 2, 0.02), ("free-plate", 1, 2, None)),
    (("centre-held-plate", 0, 3, None), ("free-plate", 1, 3, None)),
    (("free-plate", 3, 2, None), ("clamped-plate", 3, 1, None)),
    (("clamped-plate", 3, 1, None), ("free-plate", 3, 2, None)),
    (("clamped-membrane", 4, 1, None), ("clamped-membrane", 2, 1, None)),
])
@pytest.mark.parametrize("seed", [0, 1])
def test_the_mode_that_drew_the_powder_scores_highest(truth, other, seed):
    model, m, n, hub = truth
    d, plate = _powder(model, m, n, 20.0, noise=0.1, seed=seed, hub=hub)
    (right, _), (wrong, _) = _scores(d, plate, [truth, other])
    assert right > 0.4
    assert right > wrong + 0.02


@pytest.mark.parametrize("m,phi_deg", [(1, 35.0), (3, 7.0), (5, 31.0)])
def test_orientation_is_the_antinode_direction(m, phi_deg):
    d, plate = _powder("clamped-membrane", m, 2, phi_deg, noise=0.2)
    (score, phi), = _scores(d, plate, [("clamped-membrane", m, 2, None)])
    assert score > 0.4
    period = 180.0 / m
    err = (phi - phi_deg + period / 2) % period - period / 2
    assert abs(err) <= 1.0          # the polar grid's angular step


def test_radial_mode_has_no_orientation_and_a_missing_mode_scores_minus_one():
    d, plate = _powder("clamped-plate", 0, 2)
    (s0, phi0), (s_none, phi_none) = _scores(d, plate, [("clamped-plate", 0, 2, None),
                                                        ("free-plate", 0, 0, None)])
    assert s0 > 0.5 and phi0 is None
    assert (s_none, phi_none) == (-1.0, None)      # a free plate's (0, 0) is rigid motion


def test_no_powder_scores_zero():
    plate = plate_mask((SIZE, SIZE), C, R)
    d = np.zeros((SIZE, SIZE), np.float32)
    assert _scores(d, plate, [("clamped-plate", 2, 1, None)]) == [(0.0, None)]


@pytest.mark.slow
@pytest.mark.parametrize("n", [2, 3])
@pytest.mark.parametrize("seed", [1, 2])
def test_centre_held_rings_of_powder_are_no_free_plate_lobes(n, seed):
    """A centre-held plate's (0, n) in powder: its mound rings and a free plate's (1, n) lobes
    have the same nodal radii within 0.01 a, and a gap in a ring passes for a diameter's end;
    only the powder's map tells them apart (all four were read (1, n) before it was asked)."""
    from test_pipeline import _decode, _render

    from chladni_vision import analyse

    rend = _render("centre-held-plate", 0, n, particles="antinodes", grains=60000, seed=seed)
    res = analyse(_decode(rend), rig=rend.rig, camera=rend.camera)
    assert (res.status, res.m, res.n, res.model) == ("ok", 0, n, "centre-held-plate")
    assert res.particles == "antinodes"
    ev = res.details["identify"]["evidence"]
    assert ev["mound_score"] > 0.3


def _powder_measurement(m, radii):
    """A powder reading's Measurement: circles at ``radii`` (the valleys between mound rings),
    the comb undecided between m = 0 and m = 1 (a gap in a ring looks like a diameter's end)."""
    from chladni_vision.identify import Measurement

    return Measurement(m_scores={0: 0.3, 1: 0.3, 2: 0.1}, radii_over_a=np.asarray(radii, float),
                       radii_std_over_a=np.full(len(radii), 0.01), coverage=np.full(len(radii), 0.9),
                       particles="antinodes")


def test_identify_follows_the_powder_map_where_the_counts_tie():
    from chladni_vision.identify import identify

    radii = physics.get_mode("centre-held-plate", 0, 2).circle_radii_over_a
    meas = _powder_measurement(0, radii)
    d, plate = _powder("centre-held-plate", 0, 2, noise=0.1)
    pd = polar_evidence(d, plate, C, R)
    idf = identify(meas, mound=lambda hyps: mound_scores(pd, hyps))
    assert (idf.status, idf.m, idf.n, idf.model) == ("ok", 0, 2, "centre-held-plate")
    ev = idf.evidence
    assert ev["mound_score"] > 0.4
    assert ev["mound_rival"] < 0            # every other counts' mode explains the powder worse
    # the same reading judged on a free plate's (1, 2) lobes goes the other way
    d1, _ = _powder("free-plate", 1, 2, 30.0, noise=0.1)
    pd1 = polar_evidence(d1, plate, C, R)
    idf1 = identify(meas, mound=lambda hyps: mound_scores(pd1, hyps))
    assert (idf1.m, idf1.n) == (1, 2)
    # no map, no say: the evidence records none
    assert identify(meas).evidence["mound_score"] is None


def test_powder_that_no_mode_explains_is_no_single_mode():
    from chladni_vision.identify import MOUND_MIN, identify

    meas = _powder_measurement(0, physics.get_mode("centre-held-plate", 0, 2).circle_radii_over_a)
    low = identify(meas, mound=lambda hyps: [(MOUND_MIN - 0.05, None)] * len(hyps))
    assert not low and low.status == "not_a_single_mode" and "powder does not gather" in low.reason
    fair = identify(meas, mound=lambda hyps: [(MOUND_MIN + 0.05, None)] * len(hyps))
    assert fair
