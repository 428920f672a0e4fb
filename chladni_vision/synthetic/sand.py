"""Where the grains lie (plate frame) and how they look in the photo (image space).

Physics of the look: heavy sand is thrown off wherever the plate moves and comes to rest where
the time-averaged amplitude A is smallest, so its density follows the distance to the nodal
line, d ~ A / |grad A|; light powder is carried by air currents to the amplitude maxima.
Real lines are ragged: their width varies along them, sand clumps and leaves gaps, some grains
never settle (a haze in low-amplitude areas) and strays lie everywhere.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import physics

_GRID = 640  # density grid over the plate's bounding square (cell ~ a / 320)


@dataclass(frozen=True)
class Grains:
    """Grain centres (N, 2) in plate mm, semi-axes (N, 2) mm, orientation (N,) rad, colour (N, 3)."""

    xy_mm: np.ndarray
    axes_mm: np.ndarray
    angle_rad: np.ndarray
    colour: np.ndarray
    kind: np.ndarray  # 0 line, 1 clump, 2 stray, 3 spill, 4 haze
    band: np.ndarray | None = None   # continuous sand: covered area fraction on the density grid
    band_extent_mm: float = 0.0      # the grid spans [-L, L]^2 (cell centres as density_grid)
    band_grains: int = 0             # grains the band stands for (not in xy_mm)

    def __len__(self) -> int:
        return len(self.xy_mm)


def smooth_noise(rng, shape, scale_cells: float) -> np.ndarray:
    """Zero-mean, unit-variance Gaussian random field (float32) with correlation length ``scale_cells``.

    Large scales are filtered on a coarse grid and upsampled (bicubic), so cost stays ~ the size.
    """
    import cv2

    h, w = int(shape[0]), int(shape[1])
    scale = max(float(scale_cells), 0.3)
    f = max(1.0, scale / 2.0)
    ch, cw = max(4, int(math.ceil(h / f)) + 4), max(4, int(math.ceil(w / f)) + 4)
    g = rng.standard_normal((ch, cw)).astype(np.float32)
    sig = scale / f
    g = cv2.GaussianBlur(g, (0, 0), sig, borderType=cv2.BORDER_REFLECT)
    if f > 1.0:
        g = cv2.resize(g, (int(round(cw * f)), int(round(ch * f))), interpolation=cv2.INTER_CUBIC)
    g = g[:h, :w]
    return ((g - g.mean()) / (g.std() + 1e-12)).astype(np.float32)


def _radial_table(mode, per_lobe: bool):
    """R(r/a) tabulated on 4001 points of [0, 1] (optionally each lobe scaled to peak 1)."""
    rr = np.linspace(0.0, 1.0, 4001)
    R = physics.radial_shape(mode, rr)
    if per_lobe:
        # Powder gathers at every antinode, not only at the strongest one: each lobe peaks at 1.
        edges = np.concatenate([[0.0], np.asarray(mode.circle_radii_over_a), [1.0 + 1e-9]])
        lobe = np.clip(np.searchsorted(edges, rr, side="right") - 1, 0, len(edges) - 2)
        peaks = np.ones(len(edges) - 1)
        for k in range(len(peaks)):
            sel = lobe == k
            if sel.any():
                peaks[k] = max(np.abs(R[sel]).max(), 1e-6)
        R = R / peaks[lobe]
    return rr, R


def _radial(mode, r, per_lobe=False):
    rr, R = _radial_table(mode, per_lobe)
    return np.interp(r, rr, R)


def amplitude_field(scene, r_over_a: np.ndarray, theta: np.ndarray, *, per_lobe: bool = False):
    """Time-RMS amplitude A (up to a factor) of the scene's vibration at plate points.

    A^2 = u1^2 + w^2 u2^2 + 2 w u1 u2 cos(phase): an exact sum for phase 0, a time mix otherwise.
    For the rectangular membrane r_over_a/theta are read as x/lx, y/ly in [0, 1].
    """
    if scene.is_square:
        mix = np.deg2rad(scene.mix_deg)
        u1 = physics.rect_mode_shape(scene.m, scene.n, r_over_a, theta, mix)
        u2 = None
        sp = scene.superposition
        if sp is not None:
            u2 = physics.rect_mode_shape(sp.m, sp.n, r_over_a, theta, np.deg2rad(sp.phi_deg))
    else:
        mode = physics.get_mode(scene.model, scene.m, scene.n, nu=scene.nu, hub_ratio=scene.hub_ratio)
        R1 = _radial(mode, r_over_a, per_lobe)
        u1 = R1 * np.cos(scene.m * (theta - np.deg2rad(scene.phi_deg)))
        u2 = None
        sp = scene.superposition
        if sp is not None:
            mode2 = physics.get_mode(scene.model, sp.m, sp.n, nu=scene.nu, hub_ratio=scene.hub_ratio)
            R2 = _radial(mode2, r_over_a, per_lobe)
            u2 = R2 * np.cos(sp.m * (theta - np.deg2rad(sp.phi_deg)))
    if u2 is None:
        return np.abs(u1)
    w = scene.superposition.weight
    a2 = u1 * u1 + w * w * u2 * u2 + 2 * w * u1 * u2 * np.cos(np.deg2rad(scene.superposition.phase_deg))
    return np.sqrt(np.maximum(a2, 0.0))


def density_grid(scene, rng):
    """Sand density on a square grid over the plate: (density, extent_mm, inside mask).

    Grid cell (i, j) centre: x = -L + (j + 0.5) * 2L / G (same for y), L = half-size (mm).
    """
    G = _GRID
    a = scene.radius_mm
    L = a
    c = (np.arange(G) + 0.5) / G * 2 - 1  # in units of L
    X, Y = np.meshgrid(c, c)
    s = scene.sand
    if scene.is_square:
        inside = (np.abs(X) < 1) & (np.abs(Y) < 1)
        A = amplitude_field(scene, 0.5 * (X + 1), 0.5 * (Y + 1))
        edge_d = np.minimum(1 - np.abs(X), 1 - np.abs(Y))
    else:
        r = np.hypot(X, Y)
        th = np.arctan2(Y, X)
        inside = r < 1.0
        A = amplitude_field(scene, np.minimum(r, 1.0), th, per_lobe=s.particles == "antinodes")
        edge_d = 1 - r
    cell = 2.0 / G  # in units of a
    if s.particles == "nodes":
        gy, gx = np.gradient(A, cell)
        grad = np.hypot(gx, gy)
        d = A / (grad + 1e-9)  # ~ distance to the nearest nodal line, in a
        wvar = np.exp(s.width_variation * smooth_noise(rng, (G, G), G * 0.06) - 0.5 * s.width_variation ** 2)
        half_w = 0.5 * s.line_width_over_a * wvar
        dens = np.exp(-(d / half_w) ** 2)
        # Sand that has not reached the lines yet rests where the plate barely moves.
        amax = np.percentile(A[inside], 99) + 1e-12
        dens += (1.0 - s.settling) * 0.25 * np.exp(-(A / (0.25 * amax)) ** 2)
    else:
        amax = np.percentile(A[inside], 99.5) + 1e-12
        An = np.clip(A / amax, 0, 1)
        dens = An ** 6 + (1.0 - s.settling) * 0.1 * An ** 2
    # Clumps and gaps: a lognormal field at the scale of a few line widths.
    if s.raggedness > 0:
        rag = smooth_noise(rng, (G, G), max(1.0, G * 0.004 * (1 + 4 * s.line_width_over_a / 0.03)))
        rag2 = smooth_noise(rng, (G, G), G * 0.02)
        dens *= np.exp(s.raggedness * (0.8 * rag + 0.6 * rag2))
    dens *= inside
    # Grains cannot rest beyond a free edge or on a bolt; a clamped rim keeps them on the plate.
    dens *= np.clip(edge_d / 0.004, 0, 1)
    if has_bolt(scene):
        bolt = _bolt_radius_mm(scene) / a
        dens *= np.clip((np.hypot(X, Y) - bolt) / 0.01, 0, 1)
    return dens, L, inside


def has_bolt(scene) -> bool:
    """A bolt at the plate centre: centre-held plates (and square plates that show one)."""
    return scene.model == "centre-held-plate" or bool(scene.look.centre_bolt)


def _bolt_radius_mm(scene) -> float:
    if scene.look.bolt_mm is not None:
        return float(scene.look.bolt_mm)
    hub = scene.hub_ratio if scene.hub_ratio is not None else 0.0
    return max(0.035 * scene.radius_mm, hub * scene.radius_mm)


def sample_grains(scene, rng) -> Grains:
    """Draw the grains of a scene (positions in plate mm, sizes, colours)."""
    from .scene import SAND_COLOURS

    s = scene.sand
    a = scene.radius_mm
    N = int(s.n_grains)
    dens, L, inside = density_grid(scene, rng)
    G = dens.shape[0]
    n_stray = int(round(N * s.stray_fraction))
    n_spill = int(round(N * s.spill_fraction))
    n_clump_grains = int(round((N - n_stray - n_spill) * s.clump_fraction))
    n_line = max(0, N - n_stray - n_spill - n_clump_grains)
    # Fine dense sand reads as a continuous band: that share of the line grains becomes an
    # area-coverage field with the same density (the grains' total area is kept).
    n_band = int(round(n_line * float(s.continuous)))
    n_line -= n_band
    p = dens.ravel()
    tot = p.sum()
    cellmm = 2 * L / G
    pts, kinds = [], []
    if tot > 0 and n_line > 0:
        idx = rng.choice(p.size, size=n_line, p=p / tot)
        iy, ix = np.divmod(idx, G)
        xy = np.column_stack([ix, iy]) + rng.random((n_line, 2))
        pts.append(xy * cellmm - L)
        kinds.append(np.zeros(n_line, np.int8))
    if tot > 0 and n_clump_grains > 0:
        per = rng.integers(4, 40, size=max(1, n_clump_grains // 15))
        per = per[np.cumsum(per) <= n_clump_grains] if per.sum() > n_clump_grains else per
        idx = rng.choice(p.size, size=len(per), p=p / tot)
        iy, ix = np.divmod(idx, G)
        centres = (np.column_stack([ix, iy]) + 0.5) * cellmm - L
        spread = s.grain_mm * rng.uniform(1.0, 3.0, size=len(per))
        c = np.repeat(centres, per, axis=0) + rng.standard_normal((per.sum(), 2)) * np.repeat(spread, per)[:, None]
        pts.append(c)
        kinds.append(np.ones(len(c), np.int8))
    if n_stray:
        if scene.is_square:
            st = rng.uniform(-a, a, size=(n_stray, 2))
        else:
            rr = a * np.sqrt(rng.random(n_stray)) * 0.995
            tt = rng.uniform(0, 2 * np.pi, n_stray)
            st = np.column_stack([rr * np.cos(tt), rr * np.sin(tt)])
        pts.append(st)
        kinds.append(np.full(n_stray, 2, np.int8))
    if n_spill:
        ring = _outer_radius_mm(scene)
        rr = ring + rng.exponential(0.06 * a, n_spill)
        tt = rng.uniform(0, 2 * np.pi, n_spill)
        pts.append(np.column_stack([rr * np.cos(tt), rr * np.sin(tt)]))
        kinds.append(np.full(n_spill, 3, np.int8))
    xy = np.concatenate(pts) if pts else np.zeros((0, 2))
    kind = np.concatenate(kinds) if kinds else np.zeros(0, np.int8)
    # Keep grains on the plate (clumps may scatter past the edge) except the spill.
    if scene.is_square:
        on = np.all(np.abs(xy) < a, axis=1)
    else:
        on = np.hypot(xy[:, 0], xy[:, 1]) < a
        if has_bolt(scene):
            on &= np.hypot(xy[:, 0], xy[:, 1]) > _bolt_radius_mm(scene)
    keep = on | (kind == 3)
    xy, kind = xy[keep], kind[keep]
    n = len(xy)
    size = 0.5 * s.grain_mm * np.exp(s.grain_size_spread * rng.standard_normal(n))
    aspect = rng.uniform(0.55, 1.0, n)
    axes = np.column_stack([size, size * aspect])
    ang = rng.uniform(0, np.pi, n)
    base = np.asarray(SAND_COLOURS[s.colour])
    # Grains differ mostly in brightness (facets, size), a little in hue.
    bright = np.exp(s.colour_spread * 1.5 * rng.standard_normal(n))[:, None]
    tint = 1 + 0.3 * s.colour_spread * rng.standard_normal((n, 3))
    col = np.clip(base * bright * tint, 0.005, 1.0)
    # A few grains of other minerals (real sand is never one colour): dark, brown, rust.
    odd = rng.random(n) < 0.03
    palette = np.array([[0.04, 0.04, 0.045], [0.06, 0.12, 0.2], [0.05, 0.08, 0.25], [0.3, 0.35, 0.4]])
    if s.colour in ("black", "pepper", "coffee"):  # dark sands: the odd grains are light ones
        palette = np.array([[0.5, 0.5, 0.5], [0.3, 0.4, 0.5], [0.15, 0.2, 0.25], [0.6, 0.6, 0.6]])
    col[odd] = palette[rng.integers(0, len(palette), odd.sum())] * rng.uniform(0.6, 1.4, (odd.sum(), 1))
    band = None
    if n_band > 0 and tot > 0:
        # Mean grain area (mm^2) x grains per cell / cell area = covered fraction (before overlap).
        mean_area = np.pi * (0.5 * s.grain_mm) ** 2 * math.exp(2 * s.grain_size_spread ** 2) * 0.775
        frac = (n_band * mean_area / (cellmm * cellmm)) * (dens / tot)
        # Grain-scale mottling: a dense band is never a flat paint stroke.
        frac *= np.exp(0.45 * smooth_noise(rng, (G, G), 0.6) - 0.5 * 0.45 ** 2)
        band = (1.0 - np.exp(-frac)).astype(np.float32)
    return Grains(xy, axes, ang, col, kind, band, float(L), int(n_band if band is not None else 0))


def _outer_radius_mm(scene) -> float:
    from .textures import ring_width_mm

    return scene.radius_mm + ring_width_mm(scene)


# ------------------------------------------------------------------------------- splatting

class _Scatter:
    """Sums weights into n pixels (np.bincount), batching many small adds into few big ones."""

    def __init__(self, n: int, channels: int, batch: int = 8_000_000):
        self.n, self.batch = n, batch
        self.out = [np.zeros(n) for _ in range(channels)]
        self.idx, self.w, self.count = [], [[] for _ in range(channels)], 0

    def add(self, idx, *weights):
        self.idx.append(idx)
        for lst, wgt in zip(self.w, weights):
            lst.append(wgt)
        self.count += len(idx)
        if self.count >= self.batch:
            self._flush()

    def _flush(self):
        if not self.idx:
            return
        idx = np.concatenate(self.idx)
        for o, lst in zip(self.out, self.w):
            o += np.bincount(idx, np.concatenate(lst), minlength=self.n)
            lst.clear()
        self.idx, self.count = [], 0

    def result(self):
        self._flush()
        return self.out


def _jacobian_field(view, xy):
    """d(pixel)/d(plate mm) at plate points, interpolated from a 33 x 33 grid over their extent.

    The projection is smooth on the scale of a grain, so this matches per-point differences
    to ~1e-4 relative at a hundredth of the cost.
    """
    from scipy.interpolate import RegularGridInterpolator

    lo, hi = xy.min(0) - 1.0, xy.max(0) + 1.0
    gx, gy = np.linspace(lo[0], hi[0], 33), np.linspace(lo[1], hi[1], 33)
    GX, GY = np.meshgrid(gx, gy, indexing="ij")
    J = view.jacobian(np.column_stack([GX.ravel(), GY.ravel()])).reshape(33, 33, 4)
    f = RegularGridInterpolator((gx, gy), J, method="linear")
    return f(xy).reshape(-1, 2, 2)


def splat(view, grains: Grains, shape, rng, *, light_dir=(0.6, -0.8), shadow: float = 0.0,
          shadow_len: float = 0.8, shading: float = 0.35):
    """Rasterise grains: returns (box, coverage, colour*coverage, shadow), float32 arrays over box.

    box = (x0, y0, x1, y1), the pixel block holding every grain (image of ``shape`` (h, w)).
    Each grain is an ellipse in the plate plane mapped to the image with the local Jacobian of
    the projection (so tilt foreshortens it), drawn with a soft edge (antialiased, its integral
    equal to the grain's area in px^2) and shaded toward the light (``shading``: brightness
    change across the grain). Its shadow (strength ``shadow``) falls ``shadow_len`` grain radii
    away from the light (a low lamp throws long shadows).
    """
    h, w = shape
    empty = (0, 0, 0, 0), np.zeros((0, 0), np.float32), np.zeros((0, 0, 3), np.float32), \
        np.zeros((0, 0), np.float32)
    if len(grains) == 0:
        return empty
    xy = grains.xy_mm
    front = view.depth(xy) > 1.0
    p = view.project(xy)
    ok = front & np.all(np.isfinite(p), axis=1) & (p[:, 0] > -8) & (p[:, 0] < w + 7) & \
        (p[:, 1] > -8) & (p[:, 1] < h + 7)
    if not ok.any():
        return empty
    sel_ok = np.nonzero(ok)[0]
    p = p[sel_ok]
    J = _jacobian_field(view, xy[sel_ok])
    ang = grains.angle_rad[sel_ok]
    ax = grains.axes_mm[sel_ok]
    colour = grains.colour[sel_ok].astype(np.float32)
    ca, sa = np.cos(ang), np.sin(ang)
    M = np.empty((len(p), 2, 2))
    M[:, 0, 0], M[:, 0, 1] = ca * ax[:, 0], -sa * ax[:, 1]
    M[:, 1, 0], M[:, 1, 1] = sa * ax[:, 0], ca * ax[:, 1]
    JM = J @ M
    S = JM @ JM.transpose(0, 2, 1)  # image-space covariance of the ellipse (px^2)
    area = np.pi * np.abs(np.linalg.det(JM))
    S_eff = S + 0.3 ** 2 * np.eye(2)  # antialiasing
    rad = np.sqrt(np.linalg.eigvalsh(S_eff)[:, 1])
    lx, ly = light_dir
    r_all = np.sqrt(S_eff[:, 0, 0] + S_eff[:, 1, 1])
    # Shadow offsets (integer px) per grain, capped so the box margin holds them.
    max_off = 24
    sxo = np.clip(np.floor(-lx * r_all * shadow_len + 0.5), -max_off, max_off).astype(np.int64)
    syo = np.clip(np.floor(-ly * r_all * shadow_len + 0.5), -max_off, max_off).astype(np.int64)
    margin = 16 + (max_off if shadow > 0 else 0)
    bx0 = int(max(0, np.floor(p[:, 0].min()) - margin))
    by0 = int(max(0, np.floor(p[:, 1].min()) - margin))
    bx1 = int(min(w, np.ceil(p[:, 0].max()) + margin + 1))
    by1 = int(min(h, np.ceil(p[:, 1].max()) + margin + 1))
    bw, bh = bx1 - bx0, by1 - by0
    n_px = bw * bh
    acc, sacc = _Scatter(n_px, 4), _Scatter(n_px, 1)
    cx_all = np.floor(p[:, 0] + 0.5).astype(np.int64)
    cy_all = np.floor(p[:, 1] + 0.5).astype(np.int64)
    # Scatter in raster order: np.bincount is twice as fast with local memory access.
    order = np.argsort(cy_all * bw + cx_all, kind="stable")
    cx_all, cy_all, p = cx_all[order], cy_all[order], p[order]
    rad, r_all, sxo, syo, area = rad[order], r_all[order], sxo[order], syo[order], area[order]
    S_eff, colour = S_eff[order], colour[order]
    Si_all = np.linalg.inv(S_eff).astype(np.float32)
    fx_all = (cx_all - p[:, 0]).astype(np.float32)  # stamp centre - grain centre (px)
    fy_all = (cy_all - p[:, 1]).astype(np.float32)
    for lo, hi, k in ((0, 0.9, 2), (0.9, 1.8, 3), (1.8, 3.2, 5), (3.2, 6.0, 8), (6.0, 1e9, 14)):
        sel = np.nonzero((rad >= lo) & (rad < hi))[0]
        if len(sel) == 0:
            continue
        offs = np.arange(-k, k + 1)
        ox, oy = np.meshgrid(offs, offs)
        ox, oy = ox.ravel(), oy.ravel()
        oxf, oyf = ox.astype(np.float32), oy.astype(np.float32)
        ooff = oy * bw + ox
        for chunk in np.array_split(sel, len(sel) * len(ox) // 1_000_000 + 1):
            cx, cy = cx_all[chunk], cy_all[chunk]
            vx = oxf[None] + fx_all[chunk, None]
            vy = oyf[None] + fy_all[chunk, None]
            Si = Si_all[chunk]
            q = vx * (Si[:, 0, 0, None] * vx + 2 * Si[:, 0, 1, None] * vy)
            q += Si[:, 1, 1, None] * (vy * vy)
            q *= q
            q *= np.float32(-0.6931)
            c = np.exp(q, out=q)  # flat top, half coverage on the ellipse's edge
            tot = c.sum(1, keepdims=True) + 1e-12
            c *= np.minimum(1.0, area[chunk, None] / tot).astype(np.float32)
            r_px = r_all[chunk].astype(np.float32)[:, None]
            shade = vx * np.float32(lx) + vy * np.float32(ly)
            shade *= np.float32(shading) / r_px
            shade += np.float32(1.0)
            np.clip(shade, 0.3, 1.6, out=shade)
            shade *= c
            base = (cy - by0) * bw + (cx - bx0)
            flat = base[:, None] + ooff[None]
            inside = (cx.min() - k >= bx0 and cx.max() + k < bx1 and cy.min() - k >= by0 and cy.max() + k < by1)
            if inside:
                acc.add(flat.ravel(), c.ravel(), *((shade * colour[chunk, ch, None]).ravel() for ch in range(3)))
            else:
                px = cx[:, None] + ox[None]
                py = cy[:, None] + oy[None]
                inb = (px >= bx0) & (px < bx1) & (py >= by0) & (py < by1)
                acc.add(flat[inb], c[inb], *((shade * colour[chunk, ch, None])[inb] for ch in range(3)))
            if shadow > 0:
                fs = flat + (syo[chunk] * bw + sxo[chunk])[:, None]
                if inside and (cx + sxo[chunk]).min() - k >= bx0 and (cx + sxo[chunk]).max() + k < bx1 \
                        and (cy + syo[chunk]).min() - k >= by0 and (cy + syo[chunk]).max() + k < by1:
                    sacc.add(fs.ravel(), c.ravel())
                else:
                    qx = cx[:, None] + sxo[chunk, None] + ox[None]
                    qy = cy[:, None] + syo[chunk, None] + oy[None]
                    inb2 = (qx >= bx0) & (qx < bx1) & (qy >= by0) & (qy < by1)
                    sacc.add(fs[inb2], c[inb2])
    cov, *cols = acc.result()
    colour_img = np.empty((bh, bw, 3), np.float32)
    for ch in range(3):
        colour_img[..., ch] = cols[ch].reshape(bh, bw)
    del cols
    shd = (np.float32(shadow) * sacc.result()[0].astype(np.float32)).reshape(bh, bw) if shadow > 0 \
        else np.zeros((bh, bw), np.float32)
    return (bx0, by0, bx1, by1), cov.reshape(bh, bw).astype(np.float32), colour_img, shd
