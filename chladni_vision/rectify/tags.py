"""Fiducial path: AprilTag / ArUco tags or a ChArUco board in the plate plane -> homography.

Tags are found on a reduced image (a 24 MP photo costs about as much as a 1.5 MP one) and their
corners refined at full resolution, reading only small windows about each tag's edges. All
corners of all rig tags seen go into one robust homography (USAC MAGSAC++), fitted plate -> image
so that the threshold and the least-squares refinement act on pixel errors, where the noise is.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..formats import Camera, Rig, aruco_dictionary
from ._core import (Rectification, apply_h, as_grey8, camera_for, failed, finish, undistort_px)

#: Detection runs on an image reduced by a power of two (2 x 2 box means, ~1 ms per halving at
#: 12 MP) to about this many pixels, by at most 4x per side: 2x from 1.4 MP, 4x from 5.6 MP, so
#: a 30 mm tag (~100 px at 12 MP) keeps >= 24 px. Tags missed there are looked for again at the
#: reduction their predicted size needs (rectify_markers).
_DETECT_PIXELS = 0.35e6
_MAX_DOWNSCALE = 4
#: Smallest tag side (px, in the reduced image) that the detector finds reliably.
_MIN_DETECT_SIDE_PX = 24.0


@dataclass
class TagDetections:
    """Tags found in a photo: ``ids`` (N,) int, ``corners_px`` (N, 4, 2) in input photo px, OpenCV
    corner order (top-left, top-right, bottom-right, bottom-left of the tag as printed)."""

    ids: np.ndarray
    corners_px: np.ndarray
    downscale: int = 1
    refined: np.ndarray | None = None  # (N,) bool: full-resolution refinement accepted

    def __len__(self) -> int:
        return len(self.ids)

    def select(self, keep) -> "TagDetections":
        keep = np.asarray(keep, dtype=bool)
        ref = None if self.refined is None else self.refined[keep]
        return TagDetections(self.ids[keep], self.corners_px[keep], self.downscale, ref)


def auto_downscale(shape) -> int:
    """Reduction per side (a power of two) for detection on an image of ``shape`` (h, w)."""
    n = float(shape[0]) * float(shape[1])
    r = math.sqrt(max(n, 1.0) / _DETECT_PIXELS)
    return int(min(_MAX_DOWNSCALE, 2 ** max(0, math.floor(math.log2(max(r, 1.0))))))


def reduce_image(grey8: np.ndarray, f: int) -> np.ndarray:
    """``grey8`` reduced ``f`` times per side by f x f box means (pixel (i, j) of the result covers
    full-resolution px [f i, f i + f) x [f j, f j + f): x_full = (x_small + 0.5) f - 0.5).

    A power of two is a cascade of exact halvings (INTER_LINEAR at 0.5 is the 2 x 2 mean and the
    fastest reduction OpenCV has); other factors use INTER_AREA on a crop to a multiple of f, which
    keeps its exact-integer path (a non-integer ratio is ~3x slower).
    """
    import cv2

    if f == 1:
        return grey8
    if f & (f - 1) == 0:
        s = grey8
        while f > 1:
            h, w = s.shape
            s = cv2.resize(s[: h // 2 * 2, : w // 2 * 2], (w // 2, h // 2), interpolation=cv2.INTER_LINEAR)
            f //= 2
        return s
    h, w = grey8.shape
    return cv2.resize(grey8[: h // f * f, : w // f * f], (w // f, h // f), interpolation=cv2.INTER_AREA)


def _bilinear(grey8: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear samples of ``grey8`` at (x, y) px (clamped to the image), float32.

    Gathers only the samples asked for: no full-image float copy, no remap map-size limit.
    """
    h, w = grey8.shape
    x = np.clip(x, 0.0, w - 1.000001)
    y = np.clip(y, 0.0, h - 1.000001)
    x0 = np.floor(x).astype(np.intp)
    y0 = np.floor(y).astype(np.intp)
    fx = (x - x0).astype(np.float32)
    fy = (y - y0).astype(np.float32)
    x1 = np.minimum(x0 + 1, w - 1)
    y1 = np.minimum(y0 + 1, h - 1)
    top = grey8[y0, x0] * (1 - fx) + grey8[y0, x1] * fx
    bot = grey8[y1, x0] * (1 - fx) + grey8[y1, x1] * fx
    return top * (1 - fy) + bot * fy


def _detector(dictionary: str, refine: str = "none", *, reduced: bool = False):
    import cv2

    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = {"none": cv2.aruco.CORNER_REFINE_NONE,
                                     "subpix": cv2.aruco.CORNER_REFINE_SUBPIX}[refine]
    if reduced:
        # A reduced image is chosen so that tags keep >= 3 px cells: the 3 px threshold window
        # (OpenCV's default scales are 3, 13, 23) only serves finer tags. Two scales, 5 and 15,
        # cost 0.6x the default and found as many tags on 12 MP renders (one more at 45 deg).
        params.adaptiveThreshWinSizeMin = 5
        params.adaptiveThreshWinSizeMax = 15
        params.adaptiveThreshWinSizeStep = 10
    return cv2.aruco.ArucoDetector(aruco_dictionary(dictionary), params)


def refine_corners(grey8: np.ndarray, corners_px: np.ndarray, cells: int, *, max_shift_px: float) -> tuple:
    """Sub-pixel refinement of tag corners at full resolution.

    The window is a third of one border cell (``cells`` = cells per tag side incl. the black border)
    so that it sees the two border edges meeting at the corner and not the data bits inside.
    Returns (corners (N, 4, 2), accepted (N,) bool); a tag whose corners moved more than
    ``max_shift_px`` keeps its detector corners.
    """
    import cv2

    c0 = np.asarray(corners_px, np.float64).reshape(-1, 4, 2)
    out = c0.copy()
    ok = np.zeros(len(c0), bool)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 40, 0.005)
    side = np.linalg.norm(c0 - np.roll(c0, 1, axis=1), axis=2).min(axis=1)  # shortest side, px
    wins = np.clip(np.round(side / cells / 3.0), 2, 30).astype(int)
    h, w = grey8.shape
    for win in np.unique(wins):  # one call per window size: vectorised over tags
        idx = np.flatnonzero(wins == win)
        pts = c0[idx].reshape(-1, 1, 2).astype(np.float32)
        inside = ((pts[:, 0, 0] > win + 1) & (pts[:, 0, 0] < w - win - 2)
                  & (pts[:, 0, 1] > win + 1) & (pts[:, 0, 1] < h - win - 2))
        if not inside.any():
            continue
        sub = pts[inside].copy()
        cv2.cornerSubPix(grey8, sub, (int(win), int(win)), (-1, -1), crit)
        ref = pts.copy()
        ref[inside] = sub
        ref = ref.reshape(-1, 4, 2).astype(np.float64)
        moved = np.linalg.norm(ref - c0[idx], axis=2).max(axis=1)
        good = (moved <= max_shift_px) & inside.reshape(-1, 4).all(axis=1)
        out[idx[good]] = ref[good]
        ok[idx[good]] = True
    return out, ok


def refine_corners_edges(grey8: np.ndarray, corners_px: np.ndarray, cells: int, *, n_samples: int = 12,
                         step_px: float = 0.25, iterations: int = 4, max_shift_px=None,
                         srgb: bool = False) -> tuple:
    """Corners as intersections of the four fitted outer border edges (unbiased under symmetric blur).

    cornerSubPix pulls the corner of a blurred L into the square (about 0.35 sigma of the blur
    along the diagonal); the straight outer edges of the black border do not move under blur.
    Each side is sampled at ``n_samples`` points between 15 % and 85 % of its length; along the
    normal, within +-40 % of a border cell (so that the data bits stay out), the edge is where
    the profile crosses the mean of its two ends: for a symmetric blur of a step that is the
    step itself. The window is re-centred on the edge found and the search repeated.
    ``srgb``: the grey levels are sRGB-encoded (a camera JPEG): the crossing is found in linear
    light, where the blur happened (encoded, a blurred step's mid-level lies on its dark side:
    the tag shrinks by ~0.2 blur widths).
    Returns (corners (N, 4, 2), ok (N,) bool); a tag whose edges are not clean, or whose corners
    moved more than ``max_shift_px`` (scalar or (N,); default 0.3 of a border cell + 0.5 px),
    keeps its input.
    """
    c = np.asarray(corners_px, np.float64).reshape(-1, 4, 2)
    n = len(c)
    if n == 0:
        return c.copy(), np.zeros(0, bool)
    p0, p1 = c, np.roll(c, -1, axis=1)                                # side k: corner k -> k+1
    d = p1 - p0
    L = np.linalg.norm(d, axis=2)
    u = d / L[..., None]
    nrm = np.stack([u[..., 1], -u[..., 0]], axis=-1)
    ctr = c.mean(axis=1, keepdims=True)                               # normals point outward:
    flip = np.sum((0.5 * (p0 + p1) - ctr) * nrm, axis=2) < 0          # profiles run dark -> light
    nrm = np.where(flip[..., None], -nrm, nrm)
    half = np.maximum(1.5, 0.4 * L / cells)                           # (n, 4) half window, px
    t = np.linspace(0.15, 0.85, n_samples)
    base = p0[:, :, None, :] + t[None, None, :, None] * d[:, :, None, :]   # (n, 4, k, 2)
    m = int(np.ceil(half.max() / step_px))
    s = np.arange(-m, m + 1) * step_px
    inside = np.abs(s)[None, None, :] <= half[..., None]                # (n, 4, P)
    edge = np.zeros(base.shape[:-1])                                   # offset of the edge along nrm
    good = np.ones(base.shape[:-1], bool)
    for _ in range(iterations):
        pts = base[..., None, :] + (edge[..., None, None] + s[:, None]) * nrm[:, :, None, None, :]
        prof = _bilinear(grey8, pts[..., 0], pts[..., 1])                # (n, 4, k, P)
        ia = m - np.floor(half / step_px).astype(int)                  # window ends per side
        ib = m + np.floor(half / step_px).astype(int)
        lo = np.take_along_axis(prof, np.broadcast_to(ia[:, :, None, None], prof.shape[:-1] + (1,)), -1)[..., 0]
        hi = np.take_along_axis(prof, np.broadcast_to(ib[:, :, None, None], prof.shape[:-1] + (1,)), -1)[..., 0]
        step = hi - lo
        if srgb:
            prof, lo, hi = _srgb_to_linear(prof), _srgb_to_linear(lo), _srgb_to_linear(hi)
        mid = 0.5 * (lo + hi)
        above = (prof >= mid[..., None]) & inside[:, :, None, :]
        below = (prof < mid[..., None]) & inside[:, :, None, :]
        # The crossing: last sample below mid followed by one at or above it, nearest the centre.
        cross = below[..., :-1] & above[..., 1:]
        dist = np.where(cross, np.abs(np.arange(len(s) - 1) + 0.5 - m), np.inf)
        q = np.argmin(dist, axis=-1)
        found = np.isfinite(np.min(dist, axis=-1))
        a = np.take_along_axis(prof, q[..., None], -1)[..., 0]
        b = np.take_along_axis(prof, (q + 1)[..., None], -1)[..., 0]
        with np.errstate(invalid="ignore", divide="ignore"):
            frac = np.clip(np.where(b > a, (mid - a) / (b - a), 0.5), 0.0, 1.0)
        delta = np.where(found, s[q] + frac * step_px, 0.0)
        edge = edge + delta
        good = found & (step > 10.0)                                   # a real step, not noise
        if not good.any() or np.abs(delta[good]).max() < 0.005:       # converged (px)
            break
    ep = base + edge[..., None] * nrm[:, :, None, :]
    tol = 0.3 * L.min(axis=1) / cells + 0.5 if max_shift_px is None else np.broadcast_to(
        np.asarray(max_shift_px, np.float64), (n,))
    # Total least squares line per side (all sides at once: weighted 2 x 2 scatter, eigh), then
    # once more without the samples beyond 3 robust sigmas (min 0.3 px) when >= 4 remain.
    o, nv, res = _tls_lines(ep, good)
    a = np.where(good, np.abs(res), np.inf)
    srt = np.sort(a, axis=-1)
    cnt = good.sum(axis=-1)
    lo_i, hi_i = np.maximum(cnt - 1, 0) // 2, cnt // 2
    med = 0.5 * (np.take_along_axis(srt, lo_i[..., None], -1)[..., 0]
                 + np.take_along_axis(srt, np.minimum(hi_i, n_samples - 1)[..., None], -1)[..., 0])
    keep = good & (a < np.maximum(0.3, 3.0 * 1.4826 * med)[..., None])
    nk = keep.sum(axis=-1)
    use = np.where(((nk >= 4) & (nk < cnt))[..., None], keep, good)
    o, nv, _ = _tls_lines(ep, use)
    lines = np.concatenate([nv, -np.sum(nv * o, axis=-1, keepdims=True)], axis=-1)  # a x + b y + c = 0
    X = np.cross(np.roll(lines, 1, axis=1), lines)                   # corner k: sides k-1 and k
    valid = (cnt >= max(4, n_samples // 2)).all(axis=1) & (np.abs(X[..., 2]) >= 1e-12).all(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        new = X[..., :2] / X[..., 2:3]
    valid &= np.isfinite(new).all(axis=(1, 2))
    new = np.where(valid[:, None, None], new, c)
    moved = np.where(valid, np.linalg.norm(new - c, axis=2).max(axis=1), np.inf)
    ok = valid & (moved < tol)
    out = np.where(ok[:, None, None], new, c)
    return out, ok


def _srgb_to_linear(v: np.ndarray) -> np.ndarray:
    """sRGB-encoded grey levels (0-255) -> linear light on the same 0-255 scale."""
    x = np.clip(np.asarray(v, np.float32) / 255.0, 0.0, 1.0)
    return 255.0 * np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def _tls_lines(pts: np.ndarray, w: np.ndarray):
    """Total least squares lines through ``pts`` (..., k, 2) with 0/1 weights ``w`` (..., k):
    (centroid (..., 2), unit normal (..., 2), signed residuals (..., k))."""
    wf = w.astype(np.float64)
    sw = np.maximum(wf.sum(axis=-1), 1.0)
    o = np.einsum("...k,...ki->...i", wf, pts) / sw[..., None]
    dq = pts - o[..., None, :]
    C = np.einsum("...k,...ki,...kj->...ij", wf, dq, dq)
    _, vec = np.linalg.eigh(C)                                       # ascending: normal first
    nv = vec[..., :, 0]
    return o, nv, np.einsum("...ki,...i->...k", dq, nv)


def detect_tags(grey, dictionary: str = "DICT_APRILTAG_36h11", *, downscale: int | None = None,
                refine: str = "edges", srgb: bool = False) -> TagDetections:
    """Find tags of an OpenCV dictionary in a grey (or BGR) photo.

    ``downscale``: integer reduction per side for the detection pass (None: automatic, a power of
    two, at most 4x; see auto_downscale); the corners are then refined on the full image
    (cv2.cornerSubPix, then the border's edge lines unless ``refine="subpix"``). A corner that
    started far from its refined place (coarse detection of a small tag) is kept only when a
    second refinement from it stays within 0.25 px; else ``refined`` is False for that tag.
    ``srgb=True``: find the edges in linear light (the grey levels of a camera JPEG are
    sRGB-encoded; see refine_corners_edges). Off by default.
    Corners are in the input photo's px frame (pixel-centre convention).
    """
    g = as_grey8(grey, "grey")
    f = auto_downscale(g.shape) if downscale is None else int(downscale)
    if f < 1:
        raise ValueError(f"downscale must be a positive integer, got {downscale!r}")
    det = _detector(dictionary, "none", reduced=f > 1)
    small = reduce_image(g, f)
    corners, ids, _ = det.detectMarkers(small)
    if ids is None or len(ids) == 0:
        return TagDetections(np.zeros(0, int), np.zeros((0, 4, 2)), f, np.zeros(0, bool))
    c = np.asarray(corners, np.float64).reshape(-1, 4, 2)
    if f > 1:  # pixel-centre convention: x_full = (x_small + 0.5) f - 0.5
        c = (c + 0.5) * f - 0.5
    cells = int(aruco_dictionary(dictionary).markerSize) + 2
    c, ok = refine_corners(g, c, cells, max_shift_px=max(2.0, 1.5 * f))
    if refine == "edges":
        # A corner from a coarse detection of a small tag can be off by ~1 px of the reduced image;
        # the edges then still converge onto the border, but the move exceeds the tight limit.
        # Such a tag is accepted only when the refinement started from its result stays put.
        strict = 0.3 * np.linalg.norm(c - np.roll(c, 1, axis=1), axis=2).min(axis=1) / cells + 0.5
        c_e, ok_e = refine_corners_edges(g, c, cells, max_shift_px=strict + 1.5 * (f - 1), srgb=srgb)
        far = ok_e & (np.linalg.norm(c_e - c, axis=2).max(axis=1) >= strict)
        if far.any():
            c_2, ok_2 = refine_corners_edges(g, c_e[far], cells, srgb=srgb)
            stable = ok_2 & (np.linalg.norm(c_2 - c_e[far], axis=2).max(axis=1) < 0.25)
            idx = np.flatnonzero(far)
            c_e[idx[stable]] = c_2[stable]
            c_e[idx[~stable]] = c[idx[~stable]]
            ok_e[idx[~stable]] = False
        c = c_e
        ok &= ok_e
    return TagDetections(np.asarray(ids, int).ravel(), c, f, ok)


# ------------------------------------------------------------------ rig -> homography


def _board_points(grey8, rig: Rig, f: int):
    """ChArUco corners of the rig's board: (plate_mm (N, 2), image_px (N, 2)) or None."""
    import cv2

    board = rig.board.cv_board()
    det = cv2.aruco.CharucoDetector(board)
    small = reduce_image(grey8, f)
    ch_corners, ch_ids, _, _ = det.detectBoard(small)
    if ch_ids is None or len(ch_ids) < 4:
        return None
    img = np.asarray(ch_corners, np.float64).reshape(-1, 2)
    if f > 1:
        img = (img + 0.5) * f - 0.5
        win = int(np.clip(round(0.15 * rig.board.square_mm * _px_per_mm_guess(img, ch_ids, rig)), 2, 30))
        pts = img.reshape(-1, 1, 2).astype(np.float32)
        cv2.cornerSubPix(grey8, pts, (win, win), (-1, -1),
                         (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 40, 0.005))
        img = pts.reshape(-1, 2).astype(np.float64)
    obj, _ = board.matchImagePoints(img.reshape(-1, 1, 2).astype(np.float32), ch_ids)
    obj = np.asarray(obj, np.float64).reshape(-1, 3)[:, :2]
    sq = rig.board.square_mm
    # OpenCV puts chessboard corner 0 at (square, square) in the board frame.
    plate = obj - np.array([sq, sq]) + np.asarray(rig.board_origin_mm or (0.0, 0.0))
    return plate, img


def _px_per_mm_guess(img, ids, rig) -> float:
    """Rough image scale from the spread of detected board corners (for the refinement window)."""
    n = (rig.board.squares_x - 1)
    ids = np.asarray(ids).ravel()
    xy = np.c_[ids % n, ids // n] * rig.board.square_mm
    d_mm = np.ptp(xy, axis=0).max()
    d_px = np.ptp(img, axis=0).max()
    return float(d_px / d_mm) if d_mm > 0 else 1.0


def _retry_downscale(det: TagDetections, mk, camera, size, f: int) -> int | None:
    """A finer reduction to look again at, when a rig tag was not found although the tags found
    put it inside the photo; None when there is no need (or no hope: the tag would not be larger).

    With two or more rig tags found, the missing tags' predicted sides give the reduction that
    makes them >= _MIN_DETECT_SIDE_PX (a tag big enough already is occluded or not there: no
    second pass). With fewer, half the reduction.
    """
    found = set(det.ids.tolist())
    missing = [tid for tid in mk.tags if tid not in found]
    if not missing or f <= 1:
        return None
    seen = [i for i, tid in enumerate(det.ids.tolist()) if tid in mk.tags]
    if len({det.ids[i] for i in seen}) < 2:
        return f // 2
    plate = np.vstack([mk.tag_corners_mm(det.ids[i]) for i in seen])
    img = undistort_px(np.vstack([det.corners_px[i] for i in seen]), camera)
    H, _ = _fit_homography(plate, img, 1.0e3)
    if H is None:
        return f // 2
    w, h = size
    sides = []
    for tid in missing:
        c = apply_h(H, mk.tag_corners_mm(tid))
        if np.all((c[:, 0] > 0) & (c[:, 0] < w - 1) & (c[:, 1] > 0) & (c[:, 1] < h - 1)):
            sides.append(np.linalg.norm(c - np.roll(c, 1, axis=0), axis=1).min())
    if not sides:
        return None
    need = min(sides) / _MIN_DETECT_SIDE_PX           # largest reduction that keeps the tag detectable
    f_new = 1 if need < 2 else 2 ** int(math.floor(math.log2(need)))
    return f_new if f_new < f else None


def _fit_homography(plate_mm: np.ndarray, img_u: np.ndarray, thr_px: float):
    """Robust plate -> undistorted image homography; returns (H_img_from_plate, inlier mask) or (None, None)."""
    import cv2

    if len(plate_mm) < 4:
        return None, None
    H, mask = cv2.findHomography(plate_mm.astype(np.float64), img_u.astype(np.float64), cv2.USAC_MAGSAC,
                                 thr_px, maxIters=10000, confidence=0.9999)
    if H is None or not np.all(np.isfinite(H)) or abs(np.linalg.det(H)) < 1e-300:
        return None, None
    return H / H[2, 2], mask.ravel().astype(bool)


def _pose_plane_shift(plate_mm, img_px, camera: Camera, height_mm: float, inliers):
    """Pose of the marker plane (solvePnP, IPPE + LM) and the homography of the plate surface.

    The plate surface is the marker plane moved by ``height_mm`` along its normal, away from the
    camera: in the marker frame (z into the scene) it is z = +height_mm.
    """
    import cv2

    obj = np.c_[plate_mm[inliers], np.zeros(int(inliers.sum()))].astype(np.float64)
    img = img_px[inliers].astype(np.float64)
    K = np.asarray(camera.K, np.float64)
    dist = np.asarray(camera.dist, np.float64)
    ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        return None
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, dist, rvec, tvec)
    R, _ = cv2.Rodrigues(rvec)
    t = tvec.ravel()
    H = K @ np.c_[R[:, 0], R[:, 1], R[:, 2] * height_mm + t]
    H_marker = K @ np.c_[R[:, 0], R[:, 1], t]
    return H / H[2, 2], H_marker / H_marker[2, 2], rvec.ravel(), t


def _tilt_deg(H_img_from_plate: np.ndarray, camera: Camera) -> float:
    """Angle between the optical axis and the plate normal from a plane homography and K."""
    M = np.linalg.solve(camera.K, H_img_from_plate)
    r1, r2 = M[:, 0] / np.linalg.norm(M[:, 0]), M[:, 1] / np.linalg.norm(M[:, 1])
    n = np.cross(r1, r2)
    return float(np.degrees(np.arccos(min(1.0, abs(n[2]) / np.linalg.norm(n)))))


def rectify_markers(grey, rig: Rig, camera: Camera | None = None, *, detections: TagDetections | None = None,
                    downscale: int | None = None, srgb: bool = False) -> Rectification:
    """Image -> plate homography from the rig's tags (and/or its ChArUco board).

    Any two rig tags (8 corners) are enough. Returns a falsy Rectification with a reason when
    fewer are found. With a camera the corners are undistorted first; with a camera and a
    non-zero ``markers.height_mm`` the pose is recovered and the plane moved to the plate surface.
    ``detections`` lets a caller pass tags it already found (input photo px); ``srgb`` is passed
    to detect_tags (edges in linear light for sRGB-encoded photos).
    """
    g = as_grey8(grey, "grey")
    h, w = g.shape
    camera = camera_for(camera, (w, h))
    method = "markers" if rig.markers is not None else "board"
    if rig.markers is None and rig.board is None:
        return failed(method, "the rig has no markers and no board")
    f = auto_downscale(g.shape) if downscale is None else int(downscale)
    plate_pts, img_pts, groups, details = [], [], [], {}
    found_ids, used_ids = [], []
    mk = rig.markers
    if mk is not None:
        det = detections if detections is not None else detect_tags(g, mk.dictionary, downscale=f, srgb=srgb)
        # Small or far tags can vanish in the reduced image: look again, finer, at most twice.
        f_try = f
        for _ in range(2):
            if detections is not None:
                break
            f_try = _retry_downscale(det, mk, camera, (w, h), f_try)
            if f_try is None:
                break
            det_fine = detect_tags(g, mk.dictionary, downscale=f_try, srgb=srgb)
            if len(set(det_fine.ids.tolist()) & set(mk.tags)) > len(set(det.ids.tolist()) & set(mk.tags)):
                det = det_fine
        found_ids = sorted(set(det.ids.tolist()))
        for tid, cpx in zip(det.ids.tolist(), det.corners_px):
            if tid in mk.tags:
                plate_pts.append(mk.tag_corners_mm(tid))
                img_pts.append(cpx)
                groups += [("tag", tid)] * 4
                used_ids.append(tid)
        details["tags_found"] = found_ids
        details["detect_downscale"] = int(det.downscale)
    if rig.board is not None:
        bp = _board_points(g, rig, f)
        if bp is not None:
            plate_pts.append(bp[0])
            img_pts.append(bp[1])
            groups += [("board", -1)] * len(bp[0])
            details["board_corners"] = int(len(bp[0]))
            if mk is None or len(set(used_ids)) < 2:
                method = "board"
    n_tags = len(set(used_ids))
    n_board = details.get("board_corners", 0)
    if n_tags < 2 and n_board < 6:
        need = sorted(mk.tags) if mk is not None else []
        if mk is not None:
            reason = f"found tags {found_ids} but the rig needs at least 2 of {need}"
        else:
            reason = f"found {n_board} ChArUco corners of the rig's board but at least 6 are needed"
        return failed(method, reason, **details)
    plate_mm = np.vstack(plate_pts).astype(np.float64)
    img_px = np.vstack(img_pts).astype(np.float64)
    img_u = undistort_px(img_px, camera)
    thr = max(2.0, 1.0e-3 * math.hypot(w, h))
    H_ip, inl = _fit_homography(plate_mm, img_u, thr)
    if H_ip is None or inl.sum() < 6:
        return failed(method, "the tags found do not fit one plane (homography failed)", **details)
    H_plane = H_ip
    height = mk.height_mm if mk is not None else 0.0
    if height != 0.0:
        if camera is None:
            details["warning"] = ("markers.height_mm is non-zero but no camera file was given: the plane "
                                  "was not moved to the plate surface")
        else:
            pose = _pose_plane_shift(plate_mm, img_px, camera, height, inl)
            if pose is None:
                return failed(method, "solvePnP failed on the tag corners", **details)
            H_ip, H_plane, rvec, tvec = pose
            details.update(rvec=rvec.tolist(), tvec_mm=tvec.tolist())
    H_pi = np.linalg.inv(H_ip)
    H_pi /= H_pi[2, 2]
    # Residuals in the marker plane (where the corners are) in mm and in image px.
    H_plane_inv = np.linalg.inv(H_plane)
    res_mm = np.linalg.norm(apply_h(H_plane_inv, img_u) - plate_mm, axis=1)
    res_px = np.linalg.norm(apply_h(H_plane, plate_mm) - img_u, axis=1)
    used = sorted({gid for (kind, gid), ok in zip(groups, inl) if ok and kind == "tag"})
    details.update(points=int(len(plate_mm)), inliers=int(inl.sum()),
                   max_residual_mm=float(res_mm[inl].max()))
    if camera is not None:
        details["tilt_deg"] = _tilt_deg(H_ip, camera)
    plate = rig.plate
    rect = Rectification(
        ok=True, method=method, H_plate_from_img=H_pi, camera=camera,
        markers_used=len(used) if mk is not None else 0, tag_ids=tuple(used),
        residual_mm=float(np.sqrt(np.mean(res_mm[inl] ** 2))),
        residual_px=float(np.sqrt(np.mean(res_px[inl] ** 2))),
        radius_mm=float(plate.radius_mm) if plate.shape == "circle" else float(plate.half_extent_mm),
        center_mm=tuple(float(v) for v in plate.center_mm), units="mm", details=details)
    details["plate_shape"] = plate.shape
    return finish(rect)
