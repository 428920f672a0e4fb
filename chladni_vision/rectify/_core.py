"""The Rectification result and the camera helpers shared by the tag, board and rim paths.

Frames (docs/conventions.md): input photo px (distorted, as decoded) --undistort--> undistorted
px (same K) --H_plate_from_img--> plate frame (mm; or plate radii for a rim-only result without
a known radius). Homographies always act on undistorted px; without a camera the two pixel
frames are the same.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..formats import Camera

#: Iterate the undistortion to convergence (OpenCV's default is 5 fixed iterations, which leaves
#: visible errors near the corners of strongly distorted photos).
_UNDISTORT_CRITERIA = (3, 40, 1e-9)  # cv2.TERM_CRITERIA_COUNT + EPS, iterations, eps (px)


def as_grey8(image: np.ndarray, name: str = "image") -> np.ndarray:
    """A uint8 single-channel view of a grey or BGR photo (uint8, uint16 or float in [0, 1]).

    16-bit and float data are stretched so that the 99.9th percentile maps to 255: detectors
    need contrast, not absolute levels (a linear RAW is often dark).
    """
    import cv2

    a = np.asarray(image)
    if a.ndim == 3 and a.shape[2] in (3, 4):
        a = cv2.cvtColor(a, cv2.COLOR_BGRA2GRAY if a.shape[2] == 4 else cv2.COLOR_BGR2GRAY)
    elif a.ndim == 3 and a.shape[2] == 1:
        a = a[..., 0]
    if a.ndim != 2 or min(a.shape) < 8:
        raise InputError(f"{name} must be a grey or BGR image of at least 8 x 8 px, got shape {a.shape}")
    if a.dtype == np.uint8:
        return a
    f = a.astype(np.float32)
    hi = float(np.percentile(f[:: max(1, f.shape[0] // 256), :: max(1, f.shape[1] // 256)], 99.9))
    if not np.isfinite(hi) or hi <= 0:
        hi = float(np.nanmax(f)) if np.isfinite(np.nanmax(f)) and np.nanmax(f) > 0 else 1.0
    return np.clip(f * (255.0 / hi), 0, 255).astype(np.uint8)


def camera_for(camera: Camera | None, image_size) -> Camera | None:
    """The camera scaled to a photo of ``image_size`` (w, h); FormatError when it is no scaling."""
    if camera is None:
        return None
    return camera.scaled_to(image_size)


def has_distortion(camera: Camera | None) -> bool:
    return camera is not None and bool(np.any(np.asarray(camera.dist) != 0))


def undistort_px(pts_px, camera: Camera | None) -> np.ndarray:
    """Input photo px (N, 2) -> undistorted px (same camera matrix). Identity without a camera."""
    pts = np.asarray(pts_px, dtype=np.float64).reshape(-1, 2)
    if not has_distortion(camera) or len(pts) == 0:
        return pts.copy()
    import cv2

    out = cv2.undistortPoints(pts.reshape(-1, 1, 2), camera.K, np.asarray(camera.dist, np.float64),
                              P=camera.K, criteria=_UNDISTORT_CRITERIA)
    return out.reshape(-1, 2)


def distort_px(pts_px, camera: Camera | None) -> np.ndarray:
    """Undistorted px (N, 2) -> input photo px (through the lens model). Identity without a camera."""
    pts = np.asarray(pts_px, dtype=np.float64).reshape(-1, 2)
    if not has_distortion(camera) or len(pts) == 0:
        return pts.copy()
    import cv2

    K = np.asarray(camera.K, np.float64)
    ray = np.linalg.solve(K, np.vstack([pts.T, np.ones(len(pts))])).T  # normalised rays, z = 1
    out, _ = cv2.projectPoints(ray.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K,
                               np.asarray(camera.dist, np.float64))
    return out.reshape(-1, 2)


def apply_h(H: np.ndarray, pts) -> np.ndarray:
    """Apply a 3x3 homography to (N, 2) points."""
    pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    q = pts @ H[:, :2].T + H[:, 2]
    return q[:, :2] / q[:, 2:3]


def ellipse_from_points(pts: np.ndarray) -> tuple:
    """(xc, yc, a, b, theta_deg) of the ellipse through dense points on a closed curve (a >= b semi-axes,
    theta the direction of the a axis from +x toward +y, in [0, 180))."""
    import cv2

    pts = np.asarray(pts, np.float64).reshape(-1, 2)
    o = pts.mean(axis=0)  # fit about the mean: OpenCV wants float32
    (xc, yc), (w, h), ang = cv2.fitEllipseDirect((pts - o).astype(np.float32).reshape(-1, 1, 2))
    xc, yc = xc + o[0], yc + o[1]
    a, b, theta = 0.5 * w, 0.5 * h, ang
    if b > a:
        a, b, theta = b, a, ang + 90.0
    return (float(xc), float(yc), float(a), float(b), float(theta % 180.0))


@dataclass
class Rectification:
    """Photo -> plate-plane mapping. Falsy on failure (``ok`` False, ``reason`` says why).

    ``H_plate_from_img`` maps UNDISTORTED photo px to the plate frame (mm, origin at the plate
    centre of the rig, x right, y down as seen from the camera). When ``units == "radius"`` (rim
    only, no radius known) the plate frame is in plate radii instead of mm and ``radius_mm`` is
    None. ``plate_center_px`` / ``plate_radius_px`` / ``rim_ellipse_px`` are in the INPUT photo
    frame (distorted px, as decoded).
    """

    ok: bool
    reason: str | None = None
    method: str = "markers"                       # "markers" | "board" | "rim"
    H_plate_from_img: np.ndarray | None = None
    camera: Camera | None = None
    markers_used: int = 0
    tag_ids: tuple = ()
    residual_mm: float | None = None
    residual_px: float | None = None
    plate_center_px: tuple | None = None
    plate_radius_px: float | None = None
    rim_ellipse_px: tuple | None = None
    radius_mm: float | None = None
    center_mm: tuple = (0.0, 0.0)
    units: str = "mm"                             # "mm" | "radius"
    details: dict = field(default_factory=dict)

    def __bool__(self) -> bool:
        return bool(self.ok)

    @property
    def radius(self) -> float | None:
        """Plate radius in plate-frame units (mm, or 1.0 when ``units == "radius"``)."""
        return 1.0 if self.units == "radius" else self.radius_mm

    @property
    def H_img_from_plate(self) -> np.ndarray:
        H = np.linalg.inv(self.H_plate_from_img)
        return H / H[2, 2]

    def plate_from_img(self, pts_px) -> np.ndarray:
        """Input photo px (N, 2) -> plate frame (N, 2): undistort, then H_plate_from_img."""
        self._need_ok()
        return apply_h(self.H_plate_from_img, undistort_px(pts_px, self.camera))

    def img_from_plate(self, pts_mm) -> np.ndarray:
        """Plate frame (N, 2) -> input photo px (N, 2), lens distortion included."""
        self._need_ok()
        return distort_px(apply_h(self.H_img_from_plate, pts_mm), self.camera)

    def _need_ok(self):
        if not self.ok or self.H_plate_from_img is None:
            raise ValueError(f"rectification failed ({self.reason}); it has no mapping")

    def summary(self) -> dict:
        """The JSON 'rectification' block of a result."""
        d = {"method": self.method, "markers_used": int(self.markers_used),
             "residual_mm": None if self.residual_mm is None else round(float(self.residual_mm), 4)}
        if not self.ok:
            d["error"] = self.reason
        return d


def failed(method: str, reason: str, **details) -> Rectification:
    return Rectification(ok=False, reason=reason, method=method, details=details)


def finish(rect: Rectification, n_rim: int = 720) -> Rectification:
    """Fill the photo-frame plate centre, mean rim radius and rim ellipse from H (and the camera)."""
    c = np.asarray(rect.center_mm, dtype=float)
    R = rect.radius
    centre_px = rect.img_from_plate(c[None])[0]
    rect.plate_center_px = (float(centre_px[0]), float(centre_px[1]))
    if R is not None:
        t = np.linspace(0, 2 * np.pi, n_rim, endpoint=False)
        rim = rect.img_from_plate(c + R * np.c_[np.cos(t), np.sin(t)])
        rect.plate_radius_px = float(np.mean(np.hypot(*(rim - centre_px).T)))
        if rect.rim_ellipse_px is None:
            rect.rim_ellipse_px = ellipse_from_points(rim)
    return rect
