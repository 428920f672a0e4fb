"""Camera calibration: detection, fitting, model choice, outliers, report, CLI (renders of a known camera)."""
from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from chladni_vision.calibration import calibrate, detect_charuco
from chladni_vision.calibration.camera import Detection, cross_validate, fit_camera
from chladni_vision.calibration.quality import covered_pixels, projection_discrepancy_px
from chladni_vision.cli import main
from chladni_vision.errors import InputError
from chladni_vision.formats import Board, Camera, load_camera
from chladni_vision.synthetic.boards import default_camera, project_board_corners, render_board_views

SIZE = (1200, 800)


@pytest.fixture(scope="module")
def views():
    """12 rendered views (k1 k2 lens, blur 1 px, noise 3 DN) of the default 9 x 6 board."""
    return render_board_views(Board(), default_camera(SIZE), n_views=12, seed=3, blur_px=1.0, noise_dn=3.0)


@pytest.fixture(scope="module")
def result(views):
    return calibrate(views.images, views.board)


# ------------------------------------------------------------------ renderer + detector


def test_render_is_deterministic():
    cam = default_camera((320, 240))
    a = render_board_views(Board(5, 4, 30, 22), cam, n_views=2, seed=7, supersample=2)
    b = render_board_views(Board(5, 4, 30, 22), cam, n_views=2, seed=7, supersample=2)
    assert all(np.array_equal(x, y) for x, y in zip(a.images, b.images))
    np.testing.assert_array_equal(a.rvecs, b.rvecs)


@pytest.mark.parametrize("legacy", [False, True])
def test_detected_corners_match_truth(legacy):
    """Sub-pixel ChArUco corners on 4x-supersampled renders: unbiased, RMS well under 0.1 px."""
    board = Board(5, 6, 30.0, 22.0, "DICT_5X5_100", legacy)   # even rows: the legacy layout differs
    v = render_board_views(board, default_camera((800, 600)), n_views=2, seed=11, blur_px=1.0, noise_dn=3.0)
    errs = []
    for i, img in enumerate(v.images):
        det = detect_charuco(img, board, name=f"v{i}")
        assert len(det) >= 10
        ids, px = v.true_corners(i)
        truth = dict(zip(ids.tolist(), px))
        errs += [det.image_points[k] - truth[c] for k, c in enumerate(det.ids) if c in truth]
        # Board points are the board's own corner coordinates.
        np.testing.assert_allclose(det.object_points, board.cv_board().getChessboardCorners()[det.ids])
    e = np.array(errs)
    assert np.sqrt(np.mean(np.sum(e * e, 1))) < 0.1
    assert np.all(np.abs(e.mean(0)) < 0.03)


def test_detect_without_board_is_falsy():
    det = detect_charuco(np.full((200, 300), 128, np.uint8), Board())
    assert not det and det.image_size == (300, 200)
    det16 = detect_charuco(np.zeros((50, 60), np.uint16), Board())
    assert not det16


def test_wrong_legacy_flag_is_explained():
    board = Board(5, 6, 30.0, 22.0, "DICT_5X5_100", legacy_pattern=True)
    v = render_board_views(board, default_camera((800, 600)), n_views=3, seed=2, supersample=2)
    res = calibrate(v.images, Board(5, 6, 30.0, 22.0, "DICT_5X5_100", legacy_pattern=False))
    if res:  # an even-row board may still match partly; then the legacy board must do clearly better
        assert res.corners_used < calibrate(v.images, board).corners_used
    else:
        assert "legacy_pattern" in res.reason


# ------------------------------------------------------------------ the quality targets


@pytest.mark.slow
def test_calibration_meets_targets(views, result):
    """fx, fy within 0.2 %, cx, cy within 2 px, model discrepancy p95 < 0.3 px over the covered area."""
    truth = views.camera
    assert result, result.reason
    cam = result.camera
    assert result.model == "k1k2"                       # the truth has no k3: parsimony picks k1 k2
    assert abs(cam.fx / truth.fx - 1) < 0.002 and abs(cam.fy / truth.fy - 1) < 0.002
    assert abs(cam.cx - truth.cx) < 2.0 and abs(cam.cy - truth.cy) < 2.0
    pix = covered_pixels([d.image_points for d in result.detections if d], truth.image_size, step_px=8)
    assert len(pix) * 64 > 0.4 * SIZE[0] * SIZE[1]      # the views cover much of the frame
    d_al = projection_discrepancy_px(truth, cam, pix, align_rotation=True)
    assert np.percentile(d_al, 95) < 0.3
    d_raw = projection_discrepancy_px(truth, cam, pix)
    assert np.percentile(d_raw, 95) < 0.3 * SIZE[0] / 3000 + np.hypot(cam.cx - truth.cx, cam.cy - truth.cy)
    # Residuals at the level of the detector's corner noise (renders: ~0.03-0.05 px), CV close to the fit.
    assert result.rms_px < 0.1
    assert result.cv_rms_px < 1.3 * result.rms_px
    # The intrinsics' standard deviations explain the error (within 4 sigma).
    for name, got, true in (("fx", cam.fx, truth.fx), ("cx", cam.cx, truth.cx), ("cy", cam.cy, truth.cy)):
        assert abs(got - true) < 4 * result.std[name] + 1e-9, name
    assert set(result.std) == {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"}
    assert not result.warnings, result.warnings


def test_fit_matches_plain_opencv_on_same_detections(result):
    """Outlier rejection may only lower the RMS relative to plain cv2 on the same corners."""
    assert result.rms_px <= result.opencv_plain_rms_px * 1.02 + 1e-9


# ------------------------------------------------------------------ fitting stage on synthetic detections


def _synthetic_detections(camera, n_views, noise_px, seed, board=Board(9, 6, 30, 22)):
    """Detections from projected true corners plus Gaussian noise (no rendering)."""
    from chladni_vision.synthetic.boards import sample_board_poses

    rng = np.random.default_rng(seed)
    rvecs, tvecs = sample_board_poses(board, camera, n_views, rng)
    obj_all = board.cv_board().getChessboardCorners().astype(float)
    dets = []
    for i in range(n_views):
        ids, px = project_board_corners(board, camera, rvecs[i], tvecs[i], margin_px=5)
        px = px + noise_px * rng.standard_normal(px.shape)
        dets.append(Detection(f"v{i}", camera.image_size, ids, px, obj_all[ids], 20))
    return dets


@pytest.mark.parametrize("k3,expect", [(0.0, {"k1k2"}), (-0.05, {"k1k2k3", "rational"})])
def test_model_choice_by_held_out_error(k3, expect):
    truth = default_camera((1500, 1000), f_px=900, dist=(-0.3, 0.12, 0.0, 0.0, k3))   # wide angle
    dets = _synthetic_detections(truth, 14, 0.08, seed=5)
    res = calibrate(dets, Board(9, 6, 30, 22))
    assert res and res.model in expect, (res.model, res.model_scores)
    assert res.rms_px == pytest.approx(0.08 * np.sqrt(2), abs=0.015)   # RMS of 2-D residual lengths
    pix = covered_pixels([d.image_points for d in dets], truth.image_size)
    assert np.percentile(projection_discrepancy_px(truth, res.camera, pix, align_rotation=True), 95) < 0.3


def test_outlier_views_and_corners_are_dropped():
    truth = default_camera((1500, 1000))
    dets = _synthetic_detections(truth, 12, 0.1, seed=8)
    rng = np.random.default_rng(1)
    bad_idx = rng.choice(len(dets[2]), 3, replace=False)
    dets[2].image_points[bad_idx] += [4.0, -3.0]               # three mislocated corners
    dets[5].image_points[:] += rng.normal(0, 1.5, dets[5].image_points.shape)  # a smeared view
    res = calibrate(dets, Board(9, 6, 30, 22))
    assert res
    assert not res.views[5].used and "far above" in res.views[5].reason
    kept = res.used_masks[res.used_index.index(2)]
    assert not kept[bad_idx].any()                      # every mislocated corner is dropped
    assert res.views[2].used and res.views[2].corners_used == len(dets[2]) - 3   # ...and no good one
    assert res.corners_rejected == 3 + len(dets[5])
    assert res.rms_px == pytest.approx(0.1 * np.sqrt(2), abs=0.02)
    assert res.opencv_plain_rms_px > 3 * res.rms_px


def test_cross_validation_sees_a_wrong_model():
    truth = default_camera((1500, 1000), f_px=900, dist=(-0.3, 0.12, 0, 0, -0.05))
    dets = _synthetic_detections(truth, 10, 0.05, seed=4)
    fit_k1k2 = fit_camera(dets, truth.image_size, "k1k2")
    cv_k1k2, per_view = cross_validate(dets, truth.image_size, "k1k2", fit_k1k2)
    cv_k3, _ = cross_validate(dets, truth.image_size, "k1k2k3")
    assert per_view.shape == (10,) and np.all(np.isfinite(per_view))
    assert cv_k3 < 0.09 and cv_k1k2 > 1.5 * cv_k3   # noise 0.05 px per axis: 0.07 px RMS


def test_too_few_views_is_falsy_with_reason():
    truth = default_camera((1500, 1000))
    dets = _synthetic_detections(truth, 2, 0.1, seed=1)
    dets.append(Detection("blank", truth.image_size))
    res = calibrate(dets, Board(9, 6, 30, 22))
    assert not res and "too few usable views: 2 of 3" in res.reason
    assert res.views[2].reason == "no board found"


def test_views_of_different_sizes_are_an_error():
    a = _synthetic_detections(default_camera((1500, 1000)), 2, 0.1, seed=1)
    b = _synthetic_detections(default_camera((1200, 800)), 2, 0.1, seed=1)
    with pytest.raises(InputError, match="1200 x 800"):
        calibrate(a + b, Board(9, 6, 30, 22))


def test_poor_coverage_and_few_views_warn():
    truth = default_camera((1500, 1000))
    board = Board(9, 6, 30, 22)
    rng = np.random.default_rng(0)
    from chladni_vision.synthetic.boards import sample_board_poses

    # Boards kept small in the middle of the frame.
    rvecs, tvecs = sample_board_poses(board, truth, 5, rng, fill=(0.25, 0.3))
    obj = board.cv_board().getChessboardCorners().astype(float)
    dets = []
    for i in range(5):
        tv = tvecs[i].copy()
        ids, px = project_board_corners(board, truth, rvecs[i], tv)
        centre = px.mean(0)
        # Re-aim every board at the image centre.
        shift = (np.array([750, 500]) - centre) * tv[2] / truth.fx
        tv[:2] += shift
        ids, px = project_board_corners(board, truth, rvecs[i], tv)
        dets.append(Detection(f"v{i}", truth.image_size, ids, px + 0.05 * rng.standard_normal(px.shape),
                              obj[ids], 20))
    res = calibrate(dets, board)
    assert res
    text = " ".join(res.warnings)
    assert "only 5 usable views" in text and "poor coverage" in text and "top-left" in text


# ------------------------------------------------------------------ quality metric


def test_discrepancy_metric():
    cam = default_camera((1500, 1000))
    pix = np.column_stack([np.random.default_rng(0).uniform(0, 1499, 500), np.random.default_rng(1).uniform(0, 999, 500)])
    assert projection_discrepancy_px(cam, cam, pix).max() < 1e-6
    K = cam.K.copy()
    K[0, 2] += 1.0                               # a principal point 1 px off
    moved = Camera(cam.image_size, K, cam.dist)
    d = projection_discrepancy_px(cam, moved, pix)
    assert np.allclose(d, 1.0, atol=1e-6)        # ray by ray: exactly the shift
    assert np.percentile(projection_discrepancy_px(cam, moved, pix, align_rotation=True), 95) < 0.15
    K2 = cam.K.copy()
    K2[0, 0] *= 1.001                            # fx 0.1 % off: grows towards the sides, cannot be rotated away
    d2 = projection_discrepancy_px(cam, Camera(cam.image_size, K2, cam.dist), pix, align_rotation=True)
    assert 0.2 < d2.max() < 1.0


# ------------------------------------------------------------------ command line


@pytest.fixture(scope="module")
def shot_dir(views, tmp_path_factory):
    d = tmp_path_factory.mktemp("shots")
    for i, img in enumerate(views.images[:8]):
        cv2.imwrite(str(d / f"shot{i:02d}.png"), img)
    return d


def test_cli_calibrate_writes_camera_yaml_and_plots(shot_dir, views, tmp_path, capsys, caplog):
    board = tmp_path / "board.json"
    board.write_text(json.dumps(views.board.to_dict()))
    shots = sorted(str(p) for p in shot_dir.glob("*.png"))
    out, yml, plots = tmp_path / "camera.json", tmp_path / "camera.yaml", tmp_path / "plots"
    rc = main(["calibrate", *shots, "--board", str(board), "--out", str(out), "--opencv-yaml", str(yml),
               "--plots", str(plots)])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "RMS" in cap.out and "leave-one-view-out" in cap.out and "shot07.png" in cap.out
    cam = load_camera(out)
    assert cam.image_size == SIZE and abs(cam.fx / views.camera.fx - 1) < 0.003
    d = json.loads(out.read_text())
    for key in ("rms_px", "cv_rms_px", "std", "per_view", "views_used", "views_rejected", "corners_used",
                "corners_rejected", "model", "board", "warnings"):
        assert key in d, key
    assert len(d["per_view"]) == 8 and d["std"]["fx"] > 0
    back = load_camera(yml)
    np.testing.assert_allclose(back.K, cam.K, rtol=1e-12)
    np.testing.assert_allclose(back.dist, cam.dist, rtol=1e-12)
    assert sorted(p.name for p in plots.iterdir()) == ["coverage.png", "per_view.png", "residuals.png"]
    assert "warning: only 8 usable views" in caplog.text   # on stderr through logging


def test_cli_calibrate_too_few_views_exit_2(shot_dir, views, tmp_path, capsys):
    board = tmp_path / "board.json"
    board.write_text(json.dumps(views.board.to_dict()))
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((SIZE[1], SIZE[0]), 200, np.uint8))
    shots = sorted(str(p) for p in shot_dir.glob("*.png"))[:2] + [str(blank)]
    rc = main(["calibrate", *shots, "--board", str(board), "--out", str(tmp_path / "c.json")])
    cap = capsys.readouterr()
    assert rc == 2 and "too few usable views" in cap.err and len(cap.err.strip().splitlines()) == 1
    assert not (tmp_path / "c.json").exists()


def test_cli_calibrate_different_sizes_exit_2(shot_dir, views, tmp_path, capsys):
    board = tmp_path / "board.json"
    board.write_text(json.dumps(views.board.to_dict()))
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), cv2.resize(views.images[0], (600, 400), interpolation=cv2.INTER_AREA))
    shots = sorted(str(p) for p in shot_dir.glob("*.png"))[:3] + [str(small)]
    assert main(["calibrate", *shots, "--board", str(board), "--out", str(tmp_path / "c.json")]) == 2
    err = capsys.readouterr().err
    assert "small.png" in err and "600 x 400" in err
