"""A clamped plate's rim broken by the sand heaped on it, beside round clutter on the table."""
from __future__ import annotations

import numpy as np
import pytest

from chladni_vision.rectify import rectify
from chladni_vision.synthetic import Degradations, Pose, Sand, Scene, default_camera, default_rig, render


def _scene(tilt, seed, m=2, n=2):
    sc = Scene(model="clamped-plate", m=m, n=n, phi_deg=17.0, rig=default_rig(150.0, n_tags=0),
               camera=default_camera((1200, 900), dist=(-0.04, 0.0, 0.0, 0.0, 0.0)),
               pose=Pose(tilt_deg=tilt, tilt_azimuth_deg=35.0, roll_deg=7.0),
               sand=Sand(n_grains=40000, line_width_over_a=0.03), degrade=Degradations(noise=1.0))
    return render(sc, seed=seed)


@pytest.mark.slow
@pytest.mark.parametrize("tilt,seed", [(3, 100), (10, 101)])
def test_plate_with_a_sand_broken_rim_beats_a_lid(tilt, seed):
    """The sand on the clamped rim breaks its edge (the plate's border fits 0.4-0.5 of its
    angles, yet parts plate from table on 98-99 % of them); a lid on the table fits 1.0 at
    1/11 of the area. The lid was taken (200 mm off); the plate must be."""
    import cv2

    r = _scene(tilt, seed)
    grey = cv2.imdecode(np.frombuffer(r.jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)
    rect = rectify(grey, r.rig, r.camera)
    assert rect and rect.method == "rim", rect.reason
    mm_per_px = 150.0 / r.truth["plate"]["radius_px"]
    err_mm = np.hypot(*np.subtract(rect.plate_center_px, r.truth["plate"]["center_px"])) * mm_per_px
    assert err_mm < 4.0       # the rim alone (the pipeline's nodal circles refine it further)
    assert abs(rect.plate_radius_px / r.truth["plate"]["radius_px"] - 1.0) < 0.01


@pytest.mark.slow
def test_a_rim_broken_all_round_is_found_from_the_sand_region():
    """Frontal, white sand heaped on the whole clamped rim between black steel and grey wood:
    no edge arc of the rim is proposed (wood grain and sand arcs win), so no border was found
    (no_plate). The grainy region's outline starts a border search when nothing else did."""
    import cv2

    r = _scene(0.0, 100, m=1, n=3)
    grey = cv2.imdecode(np.frombuffer(r.jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)
    rect = rectify(grey, r.rig, r.camera)
    assert rect and rect.method == "rim" and rect.details.get("sand_region_start"), rect.reason
    mm_per_px = 150.0 / r.truth["plate"]["radius_px"]
    err_mm = np.hypot(*np.subtract(rect.plate_center_px, r.truth["plate"]["center_px"])) * mm_per_px
    assert err_mm < 1.0
    assert abs(rect.plate_radius_px / r.truth["plate"]["radius_px"] - 1.0) < 0.005


@pytest.mark.slow
def test_sand_heaped_on_the_rim_is_no_shadow_crescent():
    """Frontal, sand heaped inside the clamped rim of black steel: an ellipse along the sand's
    edge, shifted 11 px, passed for the plate inside a hard shadow's outline (the outline, the
    plate's own edge, was taken for plate + shadow: the rim ellipse 5.5 px off). The crescent
    between them is grains, not the table darkened: the outline stays the rim."""
    import cv2

    from chladni_vision.rectify.rim import find_rim

    r = _scene(0.0, 100)
    grey = cv2.imdecode(np.frombuffer(r.jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)
    fit = find_rim(grey)
    assert fit, fit.reason
    assert "crescent_shadow" not in fit.details and fit.details["crescent_roughness"] > 5.0
    truth = r.truth["rim"]
    assert np.hypot(*np.subtract(fit.ellipse[:2], truth["ellipse_center_px"])) < 1.0
    assert abs(2 * fit.ellipse[2] / max(truth["ellipse_axes_px"]) - 1.0) < 0.005


def test_crescent_roughness_tells_a_shadow_from_sand():
    """A shadow's crescent is the table darkened (as smooth as it); sand is grains."""
    from chladni_vision.rectify.rim import _crescent_roughness

    rng = np.random.default_rng(3)
    yy, xx = np.mgrid[0:240, 0:240]
    table = 150.0 + 3.0 * rng.standard_normal((240, 240))
    P, v = (120.0, 120.0, 80.0, 70.0, 20.0), (10.0, 4.0, 1.02)     # plate, its shadow's shift
    S = (P[0] + v[0], P[1] + v[1], P[2] * v[2], P[3] * v[2], P[4])

    def inside(e):
        c, s = np.cos(np.radians(e[4])), np.sin(np.radians(e[4]))
        u, w = (xx - e[0]) * c + (yy - e[1]) * s, -(xx - e[0]) * s + (yy - e[1]) * c
        return (u / e[2]) ** 2 + (w / e[3]) ** 2 <= 1.0

    crescent = inside(S) & ~inside(P)
    shadow = np.where(inside(P), 40.0, np.where(crescent, table - 70.0, table))
    sand = np.where(inside(P), 40.0, np.where(crescent, 40.0 + 180.0 * (rng.random((240, 240)) < 0.3),
                                              table))
    r_shadow = _crescent_roughness(np.clip(shadow, 0, 255).astype(np.uint8), P, v, 1.0)
    r_sand = _crescent_roughness(np.clip(sand, 0, 255).astype(np.uint8), P, v, 1.0)
    assert r_shadow < 1.5
    assert r_sand > 5.0


@pytest.mark.slow
def test_the_border_the_sand_leads_to_at_30_deg_is_the_rim():
    """(1, 3) at 30 deg: no edge arc leads to a credible border, the grainy region's outline
    leads to the rim (fit 0.46, right to 1 px), but the sand heaped on the near side hides the
    step on 10 % of the angles (sustained 0.90 < 0.95): no_plate. A border the sand led to that
    holds the grainy region and parts two regions on >= 90 % of the angles is the plate."""
    import cv2

    from chladni_vision.rectify.rim import find_rim

    r = _scene(30.0, 101, m=1, n=3)
    grey = cv2.imdecode(np.frombuffer(r.jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)
    fit = find_rim(grey)
    assert fit and fit.details.get("sand_region_rim"), fit.reason
    truth = r.truth["rim"]
    assert np.hypot(*np.subtract(fit.ellipse[:2], truth["ellipse_center_px"])) < 1.5
    assert abs(2 * fit.ellipse[2] / max(truth["ellipse_axes_px"]) - 1.0) < 0.005
