"""Geometry checks from the physics of a single mode: a diameter crosses the centre on both
sides, and radial nodes are about evenly spaced with the first no nearer the centre than ~3/4
of a spacing (so sand piled against a hub is no nodal circle)."""
from __future__ import annotations

import numpy as np

from chladni_vision.geometry import (NodalCircle, NodalDiameter, hub_band_circles,
                                     lone_diameter_doubt, measure)
from chladni_vision.segment import segment
from sandbed import sand_top_view


def _circle(r):
    return NodalCircle(radius_over_a=r, radius_std_over_a=0.002, ellipticity=0.0,
                       center_offset_over_a=(0.0, 0.0), coverage=1.0, strength=0.5)


def _radii(rs, m=0):
    return [c.radius_over_a for c in hub_band_circles([_circle(r) for r in rs], m)]


def test_a_ridge_nearer_the_centre_than_the_spacing_allows_is_hub_sand():
    # centre-held (0, 3) with a 0.1 a hub (0.423, 0.682, 0.917) and sand on the hub at 0.12 a:
    # 0.12 is 0.51 of the spacing beyond it; a first radial node lies at >= 0.77 of it
    assert _radii([0.121, 0.423, 0.682, 0.918]) == [0.121]
    assert _radii([0.108, 0.424, 0.682, 0.918], 1) == [0.108]
    # real first circles: clamped membrane (0, 4) and a powder circle measured 0.045 a low
    assert _radii([0.204, 0.468, 0.734]) == []
    assert _radii([0.16, 0.456, 0.738]) == []
    # an outer circle missed widens one spacing only: the smallest is taken
    assert _radii([0.133, 0.305, 0.479, 0.826]) == []
    assert _radii([0.121, 0.423, 0.682, 0.918], 2) == []          # m >= 2: the heap rule


def test_sand_against_a_hub_inside_an_m0_pattern_is_no_nodal_circle():
    import cv2

    img, c, R, truth = sand_top_view("centre-held-plate", 0, 3, 0.0, size=400, seed=4)
    cc = (int(round(c[0])), int(round(c[1])))
    cv2.circle(img, cc, int(round(0.1 * R)), 45, -1)                       # the hub
    cv2.circle(img, cc, int(round(0.12 * R)), 200, max(2, int(0.025 * R)))  # sand piled on it
    g = measure(segment(img, c, R), c, R)
    assert g.m == 0
    assert len(g.circles) == len(truth["circles"]) == 3
    assert np.max(np.abs(np.array(g.circle_radii_over_a) - truth["circles"])) < 0.01
    hub = g.details["hub_band_circles_over_a"]
    assert len(hub) == 1 and abs(hub[0] - 0.12) < 0.01


def test_a_line_on_one_side_of_the_centre_is_no_diameter():
    scores = {0: 0.2, 1: 0.37, 2: 0.16, 3: 0.12}
    one_sided = NodalDiameter(angle_deg=80.0, strength=0.4, coverage=0.13, ray_coverage=(0.26, 0.0))
    lone = lone_diameter_doubt(scores, one_sided, [0.3])
    assert lone["doubt"] == 1.0 and lone["rival_m"] == 0 and lone["one_sided"]
    # a real diameter, partly covered on one side, keeps its evidence
    both = NodalDiameter(angle_deg=80.0, strength=0.4, coverage=0.8, ray_coverage=(0.95, 0.68))
    lone = lone_diameter_doubt(scores, both, [0.3])
    assert lone["doubt"] == 0.0 and not lone["one_sided"]
    # the rival is the best comb of >= 2 lines when one is seen
    lone = lone_diameter_doubt({**scores, 3: 0.3}, one_sided, [0.3])
    assert lone["doubt"] == 1.0 and lone["rival_m"] == 3


def test_measure_reports_m0_for_a_heap_on_one_side_of_an_m0_pattern():
    import cv2

    img, c, R, truth = sand_top_view("clamped-membrane", 0, 3, 0.0, size=400, seed=5)
    a = np.deg2rad(80.0)
    end = lambda f: (int(c[0] + f * R * np.cos(a)), int(c[1] + f * R * np.sin(a)))
    cv2.line(img, end(0.15), end(0.9), 230, max(3, int(0.05 * R)))   # a bright band, one side
    g = measure(segment(img, c, R), c, R)
    lone = g.details["lone_diameter"]
    assert lone["one_sided"] and lone["switched"] and lone["ray_ratio"] < 0.3
    assert g.m == 0 and g.diameters == []
    assert len(g.circles) == len(truth["circles"])
    # the same band through the centre, on both sides, is a diameter
    img2, *_ = sand_top_view("clamped-membrane", 0, 3, 0.0, size=400, seed=5)
    cv2.line(img2, end(-0.9), end(0.9), 230, max(3, int(0.05 * R)))
    g2 = measure(segment(img2, c, R), c, R)
    assert g2.m == 1 and abs((g2.diameters[0].angle_deg - 80.0 + 90) % 180 - 90) < 1.0
    assert not g2.details["lone_diameter"]["one_sided"]


def test_lines_far_fainter_than_the_rings_are_no_nodal_diameters():
    # Two straight lines through the centre at a third of the sand's brightness over an m = 0
    # pattern (wood grain or brushing combed into lines): every nodal line of a mode gathers
    # sand alike, so m = 0 is reported and the comb's evidence is split, not dropped.
    import cv2

    img, c, R, truth = sand_top_view("clamped-membrane", 0, 3, 0.0, size=400, seed=6)

    def with_lines(img, level):
        for ang in (20.0, 110.0):
            a = np.deg2rad(ang)
            end = lambda f: (int(c[0] + f * R * np.cos(a)), int(c[1] + f * R * np.sin(a)))
            ov = img.copy()
            cv2.line(ov, end(-0.95), end(0.95), level, 3)
            img = np.maximum(img, ov)
        return img

    img = with_lines(img, 75)
    g = measure(segment(img, c, R), c, R)
    assert g.details["weak_diameters_m"] == 2 and g.details["diameters_over_circles"] < 0.3
    assert g.m == 0 and g.diameters == [] and g.phi_deg is None
    assert abs(g.m_scores[2] - g.m_scores[0]) < 1e-12 and g.m_scores[2] > 0.3
    assert np.max(np.abs(np.array(g.circle_radii_over_a) - truth["circles"])) < 0.005
    # as bright as the rings, the same lines are the pattern's diameters
    img2 = with_lines(sand_top_view("clamped-membrane", 0, 3, 0.0, size=400, seed=6)[0], 200)
    g2 = measure(segment(img2, c, R), c, R)
    assert g2.m == 2 and "weak_diameters_m" not in g2.details


def test_a_lone_line_far_fainter_than_the_rings_is_in_doubt():
    scores = {0: 0.2, 1: 0.4, 2: 0.15, 3: 0.12}
    rings = [0.5, 0.6]                                    # median 0.55
    line = lambda rel: NodalDiameter(angle_deg=30.0, strength=rel * 0.55, coverage=1.0,
                                     ray_coverage=(1.0, 1.0))
    faint = lone_diameter_doubt(scores, line(0.3), rings)
    assert faint["doubt"] == 1.0 and faint["rival_m"] == 0
    assert abs(faint["strength_over_circles"] - 0.3) < 1e-9
    assert abs(lone_diameter_doubt(scores, line(0.45), rings)["doubt"] - 0.5) < 1e-9   # the ramp
    assert lone_diameter_doubt(scores, line(0.75), rings)["doubt"] == 0.0   # true m = 1: >= 0.73
    assert lone_diameter_doubt(scores, line(0.3), [])["doubt"] == 0.0        # no rings to compare


def test_measure_reports_m0_for_a_faint_whole_line_across_an_m0_pattern():
    # A smooth faint band right through the centre of a clamped membrane (0, 3) (a specular
    # streak that segmentation kept): both rays covered, so only its faintness gives it away.
    import cv2

    img, c, R, truth = sand_top_view("clamped-membrane", 0, 3, 0.0, size=400, seed=6)
    a = np.deg2rad(35.0)
    end = lambda f: (int(c[0] + f * R * np.cos(a)), int(c[1] + f * R * np.sin(a)))
    ov = img.copy()
    cv2.line(ov, end(-0.95), end(0.95), 80, 4)
    g = measure(segment(np.maximum(img, ov), c, R), c, R)
    lone = g.details.get("lone_diameter") or {}
    assert lone.get("strength_over_circles", 1.0) < 0.45 and lone["switched"]
    assert g.m == 0 and g.diameters == []
    assert np.max(np.abs(np.array(g.circle_radii_over_a) - truth["circles"])) < 0.005


def _rings_and_bolt(bolt_over_a, size=401, seed=0):
    # Thin sparse rings (centre-held (0, 2): 0.513, 0.872 a) and a bright bolt that
    # segmentation kept in its mask, denser than every grain of sand.
    from chladni_vision.segment import SandMask

    rng = np.random.default_rng(seed)
    R, c = 180.0, (200.0, 200.0)
    yy, xx = np.mgrid[:size, :size]
    r = np.hypot(xx - c[0], yy - c[1]) / R
    d = np.zeros((size, size), np.float32)
    for rc in (0.513, 0.872):
        d = np.maximum(d, 0.45 * np.exp(-0.5 * ((r - rc) / 0.006) ** 2) * (0.6 + 0.4 * rng.random(d.shape)))
    d[r < bolt_over_a] = 1.0
    plate = r < 0.985
    d[~plate] = 0
    m = d > 0.2
    return SandMask(ok=True, reason=None, density=d, mask=m, plate_mask=plate, particles="nodes",
                    coverage=float(m.mean()), details={"width_over_a": 0.03}), c, R


def test_a_bright_bolt_does_not_raise_the_level_circles_are_judged_by():
    ref = measure(*_rings_and_bolt(0.0))
    s, c, R = _rings_and_bolt(0.12)
    g = measure(s, c, R)
    assert abs(g.centre_bolt_radius_over_a - 0.12) < 0.01
    assert [round(x, 2) for x in g.circle_radii_over_a] == [0.51, 0.87]
    assert np.allclose([x.sand_probability for x in g.circles],
                       [x.sand_probability for x in ref.circles], atol=0.02)


def test_a_heap_on_one_side_does_not_raise_the_level_circles_are_judged_by():
    # Nodal lines run all round the plate; a dense heap (glare, a pile) filling 45 deg of one
    # side is most of the sparse rings' mask, and the rings stay sand.
    ref = measure(*_rings_and_bolt(0.0))
    s, c, R = _rings_and_bolt(0.0)
    yy, xx = np.mgrid[:s.density.shape[0], :s.density.shape[1]]
    r = np.hypot(xx - c[0], yy - c[1]) / R
    a = np.degrees(np.arctan2(yy - c[1], xx - c[0]))
    heap = (r > 0.6) & (r < 0.8) & (np.abs(a - 90.0) < 22.5)
    s.density[heap] = 1.0
    s.mask[heap] = True
    g = measure(s, c, R)
    assert g.m == 0 and [round(x, 2) for x in g.circle_radii_over_a] == [0.51, 0.87]
    assert np.allclose([x.sand_probability for x in g.circles],
                       [x.sand_probability for x in ref.circles], atol=0.05)


def test_a_lone_diameters_sand_is_no_heap():
    # m = 1: the sand fills the two sectors of its one line, stray grains the rest. The sectors
    # are judged off the traced line's strip, so the line's sand still sets the level and a
    # faint ring of stray-grain density (0.3 of the line's) is not taken for a sand circle.
    from chladni_vision.segment import SandMask

    rng = np.random.default_rng(0)
    R, c, size = 180.0, (200.0, 200.0), 401
    yy, xx = np.mgrid[:size, :size]
    r = np.hypot(xx - c[0], yy - c[1]) / R
    d = 0.9 * np.exp(-0.5 * ((yy - c[1]) / R / 0.012) ** 2) * (0.7 + 0.3 * rng.random(r.shape))
    d = np.maximum(d, np.where(rng.random(r.shape) < 0.01, 0.35, 0.0))
    d = np.maximum(d, 0.3 * np.exp(-0.5 * ((r - 0.25) / 0.006) ** 2) * (0.6 + 0.4 * rng.random(r.shape)))
    plate = r < 0.985
    d = np.where(plate, d, 0.0).astype(np.float32)
    s = SandMask(ok=True, reason=None, density=d, mask=d > 0.2, plate_mask=plate, particles="nodes",
                 coverage=float((d > 0.2).mean()), details={"width_over_a": 0.03})
    g = measure(s, c, R)
    assert g.m == 1 and abs((g.diameters[0].angle_deg + 90) % 180 - 90) < 0.5
    assert g.circles == [] and [round(x, 2) for x in g.details["faint_circles_over_a"]] == [0.25]
