"""The renderer's appearance options (dark sand, continuous bands, wear, hard light, motion,
phone processing, square plates, superposition recipes) and its fast paths (edge-only tag
supersampling, half-resolution PSF). Small images: the module runs in a few seconds.
"""
from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from chladni_vision import physics
from chladni_vision.synthetic import (DEFAULT_RANGES, Degradations, Look, Pose, Sand, Scene, default_camera,
                                      random_scene, render)
from chladni_vision.synthetic import photometry as ph
from chladni_vision.synthetic import renderer as rmod
from chladni_vision.synthetic import sand as sandmod
from chladni_vision.synthetic import textures as tx
from chladni_vision.synthetic.camera import RayGrid, make_view

SMALL = (640, 480)


def _view(sc):
    return make_view(sc.camera, sc.pose, tx.rig_half_extent_mm(sc))


LOOKS = {
    "dark-sand-phone": dict(look=Look(plate="white-paint"), sand=Sand(colour="pepper", n_grains=20000),
                            degrade=Degradations(phone=1.0, sharpen=0.0, jpeg_quality=55)),
    "band-hard-light": dict(sand=Sand(continuous=0.8, n_grains=40000), look=Look(plate="brass", wear=0.8),
                            degrade=Degradations(hard_light=1.0, light_angle_deg=200.0)),
    "spruce-motion": dict(look=Look(plate="spruce", table="dark-cloth"), sand=Sand(colour="coffee"),
                          degrade=Degradations(motion_px=7.0, motion_angle_deg=30.0)),
    "square-bolt": dict(model="rectangular-membrane", m=2, n=3, look=Look(centre_bolt=True, ring_mm=0.0)),
}


@pytest.mark.parametrize("name", sorted(LOOKS))
def test_new_looks_render_deterministically(name):
    kw = dict(model="free-plate", m=3, n=1, camera=default_camera(SMALL), pose=Pose(tilt_deg=25.0))
    kw.update(LOOKS[name])
    sc = Scene(**kw)
    a, b = render(sc, 3), render(sc, 3)
    assert a.jpeg == b.jpeg
    img = a.decoded()
    assert img.shape == (SMALL[1], SMALL[0], 3) and img.std() > 10


def _levels(r, sc, rc):
    """Median grey on the nodal circle r = rc and midway between it and the centre."""
    grey = cv2.blur(cv2.cvtColor(r.decoded(), cv2.COLOR_BGR2GRAY).astype(float), (5, 5))
    view = _view(sc)
    th = np.linspace(0, 2 * np.pi, 400, endpoint=False)

    def at(rad):
        p = view.project(np.column_stack([rad * np.cos(th), rad * np.sin(th)]))
        return np.median(grey[np.rint(p[:, 1]).astype(int), np.rint(p[:, 0]).astype(int)])

    return at(rc), at(0.5 * rc)


@pytest.mark.parametrize("continuous", [0.0, 1.0])
def test_dark_sand_on_a_light_plate_darkens_the_nodal_circle(continuous):
    sc = Scene(model="clamped-plate", m=0, n=2, camera=default_camera((800, 600)),
               look=Look(plate="white-paint", wear=0.5),
               sand=Sand(colour="black", n_grains=40000, stray_fraction=0.02, continuous=continuous),
               degrade=Degradations(noise=0.5, hard_light=0.8, phone=0.6, sharpen=0.0, jpeg_quality=70))
    r = render(sc, 4)
    rc = physics.get_mode("clamped-plate", 0, 2).circle_radii_over_a[0] * sc.radius_mm
    on, between = _levels(r, sc, rc)
    assert on < between - 30
    bands = r.truth["grains"]["in_bands"]
    assert (bands == 0) if continuous == 0 else (bands > 0.5 * sc.sand.n_grains)


def test_continuous_band_lies_on_the_nodal_lines():
    sc = Scene(model="free-plate", m=3, n=1, phi_deg=10.0, camera=default_camera(SMALL),
               sand=Sand(n_grains=30000, continuous=1.0, raggedness=0.5))
    g = sandmod.sample_grains(sc, np.random.default_rng(5))
    assert g.band is not None and g.band_grains > 0.7 * 30000
    assert np.all(g.kind != 0)  # every line grain went into the band
    G = g.band.shape[0]
    c = ((np.arange(G) + 0.5) / G * 2 - 1)
    X, Y = np.meshgrid(c, c)
    r, th = np.hypot(X, Y), np.arctan2(Y, X)
    mode = physics.get_mode("free-plate", 3, 1)
    d = np.abs(r - mode.circle_radii_over_a[0])
    ang = np.deg2rad(physics.diameter_angles_deg(3, 10.0))
    d = np.minimum(d, np.min(np.abs(np.sin(th[..., None] - ang)), axis=-1) * r)
    w = g.band / g.band.sum()
    assert w[d < 0.03].sum() > 0.8
    # The band keeps the sand's amount: covered area ~ grains x mean grain area (little overlap).
    cell = (2 * g.band_extent_mm / G) ** 2
    s = sc.sand
    grain_area = np.pi * (0.5 * s.grain_mm) ** 2 * math.exp(2 * s.grain_size_spread ** 2) * 0.775
    assert 0.5 < g.band.sum() * cell / (g.band_grains * grain_area) <= 1.0


def test_square_plate_truth_and_sand():
    sc = Scene(model="rectangular-membrane", m=2, n=3, camera=default_camera((800, 600)),
               pose=Pose(tilt_deg=20.0, tilt_azimuth_deg=40.0), look=Look(centre_bolt=True, ring_mm=15.0),
               sand=Sand(n_grains=20000, stray_fraction=0.02))
    r = render(sc, 2)
    t = r.truth
    assert t["plate"]["shape"] == "square" and t["nodal_diameters"] is None
    np.testing.assert_allclose(t["mode"]["lines_x_over_lx"], [0.5], atol=1e-12)
    np.testing.assert_allclose(t["mode"]["lines_y_over_ly"], [1 / 3, 2 / 3], atol=1e-12)
    g = sandmod.sample_grains(sc, np.random.default_rng(0))
    xy = g.xy_mm[g.kind == 0] / (2 * sc.radius_mm) + 0.5        # x/lx, y/ly in [0, 1]
    d = np.minimum(np.abs(xy[:, 0] - 0.5), np.min(np.abs(xy[:, 1:2] - np.array([[1 / 3, 2 / 3]])), axis=1))
    d = np.minimum(d, np.min(np.minimum(xy, 1 - xy), axis=1))   # the clamped edge is nodal too
    assert np.mean(d < 0.03) > 0.8
    # No sand on the centre bolt.
    rb = sandmod._bolt_radius_mm(sc)
    assert np.all(np.hypot(*g.xy_mm.T) > rb)
    # The square rig's tags project where the truth says.
    view = _view(sc)
    for tid, v in t["tags"].items():
        np.testing.assert_allclose(view.project(sc.rig.markers.tag_corners_mm(int(tid))), v["corners_px"],
                                   atol=1e-9)


def test_random_scene_draws_every_look():
    scs = [random_scene(np.random.default_rng(s), image_size=SMALL) for s in range(300)]
    colours = {s.sand.colour for s in scs}
    plates = {s.plate_look for s in scs}
    assert {"pepper", "coffee", "black"} & colours and {"white-paint", "spruce", "drum-white"} <= plates
    assert any(s.sand.continuous > 0 for s in scs) and any(s.look.wear > 0 for s in scs)
    assert any(s.degrade.hard_light > 0 for s in scs) and any(s.degrade.phone > 0 for s in scs)
    assert any(s.degrade.motion_px >= 3 for s in scs)
    phone = [s for s in scs if s.degrade.phone > 0]
    assert all(s.degrade.jpeg_quality <= DEFAULT_RANGES["phone_jpeg_quality"][1] for s in phone)
    assert all(s.model != "rectangular-membrane" for s in scs)  # squares only when asked for
    sq = [random_scene(np.random.default_rng(s), models=("rectangular-membrane",), m=(0, 4), n=(0, 4))
          for s in range(40)]
    assert all(s.m >= 1 and s.n >= 1 and s.rig.plate.shape == "square" for s in sq)
    assert any(s.look.centre_bolt for s in sq) and any(s.look.ring_mm for s in sq)


def test_superpositions_recipe_never_shows_a_single_mode(tmp_path):
    from pathlib import Path

    from chladni_vision.synthetic.dataset import load_recipe, recipe_cases, render_dataset

    rec = load_recipe(Path(__file__).resolve().parents[1] / "synthetic" / "superpositions.toml")
    cases = recipe_cases(rec)
    kinds = set()
    for c in cases:
        ss = np.random.SeedSequence([rec["seed"], c["index"]])
        sc = random_scene(np.random.default_rng(ss.spawn(1)[0]), **c["ranges"])
        sp = sc.superposition
        assert sp is not None and sp.weight >= 0.35
        kinds.add("degenerate" if (sp.m, sp.n) == (sc.m, sc.n) else "neighbour")
    assert kinds == {"degenerate", "neighbour"}
    small = dict(rec, image_size=[480, 360])
    import csv

    with render_dataset(small, tmp_path, limit=2).open() as fh:
        rows = list(csv.DictReader(fh))
    assert all(r["single_mode"] == "False" and r["superposition"] in ("degenerate", "neighbour") for r in rows)
    sq = load_recipe(Path(__file__).resolve().parents[1] / "synthetic" / "square.toml")
    assert len(recipe_cases(sq)) == 16


def test_phone_processing_keeps_the_tag_geometry():
    sc = Scene(camera=default_camera((960, 720)), pose=Pose(tilt_deg=30.0, tilt_azimuth_deg=70.0, roll_deg=10.0),
               sand=Sand(n_grains=3000), degrade=Degradations(phone=1.0, sharpen=0.0, jpeg_quality=60,
                                                              noise=1.0))
    r = render(sc, 6)
    params = cv2.aruco.DetectorParameters()
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11), params)
    corners, ids, _ = det.detectMarkers(cv2.cvtColor(r.decoded(), cv2.COLOR_BGR2GRAY))
    assert ids is not None and len(ids) == 4
    err = np.concatenate([c.reshape(4, 2) - r.truth["tags"][str(int(i))]["corners_px"]
                          for c, i in zip(corners, ids.ravel())])
    assert np.all(np.abs(err.mean(0)) < 0.3) and np.abs(err).max() < 2.0  # px


def test_edge_only_supersampling_equals_full_supersampling():
    sc = Scene(camera=default_camera((800, 600), dist=(-0.1, 0.0, 0.0, 0.0, 0.0)),
               pose=Pose(tilt_deg=45.0, tilt_azimuth_deg=120.0, roll_deg=20.0))
    view = _view(sc)
    grid = RayGrid(view)
    from chladni_vision import formats

    dic = formats.aruco_dictionary(sc.rig.markers.dictionary)
    tex, side, _ = tx.tag_texture(dic, 11, px_per_cell=12)
    cell = sc.rig.markers.size_mm / (dic.markerSize + 2)
    card = side * cell
    cx, cy = sc.rig.markers.tags[11]
    x0, y0 = cx - card / 2, cy - card / 2
    alb = np.full((600, 800, 3), 0.3, np.float32)
    rmod._composite_planar(alb, tex, x0, y0, card, card, 0.0, view, grid)
    # Brute force: 4 x 4 samples in every pixel of the tag's box.
    p = view.project(np.array([[x0, y0], [x0 + card, y0], [x0 + card, y0 + card], [x0, y0 + card]]))
    bx0, by0 = int(p[:, 0].min()) - 3, int(p[:, 1].min()) - 3
    bx1, by1 = int(p[:, 0].max()) + 4, int(p[:, 1].max()) + 4
    PX, PY = np.meshgrid(bx0 + (np.arange((bx1 - bx0) * 4) + 0.5) / 4 - 0.5,
                         by0 + (np.arange((by1 - by0) * 4) + 0.5) / 4 - 0.5)
    xn, yn, ok = grid.at(PX.astype(np.float32), PY.astype(np.float32))
    X, Y = grid.plane_points(xn, yn, 0.0)
    th, tw = tex.shape[:2]
    mx, my = ((X - x0) * tw / card - 0.5).astype(np.float32), ((Y - y0) * th / card - 0.5).astype(np.float32)
    ins = ((mx >= -0.5) & (mx <= tw - 0.5) & (my >= -0.5) & (my <= th - 0.5) & ok).astype(np.float32)
    s = cv2.remap(tex, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE) * ins[..., None]
    s = cv2.resize(s, (bx1 - bx0, by1 - by0), interpolation=cv2.INTER_AREA)
    a = cv2.resize(ins, (bx1 - bx0, by1 - by0), interpolation=cv2.INTER_AREA)[..., None]
    ref = 0.3 * (1 - a) + s
    np.testing.assert_allclose(alb[by0:by1, bx0:bx1], ref, atol=1e-5)


@pytest.mark.parametrize("motion,defocus", [(3.0, 0.0), (9.0, 2.0)])
def test_psf_per_bayer_site_equals_the_full_filter(motion, defocus):
    img = np.random.default_rng(1).random((120, 160, 3), dtype=np.float32)
    deg = Degradations(defocus_px=defocus, motion_px=motion, motion_angle_deg=30.0, lens_blur_px=0.5)
    full = ph.apply_psf(img, deg)
    ref = np.empty((120, 160), np.float32)
    for (sy, sx), ch in ph.BAYER_SITES:
        ref[sy::2, sx::2] = full[sy::2, sx::2, ch]
    got = ph.psf_mosaic(img, ph.psf_kernel(defocus, motion, 30.0, 0.5))
    np.testing.assert_allclose(got[12:-12, 12:-12], ref[12:-12, 12:-12], atol=1e-5)  # borders differ


@pytest.mark.parametrize("motion,defocus", [(3.0, 0.0), (9.0, 2.0)])
def test_psf_is_unbiased_and_keeps_light(motion, defocus):
    img = np.zeros((121, 160, 3), np.float32)
    img[60, 80] = 1.0
    deg = Degradations(defocus_px=defocus, motion_px=motion, motion_angle_deg=30.0, lens_blur_px=0.5)
    out = ph.apply_psf(img, deg)[..., 1]
    assert out.sum() == pytest.approx(1.0, abs=1e-3)
    yy, xx = np.mgrid[0:121, 0:160]
    cx, cy = (out * xx).sum() / out.sum(), (out * yy).sum() / out.sum()
    assert abs(cx - 80) < 0.05 and abs(cy - 60) < 0.05   # px: no shift
    # Elongated along the motion direction by about its length.
    d = np.array([math.cos(math.radians(30)), math.sin(math.radians(30))])
    u = (xx - cx) * d[0] + (yy - cy) * d[1]
    v = -(xx - cx) * d[1] + (yy - cy) * d[0]
    su, sv = np.sqrt((out * u * u).sum()), np.sqrt((out * v * v).sum())
    assert su > sv and su == pytest.approx(math.sqrt(motion ** 2 / 12 + 0.25 + defocus ** 2 / 4), rel=0.2)
