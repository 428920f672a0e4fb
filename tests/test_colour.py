"""Coloured sand on textured plates: the colour axis (to_grey), colour_gain, the colour path.

The plates' own texture (brushed metal, steel, wood grain) is dense, about symmetric and often
holds most of the fine-scale variance, along grey or along the plate's hue; sparse sand lies on
one side of the plate's colour. The axis must follow the sand, not the variance.
"""
from __future__ import annotations

import numpy as np
import pytest

from chladni_vision import physics
from chladni_vision.segment import COLOUR_GAIN_MIN, colour_gain, plate_mask, segment, to_grey
from sandbed import sand_top_view

SIZE = 400
GREY_STEEL = (120.0, 120.0, 120.0)          # BGR
RED_SAND = (85.0, 90.0, 185.0)              # the plate's mean level: no grey contrast at all


def _brushed(shape, amp, rng, along_deg=20.0, length_px=40.0):
    """Brushed-metal texture: noise smeared along one direction (zero mean, std ``amp``)."""
    import cv2

    n = rng.normal(0.0, 1.0, shape).astype(np.float32)
    k = np.zeros((41, 41), np.float32)
    k[20, :] = np.exp(-0.5 * (np.arange(41) - 20.0) ** 2 / (length_px / 4) ** 2)
    rot = cv2.getRotationMatrix2D((20.0, 20.0), along_deg, 1.0)
    k = cv2.warpAffine(k, rot, (41, 41))
    t = cv2.filter2D(n, -1, k / k.sum())
    return amp * t / t.std()


def _textured_plate(sand_bgr, texture_bgr=(1.0, 1.0, 1.0), amp=14.0, n_grains=9000, seed=3,
                    model="clamped-membrane", m=2, n=2):
    """A top view: sparse sand of ``sand_bgr`` on a grey-steel plate whose brushed texture has
    std ``amp`` along the colour direction ``texture_bgr`` (grey by default)."""
    import cv2

    img, c, R, truth = sand_top_view(model, m, n, 5.0, size=SIZE, colour=(GREY_STEEL, sand_bgr),
                                     n_grains=n_grains, noise=1.5, jpeg_quality=None, seed=seed)
    rng = np.random.default_rng(seed)
    tex = _brushed(img.shape[:2], amp, rng)
    u = np.asarray(texture_bgr, np.float32)
    u = u / np.linalg.norm(u) * np.sqrt(3.0)       # grey: the same amp on every channel
    img = np.clip(img.astype(np.float32) + tex[..., None] * u, 0, 255).astype(np.uint8)
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90])
    truth["phi"] = 5.0
    return cv2.imdecode(buf, cv2.IMREAD_COLOR), c, R, truth


def _nodal_distance_over_a(truth, shape, c, R):
    H, W = shape
    yy, xx = np.mgrid[:H, :W]
    x, y = (xx - c[0]) / R, (yy - c[1]) / R
    r = np.hypot(x, y)
    d = np.full(shape, np.inf)
    for rc in truth["circles"]:
        d = np.minimum(d, np.abs(r - rc))
    for a in physics.diameter_angles_deg(truth["mode"].m, truth["phi"]):
        t = np.deg2rad(a)
        d = np.minimum(d, np.abs(x * np.sin(t) - y * np.cos(t)))
    return d, r


def _line_dprime(grey, truth, c, R):
    """Separation of the nodal lines (within 0.005 a) from the bare plate (> 0.04 a from any
    line, r < 0.9 a) in a one-channel view: |mean difference| / std of the bare plate, after a
    blur over ~0.01 a (what segmentation's density does)."""
    import cv2

    g = cv2.GaussianBlur(np.asarray(grey, np.float32), (0, 0), 0.01 * R)
    d, r = _nodal_distance_over_a(truth, g.shape, c, R)
    on, off = (d < 0.005) & (r < 0.9), (d > 0.04) & (r < 0.9)
    return abs(float(g[on].mean() - g[off].mean())) / float(g[off].std())


def _precision_recall(sm, truth, c, R):
    d, r = _nodal_distance_over_a(truth, sm.mask.shape, c, R)
    inner = r < 0.95
    precision = float(np.mean(d[sm.mask & inner] < 0.03))
    core = (d < 0.005) & (r > 0.1) & (r < 0.9)
    recall = float(np.mean(sm.mask[core]))
    return precision, recall


def test_colour_axis_follows_sparse_sand_not_the_plate_texture():
    # Grey brushed texture holds most of the fine-scale variance: its principal axis is grey,
    # in which this red sand has no contrast at all. The sand's axis is one-sided.
    img, c, R, truth = _textured_plate(RED_SAND)
    disc = plate_mask(img.shape[:2], c, R, rim_margin=0.1)
    lum = img.astype(np.float32).mean(axis=2)
    assert _line_dprime(lum, truth, c, R) < 0.5             # grey: the sand is not there
    assert _line_dprime(to_grey(img, disc), truth, c, R) > 3.0
    sm = segment(img, c, R)
    assert sm and sm.particles == "nodes"
    precision, recall = _precision_recall(sm, truth, c, R)
    assert precision > 0.8 and recall > 0.6


def test_colour_axis_ignores_texture_along_the_plate_hue():
    # Brass or spruce: the texture runs along the plate's own hue (yellow-brown), the sand is
    # blue. The variance's axis is the hue's; the sand's is not.
    img, c, R, truth = _textured_plate((175.0, 110.0, 75.0), texture_bgr=(0.4, 1.0, 1.3), amp=16.0)
    disc = plate_mask(img.shape[:2], c, R, rim_margin=0.1)
    assert _line_dprime(to_grey(img, disc), truth, c, R) > 3.0
    sm = segment(img, c, R)
    precision, recall = _precision_recall(sm, truth, c, R)
    assert sm and precision > 0.8 and recall > 0.6


def test_colour_gain_on_textured_plates():
    # On the reduced decode (1/4): coloured sand on brushed grey steel asks for colour; grey
    # (dark) sand on the same plate and a plain grey image do not; nor does a plate whose only
    # colour is its own hue-textured grain under grey sand.
    img, c, R, _ = _textured_plate(RED_SAND)
    disc = plate_mask(img.shape[:2], c, R, rim_margin=0.15)[::4, ::4]
    assert colour_gain(img[::4, ::4], disc, 1.5) > 2.0 * COLOUR_GAIN_MIN
    dark, *_ = _textured_plate((60.0, 60.0, 60.0))
    assert colour_gain(dark[::4, ::4], disc, 1.5) < COLOUR_GAIN_MIN
    hue, *_ = _textured_plate((60.0, 60.0, 60.0), texture_bgr=(0.4, 1.0, 1.3), amp=16.0)
    assert colour_gain(hue[::4, ::4], disc, 1.5) < COLOUR_GAIN_MIN
    grey3 = np.repeat(dark.mean(axis=2, keepdims=True), 3, axis=2)
    assert abs(colour_gain(grey3[::4, ::4], disc, 1.5) - 1.0) < 0.05
    assert colour_gain(dark[..., 0], disc, 1.5) == 1.0


def test_to_grey_keeps_grey_for_grey_sand():
    # Grey sand on a grey plate, a colour JPEG: the projection is plain grey (no chroma noise
    # picked as an axis), and the sand reads as well as in the mean of the channels.
    img, c, R, truth = _textured_plate((60.0, 60.0, 60.0))
    disc = plate_mask(img.shape[:2], c, R, rim_margin=0.1)
    g = to_grey(img, disc)
    lum = img.astype(np.float32).mean(axis=2)
    assert abs(np.corrcoef(g[disc], lum[disc])[0, 1]) > 0.99
    assert _line_dprime(g, truth, c, R) > 0.9 * _line_dprime(lum, truth, c, R)


def _coloured_photo(tmp_path, colour, model, m, n, *, seed, n_grains, tilt_deg, noise, phi_deg=12.0,
                    glare=0.0, streaks=0):
    """A marker-rigged render of ``colour`` sand on grey steel (brushed texture), written as a
    JPEG: (path, render)."""
    from chladni_vision.synthetic import Degradations, Look, Pose, Sand, Scene, default_camera, \
        default_rig, render

    sc = Scene(model=model, m=m, n=n, phi_deg=phi_deg, rig=default_rig(150.0),
               camera=default_camera((1200, 900), dist=(0.0, 0.0, 0.0, 0.0, 0.0)),
               pose=Pose(tilt_deg=tilt_deg, tilt_azimuth_deg=40.0, roll_deg=5.0),
               sand=Sand(n_grains=n_grains, colour=colour), look=Look(plate="grey-steel"),
               degrade=Degradations(noise=noise, glare=glare, streaks=streaks))
    rend = render(sc, seed=seed)
    path = tmp_path / f"{colour}_on_steel.jpg"
    path.write_bytes(rend.jpeg)
    return path, rend


@pytest.mark.slow
@pytest.mark.parametrize("colour,model,m,n,seed,n_grains,tilt_deg,noise,min_gain", [
    # sparse red sand: grey contrast weak, the wrong pattern in grey
    ("red", "clamped-membrane", 3, 2, 4, 12000, 12.0, 1.5, COLOUR_GAIN_MIN),
    # blue sand: grey's texture passes the threshold; colour holds far more
    ("blue", "clamped-membrane", 1, 2, 2, 30000, 10.0, 1.0, 2.0)])
def test_coloured_sand_on_grey_steel_takes_the_colour_path(tmp_path, colour, model, m, n, seed,
                                                           n_grains, tilt_deg, noise, min_gain):
    # The reduced decode's gain sends the photo to colour, whose contrast wins and gives the mode.
    from chladni_vision.pipeline import run_stages

    path, rend = _coloured_photo(tmp_path, colour, model, m, n, seed=seed, n_grains=n_grains,
                                 tilt_deg=tilt_deg, noise=noise)
    st = run_stages(str(path), rig=rend.rig, camera=rend.camera)
    tm = st.timings_ms
    assert tm.get("colour_gain", 0) > min_gain and tm.get("colour")
    assert st.result.status == "ok" and (st.result.m, st.result.n) == (m, n)
    assert st.sand.details["contrast"] > 5.0


@pytest.mark.slow
def test_coloured_sand_behind_a_streak_is_retried_in_colour(tmp_path, monkeypatch):
    # Red sand on grey steel under a specular streak: the streak gives grey a good contrast
    # (>= COLOUR_CHECK_CONTRAST, so colour is not looked at first) but grey reads the wrong mode
    # at a low confidence; looking at colour after that failure finds the mode.
    import chladni_vision.pipeline as P

    path, rend = _coloured_photo(tmp_path, "red", "clamped-plate", 2, 1, seed=1, n_grains=15000,
                                 tilt_deg=8.0, noise=3.0, phi_deg=20.0, glare=0.6, streaks=1)
    st = P.run_stages(str(path), rig=rend.rig, camera=rend.camera)
    tm = st.timings_ms
    assert tm["grey_contrast"] >= P.COLOUR_CHECK_CONTRAST and tm.get("colour_retry", 0) > 0
    assert tm["colour_contrast"] > P.COLOUR_WIN_RATIO * tm["grey_contrast"] and tm.get("colour")
    assert st.result.status == "ok" and (st.result.m, st.result.n) == (2, 1)
    assert st.result.confidence > 0.5
    # without the retry, grey's wrong answer stands
    monkeypatch.setattr(P, "COLOUR_RETRY_BELOW", -1.0)
    grey = P.run_stages(str(path), rig=rend.rig, camera=rend.camera).result
    assert (grey.m, grey.n) != (2, 1)


@pytest.mark.slow
def test_colour_is_retried_when_the_gain_test_misses_it(tmp_path, monkeypatch):
    # The reduced decode's gain test can miss coloured sand (broad powder mounds, sand on a
    # textured plate: blue powder on grey steel measured 1.02). A grey reading that failed then
    # still looks at colour, after the fact: the sparse red sand of the first case above, with
    # the gain test made blind, is read in colour all the same.
    import chladni_vision.pipeline as P

    path, rend = _coloured_photo(tmp_path, "red", "clamped-membrane", 3, 2, seed=4, n_grains=12000,
                                 tilt_deg=12.0, noise=1.5)
    monkeypatch.setattr(P, "_colour_gain", lambda photo, top: 1.0)
    st = P.run_stages(str(path), rig=rend.rig, camera=rend.camera)
    tm = st.timings_ms
    assert tm["colour_gain"] == 1.0 and tm.get("colour_retry", 0) > 0 and tm.get("colour")
    assert st.result.status == "ok" and (st.result.m, st.result.n) == (3, 2)
