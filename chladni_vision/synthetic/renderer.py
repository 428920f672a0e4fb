"""render(scene, seed) -> Rendered (photo, raw, truth); write(rendered, out_dir, stem, fmt)."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import _atomic, formats, physics
from . import photometry as ph
from . import sand as sandmod
from . import textures as tx
from .camera import RayGrid, View, make_view, remap_points

TRUTH_VERSION = 1
FORMATS = ("jpg", "png", "tiff", "dng")
_SS_TAG = 4  # supersampling of tags and boards


@dataclass(eq=False)
class Rendered:
    """A rendered photo.

    image: uint8 BGR after the ISP, before JPEG; jpeg: the JPEG bytes at the scene's quality
    (what write(fmt="jpg") stores); raw: uint16 RGGB mosaic (what a DNG stores; black level
    ph.BLACK_LEVEL, white ph.WHITE_LEVEL); linear: float32 BGR linear white-balanced
    (a 16-bit TIFF stores it); truth: the truth dict; scene, seed, rig, camera.
    """

    image: np.ndarray
    jpeg: bytes
    raw: np.ndarray
    wb_bgr: np.ndarray
    neutral_rgb: np.ndarray
    truth: dict
    scene: object
    seed: int
    rig: formats.Rig
    camera: formats.Camera
    timings_s: dict = field(default_factory=dict)

    def linear(self) -> np.ndarray:
        """Linear white-balanced BGR float32 (1.0 = sensor white), demosaiced from the raw."""
        return ph.linear_image(self.raw, self.wb_bgr)

    def decoded(self, fmt: str = "jpg") -> np.ndarray:
        """The photo as an analysis would read it from the written file (JPEG decoded, or PNG)."""
        import cv2

        if fmt in ("jpg", "jpeg"):
            return cv2.imdecode(np.frombuffer(self.jpeg, np.uint8), cv2.IMREAD_COLOR)
        return self.image


def _clock():
    import time

    return time.perf_counter()


def render(scene, seed: int = 0) -> Rendered:
    """Render a scene; identical (scene, seed) give identical bytes."""
    t0 = _clock()
    times = {}
    seeds = np.random.SeedSequence(int(seed)).spawn(8)
    r_bg, r_plate, r_sand, r_splat, r_light, r_noise, r_isp, r_misc = (np.random.default_rng(s) for s in seeds)
    cam = scene.camera
    w, h = cam.image_size
    a = scene.radius_mm
    ext = tx.rig_half_extent_mm(scene)
    view = make_view(cam, scene.pose, ext)
    grid = RayGrid(view)
    times["geometry"] = _clock() - t0

    # ------------------------------------------------------------- albedo
    J0 = view.jacobian(np.zeros((1, 2)))[0]
    ppm_img = math.sqrt(abs(np.linalg.det(J0)))  # image px per plate mm at the centre
    # The table and everything on it is sampled at half resolution and upsampled: its texture
    # holds fewer texels than the image has pixels, and the measured edges (rim, tags, sand)
    # are all drawn at full resolution afterwards.
    X2, Y2, valid2 = grid.maps(0.0, 2)
    all_valid = bool(valid2.all())
    lim = 4.0 * ext
    vs = valid2[::4, ::4]
    if vs.any():
        xs, ys = X2[::4, ::4][vs], Y2[::4, ::4][vs]
        bounds = (max(float(xs.min()), -lim) - 20, max(float(ys.min()), -lim) - 20,
                  min(float(xs.max()), lim) + 20, min(float(ys.max()), lim) + 20)
    else:
        bounds = (-ext, -ext, ext, ext)
    span = max(bounds[2] - bounds[0], bounds[3] - bounds[1])
    # Texels no finer than the half-resolution pixels, and at most ~1.2 M of them.
    ppm_bg = min(0.5 * ppm_img, 2048.0 / span,
                 math.sqrt(1.2e6 / max((bounds[2] - bounds[0]) * (bounds[3] - bounds[1]), 1.0)))
    bg = tx.background_texture(scene, r_bg, bounds, ppm_bg)
    # Mipmapped (trilinear) where one pixel covers several texels: the far, foreshortened table
    # would otherwise alias fine wood grain and mat grids into moire fans.
    w2, h2 = X2.shape[1], X2.shape[0]
    lod = np.log2(np.maximum(_footprint(grid, 0.0, (0, 0, w2, h2), longest=True, scale=2) * ppm_bg, 1e-6))
    alb2 = tx.MipMap(bg).sample(X2, Y2, lod)
    del lod
    if not all_valid:
        alb2[~valid2] = np.float32([0.2, 0.2, 0.2])  # beyond the horizon: a grey wall
    del X2, Y2, valid2, bg
    alb = _upsample(alb2, 2, (w, h))
    del alb2
    times["background"] = _clock() - t0

    # ------------------------------------------------------------- sand (plate frame)
    grains = sandmod.sample_grains(scene, r_sand)
    # The plate: only inside the image box of its rim.
    rw = tx.ring_width_mm(scene)
    pb = _image_box(view, _outline_mm(scene, 1.02 + rw / a), (w, h), pad=4)
    cov_plate = None
    if pb is not None:
        x0, y0, x1, y1 = pb
        sl = (slice(y0, y1), slice(x0, x1))
        Xb, Yb, vb = grid.maps(0.0, 1, box=pb)
        # Footprint (mm per px) sets the rim's antialiasing width: a box filter across the edge.
        mmpp = _footprint(grid, 0.0, pb)
        if rw > 0:
            tx.draw_ring(alb[sl], Xb, Yb, mmpp, scene, r_misc)
        # Texels about as fine as the pixels; smooth surfaces (paint, rubber, coated heads)
        # hold no detail finer than ~2 px, so their texture is coarser (the sensor adds grain).
        kind = tx.PLATE_ALBEDO[scene.plate_look][2]
        fine = kind in ("brushed", "wood") or scene.look.wear > 0
        plate = tx.plate_texture(scene, r_plate, min((1.0 if fine else 0.6) * ppm_img, 2048 / (2.1 * a)))
        P = plate.sample(Xb, Yb)
        del plate
        if scene.is_square:
            sdf = a - np.maximum(np.abs(Xb), np.abs(Yb))
        else:
            sdf = a - np.sqrt(Xb * Xb + Yb * Yb)
        cb = np.clip(sdf / mmpp + 0.5, 0.0, 1.0)
        del sdf
        if not all_valid:
            cb[~vb] = 0
        cov_plate = cb
        blk = alb[sl]
        blk += cb[..., None] * (P - blk)
        del P
        if grains.band is not None:
            _draw_band(blk, Xb, Yb, cb, grains, scene)
        if sandmod.has_bolt(scene):
            _draw_bolt(blk, Xb, Yb, mmpp, sandmod._bolt_radius_mm(scene), r_misc)
        del Xb, Yb, vb, mmpp
    times["surfaces"] = _clock() - t0

    tags_truth = _draw_markers(alb, scene, view, grid)
    times["markers"] = _clock() - t0

    # ------------------------------------------------------------- sand (image)
    la = math.radians(scene.degrade.light_angle_deg)
    ldir = _light_dir_image(view, la)
    light_plate = scene.plate_look in tx.LIGHT_PLATES
    hard = float(scene.degrade.hard_light)
    box, cov, colw, shd = sandmod.splat(view, grains, (h, w), r_splat, light_dir=ldir,
                                        shadow=(0.35 if light_plate else 0.1) + 0.45 * hard,
                                        shadow_len=0.8 + 2.5 * hard, shading=0.35 + 0.5 * hard)
    sand_box, sand_alpha = None, None
    if cov.size:
        bx0, by0, bx1, by1 = box
        sand_box = box
        blk = alb[by0:by1, bx0:bx1]
        sand_alpha = np.minimum(cov, 1.0)
        # Only the touched pixels (grains are sparse on most plates).
        ys, xs = np.nonzero((cov > 1e-5) | (shd > 1e-5))
        px = blk[ys, xs]
        c = cov[ys, xs]
        px *= (1.0 - np.minimum(shd[ys, xs], 0.6))[:, None]
        px += sand_alpha[ys, xs, None] * (colw[ys, xs] / np.maximum(c, 1e-6)[:, None] - px)
        blk[ys, xs] = px
        del colw, shd, cov, px, c, ys, xs
    times["sand"] = _clock() - t0

    # ------------------------------------------------------------- light
    deg = scene.degrade
    light = ph.illuminant(r_light)
    # Irradiance, vignetting and glare are smooth: computed at 1/4 resolution and upsampled.
    X4, Y4, _ = grid.maps(0.0, 4)
    irr = _irradiance(scene, X4, Y4, ext, r_light)
    if deg.vignetting > 0:
        irr *= ph.vignette(irr.shape, deg.vignetting, scale=4.0, full_size=(w, h))
    irr = _upsample(irr, 4, (w, h))
    spec = _specular(scene, X4, Y4, r_light)
    del X4, Y4
    if spec is not None and cov_plate is not None:
        # Added to the albedo as spec / irradiance, so that (albedo * irradiance) gets exactly
        # the highlight, before the lens blurs both.
        x0, y0, x1, y1 = pb
        sp = _upsample(spec, 4, (w, h))[y0:y1, x0:x1] * cov_plate
        if sand_box is not None:
            _mul_overlap(sp, pb, 1.0 - 0.8 * sand_alpha, sand_box)
        sp /= irr[y0:y1, x0:x1]
        alb[y0:y1, x0:x1] += sp[..., None]
        del sp
    del spec, cov_plate, sand_alpha
    times["light"] = _clock() - t0
    # The PSF acts on albedo (at the Bayer sites only); the irradiance is smooth on its scale,
    # so it multiplies after.
    raw, neutral = ph.sensor(alb, deg, r_noise, light, irradiance=irr, psf=True)
    del alb, irr
    wb = ph.white_balance(neutral, deg, r_isp)
    image = ph.isp(raw, wb, deg)
    jpeg = ph.encode_jpeg(image, deg.jpeg_quality)
    times["sensor"] = _clock() - t0
    rig = scene.rig if scene.rig is not None else formats.Rig(
        formats.Plate("square" if scene.is_square else "circle", None if scene.is_square else a,
                      (0.0, 0.0), 2 * a if scene.is_square else None, 2 * a if scene.is_square else None))
    truth = make_truth(scene, seed, view, tags_truth, grains, ppm_img)
    times["total"] = _clock() - t0
    return Rendered(image, jpeg, raw, wb, neutral, truth, scene, int(seed), rig, cam, times)


def _draw_band(blk, X, Y, cb, grains, scene):
    """Continuous sand (Grains.band) over the plate block, shaded toward the light (in place)."""
    import cv2

    from .scene import SAND_COLOURS

    band = grains.band
    G = band.shape[0]
    L = grains.band_extent_mm
    la = math.radians(scene.degrade.light_angle_deg)
    # Relief: the band's slope toward the light brightens it, away from it darkens (a low
    # lamp makes this strong).
    gy, gx = np.gradient(band)
    e = gx * math.cos(la) + gy * math.sin(la)
    shade = np.clip(1.0 + (0.3 + 1.5 * float(scene.degrade.hard_light)) * e * 4.0, 0.5, 1.5)
    tex = np.dstack([band, shade.astype(np.float32)])
    k = G / (2.0 * L)
    mx = ((X + L) * k - 0.5).astype(np.float32)
    my = ((Y + L) * k - 0.5).astype(np.float32)
    s = cv2.remap(tex, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 1))
    cov = s[..., 0] * cb
    ys, xs = np.nonzero(cov > 1e-4)
    if not len(ys):
        return
    col = np.asarray(SAND_COLOURS[scene.sand.colour], np.float32)
    px = blk[ys, xs]
    c = cov[ys, xs, None]
    px += c * (col[None] * s[ys, xs, 1:2] * (0.9 + 0.2 * c) - px)
    blk[ys, xs] = px


def _mul_overlap(dst, dst_box, src, src_box):
    """dst *= src where the two pixel boxes (x0, y0, x1, y1) overlap (in place)."""
    x0, y0 = max(dst_box[0], src_box[0]), max(dst_box[1], src_box[1])
    x1, y1 = min(dst_box[2], src_box[2]), min(dst_box[3], src_box[3])
    if x1 > x0 and y1 > y0:
        dst[y0 - dst_box[1]:y1 - dst_box[1], x0 - dst_box[0]:x1 - dst_box[0]] *= \
            src[y0 - src_box[1]:y1 - src_box[1], x0 - src_box[0]:x1 - src_box[0]]


def _upsample(f, scale: int, size):
    """A field at the pixel centres of the image reduced ``scale`` times -> full size (bilinear)."""
    import cv2

    w, h = size
    big = cv2.resize(f, (f.shape[1] * scale, f.shape[0] * scale), interpolation=cv2.INTER_LINEAR)
    if big.shape[0] < h or big.shape[1] < w:
        big = cv2.copyMakeBorder(big, 0, max(0, h - big.shape[0]), 0, max(0, w - big.shape[1]),
                                 cv2.BORDER_REPLICATE)
    return big[:h, :w]


def _outline_mm(scene, scale=1.0) -> np.ndarray:
    a = scene.radius_mm * scale
    if scene.is_square:
        s = np.linspace(-a, a, 33)
        return np.concatenate([np.column_stack([s, -a + 0 * s]), np.column_stack([a + 0 * s, s]),
                               np.column_stack([-s, a + 0 * s]), np.column_stack([-a + 0 * s, -s])])
    th = np.linspace(0, 2 * np.pi, 181)
    return np.column_stack([a * np.cos(th), a * np.sin(th)])


def _image_box(view, pts_mm, size, pad=2, z_mm=0.0):
    """Pixel box (x0, y0, x1, y1) holding the images of points, clipped; None if empty."""
    w, h = size
    if np.any(view.depth(pts_mm, z_mm) <= 0):
        return 0, 0, w, h
    p = view.project(pts_mm, z_mm)
    x0, y0 = int(max(0, math.floor(p[:, 0].min()) - pad)), int(max(0, math.floor(p[:, 1].min()) - pad))
    x1, y1 = int(min(w, math.ceil(p[:, 0].max()) + pad + 1)), int(min(h, math.ceil(p[:, 1].max()) + pad + 1))
    if x1 <= x0 or y1 <= y0:
        return None
    return x0, y0, x1, y1


def _footprint(grid: RayGrid, z_mm: float, box, longest: bool = False, scale: int = 1) -> np.ndarray:
    """mm per px over a pixel box, from the coarse grid: the geometric mean of the pixel's
    footprint axes (sqrt |det J|; the rim's antialiasing width), or its longest axis (mipmap).
    With ``scale``, box and pixels are those of the image reduced ``scale`` times.
    """
    nodes = grid.nodes.astype(np.float64)
    Xc, Yc, ok = grid.intersect(nodes[..., 0], nodes[..., 1], z_mm)
    s = grid.step
    dXx, dXy = np.gradient(Xc, s, axis=1), np.gradient(Xc, s, axis=0)
    dYx, dYy = np.gradient(Yc, s, axis=1), np.gradient(Yc, s, axis=0)
    det = np.abs(dXx * dYy - dXy * dYx)
    if longest:
        ss = dXx ** 2 + dXy ** 2 + dYx ** 2 + dYy ** 2
        f = np.sqrt(0.5 * (ss + np.sqrt(np.maximum(ss * ss - 4 * det * det, 0.0))))
    else:
        f = np.sqrt(det)
    good = ok & np.isfinite(f)
    f = np.where(good, f, f[good].max() if good.any() else 1.0).astype(np.float32)
    x0, y0, x1, y1 = box
    return np.maximum(grid._upsampled(f * np.float32(scale), x0, y0, x1 - x0, y1 - y0, scale), 1e-4)


def _draw_bolt(alb, X, Y, mmpp, rb, rng):
    """A centre bolt: washer, hex head, a bright highlight (albedo-level shading)."""
    r = np.hypot(X, Y)
    near = r < 1.8 * rb
    if not near.any():
        return
    ys, xs = np.nonzero(near)
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    Xs, Ys, Ms = X[y0:y1, x0:x1], Y[y0:y1, x0:x1], mmpp[y0:y1, x0:x1]
    rr = np.hypot(Xs, Ys)
    th = np.arctan2(Ys, Xs)
    washer = np.clip((1.5 * rb - rr) / Ms + 0.5, 0, 1)
    hex_r = rb * np.cos(np.pi / 6) / np.cos(((th + rng.uniform(0, np.pi)) % (np.pi / 3)) - np.pi / 6)
    head = np.clip((hex_r - rr) / Ms + 0.5, 0, 1)
    metal = np.float32([0.45, 0.45, 0.47])
    sheen = (0.6 + 0.6 * np.exp(-((Xs + 0.3 * rb) ** 2 + (Ys + 0.3 * rb) ** 2) / (0.3 * rb) ** 2))
    block = alb[y0:y1, x0:x1]
    block += washer[..., None] * (metal * 0.7 * (0.8 + 0.2 * np.cos(th))[..., None] - block)
    block += head[..., None] * (metal * sheen[..., None] - block)


def _light_dir_image(view: View, la: float):
    """Image-space unit vector pointing toward the light (for grain shading)."""
    p = view.project(np.array([[0.0, 0.0], [10 * math.cos(la), 10 * math.sin(la)]]))
    d = p[1] - p[0]
    n = np.hypot(*d)
    return (float(d[0] / n), float(d[1] / n)) if n > 0 else (0.0, -1.0)


def _irradiance(scene, X, Y, ext, rng) -> np.ndarray:
    """Uneven light: a linear gradient toward the lamp and a broad soft spot (plate frame)."""
    d = scene.degrade
    la = math.radians(d.light_angle_deg)
    g = d.light_gradient
    irr = 1.0 + g * (X * math.cos(la) + Y * math.sin(la)) / (2 * ext)
    sx, sy = rng.normal(0, 0.3 * ext, 2)
    irr *= 1.0 + 0.5 * g * np.exp(-((X - sx) ** 2 + (Y - sy) ** 2) / (1.5 * ext) ** 2)
    return np.clip(irr, 0.15, None).astype(np.float32)


def _specular(scene, X, Y, rng):
    """Glare on a glossy plate: a broad highlight and tube-light streaks (linear units, unmasked)."""
    d = scene.degrade
    _, gloss, kind = tx.PLATE_ALBEDO[scene.plate_look]
    if d.glare <= 0 and d.streaks <= 0:
        return None
    a = scene.radius_mm
    spec = np.zeros(X.shape, np.float32)
    if d.glare > 0:
        cx, cy = rng.uniform(-0.6, 0.6, 2) * a
        sig = rng.uniform(0.15, 0.45) * a
        el = rng.uniform(1.0, 2.5) if kind == "brushed" else 1.0
        t = rng.uniform(0, np.pi)
        u = (X - cx) * math.cos(t) + (Y - cy) * math.sin(t)
        v = -(X - cx) * math.sin(t) + (Y - cy) * math.cos(t)
        spec += (d.glare * gloss) * np.exp(-0.5 * ((u / (sig * el)) ** 2 + (v / sig) ** 2))
    for _ in range(int(d.streaks)):
        t = rng.uniform(0, np.pi)
        off = rng.uniform(-0.7, 0.7) * a
        wid = rng.uniform(0.01, 0.04) * a
        dist = X * math.cos(t) + Y * math.sin(t) - off
        spec += (0.5 * max(d.glare, 0.3) * gloss) * np.exp(-0.5 * (dist / wid) ** 2)
    return spec.astype(np.float32)


def _draw_markers(alb, scene, view: View, grid: RayGrid) -> dict:
    """Tags (and a ChArUco board) by local 4x supersampling; returns their truth corners."""
    out = {"tags": {}, "board": None}
    rig = scene.rig
    if rig is None:
        return out
    w, h = view.image_size
    jobs = []
    if rig.markers is not None:
        mk = rig.markers
        dic = formats.aruco_dictionary(mk.dictionary)
        z = -float(mk.height_mm)
        n_cells = dic.markerSize + 2
        cell_mm = mk.size_mm / n_cells
        cell_px = _px_per_mm(view, np.zeros(2), z) * cell_mm
        ppc = int(np.clip(math.ceil(1.5 * cell_px), 8, 64))
        for tid, (cx, cy) in sorted(mk.tags.items()):
            img, side_cells, q = tx.tag_texture(dic, tid, px_per_cell=ppc)
            card = side_cells * cell_mm
            jobs.append((img, cx - card / 2, cy - card / 2, card, card, z))
            corners_mm = mk.tag_corners_mm(tid)
            px = view.project(corners_mm, z)
            inside = bool(np.all((px[:, 0] >= 0.5) & (px[:, 0] <= w - 1.5) & (px[:, 1] >= 0.5) &
                                 (px[:, 1] <= h - 1.5)) and np.all(view.depth(corners_mm, z) > 0))
            out["tags"][int(tid)] = {"corners_px": px.tolist(), "visible": inside}
    if rig.board is not None:
        b = rig.board
        ox, oy = rig.board_origin_mm or (0.0, 0.0)
        img, margin = tx.board_texture(b, px_per_square=int(np.clip(
            math.ceil(2 * _SS_TAG * _px_per_mm(view, np.array([ox, oy]), 0.0) * b.square_mm / 8) * 8, 32, 256)))
        x0, y0 = ox - b.square_mm * (1 + margin), oy - b.square_mm * (1 + margin)
        jobs.append((img, x0, y0, (b.squares_x + 2 * margin) * b.square_mm,
                     (b.squares_y + 2 * margin) * b.square_mm, 0.0))
        cb = b.cv_board()
        obj = np.asarray(cb.getChessboardCorners(), dtype=float).reshape(-1, 3)[:, :2]
        pts = obj - b.square_mm + np.array([ox, oy])
        px = view.project(pts, 0.0)
        ins = (px[:, 0] >= 0) & (px[:, 0] <= w - 1) & (px[:, 1] >= 0) & (px[:, 1] <= h - 1)
        out["board"] = {"corner_ids": list(range(len(pts))), "corners_mm": pts.tolist(),
                        "corners_px": px.tolist(), "visible": ins.tolist()}
    for img, x0, y0, wmm, hmm, z in jobs:
        _composite_planar(alb, img, x0, y0, wmm, hmm, z, view, grid)
    return out


def _px_per_mm(view: View, xy, z) -> float:
    J = view.jacobian(np.asarray(xy, float).reshape(1, 2), z)[0]
    return math.sqrt(abs(np.linalg.det(J)))


def _composite_planar(alb, tex, x0, y0, wmm, hmm, z, view: View, grid: RayGrid):
    """Paint a planar texture covering [x0, x0+wmm] x [y0, y0+hmm] on plane z into alb.

    Antialiased as a 4 x 4 supersampling would, but only the pixels whose footprint meets a
    texture edge (or the card's border) are supersampled: elsewhere one sample is exact.
    """
    import cv2

    h, w = alb.shape[:2]
    t = np.linspace(0, 1, 9)
    edge = np.concatenate([np.column_stack([x0 + t * wmm, np.full(9, y0)]),
                           np.column_stack([np.full(9, x0 + wmm), y0 + t * hmm]),
                           np.column_stack([x0 + t * wmm, np.full(9, y0 + hmm)]),
                           np.column_stack([np.full(9, x0), y0 + t * hmm])])
    if np.any(view.depth(edge, z) <= 0):
        return
    p = view.project(edge, z)
    bx0, by0 = int(max(0, math.floor(p[:, 0].min()) - 2)), int(max(0, math.floor(p[:, 1].min()) - 2))
    bx1, by1 = int(min(w, math.ceil(p[:, 0].max()) + 3)), int(min(h, math.ceil(p[:, 1].max()) + 3))
    if bx1 <= bx0 or by1 <= by0:
        return
    ss = _SS_TAG
    bw, bh = bx1 - bx0, by1 - by0
    th, tw = tex.shape[:2]
    kx, ky = tw / wmm, th / hmm

    def tex_coords(xn, yn):
        Xs, Ys = grid.plane_points(xn, yn, z)  # the block lies in front of the camera (checked above)
        return ((Xs - x0) * kx - 0.5).astype(np.float32), ((Ys - y0) * ky - 0.5).astype(np.float32)

    def card(mx, my, ok):
        # Alpha with an exact card edge: a texture pixel row of zeros outside (constant border)
        # would shift the edge by half a texel, so the card's coverage is computed directly.
        return ((mx >= -0.5) & (mx <= tw - 0.5) & (my >= -0.5) & (my <= th - 0.5) & ok).astype(np.float32)

    xn, yn, ok = grid.full(bx0, by0, bw, bh)
    mx, my = tex_coords(xn, yn)
    del xn, yn
    samp = cv2.remap(tex, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    inside = card(mx, my, ok)
    # Footprint of a pixel in texels (half-extent, plus the bilinear tap and a margin).
    gx = np.abs(np.diff(mx, axis=1)).max(initial=0) + np.abs(np.diff(mx, axis=0)).max(initial=0)
    gy = np.abs(np.diff(my, axis=1)).max(initial=0) + np.abs(np.diff(my, axis=0)).max(initial=0)
    reach = 0.5 * max(gx, gy) + 1.5
    g = tex if tex.ndim == 2 else tex.sum(axis=2)
    k3 = np.ones((3, 3), np.uint8)
    flat = (cv2.dilate(g, k3) - cv2.erode(g, k3)) <= 1e-6
    dist = cv2.distanceTransform(flat.astype(np.uint8), cv2.DIST_L2, 5)
    d_px = remap_points(dist, mx, my, cv2.INTER_NEAREST, cv2.BORDER_REPLICATE).reshape(bh, bw)
    d_card = np.minimum(np.minimum(mx + 0.5, tw - 0.5 - mx), np.minimum(my + 0.5, th - 0.5 - my))
    need = (d_px <= reach) | (np.abs(d_card) <= reach) | ~ok
    ys, xs = np.nonzero(need)
    if len(ys):
        o = (np.arange(ss, dtype=np.float32) + 0.5) / ss - 0.5
        ox, oy = np.meshgrid(o, o)
        PX = (bx0 + xs)[:, None].astype(np.float32) + ox.ravel()[None]
        PY = (by0 + ys)[:, None].astype(np.float32) + oy.ravel()[None]
        xn_s, yn_s, ok_s = grid.at(PX, PY)
        mxs, mys = tex_coords(xn_s, yn_s)
        ins = card(mxs, mys, ok_s).reshape(-1)
        sv = remap_points(tex, mxs, mys).reshape(len(ys), ss * ss, -1)
        ins = ins.reshape(len(ys), ss * ss, 1)
        samp[ys, xs] = (sv * ins).mean(axis=1).reshape(samp[ys, xs].shape)
        inside[ys, xs] = ins.mean(axis=(1, 2))
    blk = alb[by0:by1, bx0:bx1]
    a = inside[..., None]
    if samp.ndim == 2:
        samp = samp[..., None]
    blk *= (1.0 - a)
    blk += samp * a if not len(ys) else np.where(need[..., None], samp, samp * a)


# ----------------------------------------------------------------------------------- truth

def _mode_truth(scene) -> dict:
    if scene.is_square:
        rm = [m for m in physics.rect_modes(1.0, max_p=max(scene.m, 1), max_q=max(scene.n, 1))
              if (m.p, m.q) == (scene.m, scene.n)][0]
        return {"m": scene.m, "n": scene.n, "eigenvalue": rm.eigenvalue, "eigen_name": rm.eigen_name,
                "lines_x_over_lx": list(rm.lines_x_over_lx), "lines_y_over_ly": list(rm.lines_y_over_ly),
                "mix_deg": scene.mix_deg, "nodal_diameters": None, "nodal_circles": None,
                "circle_radii_over_a": [], "diameter_angles_deg": []}
    mode = physics.get_mode(scene.model, scene.m, scene.n, nu=scene.nu, hub_ratio=scene.hub_ratio)
    return {"m": scene.m, "n": scene.n, "eigenvalue": mode.eigenvalue, "eigen_name": mode.eigen_name,
            "nodal_diameters": scene.m, "nodal_circles": mode.nodal_circles,
            "circle_radii_over_a": list(mode.circle_radii_over_a),
            "diameter_angles_deg": physics.diameter_angles_deg(scene.m, scene.phi_deg).tolist(),
            "rim_is_nodal": scene.model in ("clamped-membrane", "clamped-plate", "simply-supported-plate")}


def make_truth(scene, seed, view: View, tags_truth, grains, ppm_img) -> dict:
    import cv2

    a = scene.radius_mm
    w, h = view.image_size
    centre = view.project(np.zeros((1, 2)))[0]
    th = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    rim_mm = np.column_stack([a * np.cos(th), a * np.sin(th)])
    if scene.is_square:
        s = np.linspace(-a, a, 181)
        rim_mm = np.concatenate([np.column_stack([s, -a + 0 * s]), np.column_stack([a + 0 * s, s]),
                                 np.column_stack([-s, a + 0 * s]), np.column_stack([-a + 0 * s, -s])])
    rim_px = view.project(rim_mm)
    radius_px = float(np.mean(np.hypot(*(rim_px - centre).T)))
    (ex, ey), (ea, eb), eang = cv2.fitEllipse(rim_px.astype(np.float32))
    rim_inside = bool(np.all((rim_px[:, 0] >= 0) & (rim_px[:, 0] <= w - 1) & (rim_px[:, 1] >= 0)
                             & (rim_px[:, 1] <= h - 1)))
    mt = _mode_truth(scene)
    sup = scene.superposition
    H0 = view.H_img_from_plane(0.0)
    zt = -float(scene.rig.markers.height_mm) if scene.rig is not None and scene.rig.markers else 0.0
    kinds = np.bincount(grains.kind.astype(np.int64), minlength=5) if len(grains) else np.zeros(5, int)
    expected = {
        "m": mt["m"], "n": mt["n"], "nodal_diameters": mt["nodal_diameters"],
        "nodal_circles": mt["nodal_circles"], "diameter_angles_deg": mt["diameter_angles_deg"],
        "circle_radii_over_a": mt["circle_radii_over_a"], "model": scene.model,
        "plate": {"shape": "square" if scene.is_square else "circle", "center_px": centre.tolist(),
                  "radius_px": radius_px, "radius_mm": a},
        "particles": scene.sand.particles,
    }
    return {
        "truth_version": TRUTH_VERSION,
        "generator": "chladni_vision.synthetic",
        "seed": int(seed),
        "expected": expected,
        **{k: v for k, v in expected.items()},
        "mode": mt,
        "superposition": None if sup is None else {
            "m": sup.m, "n": sup.n, "weight": sup.weight, "phi_deg": sup.phi_deg, "phase_deg": sup.phase_deg,
            "kind": "degenerate" if (sup.m, sup.n) == (scene.m, scene.n) else "neighbour"},
        "single_mode": sup is None,
        "rim": {"ellipse_center_px": [ex, ey], "ellipse_axes_px": [ea, eb], "ellipse_angle_deg": eang,
                "fully_visible": rim_inside},
        "camera_pose": {"R_cam_from_plate": view.R.tolist(), "rvec": view.rvec.tolist(),
                        "t_cam_from_plate_mm": view.t.tolist(), "camera_center_mm": view.center_mm.tolist(),
                        "tilt_deg": scene.pose.tilt_deg, "roll_deg": scene.pose.roll_deg},
        "H_img_from_plate": H0.tolist(),
        "H_img_from_marker_plane": view.H_img_from_plane(zt).tolist(),
        "px_per_mm_at_center": ppm_img,
        "tags": {str(k): v for k, v in tags_truth["tags"].items()},
        "tags_visible": sum(1 for v in tags_truth["tags"].values() if v["visible"]),
        "board": tags_truth["board"],
        "grains": {"total": int(len(grains)), "line": int(kinds[0]), "clump": int(kinds[1]),
                   "stray": int(kinds[2]), "spill": int(kinds[3]), "in_bands": int(grains.band_grains),
                   "mean_size_px": float(2 * np.mean(grains.axes_mm[:, 0]) * ppm_img) if len(grains) else 0.0},
        "scene": scene.to_dict(),
    }


# ----------------------------------------------------------------------------------- write

def write(rendered: Rendered, out_dir, stem: str, fmt: str = "jpg") -> dict:
    """Write STEM.<fmt>, STEM.rig.json, STEM.camera.json, STEM.truth.json atomically.

    fmt: jpg (the rendered JPEG), png (8-bit, lossless), tiff (16-bit linear BGR), dng (16-bit
    RGGB raw). Returns {"photo", "rig", "camera", "truth"} paths.
    """
    import cv2

    if fmt == "jpeg":
        fmt = "jpg"
    if fmt not in FORMATS:
        raise ValueError(f"fmt: {fmt!r} not one of {FORMATS}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    photo = out / f"{stem}.{fmt}"
    if fmt == "jpg":
        _atomic.write_bytes(photo, rendered.jpeg)
    elif fmt == "png":
        ok, buf = cv2.imencode(".png", rendered.image, [cv2.IMWRITE_PNG_COMPRESSION, 6])
        _atomic.write_bytes(photo, buf.tobytes())
    elif fmt == "tiff":
        import tifffile

        lin16 = np.clip(np.rint(rendered.linear()[..., ::-1] * 65535.0), 0, 65535).astype(np.uint16)
        with _atomic.atomic_path(photo) as tmp:
            tifffile.imwrite(tmp, lin16, photometric="rgb", metadata=None)
    else:
        with _atomic.atomic_path(photo) as tmp:
            ph.dng_bytes_to_path(rendered.raw, rendered.neutral_rgb, tmp)
    rig_p, cam_p, truth_p = out / f"{stem}.rig.json", out / f"{stem}.camera.json", out / f"{stem}.truth.json"
    formats.save_rig(rendered.rig, rig_p)
    formats.save_camera(rendered.camera, cam_p)
    truth = dict(rendered.truth)
    truth["file"] = photo.name
    truth["format"] = fmt
    from ..result import _jsonable

    _atomic.write_text(truth_p, json.dumps(_jsonable(truth), indent=1) + "\n")
    return {"photo": photo, "rig": rig_p, "camera": cam_p, "truth": truth_p}
