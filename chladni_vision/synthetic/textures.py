"""Surfaces in the plate frame: table, clutter, rig frame, clamp ring, plate, bolt, tags, board.

Smooth surfaces are small textures (albedo, linear BGR float32) over a plate-frame rectangle,
sampled per pixel with cv2.remap; edges that are measured (the plate's rim, tag and board
squares) are rendered exactly: the rim analytically, tags and boards by local 4x supersampling.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .sand import smooth_noise
from .scene import LIGHT_PLATES  # noqa: F401  (plates on which dark sand shows best)

PLATE_ALBEDO = {  # linear BGR, plus gloss (specular strength) and texture kind
    "black-steel": ((0.030, 0.028, 0.026), 0.5, "paint"),
    "grey-steel": ((0.20, 0.20, 0.19), 0.7, "brushed"),
    "brushed-aluminium": ((0.42, 0.42, 0.41), 0.9, "brushed"),
    "brass": ((0.10, 0.30, 0.45), 0.8, "brushed"),
    "black-rubber": ((0.022, 0.022, 0.024), 0.15, "rubber"),
    "drum-white": ((0.62, 0.66, 0.68), 0.1, "coated"),
    "drum-clear": ((0.25, 0.27, 0.28), 0.4, "clear"),
    "white-paint": ((0.66, 0.68, 0.68), 0.35, "paint"),
    "green-paint": ((0.07, 0.16, 0.05), 0.4, "paint"),
    "spruce": ((0.30, 0.50, 0.66), 0.15, "wood"),
}
TABLE_ALBEDO = {
    "wood": (0.10, 0.22, 0.38), "grey-bench": (0.22, 0.22, 0.21), "dark-cloth": (0.035, 0.03, 0.03),
    "white-paper": (0.70, 0.72, 0.72), "green-mat": (0.10, 0.22, 0.08),
}
FRAME_ALBEDO = {"white-card": (0.72, 0.74, 0.75), "wood": (0.16, 0.30, 0.45), "black-board": (0.03, 0.03, 0.03)}
PAPER = (0.78, 0.80, 0.80)   # the tag's white (paper) ...
INK = (0.035, 0.035, 0.04)   # ... and black (laser toner, matte)


def ring_width_mm(scene) -> float:
    """Clamp ring width (membranes; 0 for plates unless set)."""
    if scene.look.ring_mm is not None:
        return float(scene.look.ring_mm)
    return 0.1 * scene.radius_mm if scene.model.endswith("membrane") else 0.0


def rig_half_extent_mm(scene) -> float:
    """Half-size of a square around everything the rig holds (plate, ring, tags, board)."""
    a = scene.radius_mm * (math.sqrt(2) if scene.is_square else 1.0) + ring_width_mm(scene)
    ext = a
    rig = scene.rig
    if rig is not None and rig.markers is not None:
        for tid in rig.markers.tags:
            ext = max(ext, np.abs(rig.markers.tag_corners_mm(tid)).max() * 1.15)
    if rig is not None and rig.board is not None:
        ox, oy = rig.board_origin_mm or (0.0, 0.0)
        b = rig.board
        x0, y0 = ox - b.square_mm, oy - b.square_mm
        ext = max(ext, abs(x0), abs(y0), abs(x0 + b.squares_x * b.square_mm),
                  abs(y0 + b.squares_y * b.square_mm))
    return float(ext)


@dataclass
class Texture:
    """An image (h, w, c) over the plate-frame rectangle [x0, x0 + w/ppm] x [y0, y0 + h/ppm]."""

    image: np.ndarray
    x0: float
    y0: float
    px_per_mm: float

    def sample(self, X, Y, interp=None, border=None):
        import cv2

        mx = ((X - self.x0) * self.px_per_mm - 0.5).astype(np.float32)
        my = ((Y - self.y0) * self.px_per_mm - 0.5).astype(np.float32)
        return cv2.remap(self.image, mx, my, cv2.INTER_LINEAR if interp is None else interp,
                         borderMode=cv2.BORDER_REPLICATE if border is None else border)


class MipMap:
    """A texture and its 2x reductions (INTER_AREA), sampled trilinearly by level of detail."""

    def __init__(self, tex: Texture, levels: int = 6):
        import cv2

        self.levels = [tex]
        img, ppm = tex.image, tex.px_per_mm
        for _ in range(1, levels):
            hh, ww = img.shape[0] // 2, img.shape[1] // 2
            if hh < 4 or ww < 4:
                break
            img = cv2.resize(img[:2 * hh, :2 * ww], (ww, hh), interpolation=cv2.INTER_AREA)
            ppm /= 2.0
            self.levels.append(Texture(img, tex.x0, tex.y0, ppm))

    def sample(self, X, Y, lod):
        """lod = log2(texels of level 0 per output pixel); <= 0: level 0, bilinear.

        Beyond its rectangle the texture continues mirrored (a replicated border would smear
        into streaks across the far table).
        """
        import cv2

        b = cv2.BORDER_REFLECT_101
        out = self.levels[0].sample(X, Y, border=b)
        for k in range(1, len(self.levels)):
            wk = np.clip(lod - (k - 1), 0.0, 1.0)
            sel = wk > 0
            if not sel.any():
                break
            rows, cols = np.nonzero(sel.any(1))[0], np.nonzero(sel.any(0))[0]
            r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
            sub = self.levels[k].sample(X[r0:r1, c0:c1], Y[r0:r1, c0:c1], border=b)
            o = out[r0:r1, c0:c1]
            o += wk[r0:r1, c0:c1, None] * (sub - o)
        return out


def _grid(tex_h, tex_w, x0, y0, ppm):
    xs = x0 + (np.arange(tex_w) + 0.5) / ppm
    ys = y0 + (np.arange(tex_h) + 0.5) / ppm
    return np.meshgrid(xs.astype(np.float32), ys.astype(np.float32))


def _soft(d_mm, ppm):
    """Antialiased coverage of the region d >= 0 (d: signed distance in mm; one-texel ramp)."""
    return np.clip(d_mm * ppm + 0.5, 0.0, 1.0)


def _sub_box(bounds_px, W, H):
    x0, y0, x1, y1 = bounds_px
    x0, y0 = max(0, int(math.floor(x0))), max(0, int(math.floor(y0)))
    x1, y1 = min(W, int(math.ceil(x1))), min(H, int(math.ceil(y1)))
    return (x0, y0, x1, y1) if x1 > x0 and y1 > y0 else None


def _wood(rng, H, W, x0, y0, ppm):
    """Wood albedo factor (H, W): planks, growth rings with dark latewood, fibres and pores.

    Built along the grain (u) on a rotated grid, then turned into the texture's frame, so
    fibres are long streaks as on a real table top rather than isotropic noise.
    """
    import cv2

    ang = rng.uniform(0, 180)
    D = int(math.ceil(math.hypot(W, H))) + 4
    # Fibres: noise stretched ~25x along the grain (a coarse grid along u, upsampled).
    fib = rng.standard_normal((D, max(4, D // 24))).astype(np.float32)
    fib = cv2.resize(fib, (D, D), interpolation=cv2.INTER_CUBIC)
    fib = cv2.GaussianBlur(fib, (0, 0), 0.6)
    fib /= fib.std() + 1e-6
    vv = (np.arange(D, dtype=np.float32) - D / 2) / ppm           # across the grain, mm
    broad = smooth_noise(rng, (D, D), max(1.0, 60 * ppm))
    wob = smooth_noise(rng, (D, D), max(1.0, 25 * ppm))
    period = rng.uniform(3.0, 9.0)                                # growth ring spacing, mm
    phase = (vv[:, None] + 8.0 * broad + 1.5 * wob) / period
    fr = phase - np.floor(phase)
    # Earlywood light and wide, latewood a darker narrow band with a soft edge.
    late = np.exp(-((fr - 0.8) / rng.uniform(0.06, 0.14)) ** 2)
    v = 1.0 - 0.16 * late + 0.05 * fib + 0.04 * wob
    # Pores: short dark streaks where the fibre noise peaks.
    v -= 0.10 * np.clip(fib - 2.2, 0, 1)
    # Planks: seams along the grain, each plank its own tone and ring offset.
    pw = rng.uniform(90, 180)
    fv = (vv + rng.uniform(0, pw)) / pw
    k = np.floor(fv)
    tone = 1.0 + 0.10 * np.sin(12.9898 * k + 78.233 * (k * k % 7))
    seam_d = (0.5 - np.abs((fv - k) - 0.5)) * pw                   # mm to the nearest seam
    seam = 1.0 - 0.6 * np.clip(1.0 - seam_d * ppm / max(1.0, 0.5 * ppm), 0, 1)
    v *= (tone * seam).astype(np.float32)[:, None]
    M = cv2.getRotationMatrix2D((D / 2, D / 2), ang, 1.0)
    M[:, 2] -= [(D - W) / 2, (D - H) / 2]
    return cv2.warpAffine(v.astype(np.float32), M, (W, H), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REFLECT), ang


def background_texture(scene, rng, bounds, ppm) -> Texture:
    """Table, clutter, rig frame and clamp ring (albedo). bounds = (x0, y0, x1, y1) mm."""
    import cv2

    x0, y0, x1, y1 = bounds
    W = max(8, int(math.ceil((x1 - x0) * ppm)))
    H = max(8, int(math.ceil((y1 - y0) * ppm)))
    xs = (x0 + (np.arange(W) + 0.5) / ppm).astype(np.float32)
    ys = (y0 + (np.arange(H) + 0.5) / ppm).astype(np.float32)
    base = np.asarray(TABLE_ALBEDO[scene.look.table], np.float32)
    look = scene.look.table
    # Texture at physical scales (mm), whatever the texture resolution: broad stains, then
    # mid-scale structure, then the finest detail the texture can hold.
    broad = smooth_noise(rng, (H, W), max(1.0, 120 * ppm))
    mid = smooth_noise(rng, (H, W), max(0.7, 6 * ppm))
    fine = smooth_noise(rng, (H, W), 0.7)
    if look == "wood":
        v, _ = _wood(rng, H, W, x0, y0, ppm)
        v *= 1.0 + 0.07 * broad + 0.02 * fine
    else:
        amp = {"grey-bench": (0.04, 0.05, 0.06), "dark-cloth": (0.06, 0.15, 0.14),
               "white-paper": (0.02, 0.015, 0.02), "green-mat": (0.03, 0.03, 0.04)}[look]
        v = 1.0 + amp[0] * broad + amp[1] * mid + amp[2] * fine
        if look == "dark-cloth":  # fabric: short fibres crossing, a little fuzz
            v += 0.08 * np.clip(smooth_noise(rng, (H, W), 0.5) - 1.5, 0, 2)
    img = v[..., None] * base[None, None]
    img = img.astype(np.float32)
    if look == "green-mat":  # a cutting mat's grid: 10 mm lines, every 5th one wider
        for axis, c in ((1, xs), (0, ys)):
            d10 = np.abs(((c / 10.0) % 1.0) - 0.5) * 10.0          # mm from the mid-cell
            d50 = np.abs(((c / 50.0) % 1.0) - 0.5) * 50.0
            line = np.maximum(_soft(d10 - 4.85, ppm), _soft(d50 - 24.6, ppm)).astype(np.float32)
            line *= 0.55
            sh = (1, -1) if axis == 1 else (-1, 1)
            line = line.reshape(sh)
            img += line[..., None] * (np.float32([0.32, 0.38, 0.32]) - img)
    n1 = broad
    ext = rig_half_extent_mm(scene)
    a = scene.radius_mm
    d = scene.degrade
    la = math.radians(d.light_angle_deg)
    hard = float(d.hard_light)

    def to_px(x, y):
        return int(round((x - x0) * ppm * 16)), int(round((y - y0) * ppm * 16))

    # Clutter: pens, papers, a phone, a cable, a mug, screws, tape; each casts a soft shadow.
    occ = np.zeros((H, W), np.float32)
    items = []
    for _ in range(int(scene.look.clutter)):
        for _try in range(20):
            rr = ext * rng.uniform(1.15, 2.6)
            tt = rng.uniform(0, 2 * np.pi)
            cx, cy = rr * math.cos(tt), rr * math.sin(tt)
            if x0 < cx < x1 and y0 < cy < y1:
                break
        kind = str(rng.choice(["paper", "pen", "phone", "cable", "mug", "screw", "tape"]))
        # Muted, real-world colours: mostly neutrals, a few saturated (pens, tape, mugs).
        if kind in ("phone", "cable", "screw") or rng.random() < 0.5:
            g = float(rng.choice([0.02, 0.04, 0.15, 0.35, 0.6]))
            col = tuple(float(v) for v in g * (1 + 0.05 * rng.standard_normal(3)))
        else:
            hue = rng.uniform(0.05, 0.6, 3) * rng.uniform(0.3, 1.0)
            col = tuple(float(v) for v in hue)
        ang = rng.uniform(0, 180)
        items.append((kind, cx, cy, col, ang))
    draws = []
    for kind, cx, cy, col, ang in items:
        if kind in ("paper", "phone", "pen", "tape"):
            size = {"paper": (210, 297), "phone": (72, 150), "pen": (9, 140), "tape": (50, 50)}[kind]
            if kind == "paper":
                col = PAPER
            box = cv2.boxPoints(((cx, cy), size, ang))
            pts = np.array([to_px(*p) for p in box], np.int32)
            draws.append(("poly", pts, col))
            if kind == "phone":
                inner = cv2.boxPoints(((cx, cy), (size[0] * 0.9, size[1] * 0.92), ang))
                draws.append(("poly", np.array([to_px(*p) for p in inner], np.int32), (0.02, 0.02, 0.025)))
            height = {"paper": 0.2, "phone": 8, "pen": 9, "tape": 0.3}[kind]
        elif kind in ("mug", "screw"):
            rad = {"mug": 45, "screw": 4}[kind]
            draws.append(("circle", to_px(cx, cy), int(rad * ppm * 16), col))
            if kind == "mug":
                draws.append(("circle", to_px(cx, cy), int(rad * 0.85 * ppm * 16), tuple(0.6 * c for c in col)))
            height = {"mug": 60, "screw": 3}[kind]
        else:  # cable: a smooth random curve
            t = np.linspace(0, 1, 60)
            pts = np.column_stack([cx + 200 * (t - 0.5) * math.cos(ang) + 30 * np.sin(6 * t + ang),
                                   cy + 200 * (t - 0.5) * math.sin(ang) + 30 * np.cos(5 * t)])
            draws.append(("line", np.array([to_px(*p) for p in pts], np.int32), col, max(1, int(5 * ppm))))
            height = 5
        if draws and height > 1:  # shadow: the footprint pushed away from the light, blurred
            sh = min(height * (0.5 + 2.0 * hard), 80.0)
            dx, dy = int(-math.cos(la) * sh * ppm * 16), int(-math.sin(la) * sh * ppm * 16)
            g = draws[-1] if kind != "phone" else draws[-2]
            if g[0] == "poly":
                cv2.fillPoly(occ, [g[1] + np.array([dx, dy], np.int32)], 1.0, cv2.LINE_AA, 4)
            elif g[0] == "circle":
                cv2.circle(occ, (g[1][0] + dx, g[1][1] + dy), g[2], 1.0, -1, cv2.LINE_AA, 4)
            else:
                cv2.polylines(occ, [g[1] + np.array([dx, dy], np.int32)], False, 1.0, g[3], cv2.LINE_AA, 4)
    if draws:
        if occ.any():
            occ = cv2.GaussianBlur(occ, (0, 0), max(0.5, (6.0 - 4.0 * hard) * ppm))
            img *= (1.0 - (0.35 + 0.3 * hard) * occ)[..., None]
        for g in draws:
            if g[0] == "poly":
                cv2.fillPoly(img, [g[1]], g[2], cv2.LINE_AA, 4)
            elif g[0] == "circle":
                cv2.circle(img, g[1], g[2], g[3], -1, cv2.LINE_AA, 4)
            else:
                cv2.polylines(img, [g[1]], False, g[2], g[3], cv2.LINE_AA, 4)
    del occ
    # Rig frame: a board the tags are fixed to, as big as the tag square (antialiased edges).
    rig = scene.rig
    if rig is not None and rig.markers is not None:
        fe = ext * 1.02
        fcol = np.asarray(FRAME_ALBEDO[scene.look.frame], np.float32)
        cx_ = _soft(fe - np.abs(xs), ppm)
        cy_ = _soft(fe - np.abs(ys), ppm)
        bx = _sub_box(((-fe - x0) * ppm - 2, (-fe - y0) * ppm - 2, (fe - x0) * ppm + 2, (fe - y0) * ppm + 2), W, H)
        if bx is not None:
            bx0, by0, bx1, by1 = bx
            cov = cy_[by0:by1, None] * cx_[None, bx0:bx1]
            fr = fcol[None, None] * (1.0 + 0.04 * n1[by0:by1, bx0:bx1])[..., None]
            if scene.look.frame == "wood":
                fr *= (1.0 + 0.06 * fine[by0:by1, bx0:bx1] + 0.05 * mid[by0:by1, bx0:bx1])[..., None]
            blk = img[by0:by1, bx0:bx1]
            blk += cov[..., None] * (fr - blk)
    # Around the plate: its soft shadow, the clamp ring / frame with bolts, or the edge face.
    outer = a + ring_width_mm(scene)
    R0 = outer * 1.25 + 0.1 * a
    bx = _sub_box(((-R0 - x0) * ppm, (-R0 - y0) * ppm, (R0 - x0) * ppm, (R0 - y0) * ppm), W, H)
    if bx is None:
        return Texture(img, x0, y0, ppm)
    bx0, by0, bx1, by1 = bx
    X, Y = np.meshgrid(xs[bx0:bx1], ys[by0:by1])
    blk = img[by0:by1, bx0:bx1]
    off = (0.05 + 0.12 * hard) * a
    sx, sy = -math.cos(la) * off, -math.sin(la) * off
    if scene.is_square:
        rs = np.maximum(np.abs(X - sx), np.abs(Y - sy))
    else:
        rs = np.hypot(X - sx, Y - sy)
    soft_w = (0.08 - 0.05 * hard) * a
    shadow = 1.0 - (0.55 + 0.2 * hard) * np.clip((outer * 1.05 - rs) / soft_w + 0.5, 0, 1)
    blk *= shadow[..., None]
    del rs, shadow
    # (A clamp ring or frame is drawn at full resolution by the renderer: draw_ring.)
    if ring_width_mm(scene) <= 0 and not scene.is_square:
        # The plate's edge face, seen at grazing light as a thin bright line just outside r = a.
        r = np.hypot(X, Y)
        lip = np.clip(1 - np.abs(r - a - 0.6) / 0.8, 0, 1)
        blk += lip[..., None] * np.float32([0.12, 0.12, 0.12])
    return Texture(img, x0, y0, ppm)


def _streaks(rng, G, stretch: int, blur: float, ang_deg: float):
    """Unit-variance noise streaked along ang_deg: coarse along the streaks, upsampled."""
    import cv2

    st = rng.standard_normal((G, max(4, G // stretch))).astype(np.float32)
    st = cv2.resize(st, (G, G), interpolation=cv2.INTER_CUBIC)
    if blur > 0:
        st = cv2.GaussianBlur(st, (0, 0), blur)
    st = cv2.warpAffine(st, cvrot(ang_deg, G), (G, G), borderMode=cv2.BORDER_REFLECT)
    return st / (st.std() + 1e-6)


def draw_ring(alb, X, Y, mmpp, scene, rng):
    """The clamp ring (round membranes) or frame (square ones) with its bolts, in place.

    alb (h, w, 3) albedo block with plate coordinates X, Y (mm) and pixel footprint mmpp (mm)
    at its pixels; edges are antialiased from the footprint. Only pixels of the annulus are
    touched. The ring covers the membrane's edge beyond r = a (its inner edge is the rim).
    """
    import cv2

    a = scene.radius_mm
    rw = ring_width_mm(scene)
    if rw <= 0:
        return
    la = math.radians(scene.degrade.light_angle_deg)
    hard = float(scene.degrade.hard_light)
    sq = scene.is_square
    r = np.maximum(np.abs(X), np.abs(Y)) if sq else np.hypot(X, Y)
    sel = (r > a - 2.0) & (r < a + rw + 2.0 * mmpp + 0.5)
    ys, xs = np.nonzero(sel)
    if not len(ys):
        return
    x, y, m, rr = X[ys, xs], Y[ys, xs], mmpp[ys, xs], r[ys, xs]
    cov = np.clip((a + rw - rr) / m + 0.5, 0, 1)
    kind = str(rng.choice(["chrome", "black", "wood"] if sq else ["chrome", "black"],
                          p=[0.45, 0.35, 0.2] if sq else [0.6, 0.4]))
    metal = {"chrome": np.float32([0.30, 0.30, 0.31]), "black": np.float32([0.05, 0.05, 0.05]),
             "wood": np.float32([0.12, 0.24, 0.40])}[kind]
    # A rounded profile (bright crest, darker edges), lit from the lamp's side, with a faint
    # texture along it (machining marks, wood grain).
    if sq:
        nx, ny = np.where(np.abs(x) >= np.abs(y), np.sign(x), 0.0), np.where(np.abs(x) < np.abs(y), np.sign(y), 0.0)
        facing = nx * math.cos(la) + ny * math.sin(la)
        along = np.where(np.abs(x) >= np.abs(y), y, x)
    else:
        th = np.arctan2(y, x)
        facing = np.cos(th - la)
        along = th * (a + 0.5 * rw)
    tex = smooth_noise(rng, (1, 4096), 3.0)[0]
    t_idx = np.mod(np.rint(along * 4.0).astype(np.int64), 4096)
    prof = 1.0 - 0.35 * ((rr - a - 0.5 * rw) / (0.5 * rw)) ** 2
    shade = prof * (1.0 + (0.25 + 0.25 * hard) * facing) + (0.08 if kind == "wood" else 0.03) * tex[t_idx]
    col = metal[None] * shade[:, None]
    # Bolts: a domed head with a highlight toward the light and a dark socket; each pixel
    # looks only at its nearest bolt (by angle, or along its side of the frame).
    rb = 0.25 * rw
    if sq:
        per_side = int(rng.choice([2, 3, 4]))
        side = a + 0.5 * rw
        i = np.clip(np.floor((along / a + 1) * 0.5 * per_side), 0, per_side - 1)
        t = ((i + 0.5) / per_side * 2 - 1) * a
        bx = np.where(nx != 0, nx * side, t)
        by = np.where(ny != 0, ny * side, t)
    else:
        nb = int(rng.choice([6, 8, 10, 12]))
        o = rng.uniform(0, 2 * np.pi)
        step = 2 * np.pi / nb
        ang = o + step * np.rint((th - o) / step)
        bx, by = (a + 0.5 * rw) * np.cos(ang), (a + 0.5 * rw) * np.sin(ang)
    dx, dy = x - bx, y - by
    d = np.hypot(dx, dy)
    head = np.clip((rb - d) / m + 0.5, 0, 1)
    hl = np.exp(-((dx + 0.35 * rb * math.cos(la)) ** 2 + (dy + 0.35 * rb * math.sin(la)) ** 2) / (0.3 * rb) ** 2)
    bolt_col = (0.7 + 0.3 * (1 - (d / rb) ** 2).clip(0))[:, None] * np.float32([0.35, 0.35, 0.36])[None] \
        + 0.6 * hl[:, None]
    sock = np.clip((0.35 * rb - d) / m + 0.5, 0, 1)
    bolt_col = bolt_col * (1 - 0.85 * sock[:, None])
    col += head[:, None] * (bolt_col - col)
    px = alb[ys, xs]
    px += cov[:, None] * (col.astype(np.float32) - px)
    alb[ys, xs] = px


def plate_texture(scene, rng, ppm) -> Texture:
    """The plate surface (albedo) over [-a', a']^2, extended past the rim so edges stay exact."""
    import cv2

    a = scene.radius_mm
    L = a * 1.05
    G = max(16, min(2048, int(math.ceil(2 * L * ppm))))
    ppm_eff = G / (2 * L)
    col, gloss, kind = PLATE_ALBEDO[scene.plate_look]
    col = np.asarray(col, np.float32)
    n1 = smooth_noise(rng, (G, G), G * 0.08)
    fine = smooth_noise(rng, (G, G), 0.6)
    if kind == "brushed":
        # Brushing marks: long fine streaks and a few wider ones, all one direction (or
        # circular, lathe-turned, for a third of the plates).
        ang = rng.uniform(0, 180)
        if rng.random() < 0.33:
            c = (np.arange(G, dtype=np.float32) - G / 2 + 0.5)
            r = np.hypot(c[None, :], c[:, None])
            prof = smooth_noise(rng, (1, 4 * G), 0.8)[0]
            prof2 = smooth_noise(rng, (1, 4 * G), 6.0)[0]
            idx = np.minimum((r * 2).astype(np.int32), 4 * G - 1)
            streak = 0.8 * prof[idx] + 0.6 * prof2[idx]
        else:
            streak = 0.8 * _streaks(rng, G, 48, 0.5, ang) + 0.6 * _streaks(rng, G, 24, 2.0, ang)
        v = 1.0 + 0.06 * n1 + 0.07 * streak + 0.02 * fine
    elif kind == "paint":
        v = 1.0 + 0.12 * n1 + 0.08 * fine
        if col.mean() > 0.3:   # light paint shows the brush or roller: faint streaks
            v = v + 0.03 * _streaks(rng, G, 16, 1.0, rng.uniform(0, 180))
    elif kind == "rubber":
        v = 1.0 + 0.15 * n1 + 0.12 * fine
    elif kind == "coated":
        v = 1.0 + 0.04 * n1 + 0.06 * fine
    elif kind == "wood":   # a spruce top: fine straight grain with dark latewood lines
        ang = rng.uniform(0, 180)
        c = (np.arange(G, dtype=np.float32) - G / 2) / ppm_eff
        t = math.radians(ang)
        X, Y = np.meshgrid(c, c)
        across = -X * math.sin(t) + Y * math.cos(t)
        phase = (across + 2.0 * smooth_noise(rng, (G, G), G * 0.1)) / rng.uniform(1.2, 2.5)
        fr = phase - np.floor(phase)
        v = 1.0 - 0.22 * np.exp(-((fr - 0.8) / 0.08) ** 2) + 0.05 * n1 + 0.04 * _streaks(rng, G, 32, 0.6, ang)
        del X, Y, across, phase, fr
    else:  # clear drum head: see the shell's inside darkly, a faint logo-free sheen
        v = 1.0 + 0.2 * n1 + 0.04 * fine
    img = (v.astype(np.float32)[..., None] * col[None, None]).astype(np.float32)
    wear = float(scene.look.wear)
    if wear > 0:
        _wear(img, rng, wear, ppm_eff, G, float(col.mean()) > 0.15)
    return Texture(img, -L, -L, ppm_eff)


def _wear(img, rng, wear: float, ppm: float, G: int, light: bool):
    """Scratches, dust specks and smudges of a used plate, in place (albedo).

    On dark plates scratches and dust are lighter than the paint, on light plates darker and
    lighter mixed; dust specks are the size of fine sand grains, as on real plates.
    """
    import cv2

    sub = 16
    mask = np.zeros((G, G), np.float32)
    n_scr = int(rng.poisson(12 + 60 * wear))
    for _ in range(n_scr):
        c = rng.uniform(0.05, 0.95, 2) * G
        ln = rng.exponential(25.0) * ppm
        t = rng.uniform(0, np.pi)
        bend = rng.normal(0, 0.15)
        s = np.linspace(-0.5, 0.5, 12)
        pts = np.column_stack([c[0] + ln * s * math.cos(t) - ln * bend * s * s * math.sin(t),
                               c[1] + ln * s * math.sin(t) + ln * bend * s * s * math.cos(t)])
        cv2.polylines(mask, [np.rint(pts * sub).astype(np.int32)], False, float(rng.uniform(0.2, 1.0)),
                      1, cv2.LINE_AA, 4)
    scr_col = np.float32([0.30, 0.30, 0.30]) if not light else np.float32([0.12, 0.12, 0.12])
    img += (0.5 * min(1.0, 0.3 + wear) * mask)[..., None] * (scr_col - img)
    mask[:] = 0
    n_dust = int(rng.poisson(150 + 1200 * wear))
    xy = rng.uniform(0, G, (n_dust, 2))
    rad = np.clip(rng.exponential(0.06, n_dust) * ppm, 0.3, 6.0)
    val = rng.uniform(0.3, 1.0, n_dust)
    for (x, y), r_, v in zip(xy, rad, val):
        cv2.circle(mask, (int(x * sub), int(y * sub)), int(r_ * sub), float(v), -1, cv2.LINE_AA, 4)
    dust_col = np.float32([0.45, 0.46, 0.47]) if not light else np.float32([0.08, 0.08, 0.09])
    img += (0.6 * mask)[..., None] * (dust_col - img)
    # Smudges (fingerprints, dried water): broad blotches of slightly different albedo.
    blot = np.clip(smooth_noise(rng, (G, G), G * 0.03) - 1.2, 0, None)
    img *= (1.0 + (0.25 if not light else -0.08) * wear * blot)[..., None]


def cvrot(angle_deg, size):
    import cv2

    return cv2.getRotationMatrix2D(((size - 1) / 2, (size - 1) / 2), angle_deg, 1.0)


def tag_texture(dictionary, tag_id: int, quiet_cells: float = 1.5, px_per_cell: int = 16):
    """Albedo image of one tag with its white quiet zone; returns (image, side_cells, marker_cells).

    The marker (black border included) spans cells [q, q + n) of a (n + 2q)-cell square.
    """
    import cv2

    dic = dictionary
    n = dic.markerSize + 2
    img = cv2.aruco.generateImageMarker(dic, int(tag_id), n, borderBits=1)  # one px per cell
    q = int(math.ceil(quiet_cells))
    full = np.full((n + 2 * q, n + 2 * q), 255, np.uint8)
    full[q:q + n, q:q + n] = img
    big = cv2.resize(full, None, fx=px_per_cell, fy=px_per_cell, interpolation=cv2.INTER_NEAREST)
    b = big.astype(np.float32)[..., None] / 255.0
    alb = INK + (np.asarray(PAPER, np.float32) - np.asarray(INK, np.float32)) * b
    return alb.astype(np.float32), n + 2 * q, q


def board_texture(board, px_per_square: int = 64):
    """Albedo of a ChArUco board (with a one-square white margin), and its margin in squares."""
    import cv2

    cvb = board.cv_board()
    sx, sy = board.squares_x, board.squares_y
    img = cvb.generateImage(((sx + 2) * px_per_square, (sy + 2) * px_per_square),
                            marginSize=px_per_square, borderBits=1)
    b = img.astype(np.float32)[..., None] / 255.0
    alb = INK + (np.asarray(PAPER, np.float32) - np.asarray(INK, np.float32)) * b
    return alb.astype(np.float32), 1
