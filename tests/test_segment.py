"""Segmentation: sand density/mask on top views, polarity, robustness, real photos."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from chladni_vision import physics
from chladni_vision.segment import SandMask, plate_mask, segment, to_grey
from sandbed import sand_top_view

REAL = Path(__file__).resolve().parents[2] / "shared" / "real" / "square-plate-photos"


def _nodal_distance(mode, phi_deg, shape, center, R):
    """Distance (over a) to the true nodal set (diameters and circles) at every pixel."""
    H, W = shape
    yy, xx = np.mgrid[:H, :W]
    x, y = (xx - center[0]) / R, (yy - center[1]) / R
    r = np.hypot(x, y)
    d = np.full(shape, np.inf)
    for rc in mode.circle_radii_over_a:
        d = np.minimum(d, np.abs(r - rc))
    for a in physics.diameter_angles_deg(mode.m, phi_deg):
        t = np.deg2rad(a)
        d = np.minimum(d, np.abs(x * np.sin(t) - y * np.cos(t)))
    return d, r


def _precision_recall(sm, truth, center, R, width):
    d, r = _nodal_distance(truth["mode"], truth["phi"], sm.mask.shape, center, R)
    inside = sm.plate_mask & (r > 0.15)
    near = (d < width) & inside
    m = sm.mask & inside
    precision = (m & near).sum() / max(m.sum(), 1)
    recall = (m & (d < 0.3 * width)).sum() / max(((d < 0.3 * width) & inside).sum(), 1)
    return precision, recall


CASES = {
    "white-on-black": dict(),
    "dark-on-light": dict(plate_level=200.0, sand_level=40.0, seed=2),
    "sparse-grains": dict(n_grains=4000, stray=0.02, seed=3),
    "uneven-light": dict(vignetting=0.6, gradient=0.8, seed=4),
    "strong-noise-jpeg": dict(noise=12.0, jpeg_quality=60, seed=5),
    "wide-lines": dict(line_width_over_a=0.07, n_grains=50000, seed=6),
    "broad-glare": dict(glare=1.5, seed=7),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_mask_follows_the_nodal_lines(case):
    kw = CASES[case]
    width = kw.get("line_width_over_a", 0.03)
    img, c, R, truth = sand_top_view("clamped-membrane", 3, 3, 17.0, size=420, **kw)
    truth["phi"] = 17.0
    sm = segment(img, c, R)
    assert sm and sm.particles == "nodes"
    assert sm.density.shape == img.shape[:2] and sm.density.dtype == np.float32
    assert 0.0 <= sm.density.min() and sm.density.max() <= 1.0
    assert not sm.mask[~sm.plate_mask].any()
    precision, recall = _precision_recall(sm, truth, c, R, width)
    assert precision > 0.8, f"{case}: {precision:.2f} of the mask lies off the nodal lines"
    assert recall > 0.6, f"{case}: only {recall:.2f} of the nodal lines' cores are in the mask"
    assert 0.02 < sm.coverage < 0.45


def test_coloured_sand_of_the_plate_brightness_needs_colour():
    # Red sand on a grey-green plate of the same luminance: grey shows nothing, colour does.
    plate_bgr, sand_bgr = (90.0, 120.0, 110.0), (40.0, 60.0, 210.0)
    img, c, R, truth = sand_top_view("clamped-membrane", 2, 2, 5.0, size=400,
                                     colour=(plate_bgr, sand_bgr), seed=8)
    truth["phi"] = 5.0
    sm = segment(img, c, R)
    assert sm and sm.particles == "nodes"
    precision, recall = _precision_recall(sm, truth, c, R, 0.03)
    assert precision > 0.8 and recall > 0.6
    g = to_grey(img)
    assert g.shape == img.shape[:2] and g.dtype == np.float32


@pytest.mark.parametrize("model,m,n", [
    ("clamped-membrane", 1, 2),
    pytest.param("clamped-membrane", 0, 2, marks=pytest.mark.xfail(strict=True, reason=(
        "open: the test bed's centre heap is a solid disc ~0.5 a across (|u|^6 of J_0), which "
        "the block background and even the 0.35 a envelope take in (centre density 0.0 x the "
        "mean on both), so neither the m = 0 centre test nor radial_mounds can see it"))),
    pytest.param("free-plate", 2, 1, marks=pytest.mark.xfail(strict=True, reason=(
        "open: the block background takes in most of the mounds (mask 4 % of the plate), so the "
        "shape test vetoes the physics test; these mounds are also sharply peaked (the test "
        "bed's |u|^6), so their angular overtones (0.39) are too strong for smooth_mounds"))),
    ("clamped-plate", 3, 2)])
def test_polarity_nodes_and_antinodes(model, m, n):
    nodes = segment(*sand_top_view(model, m, n, 12.0, size=400, seed=9)[:3])
    anti = segment(*sand_top_view(model, m, n, 12.0, size=400, particles="antinodes",
                                  n_grains=60000, seed=9)[:3])
    assert nodes.particles == "nodes"
    assert anti.particles == "antinodes"


def _polar(profile_of_theta):
    """A (360 angle x 100 radius) polar warp whose every column is the given angular profile."""
    th = np.deg2rad(np.arange(360))
    return np.repeat(profile_of_theta(th)[:, None], 100, axis=1).astype(np.float32)


def test_angular_harmonics_tell_a_comb_of_lines_from_smooth_mounds():
    from chladni_vision.segment import _angular_harmonics

    m = 4
    # heavy sand: 2m lines 0.05 a wide at ~0.6 a (a Gaussian of sigma 2 deg) on a faint floor
    d = np.deg2rad((np.arange(360)[:, None] - np.arange(2 * m)[None] * 180.0 / m + 180.0) % (180.0 / m)
                   - 90.0 / m)
    lines = _polar(lambda th: 0.05 + np.exp(-0.5 * (d / np.deg2rad(2.0)) ** 2).max(axis=1))
    # powder: density ~ |u| ~ |cos m theta| between the same lines
    mounds = _polar(lambda th: np.abs(np.cos(m * th)))
    hl, hm = _angular_harmonics(lines), _angular_harmonics(mounds)
    assert hl["angular_harmonic"] == hm["angular_harmonic"] == 2 * m
    assert hl["overtone_ratio"] > 1.0 and hl["harmonic_share"] < 0.5     # (the overtones say it)
    # |cos|: the overtones 4m, 6m at 1/5 and 3/35 of the 2m-th harmonic's amplitude
    assert abs(hm["overtone_ratio"] - ((1 / 5) ** 2 + (3 / 35) ** 2)) < 0.002
    assert hm["harmonic_share"] > 0.9
    assert hm["harmonic_coherence"] > 0.99 and hl["harmonic_coherence"] > 0.99
    # the same mounds turning with the radius (one period over 0.3..0.9 a): no mode of a disc
    th, r = np.deg2rad(np.arange(360))[:, None], (np.arange(100)[None] + 0.5) / 100
    spiral = np.abs(np.cos(m * th - 2 * np.pi * (r - 0.3) / 0.6)).astype(np.float32)
    assert _angular_harmonics(spiral)["harmonic_coherence"] < 0.2


def test_smooth_mounds_needs_an_even_order_of_at_least_two_diameters():
    from chladni_vision.segment import (MOUND_HARMONIC_COHERENCE, MOUND_HARMONIC_SHARE, MOUND_OVERTONE_RATIO,
                                        smooth_mounds)

    ok = {"angular_harmonic": 8, "harmonic_share": MOUND_HARMONIC_SHARE + 0.05,
          "overtone_ratio": MOUND_OVERTONE_RATIO - 0.05, "harmonic_coherence": MOUND_HARMONIC_COHERENCE + 0.05}
    assert smooth_mounds(ok)
    # lines crossing the annuli obliquely (the phase drifts with the radius): no mode of a disc
    assert not smooth_mounds({**ok, "harmonic_coherence": MOUND_HARMONIC_COHERENCE - 0.05})
    assert not smooth_mounds({**ok, "angular_harmonic": 2})     # m = 1: a lopsided light does it
    assert not smooth_mounds({**ok, "angular_harmonic": 9})     # odd: not cos(m theta) about the centre
    assert not smooth_mounds({**ok, "harmonic_share": MOUND_HARMONIC_SHARE - 0.05})
    assert not smooth_mounds({**ok, "overtone_ratio": MOUND_OVERTONE_RATIO + 0.05})


@pytest.mark.parametrize("model,m,n", [("clamped-membrane", 5, 1), ("clamped-membrane", 4, 2)])
def test_wide_heavy_sand_lines_are_a_comb_and_powder_mounds_are_smooth(model, m, n):
    # Heavy sand in wide lines (0.06 a) and powder of the same mode: the angular spectrum of the
    # density tells them apart (dev: isolated mounds of a (5, 1) mode were read as heavy sand).
    sand = segment(*sand_top_view(model, m, n, 7.0, size=400, line_width_over_a=0.06,
                                  n_grains=40000, seed=3)[:3])
    powder = segment(*sand_top_view(model, m, n, 7.0, size=400, particles="antinodes",
                                    n_grains=30000, noise=6.0, seed=3)[:3])
    assert sand.particles == "nodes" and not sand.details["smooth_mounds"]
    assert sand.details["angular_harmonic"] == 2 * m and sand.details["overtone_ratio"] > 0.5
    assert powder.particles == "antinodes" and powder.details["smooth_mounds"]
    assert powder.details["angular_harmonic"] == 2 * m and powder.details["overtone_ratio"] < 0.25
    assert powder.details["harmonic_coherence"] > 0.95


@pytest.mark.parametrize("model,m,n", [("centre-held-plate", 0, 2), ("centre-held-plate", 0, 3)])
def test_wide_sand_rings_are_nodes_not_mounds(model, m, n):
    # Heavy sand in wide rings (0.06 a) round a bright centre bolt: the centre and shape tests
    # alone say "mounds"; the rings' width against their spacing (~0.2) says nodal circles.
    img, c, R, _ = sand_top_view(model, m, n, 0.0, size=400, line_width_over_a=0.06, seed=9)
    sm = segment(img, c, R)
    assert sm.details["n_rings"] == n and sm.details["ring_duty"] < 0.22
    assert sm.particles == "nodes"
    # powder of an m = 0 mode fills much of the gap between two nodal circles
    from chladni_vision.segment import _ring_duty

    img, c, R, _ = sand_top_view("free-plate", 0, 3, 0.0, size=400, particles="antinodes",
                                 n_grains=60000, seed=9)
    anti = segment(img, c, R, particles="antinodes")
    duty, rings = _ring_duty(anti.density, anti.plate_mask, c, R)
    assert rings == 2 and duty > 0.3


@pytest.mark.parametrize("model,m,n", [("free-plate", 2, 1), ("clamped-plate", 3, 2),
                                     ("clamped-membrane", 1, 2)])
def test_powder_mounds_come_out_whole(model, m, n):
    # Powder mounds are up to ~0.3 a wide: the background must not ride up on them. Density on
    # the mound cores (|u| > 0.7 max) high, on the nodal bands between them (|u| < 0.1) low.
    img, c, R, truth = sand_top_view(model, m, n, 12.0, size=400, particles="antinodes",
                                     n_grains=60000, seed=9)
    sm = segment(img, c, R, particles="antinodes")
    H, W = img.shape[:2]
    yy, xx = np.mgrid[:H, :W]
    x, y = (xx - c[0]) / R, (yy - c[1]) / R
    r = np.hypot(x, y)
    u = np.abs(physics.mode_shape(truth["mode"], np.minimum(r, 1.0), np.arctan2(y, x), 12.0))
    u /= u[r < 0.97].max()
    mounds, bands = sm.plate_mask & (u > 0.7), sm.plate_mask & (u < 0.1)
    assert sm.density[mounds].mean() > 0.4
    assert sm.density[bands].mean() < 0.06
    assert sm.details["background"] == "envelope"


def test_empty_plate_is_falsy_with_a_reason():
    rng = np.random.default_rng(0)
    size, R = 300, 120.0
    yy, xx = np.mgrid[:size, :size]
    img = 60 + 20 * (xx / size) + rng.normal(0, 3, (size, size))
    sm = segment(np.clip(img, 0, 255).astype(np.uint8), ((size - 1) / 2, (size - 1) / 2), R)
    assert isinstance(sm, SandMask)
    assert not sm and sm.reason and sm.status == "no_pattern"
    assert sm.coverage == 0.0 and not sm.mask.any()


def test_plate_mask_rim_and_bolt():
    pm = plate_mask((201, 201), (100.0, 100.0), 100.0, rim_margin=0.1, bolt_radius_over_a=0.2)
    assert pm[100, 100 + 50] and not pm[100, 100 + 95] and not pm[100, 100 + 15]
    # area within 1 % of the annulus 0.2 < r < 0.9
    assert abs(pm.sum() - np.pi * (90 ** 2 - 20 ** 2)) < 0.01 * np.pi * 90 ** 2


@pytest.mark.parametrize("kwargs,word", [
    (dict(top_image=np.zeros((5, 5))), "top_image"),
    (dict(top_image=np.zeros((50, 50, 2))), "top_image"),
    (dict(center_px=(1.0,)), "center_px"),
    (dict(center_px=(np.nan, 2.0)), "center_px"),
    (dict(radius_px=-3.0), "radius_px"),
    (dict(rim_margin=0.7), "rim_margin"),
    (dict(particles="dust"), "particles"),
])
def test_bad_input_names_the_parameter(kwargs, word):
    args = dict(top_image=np.zeros((64, 64), np.uint8), center_px=(32.0, 32.0), radius_px=30.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=word):
        segment(args.pop("top_image"), args.pop("center_px"), args.pop("radius_px"), **args)


@pytest.mark.real
@pytest.mark.skipif(not REAL.is_dir(), reason="real photos not available")
@pytest.mark.parametrize("i", range(1, 11))
def test_real_square_plate_photos(i, tmp_path_factory):
    import cv2

    path = REAL / f"data_{i}.jpg"
    if not path.exists():
        pytest.skip(f"{path} missing")
    img = cv2.imread(str(path), cv2.IMREAD_REDUCED_GRAYSCALE_2)
    h, w = img.shape
    sm = segment(img, ((w - 1) / 2, (h - 1) / 2), w / 2, rim_margin=0.0)
    assert sm and sm.particles == "nodes"
    # white sand on black steel: sparse lines, the mask on the bright grains
    assert 0.03 < sm.coverage < 0.35
    grey = img.astype(float)
    on, off = grey[sm.mask].mean(), grey[sm.plate_mask & ~sm.mask].mean()
    assert on > off + 20
    out = Path("/tmp") / "chladni-segment-real"
    out.mkdir(exist_ok=True)
    cv2.imwrite(str(out / f"data_{i}_mask.png"), np.hstack([img, (sm.mask * 255).astype(np.uint8)]))


# ------------------------------------------------------------------ coloured sand, colour decode

ISO_LUMINANT = ((90.0, 120.0, 110.0), (40.0, 60.0, 210.0))   # red sand on a grey-green plate (BGR)


def test_colour_gain_tells_coloured_sand_from_grey():
    from chladni_vision.segment import COLOUR_GAIN_MIN, colour_gain

    img, c, R, _ = sand_top_view("clamped-membrane", 2, 2, 5.0, size=400, colour=ISO_LUMINANT, seed=8)
    disc = plate_mask(img.shape[:2], c, R, rim_margin=0.15)
    small = img[::4, ::4]          # what a reduced decode gives (lines a few px wide)
    assert colour_gain(small, disc[::4, ::4], 1.5) > COLOUR_GAIN_MIN + 1.0
    grey, c, R, _ = sand_top_view("clamped-membrane", 2, 2, 5.0, size=400, seed=8)
    bgr = np.repeat(grey[..., None], 3, axis=2)
    assert abs(colour_gain(bgr[::4, ::4], disc[::4, ::4], 1.5) - 1.0) < 0.02
    assert colour_gain(grey, disc, 1.5) == 1.0


def test_colour_axis_is_measured_on_the_plate():
    # A table with strong colour texture round the plate must not steer the projection.
    img, c, R, truth = sand_top_view("clamped-membrane", 2, 2, 5.0, size=400, colour=ISO_LUMINANT, seed=8)
    truth["phi"] = 5.0
    rng = np.random.default_rng(1)
    off = ~plate_mask(img.shape[:2], c, R, rim_margin=-0.02)
    # colour noise across the sand-vs-plate colour difference (-50, -60, 100): a projection on
    # the table's axis would show no sand at all
    axis = np.array([2.0, -1.0, 0.4]) / np.linalg.norm([2.0, -1.0, 0.4])
    table = np.clip(128 + rng.normal(0, 50, img.shape[:2])[..., None] * axis, 0, 255)
    img = img.copy()
    img[off] = table[off].astype(np.uint8)
    sm = segment(img, c, R)
    assert sm and sm.particles == "nodes"
    precision, recall = _precision_recall(sm, truth, c, R, 0.03)
    assert precision > 0.8 and recall > 0.6


def test_reduced_colour_decode(tmp_path):
    import cv2

    from chladni_vision.io import read_reduced_colour

    img, *_ = sand_top_view("clamped-membrane", 2, 2, 5.0, size=203, colour=ISO_LUMINANT, seed=8)
    path = tmp_path / "photo.jpg"
    cv2.imwrite(str(path), img)
    small = read_reduced_colour(path, 4)
    assert small.shape == (51, 51, 3)
    assert np.abs(small.astype(float).mean(axis=(0, 1)) - img.mean(axis=(0, 1))).max() < 3.0
    assert read_reduced_colour(tmp_path / "photo.dng", 4) is None
    with pytest.raises(ValueError, match="factor"):
        read_reduced_colour(path, 3)


# ---------------------------------------------------------------- fast paths (speed) are exact

def test_plate_mask_cache_hands_out_independent_copies():
    """The masks are cached per geometry (every pipeline top view shares one): a caller that
    writes into the mask it got must not change the next caller's."""
    a = plate_mask((101, 101), (50.0, 50.0), 40.0, rim_margin=0.1)
    assert a.flags.writeable and a[50, 50]
    a[:] = False
    b = plate_mask((101, 101), (50.0, 50.0), 40.0, rim_margin=0.1)
    assert b[50, 50] and abs(int(b.sum()) - np.pi * 36 ** 2) < 0.01 * np.pi * 36 ** 2
    sm = segment(np.full((101, 101), 90, np.uint8), (50.0, 50.0), 40.0)
    sm.plate_mask[:] = False                            # the result's mask is its own too
    assert segment(np.full((101, 101), 90, np.uint8), (50.0, 50.0), 40.0).plate_mask[50, 50]


def test_hough_chords_match_the_accumulator_of_hough_line():
    from skimage.transform import hough_line

    from chladni_vision.segment import _hough_chords

    shape, (cx, cy), Rs = (173, 181), (88.3, 84.1), 70.0
    thetas = np.linspace(-np.pi / 2, np.pi / 2, 180, endpoint=False)
    acc, ang, dist = hough_line(np.zeros(shape, bool), thetas)
    long_, chord1 = _hough_chords(shape, cx, cy, Rs)
    assert long_.shape == acc.shape == chord1.shape
    rho = dist[:, None] - (cx * np.cos(ang) + cy * np.sin(ang))[None, :]
    chord = 2.0 * np.sqrt(np.clip(Rs * Rs - rho * rho, 0, None))
    assert np.array_equal(long_, chord > 0.6 * Rs) and np.array_equal(chord1, np.maximum(chord, 1))
    # a line through the centre: its chord is the diameter
    j = int(np.argmin(np.abs(ang)))
    i = int(np.argmin(np.abs(dist - cx * np.cos(ang[j]) - cy * np.sin(ang[j]))))
    assert abs(chord1[i, j] - 2 * Rs) < 1.0


@pytest.mark.parametrize("chunk,n_chunks", [(10, 5), (7, 5), (4, 3), (6, 4), (50, 5)])
def test_running_median_cols_equals_median_of_chunks_then_median_filter(chunk, n_chunks):
    from scipy import ndimage

    from chladni_vision.segment import _running_median_cols

    rng = np.random.default_rng(chunk)
    S = np.round(rng.normal(size=(9, 123)), 1).astype(np.float32)      # ties too
    got = _running_median_cols(S, chunk, n_chunks)
    nch = -(-S.shape[1] // chunk)
    Sp = np.pad(S, ((0, 0), (0, nch * chunk - S.shape[1])), mode="edge")
    M = ndimage.median_filter(np.median(Sp.reshape(9, nch, chunk), axis=2),
                              size=(1, min(n_chunks, nch)), mode="nearest")
    pos = np.clip((np.arange(S.shape[1]) - 0.5 * (chunk - 1)) / chunk, 0, nch - 1)
    i0 = np.minimum(pos.astype(np.int64), max(nch - 2, 0))
    w = pos - i0
    want = M[:, i0] * (1 - w) + M[:, np.minimum(i0 + 1, nch - 1)] * w
    assert got.shape == S.shape and np.array_equal(got, want)


@pytest.mark.parametrize("shape,b", [((70, 90), 16), ((70, 90), 13), ((64, 64), 8), ((33, 47), 5)])
def test_block_percentiles_equal_per_block_percentiles_of_the_samples(shape, b):
    from chladni_vision.segment import _block_percentiles

    rng = np.random.default_rng(b)
    img = rng.normal(100, 20, shape).astype(np.float32)
    valid = plate_mask(shape, (shape[1] / 2, shape[0] / 2), 0.45 * max(shape), rim_margin=0.0)
    lo, med = _block_percentiles(img, valid, b, (0.15, 0.5))
    st = 2 if b >= 12 else 1
    bs = -(-b // st)
    for I in range(lo.shape[0]):
        for J in range(lo.shape[1]):
            rows = [r for r in range(I * b, I * b + b, st)]
            cols = [c for c in range(J * b, J * b + b, st)]
            v = np.array([img[r, c] for r in rows for c in cols
                          if r < shape[0] and c < shape[1] and valid[r, c]])
            if v.size < 0.25 * bs * bs:
                assert np.isnan(lo[I, J]) and np.isnan(med[I, J])
                continue
            v.sort()
            for q, got in ((0.15, lo), (0.5, med)):
                assert got[I, J] == v[int(np.clip(np.round(q * (v.size - 1)), 0, bs * bs - 1))]


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_median_rows_is_np_median(dtype):
    from chladni_vision.segment import _median_rows

    rng = np.random.default_rng(3)
    for n in (1, 2, 7, 64, 315):
        X = np.round(rng.normal(size=(5, n)), 1).astype(dtype)
        X[3, 0] = np.nan                                  # a NaN row stays NaN, as np.median's
        want, got = np.median(X, axis=1), _median_rows(X)
        assert got.dtype == want.dtype and np.array_equal(got, want, equal_nan=True)


@pytest.mark.parametrize("r0", [0.0, 40.0, 70.0])        # 70: the strip's sides leave the plate
def test_strip_rows_equal_those_rows_of_the_whole_strip(r0):
    from chladni_vision.segment import _strip, _strip_geometry

    rng = np.random.default_rng(int(r0))
    g = rng.normal(100, 10, (180, 190)).astype(np.float32)
    c, R = (95.0, 90.0), 80.0
    plate_u8 = plate_mask(g.shape, c, R).astype(np.uint8)
    half, edge, chunk = _strip_geometry(R)
    rows = np.r_[0:edge, half - 3 * edge:half + 3 * edge + 1, 2 * half + 1 - edge:2 * half + 1]
    whole = _strip(g, plate_u8, c, R, 0.4, r0, half, edge, chunk)
    part = _strip(g, plate_u8, c, R, 0.4, r0, half, edge, chunk, rows=rows)
    assert whole["rows"] is None and np.array_equal(part["rows"], rows)
    assert np.array_equal(part["cols"], whole["cols"])
    assert np.array_equal(part["C"], whole["C"][rows])


@pytest.mark.parametrize("r0", [0.0, 70.0])
def test_strip_samples_off_the_plate_take_an_on_plate_neighbour_along_s(r0):
    import cv2

    from chladni_vision.segment import _running_median_cols, _strip, _strip_geometry

    rng = np.random.default_rng(7)
    g = rng.normal(100, 10, (180, 190)).astype(np.float32)
    c, R = (95.0, 90.0), 80.0
    plate_u8 = plate_mask(g.shape, c, R, bolt_radius_over_a=0.1).astype(np.uint8)
    half, edge, chunk = _strip_geometry(R)
    st = _strip(g, plate_u8, c, R, 0.4, r0, half, edge, chunk)
    # reference: sample the whole strip, then move each off-plate sample to the nearest
    # on-plate one along s before it (else the first after it), column by column
    mx, my, cols = st["mx"], st["my"], st["cols"]
    V = cv2.remap(plate_u8, mx, my, cv2.INTER_NEAREST, borderValue=0)[:, cols] > 0
    S = cv2.remap(g, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)[:, cols]
    assert not V.all()                              # the corners (and the bolt) leave the plate
    for j in range(S.shape[1]):
        on = np.flatnonzero(V[:, j])
        for i in np.flatnonzero(~V[:, j]):
            below, above = on[on < i], on[on > i]
            S[i, j] = S[below[-1] if below.size else above[0], j]
    P = _running_median_cols(S, chunk, 5)
    frac = (st["sft"][:, None] + half) / (2.0 * half)
    want = P - (P[:edge].mean(axis=0)[None] * (1 - frac) + P[-edge:].mean(axis=0)[None] * frac)
    assert np.array_equal(st["C"], want)


@pytest.mark.parametrize("k", [3, 5])
def test_block_median_is_ndimage_median_filter(k):
    from scipy import ndimage

    from chladni_vision.segment import _block_median

    rng = np.random.default_rng(k)
    for shape in ((44, 44), (7, 3), (2, 9)):
        x = np.round(rng.normal(size=shape), 1)                   # ties too
        for dt in (np.float64, np.float32):
            want = ndimage.median_filter(x.astype(dt), size=k, mode="nearest")
            got = _block_median(x.astype(dt), k)
            assert got.dtype == want.dtype and np.array_equal(got, want)


# ------------------------------------------------------------------ m = 0 powder: the centre heap

def _lopsided_m0_powder(size=400, tilt=2.0, stray=0.15, n_grains=10000, seed=0):
    """Powder of a simply supported (0, 1) mode: a heap at the centre (J_0's maximum) and a mound
    ring at ~0.7 a, heaped unevenly round the ring ((1 + cos theta)^tilt: a plate driven a little
    off level), with stray grains everywhere. Returns (grey uint8, centre, radius)."""
    import cv2

    rng = np.random.default_rng(seed)
    R, c = 0.42 * size, (size - 1) / 2
    yy, xx = np.mgrid[:size, :size]
    x, y = (xx - c) / R, (yy - c) / R
    r, th = np.hypot(x, y), np.arctan2(y, x)
    on = r < 1
    p = (np.exp(-(r / 0.09) ** 2) + np.exp(-((r - 0.7) / 0.08) ** 2) * (1 + np.cos(th)) ** tilt) * on
    p = (1 - stray) * p / p.sum() + stray * on / on.sum()
    idx = rng.choice(p.size, n_grains, p=p.ravel())
    canvas = np.zeros(p.size, np.float32)
    np.add.at(canvas, idx, 1.0)
    cover = 1 - np.exp(-cv2.GaussianBlur(canvas.reshape(p.shape), (0, 0), 0.7) * 2.0)
    img = np.where(on, 45.0, 90.0) + 165.0 * cover * on + rng.normal(0, 3, p.shape)
    return np.clip(img, 0, 255).astype(np.uint8), (c, c), R


@pytest.mark.parametrize("seed", [0, 1])
def test_m0_powder_heap_at_the_centre_is_mounds(seed):
    # Uneven powder round the ring gives the pattern some angular variance (angular_fraction
    # > 0.05) and stray grains make the rays look continuous enough (> 0.06), so the m >= 1 ray
    # test says "lines"; the round heap at the centre, where heavy sand leaves an m = 0 plate
    # bare and where every m >= 1 mode has a node, says powder.
    img, c, R = _lopsided_m0_powder(seed=seed)
    sm = segment(img, c, R)
    d = sm.details
    assert 0.05 < d["angular_fraction"] < 0.15 and d["ray_continuity"] > 0.06
    assert d["centre_ratio"] > 3.0 and d["centre_anisotropy"] < 0.15
    assert d.get("radial_mounds") and sm.particles == "antinodes"


def test_ring_duty_counts_a_heap_at_the_centre():
    from chladni_vision.segment import _ring_duty

    size, R = 400, 160.0
    c = ((size - 1) / 2, (size - 1) / 2)
    yy, xx = np.mgrid[:size, :size]
    r = np.hypot(xx - c[0], yy - c[1]) / R
    plate = r < 0.98
    sig = 0.06
    heap, ring = np.exp(-0.5 * (r / sig) ** 2), np.exp(-0.5 * ((r - 0.6) / sig) ** 2)
    dens = ((heap + ring) * plate).astype(np.float32)
    duty, rings = _ring_duty(dens, plate, c, R, with_centre=True)
    # the heap counts as a ring at r = 0, as wide as its full width at half height (2.355 sigma,
    # both sides of the centre), spaced 0.6 a from the ring
    assert rings == 2 and abs(duty - 2.355 * sig / 0.6) < 0.02
    assert np.isnan(_ring_duty(dens, plate, c, R)[0])          # (one ring without the heap)
    duty, rings = _ring_duty((ring * plate).astype(np.float32), plate, c, R, with_centre=True)
    assert np.isnan(duty)                                       # no heap at the centre


def test_centre_anisotropy_tells_a_diameter_from_a_heap():
    from chladni_vision.segment import _polarity_features

    size, R = 400, 160.0
    c = ((size - 1) / 2, (size - 1) / 2)
    yy, xx = np.mgrid[:size, :size]
    x, y = (xx - c[0]) / R, (yy - c[1]) / R
    plate = np.hypot(x, y) < 0.98
    line = (np.abs(x * np.sin(0.4) - y * np.cos(0.4)) < 0.025) & plate     # 0.05 a wide
    heap = np.exp(-0.5 * (np.hypot(x, y) / 0.06) ** 2) * plate
    a_line = _polarity_features(line.astype(np.float32), plate, c, R)["centre_anisotropy"]
    a_heap = _polarity_features(heap.astype(np.float32), plate, c, R)["centre_anisotropy"]
    assert a_line > 0.4 and a_heap < 0.05


def _dense_diameters_view(seed, motion_px):
    """A free plate (2, 0): two thin (0.015 a) lines of white sand so dense that they are flat
    white bands without grain texture, grainy clumps scattered over the plate, optionally
    smeared by motion blur (dev easy0030)."""
    import cv2

    img, c, R, truth = sand_top_view("free-plate", 2, 0, 14.0, size=420, line_width_over_a=0.015,
                                     n_grains=60000, stray=0.1, noise=2.0, seed=seed)
    rng = np.random.default_rng(seed + 100)
    img = img.astype(np.float32)
    for _ in range(40):                  # clumps: heaps of grains, textured unlike the lines
        rr, tt = np.sqrt(rng.uniform(0.04, 0.8)) * R, rng.uniform(0, 2 * np.pi)
        xs = np.round(c[0] + rr * np.cos(tt) + rng.normal(0, 4, 80)).astype(int)
        ys = np.round(c[1] + rr * np.sin(tt) + rng.normal(0, 4, 80)).astype(int)
        img[ys, xs] = np.maximum(img[ys, xs], rng.uniform(150, 230, 80))
    if motion_px:
        k = np.zeros((motion_px, motion_px), np.float32)
        k[motion_px // 2, :] = 1.0
        rot = cv2.getRotationMatrix2D(((motion_px - 1) / 2, (motion_px - 1) / 2), 58.0, 1.0)
        k = cv2.warpAffine(k, rot, (motion_px, motion_px))
        img = cv2.filter2D(img, -1, k / k.sum())
    return np.clip(img, 0, 255).astype(np.uint8), c, R, truth


@pytest.mark.parametrize("motion_px", [0, 8])
def test_smooth_dense_diameters_crossing_at_the_centre_are_not_streaks(motion_px):
    # Each line alone is as smooth as a specular streak and passes through the centre; two such
    # bands crossing there are nodal diameters, and both must stay in the mask.
    img, c, R, truth = _dense_diameters_view(0, motion_px)
    sm = segment(img, c, R)
    assert sm and sm.particles == "nodes"
    yy, xx = np.mgrid[:img.shape[0], :img.shape[1]]
    x, y = (xx - c[0]) / R, (yy - c[1]) / R
    r = np.hypot(x, y)
    for a in physics.diameter_angles_deg(2, 14.0):
        t = np.deg2rad(a)
        core = (np.abs(x * np.sin(t) - y * np.cos(t)) < 0.004) & (r > 0.15) & (r < 0.9)
        assert sm.mask[core].mean() > 0.9, f"the diameter at {a:.0f} deg was lost"
        assert np.median(sm.density[core]) > 0.5
    assert not any(b["removed"] for b in sm.details.get("streaks", []))


@pytest.mark.parametrize("seed", [0, 1])
def test_dark_diameter_inside_a_removed_glare_band_survives(seed):
    # Dark sand on a light plate, (2, 1) with diameters at 10 and 100 deg; a smooth bright glare
    # band (0.025 a sigma) runs at 4 deg, 0.08 a off the centre, so the 10 deg diameter lies
    # inside it over most of the plate (dev bolted0013). The band is removed as a streak; the
    # sand line in it must not go with it.
    img, c, R, _ = sand_top_view("clamped-membrane", 2, 1, -35.0, size=420, plate_level=150.0,
                                 sand_level=40.0, n_grains=25000, seed=seed)
    yy, xx = np.mgrid[:img.shape[0], :img.shape[1]]
    x, y = (xx - c[0]) / R, (yy - c[1]) / R
    r = np.hypot(x, y)
    tb = np.deg2rad(4.0)
    s = -x * np.sin(tb) + y * np.cos(tb) - 0.08        # across the band (over a)
    img = np.clip(img + 70.0 * np.exp(-0.5 * (s / 0.025) ** 2), 0, 255).astype(np.uint8)
    sm = segment(img, c, R)
    assert sm and not sm.details["sand_brighter"]
    assert any(b["removed"] for b in sm.details.get("streaks", []))
    t = np.deg2rad(10.0)
    core = (np.abs(x * np.sin(t) - y * np.cos(t)) < 0.005) & (r > 0.15) & (r < 0.9) & (np.abs(s) < 0.03)
    assert core.sum() > 100
    assert sm.mask[core].mean() > 0.8
    assert np.median(sm.density[core]) > 0.3
