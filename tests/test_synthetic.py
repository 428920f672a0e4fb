"""The synthetic renderer: determinism, truth consistency, geometry of the rendered pixels, sand
physics, DNG round trip, recipes and the `chladni synth` command.

Images are small (640 x 480 .. 960 x 720) so the module runs in well under a minute.
"""
from __future__ import annotations

import csv
import json
import math

import cv2
import numpy as np
import pytest

from chladni_vision import formats, physics
from chladni_vision.synthetic import (Degradations, Look, Pose, Sand, Scene, Superposition, default_camera,
                                      random_scene, render, scene_from_dict, write)
from chladni_vision.synthetic import sand as sandmod
from chladni_vision.synthetic.camera import RayGrid, make_view

SMALL = (640, 480)


def _clean(**kw):
    """Low-noise, unsharpened, high-quality JPEG: for geometric checks."""
    return Degradations(noise=0.2, sharpen=0.0, jpeg_quality=98, lens_blur_px=0.4, vignetting=0.1,
                        light_gradient=0.05, **kw)


@pytest.fixture(scope="module")
def tilted():
    sc = Scene(model="clamped-membrane", m=2, n=3, phi_deg=20.0,
               camera=default_camera((960, 720), dist=(-0.08, 0.02, 0.0, 0.0, 0.0)),
               pose=Pose(tilt_deg=35.0, tilt_azimuth_deg=60.0, roll_deg=25.0, fill=0.8),
               degrade=_clean(), sand=Sand(n_grains=20000))
    return render(sc, 5)


# ------------------------------------------------------------------------------ determinism

def test_same_seed_same_bytes_and_different_seed_differs():
    sc = Scene(camera=default_camera(SMALL), sand=Sand(n_grains=5000))
    a, b, c = render(sc, 11), render(sc, 11), render(sc, 12)
    assert a.jpeg == b.jpeg
    assert np.array_equal(a.raw, b.raw)
    assert json.dumps(a.truth, default=str) == json.dumps(b.truth, default=str)
    assert a.jpeg != c.jpeg
    # Different seeds move grains, not the geometry.
    assert a.truth["plate"] == c.truth["plate"]


def test_scene_round_trips_through_the_truth_file(tmp_path):
    sc = random_scene(np.random.default_rng(3), image_size=SMALL)
    r = render(sc, 4)
    paths = write(r, tmp_path, "case")
    truth = json.loads(paths["truth"].read_text())
    sc2 = scene_from_dict(truth["scene"])
    assert render(sc2, truth["seed"]).jpeg == r.jpeg


# ------------------------------------------------------------------------- truth consistency

def test_truth_is_consistent_with_the_written_rig_and_camera(tilted, tmp_path):
    paths = write(tilted, tmp_path, "t")
    rig = formats.load_rig(paths["rig"])
    cam = formats.load_camera(paths["camera"])
    t = json.loads(paths["truth"].read_text())
    rvec = np.array(t["camera_pose"]["rvec"])
    tvec = np.array(t["camera_pose"]["t_cam_from_plate_mm"])
    H = np.array(t["H_img_from_plate"])
    for tid in rig.markers.tags:
        obj = np.column_stack([rig.markers.tag_corners_mm(tid), np.zeros(4)])
        px, _ = cv2.projectPoints(obj, rvec, tvec, cam.K, cam.dist)
        np.testing.assert_allclose(px.reshape(4, 2), t["tags"][str(tid)]["corners_px"], atol=1e-6)
        # H is the undistorted camera: H x == undistortPoints(distorted px) in pixels.
        und = cv2.undistortPoints(px, cam.K, cam.dist, P=cam.K,
                                  criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 50, 1e-12))
        hx = cv2.perspectiveTransform(obj[:, None, :2], H)
        np.testing.assert_allclose(hx.reshape(4, 2), und.reshape(4, 2), atol=1e-4)
    c, _ = cv2.projectPoints(np.zeros((1, 3)), rvec, tvec, cam.K, cam.dist)
    np.testing.assert_allclose(c.ravel(), t["plate"]["center_px"], atol=1e-6)
    th = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    a = rig.plate.radius_mm
    rim, _ = cv2.projectPoints(np.column_stack([a * np.cos(th), a * np.sin(th), 0 * th]), rvec, tvec,
                               cam.K, cam.dist)
    r_px = np.hypot(*(rim.reshape(-1, 2) - c.ravel()).T)
    assert abs(r_px.mean() - t["plate"]["radius_px"]) < 0.05
    # A 35 degree tilt: the rim's image is an ellipse whose centre is not the plate centre's image.
    axes = sorted(t["rim"]["ellipse_axes_px"])
    assert axes[0] / axes[1] == pytest.approx(math.cos(math.radians(35.0)), abs=0.06)
    assert t["m"] == 2 and t["n"] == 3 and t["nodal_circles"] == 2
    np.testing.assert_allclose(t["circle_radii_over_a"], physics.get_mode("clamped-membrane", 2, 3)
                               .circle_radii_over_a, atol=1e-12)
    np.testing.assert_allclose(t["diameter_angles_deg"], [65.0, 155.0], atol=1e-9)
    assert t["tags_visible"] == 4


def test_inverse_map_matches_forward_projection():
    sc = Scene(camera=default_camera((800, 600), dist=(-0.15, 0.05, 0.001, -0.001, 0.0)),
               pose=Pose(tilt_deg=55.0, tilt_azimuth_deg=200.0, roll_deg=-70.0, fill=0.6))
    view = make_view(sc.camera, sc.pose, 250.0)
    X, Y, ok = RayGrid(view).plane_maps(0.0)
    rng = np.random.default_rng(0)
    i, j = rng.integers(0, 600, 400), rng.integers(0, 800, 400)
    keep = ok[i, j]
    back = view.project(np.column_stack([X[i, j], Y[i, j]])[keep].astype(float))
    err = np.hypot(*(back - np.column_stack([j, i])[keep]).T)
    assert keep.mean() > 0.99
    assert err.max() < 0.01  # px


# --------------------------------------------------- the pixels show what the truth says

def _detect(grey, refine):
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = refine
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11), params)
    corners, ids, _ = det.detectMarkers(grey)
    return {} if ids is None else {int(i): c.reshape(4, 2) for c, i in zip(corners, ids.ravel())}


@pytest.mark.parametrize("tilt,k1", [(0.0, 0.0), (35.0, -0.08), (55.0, 0.05)])
def test_tags_are_rendered_at_the_truth_corners(tilt, k1):
    size = (960, 720) if tilt < 50 else (1280, 960)
    sc = Scene(camera=default_camera(size, dist=(k1, 0.0, 0.0, 0.0, 0.0)),
               pose=Pose(tilt_deg=tilt, tilt_azimuth_deg=110.0, roll_deg=15.0, fill=0.75 if tilt < 50 else 0.7),
               degrade=_clean(), sand=Sand(n_grains=3000))
    r = render(sc, 2)
    # The photo as a user gets it: every tag found, no net shift (the sRGB tone curve makes
    # dark squares look smaller, as in real photos, so corners sit a few tenths px inward).
    found = _detect(cv2.cvtColor(r.decoded(), cv2.COLOR_BGR2GRAY), cv2.aruco.CORNER_REFINE_NONE)
    assert set(found) <= set(sc.rig.markers.tags)
    assert len(found) >= (4 if tilt < 50 else 3)  # at 55 degrees the far tag is ~16 px a side
    err = np.concatenate([c - r.truth["tags"][str(i)]["corners_px"] for i, c in found.items()])
    assert np.all(np.abs(err.mean(0)) < 0.2) and np.abs(err).max() < 2.0
    # Geometry in linear light, measured with AprilTag's edge-line fit (unbiased up to its
    # documented +0.46 px offset from OpenCV's pixel-centre convention).
    lin = cv2.cvtColor(r.linear(), cv2.COLOR_BGR2GRAY)
    grey = np.clip(lin * (255.0 / np.percentile(lin, 99.5)), 0, 255).astype(np.uint8)
    found = _detect(grey, cv2.aruco.CORNER_REFINE_APRILTAG)
    assert len(found) >= 2
    err = np.concatenate([c - r.truth["tags"][str(i)]["corners_px"] for i, c in found.items()])
    off = err.mean(0)
    assert np.all(np.abs(off - 0.46) < 0.1)
    assert np.sqrt(((err - off) ** 2).sum(1).mean()) < 0.15  # px


def test_rim_edge_is_where_the_truth_puts_it():
    """A white drum head in a dark ring: the 50 % crossing of radial profiles sits on the rim."""
    sc = Scene(model="clamped-membrane", m=0, n=1, camera=default_camera((800, 600), dist=(-0.05, 0, 0, 0, 0)),
               pose=Pose(tilt_deg=30.0, tilt_azimuth_deg=45.0, fill=0.7), look=Look(plate="drum-white"),
               degrade=Degradations(noise=0.1, sharpen=0.0, lens_blur_px=0.5, vignetting=0.0,
                                    light_gradient=0.0), sand=Sand(n_grains=0, stray_fraction=0.0))
    r = render(sc, 1)
    lin = r.linear()[..., 1]
    view = make_view(sc.camera, sc.pose, __import__("chladni_vision.synthetic.textures",
                                                    fromlist=["x"]).rig_half_extent_mm(sc))
    a = sc.radius_mm
    errs = []
    for th in np.linspace(0, 2 * np.pi, 24, endpoint=False):
        d = np.array([math.cos(th), math.sin(th)])
        s_mm = np.linspace(a - 3, a + 3, 241)  # inside the clamp ring's bolts (from a + 3.75 mm)
        px = view.project(s_mm[:, None] * d[None])
        prof = cv2.remap(lin, px[:, 0].astype(np.float32)[None], px[:, 1].astype(np.float32)[None],
                         cv2.INTER_LINEAR).ravel()
        inner, outer = np.median(prof[:40]), np.median(prof[-40:])
        k = np.nonzero(prof < 0.5 * (inner + outer))[0][0]
        f = (prof[k - 1] - 0.5 * (inner + outer)) / (prof[k - 1] - prof[k])
        edge_mm = s_mm[k - 1] + f * (s_mm[1] - s_mm[0])
        edge_px = view.project(np.array([edge_mm * d]))[0]
        rim_px = view.project(np.array([a * d]))[0]
        errs.append(np.dot(edge_px - rim_px, (px[-1] - px[0]) / np.linalg.norm(px[-1] - px[0])))
    errs = np.array(errs)
    assert np.abs(errs).max() < 0.35 and abs(errs.mean()) < 0.15  # px


def test_white_sand_is_brighter_on_the_nodal_lines_than_between():
    sc = Scene(model="free-plate", m=3, n=1, phi_deg=0.0, camera=default_camera((800, 600)),
               look=Look(plate="black-steel"), sand=Sand(n_grains=40000, stray_fraction=0.02),
               degrade=_clean())
    r = render(sc, 8)
    grey = cv2.cvtColor(r.decoded(), cv2.COLOR_BGR2GRAY).astype(float)
    mode = physics.get_mode("free-plate", 3, 1)
    view = make_view(sc.camera, sc.pose, __import__("chladni_vision.synthetic.textures",
                                                    fromlist=["x"]).rig_half_extent_mm(sc))
    a = sc.radius_mm
    rc = mode.circle_radii_over_a[0] * a
    th = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    on = view.project(np.column_stack([rc * np.cos(th), rc * np.sin(th)]))
    off = view.project(np.column_stack([0.5 * (rc + 0.2 * a) * np.cos(th), 0.5 * (rc + 0.2 * a) * np.sin(th)]))
    diam = np.deg2rad(physics.diameter_angles_deg(3, 0.0))
    rr = np.linspace(0.25, 0.55, 40) * a
    on_d = view.project(np.concatenate([np.column_stack([rr * np.cos(t), rr * np.sin(t)]) for t in diam]))
    between = view.project(np.concatenate([np.column_stack([rr * np.cos(t + np.pi / 6), rr * np.sin(t + np.pi / 6)])
                                           for t in diam]))

    def level(p):
        return np.median(cv2.blur(grey, (5, 5))[np.rint(p[:, 1]).astype(int), np.rint(p[:, 0]).astype(int)])

    assert level(on) > level(off) + 30
    assert level(on_d) > level(between) + 30


# ------------------------------------------------------------------------------ sand physics

@pytest.mark.parametrize("model,m,n", [("clamped-membrane", 2, 3), ("clamped-plate", 1, 2),
                                       ("free-plate", 4, 1), ("centre-held-plate", 0, 2)])
def test_line_grains_lie_on_nodal_lines(model, m, n):
    sc = Scene(model=model, m=m, n=n, phi_deg=13.0, camera=default_camera(SMALL),
               sand=Sand(n_grains=20000, line_width_over_a=0.03, raggedness=0.5))
    g = sandmod.sample_grains(sc, np.random.default_rng(1))
    mode = physics.get_mode(model, m, n)
    xy = g.xy_mm[g.kind == 0] / sc.radius_mm
    r, th = np.hypot(*xy.T), np.arctan2(xy[:, 1], xy[:, 0])
    d_circ = np.min(np.abs(r[:, None] - np.array(list(mode.circle_radii_over_a) + [9.0])[None]), axis=1)
    if model.startswith("clamped") or model == "simply-supported-plate":
        d_circ = np.minimum(d_circ, 1 - r)
    d = d_circ
    if m:
        ang = np.deg2rad(physics.diameter_angles_deg(m, 13.0))
        d_diam = np.min(np.abs(np.sin(th[:, None] - ang[None])), axis=1) * r
        d = np.minimum(d, d_diam)
    if model == "centre-held-plate":
        d = np.minimum(d, r)  # sand piles round the bolt
    assert np.mean(d < 0.03) > 0.8          # within one line width of a nodal line
    assert np.median(d) < 0.015


def test_powder_gathers_at_antinodes():
    sc = Scene(model="clamped-membrane", m=0, n=2, camera=default_camera(SMALL),
               sand=Sand(particles="antinodes", n_grains=20000, grain_mm=0.15))
    g = sandmod.sample_grains(sc, np.random.default_rng(2))
    r = np.hypot(*(g.xy_mm[g.kind == 0] / sc.radius_mm).T)
    rc = physics.get_mode("clamped-membrane", 0, 2).circle_radii_over_a[0]
    assert np.mean(np.abs(r - rc) < 0.05) < 0.05   # almost none on the nodal circle
    mode = physics.get_mode("clamped-membrane", 0, 2)
    rr = np.linspace(rc, 1.0, 2000)
    r_star = rr[np.argmax(np.abs(physics.radial_shape(mode, rr)))]  # the outer antinode ring
    d = np.minimum(r, np.abs(r - r_star))
    assert np.median(d) < 0.12 and np.mean(d < 0.2) > 0.8


def test_degenerate_time_mix_smears_the_diameters():
    base = Scene(model="clamped-membrane", m=2, n=1, camera=default_camera(SMALL),
                 sand=Sand(n_grains=20000, raggedness=0.0, stray_fraction=0.0, clump_fraction=0.0))
    mixed = base.replace(superposition=Superposition(2, 1, weight=0.5, phi_deg=45.0, phase_deg=90.0))
    def spread(sc):
        g = sandmod.sample_grains(sc, np.random.default_rng(0))
        xy = g.xy_mm[(g.kind == 0)]
        r = np.hypot(*xy.T) / sc.radius_mm
        th = np.arctan2(xy[:, 1], xy[:, 0])
        sel = (r > 0.3) & (r < 0.8)
        return np.mean(np.abs(np.cos(2 * th[sel])) > 0.3)  # far from the 45/135 degree diameters
    assert spread(base) < 0.1 < spread(mixed)
    t = render(mixed, 0).truth
    assert t["single_mode"] is False and t["superposition"]["kind"] == "degenerate"


# ------------------------------------------------------------------------------------ RAW

def test_dng_reads_back_bit_exact_with_rawpy(tmp_path):
    rawpy = pytest.importorskip("rawpy")
    r = render(Scene(camera=default_camera(SMALL), sand=Sand(n_grains=4000)), 9)
    paths = write(r, tmp_path, "raw", "dng")
    with rawpy.imread(str(paths["photo"])) as raw:
        assert np.array_equal(raw.raw_image_visible, r.raw)
        assert raw.raw_pattern.tolist() == [[0, 1], [3, 2]]
        assert raw.white_level == 16383
        rgb = raw.postprocess(use_camera_wb=True, output_bps=16, no_auto_bright=True, gamma=(1, 1),
                              adjust_maximum_thr=0.0, user_flip=0)
    assert rgb.shape[:2] == (SMALL[1], SMALL[0])
    ours = r.linear()[..., ::-1].mean((0, 1))
    np.testing.assert_allclose(rgb.reshape(-1, 3).mean(0) / 65535.0, ours, rtol=0.02)
    cam = formats.load_camera(paths["camera"])
    assert cam.image_size == SMALL


def test_png_and_tiff_outputs(tmp_path):
    import tifffile

    r = render(Scene(camera=default_camera(SMALL), sand=Sand(n_grains=2000)), 1)
    p = write(r, tmp_path, "a", "png")["photo"]
    assert np.array_equal(cv2.imread(str(p)), r.image)
    t = write(r, tmp_path, "a", "tiff")["photo"]
    arr = tifffile.imread(t)
    assert arr.dtype == np.uint16 and arr.shape == (SMALL[1], SMALL[0], 3)


# ------------------------------------------------------------------- scenes, recipes, CLI

def test_random_scenes_are_valid_and_deterministic():
    a = [random_scene(np.random.default_rng(s)).to_dict() for s in range(60)]
    b = [random_scene(np.random.default_rng(s)).to_dict() for s in range(60)]
    assert json.dumps(a, default=str) == json.dumps(b, default=str)
    for d in a:
        sc = scene_from_dict(d)
        if sc.model != "rectangular-membrane":
            physics.get_mode(sc.model, sc.m, sc.n, nu=sc.nu, hub_ratio=sc.hub_ratio)  # exists
    assert len({d["model"] for d in a}) >= 5


def test_random_scene_rejects_unknown_ranges():
    with pytest.raises(ValueError, match="tilt"):
        random_scene(0, tilt=(0, 10))


def test_recipe_renders_a_dataset_with_an_index(tmp_path):
    from chladni_vision.synthetic.dataset import load_recipe, recipe_cases, render_dataset

    rec = tmp_path / "r.toml"
    rec.write_text('name = "t"\nseed = 4\nimage_size = [480, 360]\nformat = ["jpg", "dng"]\n'
                   '[ranges]\nn_grains = [2000, 4000]\n[grid]\nmodel = ["clamped-membrane", "free-plate"]\n'
                   'm = [1, 3]\n')
    cases = recipe_cases(load_recipe(rec))
    assert len(cases) == 4
    idx = render_dataset(rec, tmp_path / "out", limit=2)
    with idx.open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["stem"] for r in rows] == ["t0000", "t0001"]
    assert rows[0]["model"] == "clamped-membrane" and rows[1]["m"] == "3"
    assert (tmp_path / "out" / "t0001.dng").is_file()
    t = json.loads((tmp_path / "out" / "t0000.truth.json").read_text())
    assert t["m"] == 1 and t["model"] == "clamped-membrane"


@pytest.mark.parametrize("name", ["quick", "tests", "full"])
def test_shipped_recipes_load(name):
    from pathlib import Path

    from chladni_vision.synthetic.dataset import load_recipe, recipe_cases

    path = Path(__file__).resolve().parents[1] / "synthetic" / f"{name}.toml"
    cases = recipe_cases(load_recipe(path))
    assert len(cases) >= 10
    for c in cases[:50]:
        random_scene(np.random.default_rng(0), **c["ranges"])  # every case is drawable


def test_cli_synth_writes_the_four_files(tmp_path, capsys):
    from chladni_vision.cli import main

    code = main(["synth", "--model", "clamped-plate", "--m", "1", "--n", "1", "--seed", "3",
                 "--size", "480x360", "--out", str(tmp_path)])
    assert code == 0
    out = capsys.readouterr().out.split()
    assert len(out) == 4 and all(p.startswith(str(tmp_path)) for p in out)
    from pathlib import Path

    t = json.loads(Path(out[3]).read_text())
    assert (t["m"], t["n"], t["nodal_circles"]) == (1, 1, 1)


def test_cli_synth_rejects_a_mode_the_model_lacks(tmp_path, capsys):
    from chladni_vision.cli import main

    assert main(["synth", "--model", "free-plate", "--m", "0", "--n", "0", "--size", "320x240",
                 "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "n:" in err and len(err.strip().splitlines()) == 1
