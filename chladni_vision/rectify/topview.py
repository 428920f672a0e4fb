"""Metric top view: a square image of the plate, its centre in the middle, the rim at radius_px."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._core import Rectification, apply_h, distort_px, has_distortion, undistort_px

#: The lens-distortion map is evaluated exactly on a grid of this step (top-view px) and
#: interpolated bilinearly in between: distortion is smooth, so the error stays near 0.002 px
#: (k1 = -0.2) while the map costs 1/step^2 of the projections. (cv2.resize's bicubic kernel,
#: a = -0.75, does not reproduce a linear ramp and was 0.8 px off.)
_MAP_STEP = 8


@dataclass
class TopView:
    """A rectified top view. Plate frame -> top px: (x, y) -> centre_px + px_per_unit * ((x, y) - center_mm).

    ``px_per_mm`` / ``mm_per_px`` are None when the plate frame has no metric scale (rim only,
    no radius given: the unit is then the plate radius, ``units == "radius"``).
    ``H_top_from_img`` maps UNDISTORTED photo px to top-view px.
    """

    image: np.ndarray
    px_per_unit: float
    px_per_mm: float | None
    mm_per_px: float | None
    H_top_from_img: np.ndarray
    center_px: tuple
    radius_px: float
    units: str
    rect: Rectification

    @property
    def H_top_from_plate(self) -> np.ndarray:
        s, (cx, cy) = self.px_per_unit, self.center_px
        ox, oy = self.rect.center_mm
        return np.array([[s, 0, cx - s * ox], [0, s, cy - s * oy], [0, 0, 1.0]])

    def top_from_img(self, pts_px) -> np.ndarray:
        """Input photo px (N, 2) -> top-view px."""
        return apply_h(self.H_top_from_img, undistort_px(pts_px, self.rect.camera))

    def img_from_top(self, pts_top) -> np.ndarray:
        """Top-view px (N, 2) -> input photo px (lens distortion included)."""
        H = np.linalg.inv(self.H_top_from_img)
        return distort_px(apply_h(H, pts_top), self.rect.camera)

    def plate_from_top(self, pts_top) -> np.ndarray:
        """Top-view px (N, 2) -> plate frame (mm, or radii when units == 'radius')."""
        return apply_h(np.linalg.inv(self.H_top_from_plate), pts_top)

    def top_from_plate(self, pts) -> np.ndarray:
        return apply_h(self.H_top_from_plate, pts)


def top_view(image: np.ndarray, rect: Rectification, *, radius_px: float | None = 600,
             px_per_mm: float | None = None, margin: float = 1.08, interpolation=None,
             border_value=0) -> TopView:
    """Warp ``image`` (grey or colour, any dtype cv2.remap takes) to a square top view of the plate.

    The rim (rect.radius) lands at ``radius_px`` from the centre; or give ``px_per_mm`` instead
    (metric rectifications only). The side is 2 * ceil(radius_px * margin) + 1 px, the plate
    centre at its middle pixel. Lens distortion is part of the map (top px -> plate -> undistorted
    px -> distorted px). When the top view is much coarser than the photo, the photo is first
    reduced with cv2.pyrDown so that bilinear sampling does not alias.
    """
    import cv2

    if not rect:
        raise ValueError(f"cannot make a top view: rectification failed ({rect.reason})")
    if rect.radius is None:
        raise ValueError("cannot make a top view: the rectification has no plate radius")
    if px_per_mm is not None:
        if rect.units != "mm":
            raise ValueError("px_per_mm needs a metric rectification (units 'mm'); give radius_px")
        if not (px_per_mm > 0 and math.isfinite(px_per_mm)):
            raise ValueError(f"px_per_mm must be positive, got {px_per_mm!r}")
        s = float(px_per_mm)
        radius_px = s * rect.radius
    else:
        if radius_px is None or not (radius_px > 0 and math.isfinite(radius_px)):
            raise ValueError(f"radius_px must be positive, got {radius_px!r}")
        s = float(radius_px) / rect.radius
    if not (margin >= 1.0 and math.isfinite(margin)):
        raise ValueError(f"margin must be >= 1, got {margin!r}")
    if interpolation is None:
        interpolation = cv2.INTER_LINEAR
    half = int(math.ceil(radius_px * margin))
    n = 2 * half + 1
    if n > 20000:
        raise ValueError(f"top view of {n} x {n} px is too large; lower radius_px or px_per_mm")
    ox, oy = rect.center_mm
    H_top_from_plate = np.array([[s, 0, half - s * ox], [0, s, half - s * oy], [0, 0, 1.0]])
    H_top_from_img = H_top_from_plate @ rect.H_plate_from_img
    H_top_from_img /= H_top_from_img[2, 2]
    H_img_from_top = np.linalg.inv(H_top_from_img)

    src = np.asarray(image)
    # Photo px per top px at the plate centre: pre-reduce the photo by 2^k when it is > 2.
    J = _jacobian_scale(H_img_from_top, half)
    k = max(0, int(math.floor(math.log2(J / 2.0)))) if J > 2.0 else 0
    k = min(k, max(0, int(math.log2(max(1, min(src.shape[:2]) // 32)))))
    for _ in range(k):
        src = cv2.pyrDown(src)
    red = 2.0 ** k

    if not has_distortion(rect.camera):
        S = np.diag([1.0 / red, 1.0 / red, 1.0])
        S[:2, 2] = 0.5 / red - 0.5  # x_small = (x + 0.5) / 2^k - 0.5
        out = cv2.warpPerspective(src, S @ H_img_from_top, (n, n), flags=interpolation | cv2.WARP_INVERSE_MAP,
                                  borderMode=cv2.BORDER_CONSTANT, borderValue=border_value)
    else:
        mxy = _distorted_map(H_img_from_top, rect.camera, n)
        if k:
            mxy = (mxy + 0.5) / red - 0.5
        out = cv2.remap(src, mxy, None, interpolation, borderMode=cv2.BORDER_CONSTANT, borderValue=border_value)
    metric = rect.units == "mm"
    return TopView(image=out, px_per_unit=s, px_per_mm=s if metric else None,
                   mm_per_px=1.0 / s if metric else None, H_top_from_img=H_top_from_img,
                   center_px=(float(half), float(half)), radius_px=float(radius_px), units=rect.units, rect=rect)


def _jacobian_scale(H_img_from_top: np.ndarray, c: float) -> float:
    """sqrt(|det J|) of top -> photo at the top-view centre: photo px per top px."""
    p = np.array([[c, c], [c + 1, c], [c, c + 1]], float)
    q = apply_h(H_img_from_top, p)
    J = np.c_[q[1] - q[0], q[2] - q[0]]
    return float(math.sqrt(abs(np.linalg.det(J))))


def _distorted_map(H_img_from_top: np.ndarray, camera, n: int):
    """float32 map (n, n, 2) of top px -> distorted photo px: exact on a coarse grid, bilinear between."""
    import cv2

    step = _MAP_STEP
    m = -(-n // step) + 2  # nodes j = 0..m-1 at top px (j - 1 + 0.5) * step - 0.5: one node beyond each edge
    g = (np.arange(m, dtype=np.float64) - 0.5) * step - 0.5
    gx, gy = np.meshgrid(g, g)
    und = apply_h(H_img_from_top, np.c_[gx.ravel(), gy.ravel()])
    dis = distort_px(und, camera).reshape(m, m, 2).astype(np.float32)
    # cv2.resize samples source (x + 0.5) / step - 0.5 for output x: output x is top px x - step.
    big = cv2.resize(dis, (m * step, m * step), interpolation=cv2.INTER_LINEAR)
    return big[step:step + n, step:step + n]
