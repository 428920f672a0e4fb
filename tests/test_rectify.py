"""Rectification from tags: accuracy on warped renders of known geometry, failures, top view.

The scenes here are a plate-plane texture (tags printed at exact size, the plate disc) seen by
a pinhole camera with optional lens distortion, supersampled 3x and reduced with INTER_AREA so
that edges are area-sampled like a sensor does. The project's renderer is used in
test_rectify_render.py; these keep the tag path testable on its own, with exact truth.
"""
from __future__ import annotations

import math
import re
import time

import cv2
import numpy as np
import pytest

from chladni_vision.formats import Camera, load_rig
from chladni_vision.rectify import detect_tags, rectify, rectify_markers, top_view
from chladni_vision.rectify._core import apply_h

RIG = {"plate": {"shape": "circle", "radius_mm": 150.0},
       "markers": {"dictionary": "DICT_APRILTAG_36h11", "size_mm": 36.0,
                   "tags": {"3": [-195, -195], "11": [195, -195], "17": [195, 195], "29": [-195, 195]}}}


def camera(w=1200, h=800, dist=None, f_scale=1.1):
    f = f_scale * max(w, h)
    K = np.array([[f, 0, w / 2 - 0.5 + 7.0], [0, f, h / 2 - 0.5 - 5.0], [0, 0, 1]])
    return Camera((w, h), K, np.zeros(5) if dist is None else np.asarray(dist, float))


def pose(tilt_deg, azimuth_deg=0.0, roll_deg=0.0, distance_mm=900.0):
    """R, t (X_cam = R X_plate + t) of a camera looking at the plate centre from tilt_deg off the normal."""
    th, ph, ro = map(math.radians, (tilt_deg, azimuth_deg, roll_deg))
    C = distance_mm * np.array([math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), -math.cos(th)])
    z = -C / np.linalg.norm(C)
    x = np.array([1.0, 0, 0]) - z * z[0]
    x /= np.linalg.norm(x)
    R0 = np.vstack([x, np.cross(z, x), z])
    Rr = np.array([[math.cos(ro), math.sin(ro), 0], [-math.sin(ro), math.cos(ro), 0], [0, 0, 1]])
    R = Rr @ R0
    return R, -R @ C


def framed_pose(cam, tilt_deg, azimuth_deg=0.0, roll_deg=0.0, rig_half_mm=215.0, margin_px=12):
    """The nearest camera pose (10 % steps) that keeps the whole rig inside the photo."""
    w, h = cam.image_size
    corners = rig_half_mm * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)
    d = 0.6 * cam.fx * 2 * rig_half_mm / min(w, h)
    for _ in range(40):
        R, t = pose(tilt_deg, azimuth_deg, roll_deg, d)
        p = project(cam, R, t, corners)
        if p[:, 0].min() > margin_px and p[:, 1].min() > margin_px and p[:, 0].max() < w - 1 - margin_px \
                and p[:, 1].max() < h - 1 - margin_px:
            return R, t
        d *= 1.1
    raise AssertionError("no framing found")


def project(cam, R, t, pts_mm, z_mm=0.0):
    """Plate-frame points (N, 2) at height z (z into the scene) -> distorted photo px."""
    P = np.c_[np.asarray(pts_mm, float), np.full(len(pts_mm), z_mm)]
    out, _ = cv2.projectPoints(P, cv2.Rodrigues(R)[0], t, cam.K, cam.dist)
    return out.reshape(-1, 2)


def texture(rig, ppm=6.0, half_mm=240.0, tags=None):
    n = int(round(2 * half_mm * ppm))
    T = np.full((n, n), 235, np.uint8)
    c = (n - 1) / 2
    cv2.circle(T, (round(c * 16), round(c * 16)), round(rig.plate.radius_mm * ppm * 16), 60, -1, cv2.LINE_AA, shift=4)
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, rig.markers.dictionary))
    s = rig.markers.size_mm
    for tid, (x, y) in rig.markers.tags.items():
        if tags is not None and tid not in tags:
            continue
        side = round(s * ppm)
        x0, y0 = round((x - s / 2 + half_mm) * ppm), round((y - s / 2 + half_mm) * ppm)
        T[y0:y0 + side, x0:x0 + side] = cv2.aruco.generateImageMarker(d, tid, side, borderBits=1)
    # texture px (u, v) -> plate mm; pixel u spans [u - 0.5, u + 0.5]
    A = np.array([[1 / ppm, 0, 0.5 / ppm - half_mm], [0, 1 / ppm, 0.5 / ppm - half_mm], [0, 0, 1]])
    return T, A


def _srgb_decode(v):
    x = np.asarray(v, np.float32) / 255.0
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def _srgb_encode(lin):
    x = np.clip(lin, 0.0, 1.0)
    return 255.0 * np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)


def render(rig, cam, R, t, *, ss=3, blur=0.7, noise=2.0, seed=0, tags=None, srgb=False):
    """Grey photo of the plate plane (z = 0) and H_img_from_plate (undistorted px).

    ``srgb``: the optics (sampling, blur) act in linear light and the photo is sRGB-encoded, as a
    camera JPEG is; else everything happens on the grey levels directly.
    """
    w, h = cam.image_size
    T, A = texture(rig, tags=tags)
    if srgb:
        T = _srgb_decode(T)
    H = cam.K @ np.c_[R[:, 0], R[:, 1], t]
    H /= H[2, 2]
    W, Hh = w * ss, h * ss
    if np.any(cam.dist != 0):
        u, v = np.meshgrid((np.arange(W) + 0.5) / ss - 0.5, (np.arange(Hh) + 0.5) / ss - 0.5)
        und = cv2.undistortPoints(np.c_[u.ravel(), v.ravel()].reshape(-1, 1, 2), cam.K, cam.dist, P=cam.K,
                                  criteria=(3, 30, 1e-9)).reshape(-1, 2)
        tx = apply_h(np.linalg.inv(A) @ np.linalg.inv(H), und).astype(np.float32).reshape(Hh, W, 2)
        big = cv2.remap(T, tx, None, cv2.INTER_LINEAR, borderValue=200)
    else:
        S = np.array([[ss, 0, 0.5 * ss - 0.5], [0, ss, 0.5 * ss - 0.5], [0, 0, 1]])
        big = cv2.warpPerspective(T, S @ H @ A, (W, Hh), flags=cv2.INTER_LINEAR, borderValue=200)
    img = cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA).astype(np.float32)
    if blur:
        img = cv2.GaussianBlur(img, (0, 0), blur)
    if srgb:
        img = _srgb_encode(img)
    img += np.random.default_rng(seed).normal(0, noise, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8), H


def rim_px(cam, R, t, radius_mm=150.0, z_mm=0.0, n=360):
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return project(cam, R, t, radius_mm * np.c_[np.cos(a), np.sin(a)], z_mm)


def centre_radius_error(rect, cam, R, t, z_mm=0.0):
    """(centre error mm, radius error %) of the rectification against the true geometry."""
    c_px = project(cam, R, t, np.zeros((1, 2)), z_mm)
    c_mm = rect.plate_from_img(c_px)[0]
    r_mm = np.hypot(*rect.plate_from_img(rim_px(cam, R, t, z_mm=z_mm)).T).mean()
    return float(np.hypot(*c_mm)), float(100 * (r_mm / 150.0 - 1))


@pytest.fixture(scope="module")
def rig():
    return load_rig(RIG)


DIST = [-0.12, 0.05, 0.001, -0.0005, 0.0]


@pytest.mark.parametrize("tilt", [0, 20, 45])
@pytest.mark.parametrize("roll,with_dist", [(0, False), (25, True)])
def test_markers_centre_and_radius(rig, tilt, roll, with_dist):
    cam = camera(960, 720, DIST if with_dist else None)
    R, t = framed_pose(cam, tilt, 30, roll)
    img, _ = render(rig, cam, R, t, ss=2 if with_dist else 3)
    rect = rectify_markers(img, rig, cam if with_dist else None)
    assert rect, rect.reason
    assert rect.method == "markers" and rect.markers_used >= 3
    c_err, r_err = centre_radius_error(rect, cam, R, t)
    assert c_err < 0.3          # mm (target)
    assert abs(r_err) < 0.2     # % (target)
    # Corners are good to ~0.1 px here; at ~1.3 px/mm that is ~0.1 mm in the plane.
    assert rect.residual_mm < 0.15
    # Photo-frame outputs: the image of the centre and the rim's mean radius.
    truth_c = project(cam, R, t, np.zeros((1, 2)))[0]
    assert np.hypot(*(np.asarray(rect.plate_center_px) - truth_c)) < 0.4      # px
    truth_r = np.hypot(*(rim_px(cam, R, t) - truth_c).T).mean()
    assert abs(rect.plate_radius_px - truth_r) < 0.5                            # px
    if with_dist:
        assert abs(rect.details["tilt_deg"] - tilt) < 0.5


def test_corner_accuracy_under_blur(rig):
    """Edge-line corners stay within 0.1 px where cornerSubPix alone is pulled ~0.35 sigma inward."""
    cam = camera(1200, 800)
    R, t = framed_pose(cam, 15, 60, 12)
    img, H = render(rig, cam, R, t, blur=1.5, noise=1.0)
    for refine, tol in (("edges", 0.12), ("subpix", 1.0)):
        det = detect_tags(img, rig.markers.dictionary, refine=refine)
        assert sorted(det.ids.tolist()) == [3, 11, 17, 29]
        err = [np.linalg.norm(c - apply_h(H, rig.markers.tag_corners_mm(i)), axis=1)
               for i, c in zip(det.ids, det.corners_px)]
        assert np.max(err) < tol, refine
        if refine == "subpix":
            assert np.mean(err) > 0.25  # the bias the edge refinement removes (keeps this test honest)


def test_srgb_edges_remove_the_gamma_shrink(rig):
    """Blur in linear light, then the sRGB curve: the encoded mid-level of a blurred border lies on
    its dark side, so the tag shrinks (~1.1 px at sigma 1 here); srgb=True finds the edges in
    linear light. On the tests' other (encoded-space) renders the default is the unbiased one."""
    cam = camera(1200, 800)
    R, t = framed_pose(cam, 20, 30, 10)
    img, H = render(rig, cam, R, t, blur=1.0, noise=1.0, srgb=True)
    inward = {}
    for srgb in (False, True):
        det = detect_tags(img, rig.markers.dictionary, srgb=srgb)
        assert sorted(det.ids.tolist()) == [3, 11, 17, 29] and det.refined.all()
        d = []
        for i, c in zip(det.ids, det.corners_px):
            ref = apply_h(H, rig.markers.tag_corners_mm(i))
            out = (ref - ref.mean(axis=0)) / np.linalg.norm(ref - ref.mean(axis=0), axis=1)[:, None]
            d.append(np.sum((ref - c) * out, axis=1))      # > 0: the corner lies inside the tag
        inward[srgb] = np.concatenate(d)
    assert inward[False].mean() > 0.5                       # px: the bias (keeps this test honest)
    assert abs(inward[True].mean()) < 0.1 and np.abs(inward[True]).max() < 0.2    # px


def test_two_tags_are_enough_and_one_is_not(rig):
    cam = camera(960, 720)
    R, t = framed_pose(cam, 30, -40)
    img, _ = render(rig, cam, R, t, tags={3, 17})
    rect = rectify_markers(img, rig)
    assert rect and rect.markers_used == 2 and rect.tag_ids == (3, 17)
    c_err, r_err = centre_radius_error(rect, cam, R, t)
    assert c_err < 0.3 and abs(r_err) < 0.2
    img1, _ = render(rig, cam, R, t, tags={11})
    bad = rectify_markers(img1, rig)
    assert not bad and bad.method == "markers"
    assert "found tags [11]" in bad.reason and "at least 2 of [3, 11, 17, 29]" in bad.reason
    with pytest.raises(ValueError):
        bad.plate_from_img([[0, 0]])


def test_large_photo_detects_on_reduced_image(rig):
    cam = camera(4000, 3000)
    R, t = framed_pose(cam, 30, 10, 5)
    img, H = render(rig, cam, R, t, ss=1, blur=1.2)
    t0 = time.perf_counter()
    det = detect_tags(img, rig.markers.dictionary)
    elapsed = time.perf_counter() - t0
    assert det.downscale == 4 and det.refined.all()
    err = [np.linalg.norm(c - apply_h(H, rig.markers.tag_corners_mm(i)), axis=1)
           for i, c in zip(det.ids, det.corners_px)]
    assert len(det) == 4 and np.max(err) < 0.15
    assert elapsed < 2.0  # ~30 ms alone on 2 cores; generous for a shared CI machine


@pytest.mark.parametrize("f", [2, 3, 4, 8])
def test_reduce_image_keeps_the_pixel_centre_convention(f):
    """A blob's centroid in the reduced image maps back with x_full = (x_small + 0.5) f - 0.5."""
    from chladni_vision.rectify.tags import reduce_image

    h, w = 403, 611                                   # not multiples of f: the crop must not shift
    yy, xx = np.mgrid[0:h, 0:w]
    x0, y0 = 301.3, 187.8
    img = np.clip(200 * np.exp(-((xx - x0) ** 2 + (yy - y0) ** 2) / (2 * 9.0 ** 2)), 0, 255).astype(np.uint8)
    small = reduce_image(img, f).astype(float)
    assert small.shape == (h // f, w // f)
    ys, xs = np.mgrid[0:small.shape[0], 0:small.shape[1]]
    cx, cy = (xs * small).sum() / small.sum(), (ys * small).sum() / small.sum()
    assert abs((cx + 0.5) * f - 0.5 - x0) < 0.05 and abs((cy + 0.5) * f - 0.5 - y0) < 0.05   # px


def test_retry_downscale_from_predicted_tag_size(rig):
    """A rig tag missing from the reduced image is looked for at the reduction its predicted size
    needs (>= 24 px when reduced); one big enough already is occluded: no second pass."""
    from chladni_vision.rectify.tags import TagDetections, _retry_downscale

    mk = rig.markers
    size = (4000, 3000)
    for px_per_mm, f, want in ((2.0, 4, 2), (1.0, 4, 1), (4.0, 4, None), (2.0, 2, None)):
        H = np.array([[px_per_mm, 0, 2000.0], [0, px_per_mm, 1500.0], [0, 0, 1]])  # side 36 mm x px/mm
        ids = np.array([3, 11, 17])
        corners = np.array([apply_h(H, mk.tag_corners_mm(i)) for i in ids])
        det = TagDetections(ids, corners, f)
        assert _retry_downscale(det, mk, None, size, f) == want, (px_per_mm, f)
        assert _retry_downscale(det.select([True, False, False]), mk, None, size, f) == f // 2
        assert _retry_downscale(det.select([True, False, False]), mk, None, size, 1) is None


def test_small_tags_in_a_large_photo_are_found_finer(rig):
    """Tags of ~50 px in a 12 MP photo vanish at the automatic 4x reduction; rectify_markers looks
    again at 2x and meets the accuracy target."""
    cam = camera(4000, 3000)
    R, t = pose(15, 40, 5, distance_mm=3100.0)          # 36 mm tags ~ 50 px
    img, H = render(rig, cam, R, t, ss=1, blur=1.0)
    side = np.linalg.norm(np.diff(apply_h(H, rig.markers.tag_corners_mm(3)), axis=0), axis=1).min()
    assert 40 < side < 60
    assert len(detect_tags(img, rig.markers.dictionary)) < 4       # the premise: some missed at 4x
    rect = rectify_markers(img, rig)
    assert rect and rect.markers_used == 4 and rect.details["detect_downscale"] == 2
    c_err, r_err = centre_radius_error(rect, cam, R, t)
    assert c_err < 0.3 and abs(r_err) < 0.2


def test_height_moves_plane_to_plate_surface(rig):
    """Tags 12 mm above the plate surface: with a camera the plate is found at z = +12 mm."""
    h = 12.0
    # height_mm > 0: the markers are nearer the camera than the plate, whose plane is z = +h.
    rig_h = load_rig({**RIG, "markers": {**RIG["markers"], "height_mm": h}})
    cam = camera(960, 720, DIST)
    R, t = framed_pose(cam, 35, 20)
    img, _ = render(rig_h, cam, R, t, ss=2)
    rect = rectify_markers(img, rig_h, cam)
    assert rect
    c_err, r_err = centre_radius_error(rect, cam, R, t, z_mm=h)
    assert c_err < 0.3 and abs(r_err) < 0.2
    # Ignoring the height would be wrong by far more than the tolerance.
    flat = rectify_markers(img, rig, cam)
    c_flat, r_flat = centre_radius_error(flat, cam, R, t, z_mm=h)
    assert c_flat > 1.0 or abs(r_flat) > 0.5
    # Without a camera the shift cannot be made: said so, not silently.
    nocam = rectify_markers(img, rig_h)
    assert "height_mm" in nocam.details.get("warning", "")


def test_round_trip_and_summary(rig):
    cam = camera(960, 720, DIST)
    R, t = framed_pose(cam, 25, 100)
    img, _ = render(rig, cam, R, t, ss=2)
    rect = rectify(img, RIG, cam)
    pts = np.array([[0.0, 0.0], [100.0, -50.0], [-140.0, 20.0]])
    assert np.allclose(rect.plate_from_img(rect.img_from_plate(pts)), pts, atol=1e-6)
    s = rect.summary()
    assert s["method"] == "markers" and s["markers_used"] == 4 and s["residual_mm"] < 0.2


@pytest.mark.parametrize("with_dist", [False, True])
def test_top_view_puts_tags_where_the_rig_says(rig, with_dist):
    cam = camera(960, 720, DIST if with_dist else None)
    R, t = framed_pose(cam, 30, 45, 15)
    img, _ = render(rig, cam, R, t, ss=2)
    rect = rectify_markers(img, rig, cam if with_dist else None)
    tv = top_view(img, rect, radius_px=240, margin=1.5)
    n = 2 * math.ceil(240 * 1.5) + 1
    assert tv.image.shape == (n, n) and tv.center_px == ((n - 1) / 2, (n - 1) / 2)
    assert tv.px_per_mm == pytest.approx(240 / 150) and tv.radius_px == 240
    det = detect_tags(tv.image, rig.markers.dictionary)
    assert sorted(det.ids.tolist()) == [3, 11, 17, 29]
    for i, c in zip(det.ids, det.corners_px):
        assert np.abs(c - tv.top_from_plate(rig.markers.tag_corners_mm(i))).max() < 0.35  # top px
    # The photo <-> top maps agree with the rectification.
    p = np.array([[300.0, 200.0], [600.0, 500.0]])
    assert np.allclose(tv.img_from_top(tv.top_from_img(p)), p, atol=1e-6)
    assert np.allclose(tv.plate_from_top(tv.top_from_img(p)), rect.plate_from_img(p), atol=1e-6)
    # Colour works and matches grey.
    col = top_view(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), rect, radius_px=240, margin=1.5)
    assert col.image.shape == (n, n, 3)
    assert np.abs(col.image[..., 1].astype(int) - tv.image).max() <= 1


def test_top_view_px_per_mm_and_prefilter(rig):
    cam = camera(1600, 1200)
    R, t = framed_pose(cam, 10)
    img, _ = render(rig, cam, R, t, ss=2)
    rect = rectify_markers(img, rig)
    tv = top_view(img, rect, px_per_mm=0.8, margin=1.0)  # ~4x coarser than the photo: pyrDown first
    assert tv.radius_px == pytest.approx(120) and tv.image.shape == (241, 241)
    c = tv.image[115:126, 115:126].astype(float)
    assert abs(c.mean() - 60) < 6 and c.std() < 3  # the plate disc, not aliased noise
    with pytest.raises(ValueError):
        top_view(img, rect, radius_px=-1)


# --------------------------------------------------------------------------- real photos

def _reference(path):
    tags = []
    for line in path.read_text().splitlines():
        nums = [float(v) for v in re.findall(r"-?\d+(?:\.\d+)?", line)]
        if len(nums) >= 9:
            tags.append(np.array(nums[1:9]).reshape(4, 2))
    return np.array(tags)


@pytest.mark.real
@pytest.mark.parametrize("name,min_found,max_median_px", [
    ("33369213973_9d9bb4cc96_c", 12, 0.45),
    ("34085369442_304b6bafd9_c", 15, 1.2),   # tags of 10-19 px: edges too short to refine
    ("34139872896_defdb2f8d9_c", 9, 0.45),
])
def test_real_apriltag_photos(real_dir, name, min_found, max_median_px):
    folder = real_dir / "apriltag-photos"
    if not (folder / f"{name}.jpg").is_file():
        pytest.skip("AprilTag photos not available")
    grey = cv2.imread(str(folder / f"{name}.jpg"), cv2.IMREAD_GRAYSCALE)
    # The AprilTag library puts pixel centres at +0.5 (OpenCV's APRILTAG refinement reproduces its
    # corners exactly, ~0.46 px off OpenCV's convention): compare in OpenCV's convention.
    ref = _reference(folder / f"{name}.txt") - 0.5
    det = detect_tags(grey, "DICT_APRILTAG_36h11")
    errs = []
    for c in det.corners_px:
        k = np.argmin(np.linalg.norm(ref.mean(axis=1) - c.mean(axis=0), axis=1))
        if np.linalg.norm(ref[k].mean(axis=0) - c.mean(axis=0)) < 4:
            errs.append(np.linalg.norm(c[:, None] - ref[k][None], axis=2).min(axis=1))
    assert len(errs) >= min_found
    assert np.median(errs) < max_median_px


@pytest.mark.parametrize("clean_fraction,is_ring", [(0.5, False), (0.9, True)])
def test_a_ring_ends_on_a_clean_circle(clean_fraction, is_ring):
    """A clamp ring's band ends on its inner edge all round; a band of sand or wear on a plate
    ends raggedly, here on a concentric circle over only half its angles: not a ring."""
    from chladni_vision.rectify.rim import _ring_inner

    rng = np.random.default_rng(7)
    h = w = 600
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    r = np.hypot(xx - 300, yy - 300)
    th = np.arctan2(yy - 300, xx - 300)
    # The band's inner end: 205 px on a clean share of the angles, ragged (160-240) elsewhere.
    k = np.arange(180)
    end = np.where((k % 10) < 10 * clean_fraction, 205.0, rng.uniform(160, 240, 180))
    r_in = end[((th + np.pi) / (2 * np.pi) * 180).astype(int) % 180]
    img = np.full((h, w), 90.0, np.float32)                  # table
    img[r < 250] = 120.0                                     # inside the band
    img[(r < 250) & (r >= r_in)] = 175.0                     # the band
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    found = _ring_inner(img, (300.0, 300.0, 250.0, 250.0, 0.0))
    assert (found is not None) is is_ring
    if is_ring:
        assert abs(found[0][2] - 205.0) < 1.5 and abs(found[0][3] - 205.0) < 1.5


@pytest.mark.parametrize("b_px", [250.0, 180.0, 130.0])
@pytest.mark.parametrize("kind", ["line", "ring"])
def test_a_ring_ends_on_a_step_not_a_sand_line(kind, b_px):
    """A dark plate on a white table with a broad sand line at 0.83-0.9 of its size: the band
    between the border and the line is smooth and ends cleanly, but beyond the line the plate
    resumes, so it is no clamp ring. On a tilted view a window starting just inside the band's
    end lies on the line (minor axis: 0.15 b is ~ the line's width) and took it for one. A
    ring whose inside stays at the line's level (a membrane) is still found."""
    from chladni_vision.rectify.rim import _ring_inner

    h, w = 400, 600
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    s = np.hypot((xx - 300) / 250.0, (yy - 200) / b_px)      # 1 on the plate's border
    img = np.full((h, w), 200.0, np.float32)                  # white table
    img[s < 1] = 50.0                                         # dark plate (or ring)
    if kind == "line":
        img[(s < 0.9) & (s >= 0.83)] = 95.0                   # sand, the plate again beyond
    else:
        img[s < 0.9] = 95.0                                   # a membrane inside a ring
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    found = _ring_inner(img, (300.0, 200.0, 250.0, b_px, 0.0))
    assert (found is not None) is (kind == "ring")
    if found is not None:
        assert abs(found[0][2] - 225.0) < 1.5 and abs(found[0][3] - 0.9 * b_px) < 1.5   # px


def test_a_ring_inside_an_outline_that_kept_a_sliver_of_shadow():
    """Once a shadow was cut off the outline, what is left may keep a sliver of it where the
    shadow is as grey as the clamp ring (dev rim0018: grey ring, soft shadow on white paper):
    the outline is then 4-5 % off the ring's centre, and the ring's inner edge, a clean circle
    the band ends on all round, must still be found (centre_frac 0.07 after a shadow, 0.03
    otherwise: a band ending off-centre is sand or wear)."""
    from chladni_vision.rectify.rim import _ring_inner

    h = w = 600
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    r = np.hypot(xx - 300, yy - 300)
    outline = np.hypot(xx - 288, yy - 300) < 262               # ring + a 24 px sliver on the left
    img = np.full((h, w), 200.0, np.float32)                   # white paper
    img[outline] = 130.0                                       # the ring and its shadow, alike
    img[r < 205] = 40.0                                        # the membrane
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    e_outline = (288.0, 300.0, 262.0, 262.0, 0.0)
    assert _ring_inner(img, e_outline) is None                 # 4.6 % off: not concentric
    found = _ring_inner(img, e_outline, centre_frac=0.07)
    assert found is not None
    e = found[0]
    assert math.hypot(e[0] - 300.0, e[1] - 300.0) < 1.0 and abs(e[2] - 205.0) < 1.5 and abs(e[3] - 205.0) < 1.5


def test_the_plate_not_the_cleanest_circle_on_the_table():
    """A lid on the table is a perfect circle; the plate's edge, broken by sand heaped across
    it on 40 % of its perimeter, fits only ~65 % of its angles. The plate (13x the lid's area)
    is the rim."""
    from chladni_vision.rectify import find_rim

    rng = np.random.default_rng(0)
    img = np.full((900, 1200), 120, np.uint8)
    cv2.circle(img, (560, 450), 330, 50, -1, lineType=cv2.LINE_AA)
    for t in rng.uniform(0, 2 * np.pi, 260):
        if (t % (2 * np.pi / 5)) < 0.6 * 2 * np.pi / 5:
            continue
        r = 330 + rng.normal(0, 10)
        cv2.circle(img, (int(560 + r * np.cos(t)), int(450 + r * np.sin(t))), int(rng.uniform(4, 12)),
                   int(rng.uniform(170, 230)), -1)
    cv2.circle(img, (1080, 130), 90, 215, -1, lineType=cv2.LINE_AA)
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    fit = find_rim(img)
    assert fit and fit.details["border_fit"] < 0.75
    xc, yc, a, b, _ = fit.ellipse
    assert math.hypot(xc - 560, yc - 450) < 1.0 and abs(a - 330) < 1.5 and abs(b - 330) < 1.5


def _iso_luminant_plate(seed=0):
    """A red-brown disc on a grey table of the same grey level (BT.601 weights): no grey rim."""
    rng = np.random.default_rng(seed)
    img = np.empty((600, 800, 3), np.float32)
    img[:] = (128, 128, 128)                                  # table, BGR
    plate = np.zeros((600, 800), np.uint8)
    cv2.ellipse(plate, ((410.0, 290.0), (2 * 250.0, 2 * 215.0), 20.0), 255, -1, lineType=cv2.LINE_AA)
    a = plate.astype(np.float32)[..., None] / 255.0
    img = img * (1 - a) + np.array([83.0, 100.0, 200.0], np.float32) * a   # grey 128.0 too
    img = cv2.GaussianBlur(img, (0, 0), 1.2) + rng.normal(0, 2.0, img.shape)
    return np.clip(img + 0.5, 0, 255).astype(np.uint8)


def test_rim_in_colour_when_grey_sees_none():
    """A plate as bright as its table in grey is found in its colour, and only the grey search's
    failure pays for it (the loader is called then, not before)."""
    from chladni_vision.rectify import find_rim, rectify_rim

    bgr = _iso_luminant_plate()
    grey = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    assert not find_rim(grey)
    calls = []

    def loader():
        calls.append(1)
        return bgr

    rect = rectify_rim(grey, None, radius_mm=150.0, colour=loader)
    assert rect, rect.reason
    assert calls == [1] and rect.details["rim_search"] == "colour"
    xc, yc, a, b, th = rect.rim_ellipse_px
    assert math.hypot(xc - 410.0, yc - 290.0) < 1.0 and abs(a - 250.0) < 1.5 and abs(b - 215.0) < 1.5
    assert rectify(grey, {"plate": {"shape": "circle", "radius_mm": 150.0}}, colour=bgr)
    # A photo whose grey shows the rim never calls the loader.
    calls.clear()
    bright = grey.copy()
    bright[cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)[..., 1] > 60] = 60
    assert rectify_rim(bright, None, colour=loader) and calls == []
    # Neutral grey everywhere: no colour to find a rim in, still falsy with the grey reason.
    neutral = cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)
    rect = rectify_rim(grey, None, colour=neutral)
    assert not rect and rect.reason.startswith("not circular")
    with pytest.raises(ValueError):
        rectify_rim(grey, None, colour=bgr[:100])
