"""Geometry: polar warp, diameter scores, circles/diameters on test-bed and rendered top views."""
from __future__ import annotations

import numpy as np
import pytest

from chladni_vision.geometry import (M_MIN_SCORE, M_SHARPNESS, NodalCircle, NodalGeometry,
                                     Polar, NodalDiameter, diameter_scores, hub_band_circles,
                                     lone_diameter_doubt, m_evidence, measure, nodal_evidence,
                                     line_exclusion, pick_m, polar_maps, polar_warp,
                                     radial_profile, streak_along)
from chladni_vision.segment import segment
from sandbed import sand_top_view


def _angle_errors(got, truth):
    got = np.asarray(got, float)
    return [float(np.min(np.abs((got - a + 90.0) % 180.0 - 90.0))) for a in truth]


def test_polar_warp_convention():
    img = np.zeros((201, 201), np.float32)
    img[100, 160] = 1.0          # r = 60 px at 0 deg
    img[130, 100] = 2.0          # r = 30 px at 90 deg (y down)
    p = polar_warp(img, (100.0, 100.0), 100.0, n_r=100, n_theta=360)
    i, j = np.unravel_index(np.argmax(p.values == p.values.max()), p.values.shape)
    assert (p.theta_deg[i], p.r_over_a[j]) == (90.0, 0.3)
    row0 = p.values[0]
    assert abs(p.r_over_a[int(np.argmax(row0))] - 0.6) < 1e-9


def test_polar_valid_is_cached_on_the_masks_bits_and_the_grid():
    # The plate mask's polar warp is cached (the same disc photo after photo): a second warp
    # with an equal mask (another array) reuses it, read-only; a mask that differs in one
    # pixel, another grid or another centre gets its own warp, equal to an uncached remap.
    import cv2

    from chladni_vision import geometry as G

    yy, xx = np.mgrid[:121, :121]
    disc = (xx - 60.3) ** 2 + (yy - 59.8) ** 2 < 50.0 ** 2
    img = np.random.default_rng(1).random((121, 121)).astype(np.float32)

    def uncached(mask, c, n_r, n_theta):
        mx, my = polar_maps(c, 55.0, n_r, n_theta)
        return cv2.remap(mask.astype(np.float32), mx, my, cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT) > 0.5

    G._VALID_CACHE.clear()
    p1 = polar_warp(img, (60.0, 60.0), 55.0, valid=disc, n_r=80, n_theta=180)
    p2 = polar_warp(img * 2, (60.0, 60.0), 55.0, valid=disc.copy(), n_r=80, n_theta=180)
    assert p2.valid is p1.valid and not p1.valid.flags.writeable
    assert np.array_equal(p2.values, 2 * p1.values)
    np.testing.assert_array_equal(p1.valid, uncached(disc, (60.0, 60.0), 80, 180))
    holed = disc.copy()
    holed[60, 40:81] = False                  # a one-pixel-wide cut through the disc
    p3 = polar_warp(img, (60.0, 60.0), 55.0, valid=holed, n_r=80, n_theta=180)
    np.testing.assert_array_equal(p3.valid, uncached(holed, (60.0, 60.0), 80, 180))
    assert p3.valid.sum() < p1.valid.sum()
    for c, n_r, n_theta in [((60.0, 60.0), 60, 180), ((60.0, 60.0), 80, 90), ((58.5, 61.0), 80, 180)]:
        p4 = polar_warp(img, c, 55.0, valid=disc, n_r=n_r, n_theta=n_theta)
        np.testing.assert_array_equal(p4.valid, uncached(disc, c, n_r, n_theta))
    # a fractional (float) mask is warped as it is, never cached
    soft = disc * np.float32(0.6)
    n_cached = len(G._VALID_CACHE)
    p5 = polar_warp(img, (60.0, 60.0), 55.0, valid=soft, n_r=80, n_theta=180)
    np.testing.assert_array_equal(p5.valid, uncached(soft, (60.0, 60.0), 80, 180))
    assert len(G._VALID_CACHE) == n_cached


@pytest.mark.parametrize("interp", ["linear", "nearest"])
def test_cached_polar_maps_give_warp_polars_very_pixels(interp):
    # The maps are cached and remapped instead of cv2.warpPolar (which rebuilds them each
    # call): same pixels, off-grid centres and odd sizes included, values and masks alike.
    import cv2

    rng = np.random.default_rng(3)
    flag = cv2.INTER_LINEAR if interp == "linear" else cv2.INTER_NEAREST
    for _ in range(6):
        h, w = rng.integers(80, 400, 2)
        img = rng.random((h, w)).astype(np.float32)
        c = (float(rng.uniform(0, w)), float(rng.uniform(0, h)))
        R, n_r, n_t = float(rng.uniform(20, 300)), int(rng.integers(50, 400)), int(rng.choice([120, 360]))
        for im in (img, (img > 0.5).astype(np.uint8)):
            ref = cv2.warpPolar(im, (n_r, n_t), c, R, cv2.WARP_POLAR_LINEAR | flag | cv2.WARP_FILL_OUTLIERS)
            got = cv2.remap(im, *polar_maps(c, R, n_r, n_t), flag, borderMode=cv2.BORDER_CONSTANT)
            assert np.array_equal(ref, got)
    p = polar_warp(img, c, R, valid=img > 0.2, n_r=n_r, n_theta=n_t)
    flags = cv2.WARP_POLAR_LINEAR | cv2.INTER_LINEAR | cv2.WARP_FILL_OUTLIERS
    assert np.array_equal(p.values, cv2.warpPolar(img, (n_r, n_t), c, R, flags))
    assert np.array_equal(p.valid, cv2.warpPolar((img > 0.2).astype(np.float32), (n_r, n_t), c, R, flags) > 0.5)


def test_line_exclusion_is_the_band_round_each_diameter():
    n_r, n_t = 300, 360
    pol = Polar(np.zeros((n_t, n_r)), np.ones((n_t, n_r), bool), np.arange(n_r) / n_r,
                np.arange(n_t) * (360.0 / n_t))
    th, r = np.deg2rad(pol.theta_deg)[:, None], pol.r_over_a[None, :]
    x, y = r * np.cos(th), r * np.sin(th)
    rng = np.random.default_rng(5)
    for k in (0, 1, 2, 3, 7):
        angles = rng.uniform(0.0, 180.0, k)
        hw = float(rng.uniform(0.01, 0.08))
        # distance of each sample to each line through the centre at angle a
        d = [np.abs(-np.sin(np.deg2rad(a)) * x + np.cos(np.deg2rad(a)) * y) for a in angles]
        truth = np.min(d, axis=0) < hw if k else np.zeros((n_t, n_r), bool)
        got = line_exclusion(pol, angles, hw)
        assert got.shape == (n_t, n_r) and got.dtype == bool
        # equal but for samples within rounding of a band's edge
        edge = np.min(np.abs(np.array(d) - hw), axis=0) < 1e-12 if k else np.zeros_like(got)
        assert np.array_equal(got[~edge], truth[~edge])
    assert not line_exclusion(pol, [], 0.05).any()


@pytest.mark.parametrize("m", [1, 2, 3, 4, 5, 6, 8])
def test_diameter_scores_pick_the_comb(m):
    rng = np.random.default_rng(m)
    th = np.arange(720) * 0.5
    first = 7.3 % (180.0 / m)
    prof = []
    for width in (1.5, 3.0, 5.0):      # three annuli, lines wider toward the centre
        d = np.min([np.abs((th - (first + k * 180.0 / m) + 180) % 360 - 180) for k in range(2 * m)],
                   axis=0)
        prof.append(np.exp(-0.5 * (d / width) ** 2) + rng.normal(0, 0.15, th.size))
    scores, angles, per, purity = diameter_scores(np.array(prof))
    assert pick_m(scores) == m
    assert abs((angles[m] - first + 90 / m) % (180 / m) - 90 / m) < 0.5
    assert scores[m] > 0.7 and purity[m] > 0.5


def _line_profiles(angles_deg, amplitudes, seed, width_deg=2.0, noise=0.1):
    rng = np.random.default_rng(seed)
    th = np.arange(720) * 0.5
    prof = np.zeros((3, th.size))
    for a, amp in zip(angles_deg, amplitudes):
        for ray in (a, a + 180.0):
            d = np.abs((th - ray + 180) % 360 - 180)
            prof += amp * np.exp(-0.5 * (d / width_deg) ** 2)
    return prof + rng.normal(0, noise, prof.shape)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_lone_diameter_of_faint_m3_lines_is_in_doubt(seed):
    # m = 3 with one line traced strongly and the other two at 60 deg faint: the 1-comb wins,
    # but the 3-comb explains the profile nearly as well
    s3, *_ = diameter_scores(_line_profiles([20.0, 80.0, 140.0], [1.0, 0.3, 0.3], seed))
    lone3 = lone_diameter_doubt(m_evidence(s3)[0])
    assert pick_m(s3) == 1 and lone3["doubt"] > 0.9 and lone3["rival_m"] == 3
    # a true m = 1 (one line pair, bare elsewhere) keeps its evidence
    s1, *_ = diameter_scores(_line_profiles([20.0], [1.0], seed))
    lone1 = lone_diameter_doubt(m_evidence(s1)[0])
    assert pick_m(s1) == 1 and lone1["doubt"] == 0.0


def test_a_partial_line_weaker_than_the_rings_is_in_doubt():
    scores = {0: 0.2, 1: 0.3, 2: 0.15, 3: 0.12}
    streak = NodalDiameter(angle_deg=30.0, strength=0.2, coverage=0.55)
    lone = lone_diameter_doubt(scores, streak, [0.35, 0.4])
    assert lone["doubt"] == 1.0 and lone["rival_m"] == 0
    strong = NodalDiameter(angle_deg=30.0, strength=0.5, coverage=0.55)   # rings fainter
    assert lone_diameter_doubt(scores, strong, [0.35, 0.4])["doubt"] == 0.0


def _band(line_angle_deg, offset_over_a=0.0, width_over_a=0.03, reference_ratio=0.0,
          removed=0.0):
    # segment's streak bands: angle_deg is the Hough normal's, the line runs at +90 deg
    return dict(angle_deg=line_angle_deg - 90.0, offset_over_a=offset_over_a,
                width_over_a=width_over_a, reference_ratio=reference_ratio, removed=removed)


def test_streak_along_finds_the_band_a_diameter_runs_in():
    d = NodalDiameter(angle_deg=47.9, strength=0.5, coverage=1.0)
    assert streak_along(d, [_band(42.2, 0.015, 0.24)], 0.05) is not None    # inside a wide band
    assert streak_along(d, [_band(47.0, 0.01, 0.03)], 0.04) is not None
    assert streak_along(d, [_band(42.2, 0.015, 0.03)], 0.04) is None        # 5.7 deg off a thin one
    assert streak_along(d, [_band(47.9, 0.3, 0.03)], 0.04) is None          # a chord, not through
    assert streak_along(d, [_band(47.9, 0.3, removed=1.0)], 0.04) is None   # removed, far off
    assert streak_along(d, [], 0.04) is None and streak_along(None, [_band(47.9)], 0.04) is None


def test_a_lone_diameter_along_a_removed_streak_is_its_residue():
    """held-out rim0018: a specular streak on black steel 0.117 a off the centre, 0.109 a wide,
    removed by segmentation; its flanks survive as a line through the centre (1.3 line widths
    from the band's edge) that read as a lone diameter. Sand running along the band would have
    gone with it: a line there is the removal's residue, whatever backs it up."""
    d = NodalDiameter(angle_deg=111.2, strength=0.34, coverage=0.93)
    removed = _band(113.8, 0.117, 0.109, reference_ratio=0.5, removed=1.0)
    assert streak_along(d, [removed], 0.08) is removed
    assert streak_along(d, [dict(removed, removed=0.0)], 0.08) is None      # a kept band: 1 width
    scores = {0: 0.12, 1: 0.51, 2: 0.31, 3: 0.23}
    lone = lone_diameter_doubt(scores, d, [0.3], removed, 0.08)
    assert lone["doubt"] == 1.0 and lone["streak"] and lone["rival_m"] == 2
    assert lone_diameter_doubt(scores, d, [0.3], None, 0.08)["doubt"] == 0.0


def test_a_lone_diameter_along_an_unchecked_streak_is_in_doubt():
    scores = {0: 0.1, 1: 0.85, 2: 0.55, 3: 0.4}
    line = NodalDiameter(angle_deg=36.0, strength=0.5, coverage=1.0)
    # no sand texture to check the band against and no circle: the streak is all there is
    lone = lone_diameter_doubt(scores, line, [], _band(36.0), 0.045)
    assert lone["doubt"] == 1.0 and lone["streak"] and lone["rival_m"] == 2
    assert lone_diameter_doubt({0: 0.1, 1: 0.6, 2: 0.2}, line, [], _band(36.0), 0.045)[
        "rival_m"] == 0                                           # no comb of >= 2 lines
    # a band far wider than a sand line is a highlight, circles or not
    wide = _band(36.0, width_over_a=0.24, reference_ratio=0.2)
    assert lone_diameter_doubt(scores, line, [0.4], wide, 0.05)["doubt"] == 1.0
    # the sand's texture matched the band's, or circles back the sand up: a sand diameter
    assert lone_diameter_doubt(scores, line, [], _band(36.0, reference_ratio=0.2), 0.045)[
        "doubt"] == 0.0
    assert lone_diameter_doubt(scores, line, [0.4, 0.5], _band(36.0), 0.045)["doubt"] == 0.0
    assert lone_diameter_doubt(scores, line, [], None, 0.045)["doubt"] == 0.0


def test_measure_doubts_a_lone_diameter_on_a_kept_streak_band():
    # An m = 1 line and nothing else: kept by segmentation as a streak band it had no texture
    # to check against, it is in full doubt; checked against sand texture, it stands.
    import dataclasses

    img, c, R, truth = sand_top_view("clamped-membrane", 1, 1, 30.0, size=300, seed=2,
                                     line_width_over_a=0.03)
    sand = segment(img, c, R)
    g0 = measure(sand, c, R)
    assert g0.m == 1 and not g0.circles and not g0.details["lone_diameter"]["streak"]
    ang = g0.diameters[0].angle_deg
    for ref, doubted in ((0.0, True), (0.2, False)):
        det = dict(sand.details, streaks=[_band(ang, 0.0, 0.03, reference_ratio=ref)])
        g = measure(dataclasses.replace(sand, details=det), c, R)
        assert g.details["lone_diameter"]["streak"] == doubted
        assert (g.details["lone_diameter"]["doubt"] == 1.0) == doubted
        assert (g.m_scores[1] < g0.m_scores[1]) == doubted          # the evidence is split


def _circle(r):
    return NodalCircle(radius_over_a=r, radius_std_over_a=0.002, ellipticity=0.0,
                       center_offset_over_a=(0.0, 0.0), coverage=1.0, strength=0.5)


def test_hub_band_circles_follow_the_spacing_of_radial_nodes():
    # sand against a 0.1 a hub, a real circle at 0.81 a: no m <= 1 mode leaves that gap
    assert [c.radius_over_a for c in hub_band_circles([_circle(0.116), _circle(0.81)], 1)] \
        == [0.116]
    assert len(hub_band_circles([_circle(0.116)], 0)) == 1          # the rim is the next node
    # a high-n mode's first circle (clamped membrane (0, 6): 0.113, 0.26, ...) is kept, and so
    # is one with a circle missed after it
    assert hub_band_circles([_circle(0.113), _circle(0.26), _circle(0.41)], 0) == []
    assert hub_band_circles([_circle(0.113), _circle(0.41)], 0) == []
    assert hub_band_circles([_circle(0.25), _circle(0.9)], 0) == []    # beyond any hub's pile
    assert hub_band_circles([_circle(0.116), _circle(0.81)], 3) == []  # m >= 2: the heap rule


def test_sand_against_a_dark_hub_is_no_nodal_circle():
    import cv2

    img, c, R, truth = sand_top_view("centre-held-plate", 1, 1, 0.0, size=400, seed=3)
    g0 = measure(segment(img, c, R), c, R)
    assert len(g0.circles) == len(truth["circles"]) == 1
    cc = (int(round(c[0])), int(round(c[1])))
    cv2.circle(img, cc, int(round(0.1 * R)), 45, -1)                     # the hub, plate-dark
    cv2.circle(img, cc, int(round(0.12 * R)), 200, max(2, int(0.025 * R)))  # sand piled on it
    g = measure(segment(img, c, R), c, R)
    assert [round(x, 2) for x in g.circle_radii_over_a] == [round(truth["circles"][0], 2)]
    hub = g.details["hub_band_circles_over_a"]
    assert len(hub) == 1 and abs(hub[0] - 0.12) < 0.01


def test_a_partial_line_through_an_m0_pattern_is_reported_as_m0():
    # A ragged half-length band through the centre of a (0,3) pattern, fainter than its rings:
    # the lone diameter is in near-certain doubt and its rival (m = 0) is reported.
    import cv2

    img, c, R, truth = sand_top_view("clamped-membrane", 0, 3, 0.0, size=400, seed=5)
    a = np.deg2rad(30.0)
    end = lambda f: (int(c[0] + f * R * np.cos(a)), int(c[1] + f * R * np.sin(a)))
    cv2.line(img, end(-0.9), end(0.1), 130, 3)
    g = measure(segment(img, c, R), c, R)
    lone = g.details["lone_diameter"]
    assert lone["doubt"] >= 0.8 and lone["rival_m"] == 0 and lone["switched"]
    assert g.m == 0 and g.diameters == [] and g.phi_deg is None
    assert len(g.circles) == len(truth["circles"])


def test_diameter_scores_on_noise_pick_nothing():
    rng = np.random.default_rng(1)
    scores, *_ = diameter_scores(rng.normal(0, 1, (4, 720)))
    assert pick_m(scores) == 0


def test_m_evidence_is_a_calibrated_distribution():
    scores = {1: 0.2, 2: 0.6, 3: 0.1}
    ms, post = m_evidence(scores)
    assert sorted(ms) == sorted(post) == [0, 1, 2, 3]
    assert abs(sum(post.values()) - 1.0) < 1e-9
    assert max(post, key=post.get) == pick_m(scores) == 2
    # identify.py reads score differences with the same sharpness: P ratio = exp(k * delta)
    assert abs(np.log(post[2] / post[1]) - M_SHARPNESS * (0.6 - 0.2)) < 1e-9
    # "no diameter" ties with the best comb at the detection threshold and leads below it
    ms, _ = m_evidence({1: M_MIN_SCORE, 2: 0.1})
    assert abs(ms[0] - ms[1]) < 1e-12
    ms, post = m_evidence({1: 0.1, 4: 0.05})
    assert pick_m({1: 0.1, 4: 0.05}) == 0 and post[0] > post[1] > post[4]


def test_diameter_scores_scale_with_the_line_width():
    # One broad lobe (lopsided light) scores far less as one diameter once the combs follow
    # a thin line width (a sinusoid spreads over one of the comb's ~15 harmonics).
    th = np.arange(720) * 0.5
    lobe = np.cos(np.deg2rad(2 * (th - 30.0)))[None, :]
    wide, *_ = diameter_scores(lobe)
    thin, *_ = diameter_scores(lobe, widths_deg=np.array([[0.5], [1.0], [2.0]]))
    assert wide[1] > thin[1] + 0.25 and thin[1] < 0.3


@pytest.mark.parametrize("angle", [17.0, 75.0])
def test_a_bright_streak_does_not_pose_as_one_diameter(angle):
    # A specular streak through the centre, brighter than any sand line, on an m = 3 pattern.
    import cv2

    img, c, R, truth = sand_top_view("clamped-membrane", 3, 2, 0.0, size=400, seed=5)
    a = np.deg2rad(angle)
    p = np.array([np.cos(a), np.sin(a)]) * R
    cv2.line(img, (int(c[0] - p[0]), int(c[1] - p[1])), (int(c[0] + p[0]), int(c[1] + p[1])),
             255, max(2, int(0.02 * R)))
    g = measure(segment(img, c, R), c, R)
    assert g.m == 3 and max(g.m_posterior, key=g.m_posterior.get) == 3
    assert max(_angle_errors(g.diameter_angles_deg, truth["diameters"])) < 1.0


@pytest.mark.parametrize("model,m", [("centre-held-plate", 0), ("clamped-membrane", 3)])
def test_centre_bolt_radius(model, m):
    # (A point-supported plate's sand heap at the centre can look like a bolt: not tested.)
    import cv2

    img, c, R, truth = sand_top_view(model, m, 2, 0.0, size=400, seed=5)
    g0 = measure(segment(img, c, R), c, R)
    assert g0.centre_bolt_radius_over_a is None
    cv2.circle(img, (int(round(c[0])), int(round(c[1]))), int(round(0.06 * R)), 230, -1)
    g = measure(segment(img, c, R), c, R)
    assert g.centre_bolt_radius_over_a is not None
    assert abs(g.centre_bolt_radius_over_a - 0.06) < 0.01
    assert g.details["centre_bolt_radius_over_a"] == g.centre_bolt_radius_over_a


def test_the_polar_warp_is_exposed():
    img, c, R, truth = sand_top_view("clamped-membrane", 2, 2, 0.0, size=300, seed=1)
    sand = segment(img, c, R)
    g = measure(sand, c, R)
    assert isinstance(g.polar, Polar)
    ref = polar_warp(nodal_evidence(sand), c, R, valid=sand.plate_mask)
    assert g.polar.values.shape == ref.values.shape == (720, int(round(R)))
    assert np.array_equal(g.polar.valid, ref.valid)
    assert np.allclose(g.polar.values, ref.values)


MODES = [("clamped-membrane", 0, 3, 0.0), ("clamped-membrane", 2, 3, 10.0),
         ("clamped-membrane", 5, 2, 33.0), ("free-plate", 3, 1, 7.0),
         ("clamped-plate", 1, 2, 100.0), ("simply-supported-plate", 6, 3, 3.0),
         ("free-membrane", 4, 2, 21.0), ("centre-held-plate", 2, 2, 50.0)]


@pytest.mark.parametrize("model,m,n,phi", MODES)
def test_modes_on_the_test_bed(model, m, n, phi):
    img, c, R, truth = sand_top_view(model, m, n, phi, size=480, seed=m + 10 * n)
    g = measure(segment(img, c, R), c, R)
    assert isinstance(g, NodalGeometry) and g
    assert g.m == m
    assert len(g.circles) == len(truth["circles"])
    err = np.abs(np.array(g.circle_radii_over_a) - truth["circles"])
    assert np.all(err < 0.005), err
    if m:
        assert max(_angle_errors(g.diameter_angles_deg, truth["diameters"])) < 1.0
        assert g.phi_deg is not None and 0 <= g.phi_deg < 180.0 / m
        assert g.m_scores[m] == max(g.m_scores.values())
    for c_ in g.circles:
        assert c_.coverage > 0.8 and c_.ellipticity < 0.02
        assert np.hypot(*c_.center_offset_over_a) < 0.005
    rim = truth["mode"].model in ("clamped-membrane", "clamped-plate", "simply-supported-plate")
    assert g.rim_is_nodal is rim
    assert g.centre_blob is (m >= 2)


def test_centre_offset_and_ellipticity_are_measured():
    # The plate centre given 6 px off: every circle's fitted centre shows the offset.
    img, c, R, truth = sand_top_view("clamped-membrane", 0, 3, 0.0, size=480, seed=3)
    c_wrong = (c[0] + 6.0, c[1] - 4.0)
    g = measure(segment(img, c_wrong, R), c_wrong, R)
    assert len(g.circles) == 2
    for circ, r_true in zip(g.circles, truth["circles"]):
        dx, dy = circ.center_offset_over_a
        assert abs(dx * R + 6.0) < 1.0 and abs(dy * R - 4.0) < 1.0
        assert abs(circ.radius_over_a - r_true) < 0.004
    # Stretch x by 4 %: the circles become ellipses with 1 - b/a = 0.038.
    import cv2
    H, W = img.shape
    wide = cv2.resize(img, (int(round(W * 1.04)), H), interpolation=cv2.INTER_LINEAR)
    cw = ((c[0] + 0.5) * wide.shape[1] / W - 0.5, c[1])
    g = measure(segment(wide, cw, R * 1.02), cw, R * 1.02)
    assert [abs(x.ellipticity - 0.0385) < 0.01 for x in g.circles] == [True, True]


def test_partly_covered_circle_reports_its_coverage():
    img, c, R, truth = sand_top_view("clamped-membrane", 0, 2, 0.0, size=480, seed=5)
    H, W = img.shape
    yy, xx = np.mgrid[:H, :W]
    ang = np.degrees(np.arctan2(yy - c[1], xx - c[0])) % 360
    img = img.copy()
    img[(ang > 30) & (ang < 120)] = np.median(img)   # a quarter of the plate swept clean
    g = measure(segment(img, c, R), c, R)
    assert len(g.circles) == 1
    assert abs(g.circles[0].coverage - 0.75) < 0.08
    assert abs(g.circles[0].radius_over_a - truth["circles"][0]) < 0.004


def _lathe_rings(img, c, R, amp, period_over_a):
    """A turned plate: a smooth concentric ripple of the whole plate (no grains)."""
    H, W = img.shape
    yy, xx = np.mgrid[:H, :W]
    r = np.hypot(xx - c[0], yy - c[1]) / R
    rip = amp * np.cos(2 * np.pi * r / period_over_a) * (r < 1)
    return np.clip(img.astype(float) + rip, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("model,m,n,period", [("free-plate", 4, 1, 0.1), ("clamped-membrane", 2, 3, 0.06),
                                              ("clamped-membrane", 0, 3, 0.1)])
def test_machining_rings_are_not_sand_circles(model, m, n, period):
    img, c, R, truth = sand_top_view(model, m, n, 20.0, size=400, seed=3, n_grains=12000)
    sand = segment(_lathe_rings(img, c, R, 15.0, period), c, R)
    # the ripple passes the ridge and coverage tests: many more circles than the mode has
    loose = measure(sand, c, R, min_sand_probability=0.0)
    assert len(loose.circles) >= len(truth["circles"]) + 4
    g = measure(sand, c, R)
    assert g.m == m and len(g.circles) == len(truth["circles"])
    assert np.all(np.abs(np.array(g.circle_radii_over_a) - truth["circles"]) < 0.005)
    assert all(x.sand_probability >= 0.5 and x.peak_over_line > 0.6 for x in g.circles)
    assert len(g.details["faint_circles_over_a"]) >= 4


@pytest.mark.parametrize("model,m,n", [("free-plate", 5, 1), ("clamped-membrane", 6, 2),
                                       ("clamped-membrane", 3, 2)])
def test_diameters_found_about_a_misplaced_centre(model, m, n):
    # A rim-only rectification a little off: the pattern's centre 0.067 a from the top view's.
    off = np.array([0.06, -0.03])
    img, c, R, truth = sand_top_view(model, m, n, 20.0, size=400, seed=4,
                                     center_offset_px=tuple(off * 168.0))
    c_nom = (199.5, 199.5)
    sand = segment(img, c_nom, R)
    g0 = measure(sand, c_nom, R, centre_search=False)              # the lines are not radial:
    assert g0.m != m or g0.details["lone_diameter"]["switched"]     # the comb alone misses m
    g = measure(sand, c_nom, R)
    assert g.m == m
    assert np.hypot(*(np.array(g.details["pattern_centre_offset_over_a"]) - off)) < 0.015
    assert max(_angle_errors(g.diameter_angles_deg, truth["diameters"])) < 1.0
    assert len(g.circles) == len(truth["circles"])
    assert np.all(np.abs(np.array(g.circle_radii_over_a) - truth["circles"]) < 0.005)


@pytest.mark.slow
def test_the_innermost_circle_table_follows_the_physics():
    from chladni_vision.geometry import MIN_CIRCLE_RADIUS_OVER_A, min_circle_radius_over_a
    for m in (0, 2, 5, 12):
        assert abs(MIN_CIRCLE_RADIUS_OVER_A[m] - min_circle_radius_over_a(m)) < 1e-4


def test_no_circle_inside_the_heap_where_the_lines_merge():
    # m = 5: sand heaped where the lines merge, its edge a ring at 0.22 a; the physics puts no
    # nodal circle of an m = 5 mode (<= 6 circles) inside 0.298 a.
    import cv2

    img, c, R, truth = sand_top_view("clamped-membrane", 5, 2, 10.0, size=400, seed=2)
    cv2.circle(img, (int(round(c[0])), int(round(c[1]))), int(round(0.22 * R)), 200, 3)
    sand = segment(img, c, R)
    g = measure(sand, c, R)
    assert g.m == 5 and len(g.circles) == len(truth["circles"])
    assert any(abs(x - 0.22) < 0.01 for x in g.details["centre_circles_over_a"])


def test_radial_profile_peaks_at_the_circles():
    img, c, R, truth = sand_top_view("clamped-membrane", 0, 3, 0.0, size=400, seed=2)
    sm = segment(img, c, R)
    r, prof = radial_profile(sm.density, c, R, valid=sm.plate_mask)
    for rc in truth["circles"]:
        near = np.abs(r - rc) < 0.01
        far = (np.abs(r - rc) > 0.08) & (np.abs(r - rc) < 0.12)
        assert np.nanmax(prof[near]) > 3 * np.nanmean(prof[far])


def test_no_sand_gives_a_falsy_geometry():
    from chladni_vision.segment import SandMask
    z = np.zeros((50, 50), np.float32)
    sm = SandMask(ok=False, reason="no sand", density=z, mask=z > 0, plate_mask=z == 0,
                  particles="nodes", coverage=0.0)
    g = measure(sm, (25.0, 25.0), 20.0)
    assert not g and g.reason == "no sand"


# ---------------------------------------------------------------- renderer, rectified by truth

def _rendered_top_view(scene, seed, radius_px=300):
    import cv2

    from chladni_vision.rectify import Rectification, top_view
    from chladni_vision.synthetic import render

    r = render(scene, seed=seed)
    H = np.asarray(r.truth["H_img_from_plate"], float)
    rect = Rectification(ok=True, method="markers", H_plate_from_img=np.linalg.inv(H),
                         camera=r.camera, radius_mm=r.scene.radius_mm)
    grey = cv2.cvtColor(r.decoded(), cv2.COLOR_BGR2GRAY)
    return top_view(grey, rect, radius_px=radius_px), r.truth


RENDERED = [dict(model="clamped-membrane", m=2, n=3, phi_deg=10.0),
            dict(model="free-plate", m=4, n=1, phi_deg=20.0, pose=dict(tilt_deg=25.0)),
            dict(model="simply-supported-plate", m=1, n=3, phi_deg=70.0)]


@pytest.mark.parametrize("i", range(len(RENDERED)))
def test_rendered_photos(i):
    from chladni_vision.synthetic import Pose, Scene, default_camera

    kw = dict(RENDERED[i])
    pose = Pose(**kw.pop("pose", {}))
    scene = Scene(camera=default_camera((1600, 1200)), pose=pose, **kw)
    tv, truth = _rendered_top_view(scene, seed=i)
    g = measure(segment(tv.image, tv.center_px, tv.radius_px), tv.center_px, tv.radius_px)
    assert g.m == truth["nodal_diameters"]
    assert len(g.circles) == truth["nodal_circles"]
    err = np.abs(np.array(g.circle_radii_over_a) - truth["circle_radii_over_a"])
    assert np.all(err < 0.006), err
    assert max(_angle_errors(g.diameter_angles_deg, truth["diameter_angles_deg"])) < 1.5
    assert g.rim_is_nodal is truth["mode"]["rim_is_nodal"]


def _faded_outer_band(model, m, n, fade, *, seed=2):
    """A top view whose sand beyond 0.88 a is faded to (1 - fade) of its contrast: the thin
    outer line of a free edge, where the amplitude throws grains off."""
    img, c, R, _ = sand_top_view(model, m, n, 12.0, size=480, n_grains=30000, noise=3.0, seed=seed)
    yy, xx = np.mgrid[:img.shape[0], :img.shape[1]]
    band = (np.hypot(xx - c[0], yy - c[1]) / R > 0.88)
    out = img.astype(float)
    out[band] = 45.0 + (out[band] - 45.0) * (1.0 - fade)       # 45: the test bed's plate level
    return out.astype(np.uint8), c, R


@pytest.mark.parametrize("fade", [0.7, 0.8])
def test_a_free_edges_faint_outer_circle_is_kept(fade):
    from chladni_vision import physics

    img, c, R = _faded_outer_band("free-plate", 5, 3, fade)
    g = measure(segment(img, c, R), c, R)
    truth = physics.get_mode("free-plate", 5, 3).circle_radii_over_a
    got = [ci.radius_over_a for ci in g.circles]
    assert len(got) == len(truth), (got, g.details.get("faint_circles_over_a"))
    assert np.max(np.abs(np.subtract(got, truth))) < 0.005


def test_sand_against_a_nodal_rim_is_still_no_circle():
    from chladni_vision import physics

    img, c, R = _faded_outer_band("clamped-plate", 5, 2, 0.7)
    g = measure(segment(img, c, R), c, R)
    assert len(g.circles) == len(physics.get_mode("clamped-plate", 5, 2).circle_radii_over_a)
