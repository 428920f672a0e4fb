"""The plate centre from circles concentric with the rim, without a camera (rectify.conic's
pencil functions, rectify.concentric): exact synthetic conics of known tilt and centre, then
one render through the pipeline."""
from __future__ import annotations

import math
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from chladni_vision.rectify._core import Rectification, apply_h, finish
from chladni_vision.rectify.concentric import (CirclePoints, nodal_circle_points,
                                               rectify_concentric)
from chladni_vision.rectify.conic import (centre_from_line, circle_poses, circular_points,
                                          ellipse_from_conic, fit_conic, focal_from_line,
                                          rectify_from_line, vanishing_line_from_concentric)

SIZE = (1200, 900)
A_MM = 150.0


def _rot(axis, a):
    c, s = math.cos(a), math.sin(a)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _scene(tilt_deg, f=1140.0, dist_mm=650.0, offset_mm=(25.0, -15.0)):
    """(K, H plate mm -> px) of a plate tilted by tilt_deg, its centre off the optical axis."""
    K = np.array([[f, 0, (SIZE[0] - 1) / 2], [0, f, (SIZE[1] - 1) / 2], [0, 0, 1.0]])
    R = _rot("z", 0.6) @ _rot("x", math.radians(tilt_deg)) @ _rot("z", 0.3)
    t = np.array([offset_mm[0], offset_mm[1], dist_mm])
    return K, K @ np.column_stack((R[:, 0], R[:, 1], t))


def _circle_px(H, r_mm, n=360, arc=(0.0, 2 * np.pi)):
    a = np.linspace(arc[0], arc[1], n, endpoint=False)
    return apply_h(H, r_mm * np.c_[np.cos(a), np.sin(a)])


def _rim_conic(H):
    Hi = np.linalg.inv(H)
    return Hi.T @ np.diag([1.0, 1.0, -A_MM ** 2]) @ Hi


@pytest.mark.parametrize("tilt", [10.0, 30.0, 45.0])
def test_pencil_gives_the_centre_line_and_focal_exactly(tilt):
    K, H = _scene(tilt)
    C = _rim_conic(H)
    circles = [_circle_px(H, 0.45 * A_MM), _circle_px(H, 0.75 * A_MM)]
    fit = vanishing_line_from_concentric(C, circles)
    truth_c = apply_h(H, [[0.0, 0.0]])[0]
    # The rim ellipse's own centre is far off (perspective): the pole is not a trivial answer.
    assert np.hypot(*(np.array(ellipse_from_conic(C)[:2]) - truth_c)) > 1.0
    assert np.hypot(*(np.array(centre_from_line(C, fit["line"])) - truth_c)) < 1e-6       # px
    l_true = np.linalg.inv(H).T @ [0.0, 0.0, 1.0]
    assert abs(abs(fit["line"] @ l_true) / np.linalg.norm(l_true) - 1.0) < 1e-9
    assert fit["rms_px"] < 1e-6
    f, bad = focal_from_line(C, fit["line"], K[:2, 2])
    assert f == pytest.approx(K[0, 0], abs=1e-3) and bad < 1e-6
    Hr = rectify_from_line(C, fit["line"])
    for rho, pts in zip((0.45, 0.75), circles):
        assert np.abs(np.hypot(*apply_h(Hr, pts).T) - rho).max() * A_MM < 1e-6           # mm
    assert np.hypot(*apply_h(Hr, [truth_c])[0]) * A_MM < 1e-6
    # Orientation kept: plate +x then +y turn the same way in the rectified frame.
    q = apply_h(Hr, apply_h(H, [[0.0, 0.0], [50.0, 0.0], [0.0, 50.0]]))
    u, v = q[1] - q[0], q[2] - q[0]
    assert u[0] * v[1] - u[1] * v[0] > 0


def test_noisy_partial_circles_locate_the_centre():
    rng = np.random.default_rng(3)
    K, H = _scene(30.0)
    C = _rim_conic(H)
    pts = [_circle_px(H, 0.5 * A_MM, 300, (0.3, 0.3 + 1.4 * np.pi)), _circle_px(H, 0.7 * A_MM, 300)]
    pts = [p + rng.normal(0.0, 0.7, p.shape) for p in pts]
    fit = vanishing_line_from_concentric(C, pts)
    truth_c = apply_h(H, [[0.0, 0.0]])[0]
    err_px = np.hypot(*(np.array(centre_from_line(C, fit["line"])) - truth_c))
    px_per_mm = np.hypot(*(apply_h(H, [[A_MM, 0.0]])[0] - truth_c)) / A_MM
    assert err_px < 0.4 and err_px / px_per_mm < 0.15
    assert 0.4 < fit["rms_px"] < 1.0          # the noise, in px


def test_a_line_through_the_rim_gives_no_rectification():
    K, H = _scene(20.0)
    C = _rim_conic(H)
    through = np.cross([*apply_h(H, [[-10.0, 0.0]])[0], 1.0], [*apply_h(H, [[10.0, 5.0]])[0], 1.0])
    assert circular_points(C, through) is None
    assert rectify_from_line(C, through) is None
    assert focal_from_line(C, through, K[:2, 2]) == (None, None)


def _rim_rect(H, f_assumed, unc=5.9, wrong_pose=False):
    """The rim path's rectification with an assumed focal length: the conic's pose solution
    nearest the truth (the one the rim path's symmetry vote would take), or the other one."""
    C = _rim_conic(H)
    K = np.array([[f_assumed, 0, (SIZE[0] - 1) / 2], [0, f_assumed, (SIZE[1] - 1) / 2], [0, 0, 1.0]])
    truth_c = apply_h(H, [[0.0, 0.0]])[0]
    sol = sorted(circle_poses(C, K), key=lambda s: np.hypot(*apply_h(s["H_circle_from_img"], [truth_c])[0]))[
        1 if wrong_pose else 0]
    Hp = np.diag([A_MM, A_MM, 1.0]) @ sol["H_circle_from_img"]
    return finish(Rectification(ok=True, method="rim", H_plate_from_img=Hp / Hp[2, 2], radius_mm=A_MM,
                                rim_ellipse_px=ellipse_from_conic(C),
                                details={"centre_uncertainty_mm": unc, "rim_residual_px": 0.5,
                                         "rim_coverage": 1.0, "focal_px": f_assumed}))


def _centre_error_mm(rect, H):
    return float(np.hypot(*rect.plate_from_img(apply_h(H, [[0.0, 0.0]]))[0]))


def test_rectify_concentric_removes_the_focal_bias():
    rng = np.random.default_rng(5)
    K, H = _scene(30.0)
    old = _rim_rect(H, f_assumed=1.2 * K[0, 0])       # a focal length 20 % off, as phones can be
    assert _centre_error_mm(old, H) > 2.0
    circles = [CirclePoints(r, _circle_px(H, r * A_MM, 360) + rng.normal(0, 0.7, (360, 2)), 1.0)
               for r in (0.45, 0.7)]
    fit = rectify_concentric(old, circles, image_size=SIZE)
    assert fit, fit.reason
    new = fit.rect
    err = _centre_error_mm(new, H)
    assert err < 0.3
    assert new.details["centre_from"] == "concentric circles"
    assert err < new.details["centre_uncertainty_mm"] < old.details["centre_uncertainty_mm"]
    assert abs(fit.details["focal_px_implied"] / K[0, 0] - 1.0) < 0.05
    # The old frame's rotation is kept: a rim point's angle moves by < 1 deg.
    p = apply_h(H, [[0.0, -A_MM]])
    a_old, a_new = (math.degrees(math.atan2(*r.plate_from_img(p)[0][::-1])) for r in (old, new))
    assert abs((a_new - a_old + 180) % 360 - 180) < 1.0
    # Only a rim rectification is touched.
    assert not rectify_concentric(Rectification(**{**old.__dict__, "method": "markers"}), circles)


def test_rectify_concentric_refuses_circles_that_are_not_concentric():
    K, H = _scene(30.0)
    old = _rim_rect(H, f_assumed=1.0526 * K[0, 0])
    # A circle 0.1 a off the plate's centre (a wrong circle, or no circle at all).
    a = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    off = apply_h(H, 0.5 * A_MM * np.c_[np.cos(a), np.sin(a)] + [0.1 * A_MM, 0.0])
    fit = rectify_concentric(old, [CirclePoints(0.5, off, 1.0)])
    assert not fit and "from the rim's" in fit.reason
    # A circle seen on too little of its length is not used.
    fit = rectify_concentric(old, [CirclePoints(0.5, _circle_px(H, 0.5 * A_MM, 100), 0.4)])
    assert not fit and fit.details["circles_used"] == 0
    # Nor one whose ridge scatters over the band (noise read as a ridge).
    fit = rectify_concentric(old, [CirclePoints(0.5, _circle_px(H, 0.5 * A_MM, 360), 1.0, 0.4)])
    assert not fit and fit.details["circles_used"] == 0


def test_the_circles_pick_the_rims_other_pose_solution():
    """The rim's conic has two poses; when the rim path took the wrong one (no symmetry vote, the
    aim rule failed), the circles' centre agrees with the other one, which is then used."""
    rng = np.random.default_rng(11)
    K, H = _scene(25.0, offset_mm=(120.0, 60.0))
    old = _rim_rect(H, f_assumed=1.05 * K[0, 0], unc=1.5, wrong_pose=True)
    assert _centre_error_mm(old, H) > 8.0
    circles = [CirclePoints(r, _circle_px(H, r * A_MM, 360) + rng.normal(0, 0.7, (360, 2)), 1.0)
               for r in (0.45, 0.7)]
    fit = rectify_concentric(old, circles, image_size=SIZE)
    assert fit, fit.reason
    assert fit.details["rim_pose"] == "the other solution"
    assert _centre_error_mm(fit.rect, H) < 0.5
    # Without the image size the pinhole is unknown: the disagreement stands.
    assert not rectify_concentric(old, circles)


def _rim_rect_camera(H, K, push_px=10.0, unc=2.0):
    """A rim path's rectification WITH the camera (no focal bias), whose rim edge was pushed
    inward by push_px over half its length (a clamped rim's heap of sand): the pose solution
    nearest the truth, its centre off by the pull."""
    a = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    truth_c = apply_h(H, [[0.0, 0.0]])[0]
    p = _circle_px(H, A_MM, 720)
    d = p - truth_c
    pull = push_px * np.clip(np.cos(a - 1.0), 0.0, None)
    C = fit_conic(p - pull[:, None] * d / np.hypot(*d.T)[:, None])
    sol = min(circle_poses(C, K), key=lambda s: np.hypot(*apply_h(s["H_circle_from_img"], [truth_c])[0]))
    Hp = np.diag([A_MM, A_MM, 1.0]) @ sol["H_circle_from_img"]
    cam = SimpleNamespace(K=K, dist=np.zeros(5))
    return finish(Rectification(ok=True, method="rim", H_plate_from_img=Hp / Hp[2, 2], radius_mm=A_MM, camera=cam,
                                rim_ellipse_px=ellipse_from_conic(C),
                                details={"centre_uncertainty_mm": unc, "rim_residual_px": 1.5, "rim_coverage": 0.7}))


@pytest.mark.parametrize("tilt", [15.0, 35.0])
def test_with_a_camera_the_circles_own_poses_undo_a_pulled_rim(tilt):
    rng = np.random.default_rng(17)
    K, H = _scene(tilt)
    old = _rim_rect_camera(H, K)
    assert _centre_error_mm(old, H) > 0.6            # the sand band's pull on the rim
    circles = [CirclePoints(r, _circle_px(H, r * A_MM, 360) + rng.normal(0, 0.7, (360, 2)), 1.0)
               for r in (0.42, 0.68)]
    fit = rectify_concentric(old, circles, image_size=SIZE)
    assert fit, fit.reason
    assert fit.details["method"] == "circle poses (camera)"
    err = _centre_error_mm(fit.rect, H)
    assert err < 0.25
    unc = fit.rect.details["centre_uncertainty_mm"]
    assert err < unc < 0.6 < old.details["centre_uncertainty_mm"]
    # A circle 0.05 a off the plate's centre is refused.
    a = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    off = apply_h(H, 0.5 * A_MM * np.c_[np.cos(a), np.sin(a)] + [0.05 * A_MM, 0.0])
    bad = rectify_concentric(_rim_rect_camera(H, K, push_px=0.0, unc=0.3), [CirclePoints(0.5, off, 1.0)])
    assert not bad and "from the rim's" in bad.reason


def test_nodal_circle_points_follow_the_ridge_not_the_band():
    """A ring of sand 3.6 px off the first pass's circle, on stray grains (noise), crossed by a
    diameter: the ridge points fit the ring's true centre, not the band's."""
    n, R = 801, 400.0
    yy, xx = np.mgrid[0:n, 0:n].astype(np.float32)
    cx = cy = 400.0
    true = (cx + 3.0, cy - 2.0)
    r = np.hypot(xx - true[0], yy - true[1])
    rng = np.random.default_rng(7)
    ev = rng.uniform(0.0, 0.4, r.shape) + np.exp(-0.5 * ((r - 0.5 * R) / 4.0) ** 2)   # ridge sigma 4 px
    ev += 0.8 * np.exp(-0.5 * (np.abs(yy - cy) / 4.0) ** 2)         # a nodal diameter along x
    top = SimpleNamespace(radius_px=R, center_px=(cx, cy), img_from_top=lambda p: np.asarray(p, float))
    circ = SimpleNamespace(radius_over_a=0.5, center_offset_over_a=(0.0, 0.0))
    (cp,) = nodal_circle_points(ev.astype(np.float32), top, [circ], diameters_deg=[0.0], width_over_a=0.03)
    e = ellipse_from_conic(fit_conic(cp.points_px))
    assert np.hypot(e[0] - true[0], e[1] - true[1]) < 0.2
    assert 0.85 < cp.coverage <= 1.0
    # No point where the diameter crosses the ring.
    ang = np.degrees(np.arctan2(cp.points_px[:, 1] - cy, cp.points_px[:, 0] - cx)) % 180.0
    assert np.min(np.minimum(ang, 180.0 - ang)) > 3.0
    assert cp.scatter_over_band < 0.1
    # Noise alone: what passes as a ridge scatters over the band.
    noise = nodal_circle_points(rng.uniform(0.0, 1.0, r.shape).astype(np.float32), top, [circ])
    assert all(c.scatter_over_band > 0.25 for c in noise)
    # Circles outside 0.2-0.85 a are not read.
    assert nodal_circle_points(ev, top, [SimpleNamespace(radius_over_a=0.93, center_offset_over_a=(0, 0))]) == []


def _rim_render(tilt, seed=101):
    from chladni_vision.synthetic import Degradations, Pose, Sand, Scene, default_camera, default_rig, render

    sc = Scene(model="free-plate", m=0, n=2, phi_deg=17.0, rig=default_rig(A_MM, n_tags=0),
               camera=default_camera(SIZE), pose=Pose(tilt_deg=tilt, tilt_azimuth_deg=35.0, roll_deg=7.0),
               sand=Sand(n_grains=40000, line_width_over_a=0.03), degrade=Degradations(noise=1.0))
    return render(sc, seed=seed)


@pytest.mark.slow
def test_pipeline_rim_only_without_camera_uses_the_nodal_circles():
    from chladni_vision.pipeline import run_stages

    rend = _rim_render(30.0)
    grey = cv2.imdecode(np.frombuffer(rend.jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)
    st = run_stages(grey, rig=rend.rig, camera=None)
    res = st.result
    assert res.status == "ok" and (res.m, res.n) == (0, 2)
    assert res.details["concentric"]["used"] is True
    px_per_mm = rend.truth["plate"]["radius_px"] / A_MM
    err_mm = np.hypot(*(np.asarray(res.plate["center_px"]) - rend.truth["plate"]["center_px"])) / px_per_mm
    assert err_mm < 0.8                       # 1.18 mm with the assumed focal length alone
    assert err_mm < res.details["rectify"]["centre_uncertainty_mm"]
    # With the camera file the circles' own poses are used, and stay as close.
    res_cam = run_stages(grey, rig=rend.rig, camera=rend.camera).result
    assert res_cam.details["concentric"]["used"] is True
    err_cam = np.hypot(*(np.asarray(res_cam.plate["center_px"]) - rend.truth["plate"]["center_px"])) / px_per_mm
    assert err_cam < 0.3 and err_cam < res_cam.details["rectify"]["centre_uncertainty_mm"]
