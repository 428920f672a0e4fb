"""Rim path (and tags) on photos from the project's renderer (chladni_vision.synthetic).

Accuracy targets (issue 3): rim-based within 1 mm and 0.5 % up to 30 deg of tilt, for plates
and for clamped membranes in a clamp ring (whose rim is the ring's INNER edge), with and
without a camera file; tags within 0.3 mm and 0.2 %; a ChArUco board rig; non-circular plates
refused quickly.
"""
from __future__ import annotations

import numpy as np
import pytest

synthetic = pytest.importorskip("chladni_vision.synthetic")

from chladni_vision.rectify import find_rim, rectify, rectify_markers, rectify_rim  # noqa: E402
from chladni_vision.rectify._core import apply_h, distort_px  # noqa: E402


def _render(model, m, n, tilt, rig=None, seed=0, size=(1200, 900), **kw):
    cam = synthetic.default_camera(size)
    sc = synthetic.Scene(model=model, m=m, n=n, camera=cam, rig=rig,
                         pose=synthetic.Pose(tilt_deg=tilt, tilt_azimuth_deg=35, roll_deg=7), **kw)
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
        colour = cv2.imread(str(p), cv2.IMREAD_COLOR)
        fit = find_rim(grey)
        assert not fit and fit.reason.startswith("not circular"), p.name
        rect = rectify(grey)
        assert not rect and rect.method == "rim" and "not circular" in rect.reason
        # Nor in colour (searched because grey failed): no false rim from the colour views.
        rect = rectify(grey, colour=colour)
        assert not rect and "not circular" in rect.reason


def test_square_plate_rig_needs_markers():
    rect = rectify(np.full((64, 64), 128, np.uint8),
                   {"plate": {"shape": "square", "width_mm": 240.0}})
    assert not rect and rect.reason.startswith("not circular")


@pytest.mark.parametrize("tilt,seed,with_camera", [(0, 1, True), (15, 2, True), (30, 3, True),
                                                   (20, 1, False), (30, 2, False)])
def test_clamped_membrane_rim_is_the_rings_inner_edge(tilt, seed, with_camera):
    """The skin begins at the clamp ring's inner edge: that is the rim, not the ring's outside
    (10 % larger here), even with sand piled against it and bolts in the ring."""
    r = _render("clamped-membrane", 2, 2, tilt, seed=seed)
    rect = rectify_rim(r.decoded(), r.camera if with_camera else None, radius_mm=150.0)
    assert rect, rect.reason
    assert "ring_outer_px" in rect.details           # the ring was seen as a ring
    c_err, r_err = _errors(r, rect)
    # mm, % (targets). Without a camera the focal length is assumed (f = max(w, h) against the
    # truth's 0.95 w) unless the ring constrains it: up to ~1.3 mm at 30 deg (docs).
    assert c_err < (1.0 if with_camera else 1.5) and abs(r_err) < 0.5
    if tilt >= 15:
        # The ring's outer edge is a concentric circle: it decides the pose, no guess needed.
        assert rect.details["pose_choice"] == "concentric circles"
        assert rect.details["pose_ambiguous"] is False
        assert abs(rect.details["tilt_deg"] - tilt) < 1.0
        if not with_camera and rect.details["focal_source"] == "clamp ring":
            assert abs(rect.details["focal_px"] / (0.95 * 1200) - 1) < 0.1   # truth: 0.95 w


def test_rim_pose_guess_is_reported_as_ambiguous():
    """A bare plate (a few grains, no pattern) gives no concentric or symmetric evidence: the
    pose rests on the photographer's aim."""
    r = _render("free-plate", 2, 1, 20, seed=4, sand=synthetic.Sand(n_grains=200))
    rect = rectify_rim(r.decoded(), r.camera, radius_mm=150.0)
    assert rect and rect.details["pose_choice"] == "optical axis nearest the plate centre"
    assert rect.details["pose_ambiguous"] is True and rect.details["alternative_center_shift"] > 10.0


def test_rim_pose_from_the_patterns_point_symmetry():
    """Aimed 50 mm off the plate's centre the aim rule takes the wrong pose (30 px off here);
    the sand's nodal pattern, unchanged by a half turn about the true centre, decides."""
    cam = synthetic.default_camera((1200, 900))
    sc = synthetic.Scene(model="free-plate", m=3, n=1, camera=cam, pose=synthetic.Pose(
        tilt_deg=20, tilt_azimuth_deg=35, roll_deg=7, target_mm=(40.0, -30.0)))
    r = synthetic.render(sc, seed=1)
    rect = rectify_rim(r.decoded(), r.camera, radius_mm=150.0)
    assert rect and rect.details["pose_choice"] == "point symmetry of the pattern"
    assert rect.details["pose_ambiguous"] is False and rect.details["alternative_center_shift"] > 10.0
    truth_c = np.array(r.truth["plate"]["center_px"])
    assert np.hypot(*(np.asarray(rect.plate_center_px) - truth_c)) < 1.0      # px
    c_err, r_err = _errors(r, rect)
    assert c_err < 0.3 and abs(r_err) < 0.5


def test_rectangular_membrane_is_not_circular():
    import time

    r = _render("rectangular-membrane", 1, 3, 20, seed=2, mix_deg=45.0)
    grey = r.decoded()
    t0 = time.perf_counter()
    fit = find_rim(grey)
    elapsed = time.perf_counter() - t0
    assert not fit and fit.reason.startswith("not circular")
    assert elapsed < 1.0   # ~50 ms
    rect = rectify(grey)
    assert not rect and "not circular" in rect.reason


def test_find_rim_on_a_12mp_photo_is_fast_and_consistent():
    """Search on a reduced copy, refinement along normals at full resolution: 12 MP costs ~0.1 s."""
    import time

    import cv2

    r = _render("clamped-membrane", 2, 2, 20, seed=3)
    small = cv2.cvtColor(r.decoded(), cv2.COLOR_BGR2GRAY)
    big = cv2.resize(small, (4000, 3000), interpolation=cv2.INTER_CUBIC)
    find_rim(big)  # warm-up (OpenCV's first calls)
    t0 = time.perf_counter()
    fit = find_rim(big)
    elapsed = time.perf_counter() - t0
    ref = find_rim(small)
    assert fit and ref
    s = 4000 / 1200
    e, e0 = fit.ellipse, ref.ellipse
    assert np.hypot(e[0] - ((e0[0] + 0.5) * s - 0.5), e[1] - ((e0[1] + 0.5) * s - 0.5)) < 1.0 * s   # px
    assert abs(e[2] / (e0[2] * s) - 1) < 0.002 and abs(e[3] / (e0[3] * s) - 1) < 0.002
    assert elapsed < 1.0   # ~0.1 s alone on 2 cores; generous for a shared CI machine


@pytest.mark.parametrize("with_tags", [False, True])
def test_charuco_board_rig(with_tags):
    """A ChArUco board in the plate plane beside the plate: the board alone rectifies (extrapolated
    over ~2 board widths to the plate centre), and with tags it joins their homography."""
    from chladni_vision.formats import Board

    board = Board(6, 4, 40.0, 30.0, "DICT_4X4_50", False)
    rig = synthetic.default_rig(150.0, n_tags=4 if with_tags else 0, board=board)
    r = _render("free-plate", 2, 1, 20, rig=rig, seed=6)
    rect = rectify(r.decoded(), r.rig, r.camera)
    assert rect, rect.reason
    assert rect.details["board_corners"] >= 12
    tb = r.truth["board"]
    on_board = rect.plate_from_img(np.array(tb["corners_px"]))
    assert np.abs(on_board - np.array(tb["corners_mm"])).max() < 0.3     # mm, on the board
    c_err, r_err = _errors(r, rect)
    if with_tags:
        assert rect.method == "markers" and rect.markers_used == 4
        assert c_err < 0.3 and abs(r_err) < 0.2
    else:
        assert rect.method == "board" and rect.residual_mm < 0.2
        assert c_err < 3.0 and abs(r_err) < 1.5     # extrapolated: see docs/rectification.md


@pytest.mark.parametrize("model,tilt,n_grains,with_camera", [
    ("clamped-plate", 0, 80000, True), ("clamped-plate", 20, 80000, True),
    ("clamped-plate", 30, 12000, False), ("simply-supported-plate", 15, 80000, True)])
def test_rim_with_sand_piled_on_a_clamped_edge(model, tilt, n_grains, with_camera):
    """Clamped and simply supported edges are nodal: sand piles against the rim in a bright
    band whose inner side is the stronger step. The rim is the plate's OUTER border, and the
    band is neither taken for a clamp ring nor for the rim."""
    r = _render(model, 2, 2, tilt, seed=11 + tilt, sand=synthetic.Sand(n_grains=n_grains))
    rect = rectify_rim(r.decoded(), r.camera if with_camera else None, radius_mm=150.0)
    assert rect, rect.reason
    assert "ring_outer_px" not in rect.details
    c_err, r_err = _errors(r, rect)
    assert c_err < (1.0 if with_camera else 1.5) and abs(r_err) < 0.5        # mm, % (targets)
    # The reported uncertainty covers the error (without a camera: the focal range), within 2x.
    assert 2.0 * rect.details["centre_uncertainty_mm"] >= c_err


@pytest.mark.slow
def test_centre_uncertainty_covers_an_edge_biased_over_arcs():
    """tests/test_pipeline.py's rim-only scene: a clamped plate (2, 2) at 15 deg, sand heaped on
    its rim on one side, the edge face's lip and the shadow on the other. The edge is off by
    4-7 px over whole arcs, which the ellipse absorbs (residual 1.5 px): the centre is ~2.3 mm
    off, and the reported uncertainty (0.15 mm from the residual alone) must cover it."""
    cam = synthetic.default_camera((1600, 1200), dist=(-0.04, 0.0, 0.0, 0.0, 0.0))
    sc = synthetic.Scene(model="clamped-plate", m=2, n=2, phi_deg=17.0, rig=synthetic.default_rig(150.0, n_tags=0),
                         camera=cam, pose=synthetic.Pose(tilt_deg=15.0, tilt_azimuth_deg=30.0, roll_deg=8.0),
                         sand=synthetic.Sand(n_grains=40000, line_width_over_a=0.03),
                         degrade=synthetic.Degradations(noise=1.0))
    r = synthetic.render(sc, seed=0)
    rect = rectify_rim(r.decoded(), r.camera, radius_mm=150.0)
    assert rect, rect.reason
    c_err, _ = _errors(r, rect)
    unc = rect.details["centre_uncertainty_mm"]
    assert c_err > 1.0                          # the case this test is about (mm)
    assert c_err <= 2.0 * unc and unc < 3.0 * c_err
    assert rect.details["centre_uncertainty_arcs"] > 0.5 * c_err


def test_given_focal_length_and_uncertainty():
    """Without a camera file, a known focal length (EXIF) removes most of the centre error at
    30 deg; the assumed one reports an uncertainty that covers its error."""
    r = _render("free-plate", 2, 1, 30, seed=2)
    grey = r.decoded()
    fit = find_rim(grey)
    assumed = rectify_rim(grey, None, radius_mm=150.0, rim=fit)
    given = rectify_rim(grey, None, radius_mm=150.0, rim=fit, focal_px=float(r.camera.K[0, 0]))
    assert given.details["focal_source"] == "given"
    ca, _ = _errors(r, assumed)
    cg, rg = _errors(r, given)
    assert cg < 0.4 and abs(rg) < 0.2 and cg < 0.5 * ca                       # mm, %
    assert assumed.details["centre_uncertainty_mm"] > ca                    # 0.8-1.2 x f: ~6 mm
    assert given.details["centre_uncertainty_mm"] < assumed.details["centre_uncertainty_mm"]
    with pytest.raises(ValueError, match="focal_px"):
        rectify_rim(grey, None, rim=fit, focal_px=-1.0)


@pytest.mark.parametrize("tilt", [0, 20])
def test_affine_rim_model(tilt):
    """The affine map (ellipse -> circle, no focal length) is exact only for a frontal view; it
    reports the perspective shift of the centre it ignores."""
    r = _render("free-plate", 3, 1, tilt, seed=8)
    grey = r.decoded()
    rect = rectify_rim(grey, None, radius_mm=150.0, model="affine")
    assert rect and rect.details["model"] == "affine"
    c_err, r_err = _errors(r, rect)
    shift = rect.details["affine_perspective_shift"]
    if tilt == 0:
        assert c_err < 0.3 and abs(r_err) < 0.2 and shift < 1.0             # mm, % (shift: tilt noise)
    else:
        # ~R (R / D) sin(tilt) away: the pinhole result is much better, the shift says so.
        assert c_err > 3.0 and abs(shift - c_err) < 0.3 * c_err
        assert rect.details["centre_uncertainty_mm"] > c_err


@pytest.mark.parametrize("plate,hard,light_deg", [("spruce", 0.3, 45.0), ("brass", 0.0, 136.0)])
def test_rim_is_the_plates_edge_not_its_shadows(plate, hard, light_deg):
    """A light table: the plate's shadow is a soft dark halo (offset from the lamp) whose outer
    border is the outermost region border. The plate's own edge is the crisp step inside it
    (where the plate is as dark as its shadow, it is not seen; the lit side fixes the fit)."""
    cam = synthetic.default_camera((1200, 900))
    sc = synthetic.Scene(model="free-plate", m=2, n=1, camera=cam, rig=None,
                         pose=synthetic.Pose(tilt_deg=17, tilt_azimuth_deg=35, roll_deg=7),
                         look=synthetic.Look(plate=plate, table="white-paper", clutter=0),
                         degrade=synthetic.Degradations(hard_light=hard, light_angle_deg=light_deg))
    r = synthetic.render(sc, seed=3)
    rect = rectify_rim(r.decoded(), r.camera, radius_mm=150.0)
    assert rect and rect.details["shadow"] == "soft border"
    truth_c = np.array(r.truth["plate"]["center_px"])
    assert np.hypot(*(np.asarray(rect.plate_center_px) - truth_c)) < 1.5      # px (27-79 px before)
    c_err, r_err = _errors(r, rect)
    assert c_err < 1.0 and abs(r_err) < 0.5


def test_plate_inside_its_hard_shadows_outline():
    """One low lamp: the plate's shadow is a copy of its outline moved away from the lamp, as
    crisp as the plate's edge, so the outermost border is plate + shadow (a union, not an
    ellipse) and the plate's own edge, green paint on a grey bench (alike in grey), is no region
    border of its own. The plate is the ellipse on the outline's lit side and on the weaker
    step inside the crescent, whose far edge is that ellipse moved (and scaled a few %)."""
    cam = synthetic.default_camera((800, 600))
    sc = synthetic.Scene(model="simply-supported-plate", m=4, n=1, camera=cam, rig=None,
                         pose=synthetic.Pose(tilt_deg=25, tilt_azimuth_deg=140, roll_deg=7),
                         look=synthetic.Look(plate="green-paint", table="grey-bench", clutter=0),
                         degrade=synthetic.Degradations(hard_light=0.75, light_angle_deg=250.0))
    r = synthetic.render(sc, seed=1)
    rect = rectify_rim(r.decoded(), r.camera, radius_mm=150.0)
    assert rect and rect.details["shadow"] == "hard crescent"
    shift = np.hypot(*rect.details["crescent_shadow"]["shift_px"])
    assert shift > 10.0                                                     # px: a real crescent
    truth_c = np.array(r.truth["plate"]["center_px"])
    assert np.hypot(*(np.asarray(rect.plate_center_px) - truth_c)) < 1.5      # px (86 before)
    assert abs(rect.plate_radius_px / r.truth["plate"]["radius_px"] - 1) < 0.005   # (+9 % before)


#: dev rim0044's scene: brass on white paper and a green mat, a soft shadow on one side.
_SOFT_CRESCENT_SCENE = {
    "model": "free-plate", "m": 5, "n": 4, "phi_deg": 338.1887162949945, "radius_mm": 120.0, "rig": {"plate":
    {"shape": "circle", "center_mm": [0.0, 0.0], "radius_mm": 120.0}}, "camera": {"image_size": [1800, 1350],
    "camera_matrix": [[1465.9375856433576, 0.0, 899.5], [0.0, 1465.9375856433576, 674.5], [0.0, 0.0, 1.0]],
    "dist_coeffs": [0.037663766964444984, 0.005242622895744013, -0.00017550960183196902, -0.00020033830008912734,
    0.0]}, "pose": {"tilt_deg": 16.05667572757371, "tilt_azimuth_deg": 71.07713785002225, "roll_deg":
    -58.57926864884948, "fill": 0.6181734673932855, "target_mm": [-3.5990713130620895, -3.808733212967533]},
    "sand": {"particles": "nodes", "n_grains": 13943, "line_width_over_a": 0.04933504228024122, "width_variation":
    0.23113239816638756, "raggedness": 0.8028996075454722, "clump_fraction": 0.27802461861350375,
    "stray_fraction": 0.0654024341665214, "settling": 0.7091976429590608, "spill_fraction": 0.0007530644246929008,
    "grain_mm": 0.44395653624686005, "grain_size_spread": 0.34917099497380044, "colour": "white", "colour_spread":
    0.2368827463404174, "continuous": 0.0}, "look": {"plate": "brass", "table": "green-mat", "clutter": 7,
    "frame": "black-board", "wear": 0.0}, "degrade": {"defocus_px": 0.12134968852219474, "motion_px":
    1.6524053637540346, "motion_angle_deg": 90.78139585192869, "lens_blur_px": 0.3445500529409736, "vignetting":
    0.28760257886736584, "light_gradient": 0.21740635930790952, "light_angle_deg": 271.0566833050429, "glare":
    0.41542004938358157, "streaks": 1, "exposure": 0.6454884150300804, "noise": 5.906870542871062,
    "white_balance_error": 0.014315484874081248, "sharpen": 0.3923821236827265, "jpeg_quality": 87, "hard_light":
    0.0}
}


@pytest.mark.slow
def test_plates_edge_read_again_near_where_the_sharp_read_put_it():
    """Brass on white paper and a green mat, a soft shadow on one side (dev rim0044's render):
    the outermost border is plate + shadow, soft on half of it. The sharp read inside it (out
    to 1.2x, where the shadow's ramp and the sheets' edges end lines first) places the plate's
    edge right but fits only 31 % of the lines; read again as a region border within +-3 % of
    it, it fits 72 %: the plate (36 px and +5.6 % before: the outline was taken)."""
    r = synthetic.render(synthetic.scene_from_dict(_SOFT_CRESCENT_SCENE), seed=1012117826)
    rect = rectify_rim(r.decoded(), r.camera, radius_mm=120.0)
    assert rect and rect.details.get("shadow") == "soft border"
    truth_c = np.array(r.truth["plate"]["center_px"])
    assert np.hypot(*(np.asarray(rect.plate_center_px) - truth_c)) < 2.0      # px (36 before)
    assert abs(rect.plate_radius_px / r.truth["plate"]["radius_px"] - 1) < 0.012   # (+5.6 % before)


#: dev rim0008's scene: a grey clamp ring with bolts round a black skin on white paper, a soft shadow.
_SHADED_RING_SCENE = {
    "model": "clamped-membrane", "m": 6, "n": 3, "phi_deg": 94.40747745211215, "nu": 0.3, "hub_ratio": None,
    "mix_deg": 0.0, "radius_mm": 150.0, "rig": {"plate": {"shape": "circle", "center_mm": [0.0, 0.0], "radius_mm":
    150.0}}, "camera": {"image_size": [1800, 1350], "camera_matrix": [[1765.4787029519355, 0.0, 899.5], [0.0,
    1765.4787029519355, 674.5], [0.0, 0.0, 1.0]], "dist_coeffs": [-0.05472056748542364, 0.0019749096771114944,
    9.734316605489009e-05, -0.0001539477127684387, 0.0]}, "pose": {"tilt_deg": 10.042061244289515,
    "tilt_azimuth_deg": 238.3364033681562, "roll_deg": 157.7774726949495, "fill": 0.8452465961203283, "target_mm":
    [-4.54304703597267, 9.725859783241551]}, "sand": {"particles": "nodes", "n_grains": 10233,
    "line_width_over_a": 0.037398072940611655, "width_variation": 0.5387407967661093, "raggedness":
    0.9860391312392067, "clump_fraction": 0.154464233342875, "stray_fraction": 0.018125125804680644, "settling":
    0.896476408511784, "spill_fraction": 0.006509750946693578, "grain_mm": 0.5124090504795389,
    "grain_size_spread": 0.3658808777436356, "colour": "gold", "colour_spread": 0.21811979394365033, "continuous":
    0.7736184694596469}, "superposition": None, "look": {"plate": "black-rubber", "table": "white-paper",
    "clutter": 4, "frame": "black-board", "wear": 0.0}, "degrade": {"defocus_px": 0.16427609158900025,
    "motion_px": 1.8459126850805252, "motion_angle_deg": 3.0548733914469683, "lens_blur_px": 0.4163972096416475,
    "vignetting": 0.3925631808260775, "light_gradient": 0.08963007143529743, "light_angle_deg":
    299.36225065632044, "glare": 0.0, "streaks": 0, "exposure": 0.8486472778599975, "noise": 3.517085789611262,
    "white_balance_error": 0.0892891800803047, "sharpen": 0.771175835952115, "jpeg_quality": 97, "hard_light":
    0.0}
}


@pytest.mark.slow
def test_clamp_rings_inner_edge_past_a_shaded_band():
    """A grey clamp ring round a black skin (dev rim0008's render): the ring's band is shaded
    across its width, so its first departure from the level at its outer edge is a soft ramp at
    0.955 of the outer size, not the skin's edge (0.91). The skin's edge is a crisp region border
    of its own there, concentric with the ring: it is the rim (+9.9 % radius before: the ring's
    outer edge was taken)."""
    r = synthetic.render(synthetic.scene_from_dict(_SHADED_RING_SCENE), seed=856367395)
    rect = rectify_rim(r.decoded(), r.camera, radius_mm=150.0)
    assert rect and "ring_outer_px" in rect.details and rect.details.get("ring_past_bevel")
    truth_c = np.array(r.truth["plate"]["center_px"])
    assert np.hypot(*(np.asarray(rect.plate_center_px) - truth_c)) < 1.5      # px
    assert abs(rect.plate_radius_px / r.truth["plate"]["radius_px"] - 1) < 0.005   # (+9.9 % before)


#: dev rim0025's scene at half size: faint powder mounds of a (4, 0) mode on black steel, two
#: glare streaks across the plate, a lamp; the photographer aimed 34 mm off the centre.
_STREAK_SCENE = {
    "model": "simply-supported-plate", "m": 4, "n": 0, "phi_deg": 193.283, "radius_mm": 200.0, "rig": None,
    "camera": {"image_size": [900, 675], "camera_matrix": [[805.5, 0, 449.5], [0, 805.5, 337.0], [0, 0, 1]],
               "dist_coeffs": [-0.0906, 0.0081, 0.0001, 0.0001, 0.0]},
    "pose": {"tilt_deg": 16.3, "tilt_azimuth_deg": 78.483, "roll_deg": 21.869, "fill": 0.769,
             "target_mm": [0.568, 34.344]},
    "sand": {"particles": "antinodes", "n_grains": 31402, "line_width_over_a": 0.048, "width_variation": 0.569,
             "raggedness": 0.551, "clump_fraction": 0.054, "stray_fraction": 0.106, "settling": 0.963,
             "spill_fraction": 0.002, "grain_mm": 0.18, "grain_size_spread": 0.222, "colour": "beige",
             "colour_spread": 0.181, "continuous": 0.796},
    "look": {"plate": "black-steel", "table": "dark-cloth", "clutter": 6, "frame": "white-card", "wear": 0.0},
    "degrade": {"defocus_px": 0.804, "motion_px": 1.244, "motion_angle_deg": 26.77, "lens_blur_px": 0.729,
                "vignetting": 0.126, "light_gradient": 0.16, "light_angle_deg": 197.44, "glare": 0.221,
                "streaks": 2, "exposure": 0.859, "noise": 3.107, "white_balance_error": 0.112, "sharpen": 0.176,
                "jpeg_quality": 70, "hard_light": 0.534}}


def test_pose_vote_is_not_swayed_by_glare_streaks():
    """The pose's symmetry vote reads where the pattern is, not how bright its brightest parts
    are: the high-passed top view is clipped at 2 robust sigma. Unclipped, a glare streak
    (not point symmetric) outweighed the powder in one view (votes 0.117 / -0.345: undecided),
    and the aim rule, 34 mm off, took the other pose (47 px)."""
    r = synthetic.render(synthetic.scene_from_dict(_STREAK_SCENE), seed=6)
    rect = rectify_rim(r.decoded(), r.camera, radius_mm=200.0)
    assert rect and rect.details["pose_choice"] == "point symmetry of the pattern"
    truth_c = np.array(r.truth["plate"]["center_px"])
    assert np.hypot(*(np.asarray(rect.plate_center_px) - truth_c)) < 1.0      # px (47 before)


@pytest.mark.parametrize("tilt,seed,frontal", [(2.0, 3, False), (0.0, 4, True)])
def test_near_frontal_tilt_is_kept_when_the_rim_resolves_it(tilt, seed, frontal):
    """A 2 deg tilt flattens a 340 px rim by 0.2 px: above the edge's assumed 0.25 px systematic
    error only just, yet taken as frontal it cost 5 px of centre (close camera); tilt 0 stays
    frontal."""
    cam = synthetic.default_camera((1200, 900))
    sc = synthetic.Scene(model="free-plate", m=3, n=1, camera=cam, rig=None,
                         pose=synthetic.Pose(tilt_deg=tilt, tilt_azimuth_deg=35, roll_deg=7, fill=0.9))
    r = synthetic.render(sc, seed=seed)
    rect = rectify_rim(r.decoded(), r.camera, radius_mm=150.0)
    assert rect and bool(rect.details.get("frontal")) is frontal
    truth_c = np.array(r.truth["plate"]["center_px"])
    assert np.hypot(*(np.asarray(rect.plate_center_px) - truth_c)) < 1.0      # px (5.0 before)
    assert abs(rect.details["tilt_deg"] - tilt) < 0.5


def test_focal_term_keeps_the_chosen_pose_near_frontal():
    """Without a camera the centre's focal-length term is taken GIVEN the pose choice: at 3 deg,
    aimed off the plate, the aim rule under f x 0.8 / 1.2 took the conic's other solution (the
    pattern had chosen), 7.6 mm of "focal" term that was the pose ambiguity (reported apart)."""
    cam = synthetic.default_camera((1200, 900))
    sc = synthetic.Scene(model="free-plate", m=3, n=1, camera=cam, pose=synthetic.Pose(
        tilt_deg=3.0, tilt_azimuth_deg=35, roll_deg=7, target_mm=(40.0, -30.0), fill=0.9))
    r = synthetic.render(sc, seed=1)
    rect = rectify_rim(r.decoded(), None, radius_mm=150.0)
    d = rect.details
    assert rect and d["pose_choice"] == "point symmetry of the pattern" and d["alternative_center_shift"] > 4.0
    assert d["centre_uncertainty_focal"] < 1.0                         # mm (7.55 before)
    c_err, _ = _errors(r, rect)
    assert c_err < 2.0 * d["centre_uncertainty_mm"] < 2.0


@pytest.mark.slow
@pytest.mark.parametrize("table,tilt_deg,light_deg,seed,shadow,tol_px,tol_radius", [
    # white paper: the outermost border is the ring and its shadow, soft on part of it; the
    # sharp search inside (out to 1.2x, where clutter and the shadow's far side end lines
    # first) fits the ring's outer edge on too few angles, so the ring's own region border,
    # crisp all round, is taken (held rim0017's failure: 55 px and +15 % before)
    ("white-paper", 10.0, 300.0, 1, "soft border", 3.0, 0.02),
    # green mat, hard light: the shadow is as crisp as the ring, the outer border soft nowhere;
    # the ring's own border inside it, crisp, fitting better, off-centre and leaving a crescent
    # darker than the mat and unlike the ring, is the ring (55 px and +17 % before)
    ("green-mat", 1.5, 65.0, 0, "hard crescent", 2.0, 0.01)])
def test_clamp_ring_under_one_low_lamp(table, tilt_deg, light_deg, seed, shadow, tol_px, tol_radius):
    """A clamp ring (clear drum skin) under one low lamp: the rim is the ring's INNER edge,
    wherever the ring's shadow makes the outermost border."""
    cam = synthetic.default_camera((900, 1200))
    sc = synthetic.Scene(model="clamped-membrane", m=1, n=3, camera=cam, rig=None,
                         pose=synthetic.Pose(tilt_deg=tilt_deg, tilt_azimuth_deg=160, roll_deg=7, fill=0.75),
                         look=synthetic.Look(plate="drum-clear", table=table, clutter=7),
                         degrade=synthetic.Degradations(hard_light=0.85, light_angle_deg=light_deg))
    r = synthetic.render(sc, seed=seed)
    rect = rectify_rim(r.decoded(), r.camera, radius_mm=150.0)
    assert rect and rect.details["shadow"] == shadow and "ring_outer_px" in rect.details
    truth_c = np.array(r.truth["plate"]["center_px"])
    assert np.hypot(*(np.asarray(rect.plate_center_px) - truth_c)) < tol_px      # px (55 before)
    assert abs(rect.plate_radius_px / r.truth["plate"]["radius_px"] - 1) < tol_radius
