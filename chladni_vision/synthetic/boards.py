"""Rendered calibration views of a ChArUco board seen by a known camera.

Ground truth for ``chladni calibrate``: the true camera (K, distortion) and
every board pose are returned with the images, so a test can measure how far
the recovered intrinsics are from the truth.

Rendering is exact up to supersampling: for every output pixel, S x S
sub-pixel samples are taken; each sample's pixel position is mapped to its
undistorted normalised ray (the inverse of OpenCV's distortion, solved with
``cv2.undistortPoints`` on a coarse grid and interpolated bilinearly in
float64), the ray is intersected with the board plane through the pose, and
the board texture is sampled there. The S x S samples are averaged (the same
as rendering at S x and downsampling with INTER_AREA): a plain
``warpPerspective`` aliases and biases corners by ~0.3 px. Optical blur,
shading and sensor noise are applied after. Everything is deterministic for
a seed.

Frames: board points in mm with OpenCV's CharucoBoard convention (origin at
the board's top-left outer corner, x right, y down, z into the board);
poses map board -> camera (``X_cam = R @ X_board + t``), as cv2.solvePnP.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..formats import Board, Camera

__all__ = ["BoardViews", "default_camera", "sample_board_poses", "render_board_view",
           "render_board_views", "project_board_corners", "board_texture"]


@dataclass
class BoardViews:
    """Rendered views with their ground truth."""

    images: list                      # grey uint8 (H, W) arrays
    camera: Camera                    # the true camera
    board: Board
    rvecs: np.ndarray                 # (N, 3) Rodrigues, board -> camera
    tvecs: np.ndarray                 # (N, 3) mm
    settings: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.images)

    def true_corners(self, i: int):
        """(ids, (M, 2) px) of the ChArUco corners of view ``i`` that fall inside the image."""
        return project_board_corners(self.board, self.camera, self.rvecs[i], self.tvecs[i])


def default_camera(image_size=(3000, 2000), f_px: float | None = None,
                   dist=(-0.12, 0.05, 0.0, 0.0, 0.0), principal_offset_px=(11.3, -7.6)) -> Camera:
    """A plausible test camera: square pixels, a principal point off the centre, radial distortion.

    ``f_px`` defaults to the image width (a ~53 deg horizontal field of view).
    With the default k1 = -0.12, k2 = 0.05 the image corners move by about
    3.7 % of their radius (~65 px at 3000 x 2000).
    """
    w, h = int(image_size[0]), int(image_size[1])
    f = float(w if f_px is None else f_px)
    cx = (w - 1) / 2 + principal_offset_px[0] * w / 3000
    cy = (h - 1) / 2 + principal_offset_px[1] * w / 3000
    K = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
    return Camera((w, h), K, np.asarray(dist, dtype=float), None, {"synthetic": True})


def _rotation(axis, angle_rad) -> np.ndarray:
    import cv2

    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    return cv2.Rodrigues(axis * angle_rad)[0]


def _undistort_px(camera: Camera, pts_px: np.ndarray) -> np.ndarray:
    """(N, 2) pixels -> (N, 2) undistorted normalised coordinates (converged iteration)."""
    import cv2

    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    out = cv2.undistortPoints(np.ascontiguousarray(pts_px, dtype=np.float64).reshape(-1, 1, 2),
                              camera.K, camera.dist, criteria=crit)
    return out.reshape(-1, 2)


def _reaches(px, aim, w, h, zone=0.16, inset=0.08) -> bool:
    """For an aim at an image corner, some board corner must land in that image corner's zone.

    Corners within ``inset`` of the border are not counted: their markers are
    cut by the frame, so the detector cannot identify them.
    """
    if abs(aim[0]) < 1 or abs(aim[1]) < 1:
        return True
    d = inset * w
    px = px[(px[:, 0] > d) & (px[:, 1] > d) & (px[:, 0] < w - 1 - d) & (px[:, 1] < h - 1 - d)]
    zx = px[:, 0] > (1 - zone) * w if aim[0] > 0 else px[:, 0] < zone * w
    zy = px[:, 1] > (1 - zone) * h if aim[1] > 0 else px[:, 1] < zone * h
    return bool(np.any(zx & zy))


def project_board_corners(board: Board, camera: Camera, rvec, tvec, margin_px: float = 0.0):
    """True pixel positions of the board's ChArUco corners in one view.

    Returns (ids (M,), px (M, 2)) for corners in front of the camera and at
    least ``margin_px`` inside the image.
    """
    import cv2

    obj = np.asarray(board.cv_board().getChessboardCorners(), dtype=np.float64).reshape(-1, 3)
    R = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64))[0]
    z = (obj @ R.T + np.asarray(tvec, dtype=float).ravel())[:, 2]
    px, _ = cv2.projectPoints(obj, np.asarray(rvec, dtype=np.float64), np.asarray(tvec, dtype=np.float64),
                              camera.K, camera.dist)
    px = px.reshape(-1, 2)
    w, h = camera.image_size
    ok = ((z > 0) & (px[:, 0] >= margin_px) & (px[:, 1] >= margin_px)
          & (px[:, 0] <= w - 1 - margin_px) & (px[:, 1] <= h - 1 - margin_px))
    return np.flatnonzero(ok), px[ok]


def sample_board_poses(board: Board, camera: Camera, n_views: int, rng, *, max_tilt_deg: float = 50.0,
                       fill=(0.45, 0.75), min_visible: float = 0.5, max_tries: int = 200):
    """Board poses that spread the board over the whole frame.

    The board centre is aimed at stratified positions over the image (a
    shuffled grid that includes the corners), the board fills ``fill`` of the
    image diagonal, tilts by 10..``max_tilt_deg`` degrees about a random
    in-plane axis and turns in-plane by up to 45 deg. A pose is kept when at
    least ``min_visible`` of the corners land inside the image. Returns
    (rvecs (N, 3), tvecs (N, 3)).
    """
    import cv2

    if n_views < 1:
        raise ValueError("n_views must be at least 1")
    w, h = camera.image_size
    sq = board.square_mm
    bw, bh = board.squares_x * sq, board.squares_y * sq
    centre = np.array([bw / 2, bh / 2, 0.0])
    diag_mm, diag_px = np.hypot(bw, bh), np.hypot(w, h)
    f = 0.5 * (camera.fx + camera.fy)
    # Stratified aim points: a grid of about n_views cells (corners included), shuffled.
    nx = max(1, int(round(np.sqrt(n_views * w / h))))
    ny = max(1, int(np.ceil(n_views / nx)))
    gx, gy = np.meshgrid(np.linspace(-1, 1, nx) if nx > 1 else [0.0],
                         np.linspace(-1, 1, ny) if ny > 1 else [0.0])
    aims = np.column_stack([gx.ravel(), gy.ravel()])
    aims = aims[rng.permutation(len(aims))][:n_views]
    n_all = board.n_corners
    rvecs, tvecs = [], []
    for aim in aims:
        for _ in range(max_tries):
            s = rng.uniform(*fill)
            jitter = rng.uniform(-0.08, 0.08, 2)
            a = np.clip((1.0 - 0.5 * s) * aim + jitter, -1, 1)  # corner aims let the board hang out
            u = np.array([(w - 1) / 2 * (1 + a[0]), (h - 1) / 2 * (1 + a[1])])
            ray = np.append(_undistort_px(camera, u[None])[0], 1.0)
            depth = f * diag_mm / (s * diag_px)
            tilt = np.deg2rad(rng.uniform(10.0, max_tilt_deg))
            phi = rng.uniform(0, 2 * np.pi)
            gamma = np.deg2rad(rng.uniform(-45.0, 45.0))
            R = _rotation([np.cos(phi), np.sin(phi), 0.0], tilt) @ _rotation([0, 0, 1], gamma)
            t = depth * ray - R @ centre
            rvec = cv2.Rodrigues(R)[0].ravel()
            ids, px = project_board_corners(board, camera, rvec, t, margin_px=10.0)
            if len(ids) >= min_visible * n_all and _reaches(px, aim, w, h):
                rvecs.append(rvec)
                tvecs.append(t)
                break
        else:
            raise RuntimeError("could not place the board: the camera's field of view is too small for it")
    return np.array(rvecs), np.array(tvecs)


def board_texture(board: Board, px_per_mm: float = 20.0, paper_mm: float | None = None):
    """The board image with a white paper margin.

    Returns (texture float32 in 0..1, px_per_mm_exact, margin_px): board point (X, Y) mm sits
    at texture pixel (X * px_per_mm_exact - 0.5 + margin_px, ...), OpenCV's
    pixel-centre convention. Squares are a whole number of texels, so the
    chessboard corners fall exactly on texel edges.
    """
    pps = max(8, int(round(board.square_mm * px_per_mm)))
    ppmm = pps / board.square_mm
    img = board.cv_board().generateImage((board.squares_x * pps, board.squares_y * pps), marginSize=0,
                                         borderBits=1)
    margin = int(round((board.square_mm * 0.6 if paper_mm is None else paper_mm) * ppmm))
    tex = np.pad(img, margin, constant_values=255).astype(np.float32) / 255.0
    return tex, ppmm, margin


def render_board_view(board: Board, camera: Camera, rvec, tvec, rng=None, *, supersample: int = 4,
                      blur_px: float = 0.8, noise_dn: float = 2.0, black_dn: float = 30.0,
                      white_dn: float = 215.0, background_dn: float = 90.0, shading: float = 0.15,
                      texture=None, strip_rows: int = 64) -> np.ndarray:
    """One grey uint8 view of the board at pose (rvec, tvec) through ``camera``.

    ``blur_px``: Gaussian optical blur sigma (px); ``noise_dn``: sensor noise
    sigma at mid-grey (8-bit levels, signal-dependent); ``shading``: relative
    illumination fall-off towards the image corners.
    """
    import cv2

    rng = np.random.default_rng(0) if rng is None else rng
    w, h = camera.image_size
    S = int(supersample)
    tex, ppmm, margin = texture if texture is not None else board_texture(board)
    texf = tex if tex.dtype == np.float32 else tex.astype(np.float32) / 255.0
    R = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64))[0]
    # Ray (xn, yn, 1) ~ [r1 r2 t] (X, Y, 1): the inverse gives the board point of each ray.
    H_board_from_ray = np.linalg.inv(np.column_stack([R[:, 0], R[:, 1], np.asarray(tvec, float).ravel()]))
    # Board point of every pixel on a coarse grid (step g px): the inverse distortion, then the
    # plane. Both are smooth, so separable bilinear interpolation in float64 to the sub-pixel
    # samples is exact to ~1e-6 mm (cv2.remap would quantise positions to 1/32 of a cell).
    g = 4.0
    gxs = np.arange(-2 * g, w + 2 * g, g)
    gys = np.arange(-2 * g, h + 2 * g, g)
    GX, GY = np.meshgrid(gxs, gys)
    nrm = _undistort_px(camera, np.column_stack([GX.ravel(), GY.ravel()]))
    q = H_board_from_ray @ np.vstack([nrm.T, np.ones(len(nrm))])
    behind = q[2] <= 1e-9
    q[2, behind] = 1.0
    U = (q[0] / q[2] * ppmm - 0.5 + margin).reshape(len(gys), len(gxs))
    V = (q[1] / q[2] * ppmm - 0.5 + margin).reshape(len(gys), len(gxs))
    U.ravel()[behind] = V.ravel()[behind] = -1e7
    sub = (np.arange(S) + 0.5) / S - 0.5

    def weights(pos, grid0):
        f = (pos - grid0) / g
        i0 = np.floor(f).astype(np.intp)
        return i0, (f - i0)

    # float32 is ample here (texel ulp < 1e-3 for textures below 16k texels) and halves the traffic.
    ix, wx = weights((np.arange(w)[:, None] + sub[None, :]).ravel(), gxs[0])
    wx = wx.astype(np.float32)
    U, V = U.astype(np.float32), V.astype(np.float32)
    Ux = U[:, ix] * (1 - wx) + U[:, ix + 1] * wx          # (coarse rows, W*S)
    Vx = V[:, ix] * (1 - wx) + V[:, ix + 1] * wx
    dUx, dVx = np.diff(Ux, axis=0), np.diff(Vx, axis=0)
    del U, V
    # Outside the paper: a darker background (in the 0..1 texture scale).
    bg = float(np.clip((background_dn - black_dn) / (white_dn - black_dn), 0, 1))
    out = np.empty((h, w), np.float32)
    for r0 in range(0, h, strip_rows):
        r1 = min(h, r0 + strip_rows)
        iy, wy = weights((np.arange(r0, r1)[:, None] + sub[None, :]).ravel(), gys[0])
        wy = wy.astype(np.float32)[:, None]
        mu = dUx[iy]
        mu *= wy
        mu += Ux[iy]
        mv = dVx[iy]
        mv *= wy
        mv += Vx[iy]
        samp = cv2.remap(texf, mu, mv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=bg)
        out[r0:r1] = cv2.resize(samp, (w, r1 - r0), interpolation=cv2.INTER_AREA)
    # Photometry: shading, levels, blur, signal-dependent noise, 8-bit quantisation.
    yy = ((np.arange(h, dtype=np.float32) - camera.cy) ** 2)[:, None]
    xx = ((np.arange(w, dtype=np.float32) - camera.cx) ** 2)[None, :]
    rr2 = (yy + xx) / np.float32(0.25 * (w * w + h * h))
    gain = 1.0 - shading * rr2
    img = (black_dn + (white_dn - black_dn) * out) * gain
    if blur_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_px)
    if noise_dn > 0:
        sigma = noise_dn * np.sqrt(np.maximum(img, 1.0) / 128.0)
        img = img + sigma * rng.standard_normal(img.shape, dtype=np.float32)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def render_board_views(board: Board | None = None, camera: Camera | None = None, n_views: int = 15,
                       seed: int = 0, *, max_tilt_deg: float = 50.0, supersample: int = 4,
                       blur_px: float = 0.8, noise_dn: float = 2.0, fill=(0.45, 0.75),
                       px_per_mm: float | None = None) -> BoardViews:
    """Render ``n_views`` views of ``board`` (default 9 x 6, 30/22 mm) through ``camera``.

    Deterministic for ``seed``. ``px_per_mm`` of the board texture defaults
    to about twice the finest image sampling of the board, so texels stay
    below half an output pixel.
    """
    board = Board() if board is None else board
    camera = default_camera() if camera is None else camera
    rng = np.random.default_rng(seed)
    rvecs, tvecs = sample_board_poses(board, camera, n_views, rng, max_tilt_deg=max_tilt_deg, fill=fill)
    if px_per_mm is None:
        nearest = float(np.min(tvecs[:, 2])) * np.cos(np.deg2rad(max_tilt_deg))
        px_per_mm = float(np.clip(2.0 * camera.fx / max(nearest, 1.0), 4.0, 24.0))
    tex = board_texture(board, px_per_mm)
    images = [render_board_view(board, camera, rvecs[i], tvecs[i], rng, supersample=supersample,
                                blur_px=blur_px, noise_dn=noise_dn, texture=tex) for i in range(n_views)]
    settings = {"seed": seed, "max_tilt_deg": max_tilt_deg, "supersample": supersample, "blur_px": blur_px,
                "noise_dn": noise_dn, "texture_px_per_mm": tex[1]}
    return BoardViews(images, camera, board, rvecs, tvecs, settings)
