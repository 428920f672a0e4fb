"""Camera pose and the two mappings a render needs.

Plate frame: mm, origin at the plate centre, x right, y down as seen from the camera, so the
plate normal +z points away from the camera and markers ``height_mm`` above the plate sit at
z = -height_mm. Camera frame: OpenCV's (x right, y down, z forward); X_cam = R X_plate + t.

Forward (points: grains, tag corners, rim): cv2.projectPoints, exact.
Inverse (every pixel -> plate point): undistorted normalised coordinates are computed on a
coarse grid with cv2.undistortPoints (iterated to convergence) and interpolated bilinearly,
then each pixel's ray is intersected with a plane z = const analytically; the distortion is
smooth so the interpolation error stays far below 0.01 px (tests check it).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

_GRID_STEP = 8  # px between nodes of the coarse undistortion grid


def rotation_about(axis, angle_rad: float) -> np.ndarray:
    """Rodrigues rotation matrix about a unit axis."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle_rad) * K + (1 - math.cos(angle_rad)) * K @ K


@dataclass(frozen=True, eq=False)
class View:
    """A posed camera: K, dist, image size, R_cam_from_plate, t_cam_from_plate (mm)."""

    K: np.ndarray
    dist: np.ndarray
    image_size: tuple[int, int]
    R: np.ndarray
    t: np.ndarray

    @property
    def rvec(self) -> np.ndarray:
        import cv2

        return cv2.Rodrigues(self.R)[0].ravel()

    @property
    def center_mm(self) -> np.ndarray:
        """Camera centre in the plate frame (mm)."""
        return -self.R.T @ self.t

    def H_img_from_plane(self, z_mm: float = 0.0) -> np.ndarray:
        """Homography plate plane z = z_mm (x, y in mm) -> undistorted pixels."""
        Rt = np.column_stack([self.R[:, 0], self.R[:, 1], self.R[:, 2] * z_mm + self.t])
        H = self.K @ Rt
        return H / H[2, 2]

    def project(self, pts_mm, z_mm=0.0) -> np.ndarray:
        """(N, 2) or (N, 3) plate points (mm) -> (N, 2) distorted pixel coordinates."""
        import cv2

        p = np.asarray(pts_mm, dtype=np.float64).reshape(-1, np.shape(pts_mm)[-1])
        if p.shape[1] == 2:
            p = np.column_stack([p, np.full(len(p), z_mm, dtype=np.float64)])
        if len(p) == 0:
            return np.zeros((0, 2))
        out, _ = cv2.projectPoints(p, self.rvec, self.t.astype(np.float64), self.K, self.dist)
        return out.reshape(-1, 2)

    def depth(self, pts_mm, z_mm=0.0) -> np.ndarray:
        p = np.asarray(pts_mm, dtype=np.float64)
        p = np.column_stack([p[:, 0], p[:, 1], np.full(len(p), z_mm)]) if p.shape[1] == 2 else p
        return p @ self.R[2] + self.t[2]

    def jacobian(self, pts_mm, z_mm=0.0, step_mm: float = 0.02) -> np.ndarray:
        """(N, 2, 2) d(pixel)/d(plate mm) at each point (forward differences; error ~1e-4 relative)."""
        p = np.asarray(pts_mm, dtype=np.float64)[:, :2]
        n = len(p)
        d = np.array([[0.0, 0.0], [step_mm, 0.0], [0.0, step_mm]])
        img = self.project((p[:, None, :] + d[None]).reshape(-1, 2), z_mm).reshape(n, 3, 2)
        J = np.empty((n, 2, 2))
        J[:, :, 0] = (img[:, 1] - img[:, 0]) / step_mm
        J[:, :, 1] = (img[:, 2] - img[:, 0]) / step_mm
        return J


def make_view(camera, pose, extent_mm: float) -> View:
    """Place the camera for a Pose so that a rig of half-size ``extent_mm`` fills the frame."""
    w, h = camera.image_size
    K = np.asarray(camera.K, dtype=float)
    dist = np.asarray(camera.dist, dtype=float).ravel()
    if pose.distance_mm is not None:
        D = float(pose.distance_mm)
    else:
        D = max(K[0, 0] * 2 * extent_mm / (pose.fill * w), K[1, 1] * 2 * extent_mm / (pose.fill * h))
    az = math.radians(pose.tilt_azimuth_deg)
    tilt = math.radians(pose.tilt_deg)
    # Camera body axes in the plate frame: start aligned with the plate (looking along +z), tilt
    # about the in-plane axis perpendicular to the azimuth so the camera moves toward azimuth,
    # then roll about the optical axis.
    axis = np.array([-math.sin(az), math.cos(az), 0.0])
    body = rotation_about(axis, -tilt) @ rotation_about([0, 0, 1], math.radians(pose.roll_deg))
    R = body.T
    optical = body[:, 2]
    target = np.array([pose.target_mm[0], pose.target_mm[1], 0.0])
    C = target - D * optical
    t = -R @ C
    return View(K, dist, (int(w), int(h)), R, t)


class RayGrid:
    """Undistorted normalised coordinates (x/z, y/z) of every pixel, from a coarse grid.

    Node j sits at pixel x = (j - 0.5) * step - 0.5 (same for y): then an integer cv2.resize of
    the node array reproduces bilinear interpolation at every pixel centre exactly.
    """

    def __init__(self, view: View, step: int = _GRID_STEP):
        import cv2

        self.view = view
        self.step = s = int(step)
        w, h = view.image_size
        self.nx, self.ny = -(-w // s) + 2, -(-h // s) + 2
        xs = (np.arange(self.nx) - 0.5) * s - 0.5
        ys = (np.arange(self.ny) - 0.5) * s - 0.5
        gx, gy = np.meshgrid(xs, ys)
        pts = np.stack([gx.ravel(), gy.ravel()], -1).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-10)
        und = cv2.undistortPoints(pts, view.K, view.dist, criteria=crit).reshape(self.ny, self.nx, 2)
        self.nodes = und.astype(np.float32)
        # Where the distortion model folds over (far outside its calibrated range) the inversion
        # does not round-trip; flag those nodes so the renderer can fill them as off-plane.
        back = view.project(self._cam_to_plate_pts(und.reshape(-1, 2).astype(np.float64)))
        err = np.hypot(*(back - pts.reshape(-1, 2)).T).reshape(self.ny, self.nx)
        self.node_ok = (err < 0.01).astype(np.float32)

    def _cam_to_plate_pts(self, xy_norm) -> np.ndarray:
        """Points on the plate plane along the rays (for the round-trip check)."""
        X, Y, ok = self.intersect(xy_norm[:, 0], xy_norm[:, 1], 0.0)
        P = np.column_stack([X, Y, np.zeros_like(X)])
        # Rays that miss the plane: project a point in front of the camera instead.
        C = self.view.center_mm
        d = np.column_stack([xy_norm, np.ones(len(xy_norm))]) @ self.view.R
        P[~ok] = C + d[~ok]
        return P

    def H_plane_from_norm(self, z_mm: float) -> np.ndarray:
        """Homography: undistorted normalised image coordinates -> plate plane z = z_mm (mm)."""
        return np.linalg.inv(self.view.H_img_from_plane(z_mm)) @ self.view.K

    def plane_points(self, xn, yn, z_mm: float):
        """float32 (X, Y) on the plane z = z_mm for normalised coordinates (any shape, float32)."""
        import cv2

        xy = np.stack([xn, yn], -1).astype(np.float32).reshape(1, -1, 2)
        XY = cv2.perspectiveTransform(xy, self.H_plane_from_norm(z_mm)).reshape(np.shape(xn) + (2,))
        return XY[..., 0], XY[..., 1]

    def intersect(self, xn, yn, z_mm: float):
        """Ray (xn, yn, 1) in the camera -> plate point (X, Y) mm on the plane z = z_mm."""
        R, C = self.view.R, self.view.center_mm
        dx = R[0, 0] * xn + R[1, 0] * yn + R[2, 0]
        dy = R[0, 1] * xn + R[1, 1] * yn + R[2, 1]
        dz = R[0, 2] * xn + R[1, 2] * yn + R[2, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (z_mm - C[2]) / dz
        ok = np.isfinite(s) & (s > 0)
        s = np.where(ok, s, 0.0)
        return C[0] + s * dx, C[1] + s * dy, ok

    def full(self, x0: int = 0, y0: int = 0, w: int | None = None, h: int | None = None):
        """(xn, yn, ok) float32 arrays for the pixel block [y0:y0+h, x0:x0+w]."""
        big = self._upsampled(np.dstack([self.nodes, self.node_ok]), x0, y0, w, h)
        return big[..., 0], big[..., 1], big[..., 2] > 0.999

    def _upsampled(self, nodes, x0=0, y0=0, w=None, h=None, scale: int = 1):
        """Bilinear interpolation of a node array at the pixel centres of a block.

        The block [y0:y0+h, x0:x0+w] is in pixels of the image reduced ``scale`` times (the
        reduced pixel u covers full pixels scale*u .. scale*u + scale - 1); node j sits at
        reduced pixel (j - 0.5) * step/scale - 0.5, so an integer resize is exact there too.
        """
        import cv2

        W, H = self.view.image_size
        if self.step % scale:
            raise ValueError(f"scale: {scale} does not divide the grid step {self.step}")
        s = self.step // scale
        W, H = -(-W // scale), -(-H // scale)
        w = W - x0 if w is None else w
        h = H - y0 if h is None else h
        # Only the rows/columns of nodes that the block needs, then an exact integer resize.
        j0, j1 = (x0 + s) // s - 1, -(-(x0 + w + s) // s) + 1
        i0, i1 = (y0 + s) // s - 1, -(-(y0 + h + s) // s) + 1
        j0, i0 = max(j0, 0), max(i0, 0)
        j1, i1 = min(j1, self.nx), min(i1, self.ny)
        sub = np.ascontiguousarray(nodes[i0:i1, j0:j1])
        if s == 1:
            big = sub
        else:
            big = cv2.resize(sub, ((j1 - j0) * s, (i1 - i0) * s), interpolation=cv2.INTER_LINEAR)
        # Border rows of a sub-block would be clamped by resize: the block must sit inside.
        oy, ox = s + y0 - i0 * s, s + x0 - j0 * s
        return big[oy:oy + h, ox:ox + w]

    def _good(self, z_mm: float) -> np.ndarray:
        """Per node: the ray hits the plane z in front of the camera and undistortion converged."""
        nodes = self.nodes.astype(np.float64)
        _, _, hit = self.intersect(nodes[..., 0], nodes[..., 1], z_mm)
        return (hit & (self.node_ok > 0.5)).astype(np.float32)

    def maps(self, z_mm: float = 0.0, scale: int = 1, box=None):
        """Plate coordinates (X, Y, valid) on the plane z = z_mm at the pixel centres of the image
        reduced ``scale`` times (1, 2, 4, 8), over a block box = (x0, y0, x1, y1) of it
        (default: all of it, ceil(W / scale) x ceil(H / scale)). float32, bool.
        """
        import cv2

        W, H = self.view.image_size
        x0, y0, x1, y1 = box if box is not None else (0, 0, -(-W // scale), -(-H // scale))
        big = self._upsampled(self.nodes, x0, y0, x1 - x0, y1 - y0, scale)
        XY = cv2.perspectiveTransform(np.ascontiguousarray(big).reshape(1, -1, 2),
                                      self.H_plane_from_norm(z_mm)).reshape(big.shape)
        valid = self._upsampled(self._good(z_mm), x0, y0, x1 - x0, y1 - y0, scale) > 0.999
        return XY[..., 0], XY[..., 1], valid

    def plane_maps(self, z_mm: float = 0.0):
        """Per-pixel plate coordinates on the plane z = z_mm: (X, Y, valid), float32.

        valid: the ray hits the plane in front of the camera and the undistortion converged.
        """
        return self.maps(z_mm, 1)

    def at(self, px, py):
        """(xn, yn, ok) at arbitrary pixel coordinates (float arrays of any shape, bilinear)."""
        s = self.step
        mx = (np.asarray(px, dtype=np.float32) + 0.5) / s + 0.5
        my = (np.asarray(py, dtype=np.float32) + 0.5) / s + 0.5
        out = remap_points(np.dstack([self.nodes, self.node_ok]), mx, my).reshape(mx.shape + (3,))
        return out[..., 0], out[..., 1], out[..., 2] > 0.999


def remap_points(img, mx, my, interp=None, border=None) -> np.ndarray:
    """cv2.remap at any number of points (any shape): returns (n, channels) float32.

    cv2.remap wants maps under 32767 rows and columns, so the points go through in rows of 2048.
    """
    import cv2

    mx = np.asarray(mx, np.float32).ravel()
    my = np.asarray(my, np.float32).ravel()
    n = mx.size
    cols = 2048
    rows = max(1, -(-n // cols))
    pad = rows * cols - n
    if pad:
        mx = np.concatenate([mx, np.zeros(pad, np.float32)])
        my = np.concatenate([my, np.zeros(pad, np.float32)])
    out = cv2.remap(img, mx.reshape(rows, cols), my.reshape(rows, cols),
                    cv2.INTER_LINEAR if interp is None else interp,
                    borderMode=cv2.BORDER_REPLICATE if border is None else border)
    return out.reshape(rows * cols, -1)[:n]
