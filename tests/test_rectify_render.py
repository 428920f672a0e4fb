"""Rim path (and tags) on photos from the project's renderer (chladni_vision.synthetic).

Accuracy targets (issue 3): rim-based within 1 mm and 0.5 % up to 30 deg of tilt. Measured
here for plates (no clamp ring). Clamped membranes with a clamp ring are not at target yet
(see docs/rectification.md, "Open"), so they are not asserted here.
"""
from __future__ import annotations

import numpy as np
import pytest

synthetic = pytest.importorskip("chladni_vision.synthetic")

from chladni_vision.rectify import find_rim, rectify, rectify_markers, rectify_rim  # noqa: E402
from chladni_vision.rectify._core import apply_h, distort_px  # noqa: E402


def _render(model, m, n, tilt, rig=None, seed=0, size=(1200, 900)):
    cam = synthetic.default_camera(size)
    sc = synthetic.Scene(model=model, m=m, n=n, camera=cam, rig=rig,
                         pose=synthetic.Pose(tilt_deg=tilt, tilt_azimuth_deg=35, roll_deg=7))
    return synthetic.render(sc, seed=seed)


def _errors(r, rect, radius_mm=150.0):
    """(centre error in plate units (mm, or radii), radius error %) against the render's truth."""
    H = np.array(r.truth["H_img_from_plate"])
    c_px = distort_px(apply_h(H, [[0.0, 0.0]]), r.camera)
    a = np.linspace(0, 2 * np.pi, 180, endpoint=False)
    rim = distort_px(apply_h(H, radius_mm * np.c_[np.cos(a), np.sin(a)]), r.camera)
    c = rect.plate_from_img(c_px)[0]
    rr = np.hypot(*rect.plate_from_img(rim).T)
    return float(np.hypot(*c)), float(100 * (rr.mean() / rect.radius - 1))


@pytest.mark.parametrize("model,m,n,tilt", [("free-plate", 2, 1, 15), ("centre-held-plate", 0, 1, 30),
                                            ("free-plate", 3, 0, 30)])
def test_rim_with_camera_meets_target(model, m, n, tilt):
    r = _render(model, m, n, tilt, seed=tilt)
    rect = rectify_rim(r.decoded(), r.camera, radius_mm=150.0)
    assert rect and rect.method == "rim" and rect.units == "mm"
    c_err, r_err = _errors(r, rect)
    assert c_err < 1.0 and abs(r_err) < 0.5
    truth_c = np.array(r.truth["plate"]["center_px"])
    assert np.hypot(*(np.asarray(rect.plate_center_px) - truth_c)) < 3.0      # px
    assert abs(rect.details["tilt_deg"] - tilt) < 2.0
    assert rect.details["rim_residual_px"] < 1.0


def test_rim_without_camera_or_radius():
    r = _render("free-plate", 2, 1, 20, seed=3)
    rect = rectify_rim(r.decoded(), None, radius_mm=None)
    assert rect and rect.units == "radius" and rect.radius_mm is None and rect.radius == 1.0
    assert rect.details["camera_assumed"] is True
    c_err, r_err = _errors(r, rect)
    # Assumed f = max(w, h) against the true 0.95 w: ~1 % of the radius at 20-30 deg.
    assert c_err < 0.012 and abs(r_err) < 0.5


def test_markers_on_render_meet_target():
    r = _render("clamped-membrane", 2, 2, 45, rig=synthetic.default_rig(150.0), seed=5)
    rect = rectify(r.decoded(), r.rig, r.camera)
    assert rect and rect.method == "markers" and rect.markers_used >= 3
    c_err, r_err = _errors(r, rect)
    assert c_err < 0.3 and abs(r_err) < 0.2


@pytest.mark.real
def test_square_plates_are_not_circular(real_dir):
    import cv2

    files = sorted((real_dir / "square-plate-photos").glob("*.jpg"))[:4]
    if not files:
        pytest.skip("square-plate photos not available")
    for p in files:
        grey = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        fit = find_rim(grey)
        assert not fit and fit.reason.startswith("not circular"), p.name
        rect = rectify(grey)
        assert not rect and rect.method == "rim" and "not circular" in rect.reason


def test_square_plate_rig_needs_markers():
    rect = rectify(np.full((64, 64), 128, np.uint8),
                   {"plate": {"shape": "square", "width_mm": 240.0}})
    assert not rect and rect.reason.startswith("not circular")
