"""How far a fitted camera is from a reference camera, in pixels, where it matters.

The intrinsics alone define where a ray lands in the image, so two cameras
are compared ray by ray: a pixel is back-projected to its normalised ray with
the reference camera and projected again with the other camera; the distance
is the model discrepancy at that pixel. No extrinsics enter. Optionally
(mrcal's idea) a small rotation between the two camera frames is fitted
first, because a principal-point error can be traded for a rotation of every
pose and is invisible to a user of the calibration.
"""
from __future__ import annotations

import numpy as np

from ..formats import Camera

__all__ = ["covered_pixels", "projection_discrepancy_px", "discrepancy_summary"]


def covered_pixels(point_sets, image_size, step_px: float = 10.0) -> np.ndarray:
    """Pixels (M, 2) on a ``step_px`` grid inside the union of the views' corner hulls.

    ``point_sets``: one (N, 2) px array per view (detected or true corners).
    """
    import cv2

    w, h = int(image_size[0]), int(image_size[1])
    s = 1.0 / step_px
    mw, mh = int(np.ceil(w * s)), int(np.ceil(h * s))
    mask = np.zeros((mh, mw), np.uint8)
    for p in point_sets:
        p = np.asarray(p, dtype=float).reshape(-1, 2)
        if len(p) < 3:
            continue
        hull = cv2.convexHull(np.round(p * s * 16).astype(np.int32).reshape(-1, 1, 2))
        cv2.fillConvexPoly(mask, hull, 1, lineType=cv2.LINE_8, shift=4)
    ys, xs = np.nonzero(mask)
    return np.column_stack([xs / s, ys / s]).astype(float)


def _project_rays(camera: Camera, rays_xy: np.ndarray, rvec=None) -> np.ndarray:
    import cv2

    pts = np.column_stack([rays_xy, np.ones(len(rays_xy))])
    r = np.zeros(3) if rvec is None else np.asarray(rvec, dtype=float)
    px, _ = cv2.projectPoints(pts, r, np.zeros(3), camera.K, camera.dist)
    return px.reshape(-1, 2)


def projection_discrepancy_px(reference: Camera, other: Camera, pixels, align_rotation: bool = False):
    """Per-pixel distance (px) between where ``reference`` and ``other`` put the same ray.

    ``pixels``: (M, 2) pixel positions in the reference image. With
    ``align_rotation`` a rotation of ``other``'s frame is fitted first
    (least squares over the pixels). Returns (M,) distances in px.
    """
    import cv2
    from scipy.optimize import least_squares

    p = np.asarray(pixels, dtype=float).reshape(-1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    rays = cv2.undistortPoints(p.reshape(-1, 1, 2), reference.K, reference.dist, criteria=crit).reshape(-1, 2)
    rvec = None
    if align_rotation:
        sub = np.linspace(0, len(p) - 1, min(len(p), 2000)).astype(int)

        def fun(r):
            return (_project_rays(other, rays[sub], r) - p[sub]).ravel()

        rvec = least_squares(fun, np.zeros(3), x_scale=1e-3).x
    return np.linalg.norm(_project_rays(other, rays, rvec) - p, axis=1)


def discrepancy_summary(reference: Camera, other: Camera, pixels) -> dict:
    """Percentiles (px) of the discrepancy, without and with frame rotation alignment."""
    out = {}
    for key, align in (("", False), ("aligned_", True)):
        d = projection_discrepancy_px(reference, other, pixels, align_rotation=align)
        out[f"{key}p50_px"] = float(np.percentile(d, 50))
        out[f"{key}p95_px"] = float(np.percentile(d, 95))
        out[f"{key}max_px"] = float(d.max())
    return out
