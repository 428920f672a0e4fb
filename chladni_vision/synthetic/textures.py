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

PLATE_ALBEDO = {  # linear BGR, plus gloss (specular strength) and texture kind
    "black-steel": ((0.030, 0.028, 0.026), 0.5, "paint"),
    "grey-steel": ((0.20, 0.20, 0.19), 0.7, "brushed"),
    "brushed-aluminium": ((0.42, 0.42, 0.41), 0.9, "brushed"),
    "brass": ((0.10, 0.30, 0.45), 0.8, "brushed"),
    "black-rubber": ((0.022, 0.022, 0.024), 0.15, "rubber"),
    "drum-white": ((0.62, 0.66, 0.68), 0.1, "coated"),
    "drum-clear": ((0.25, 0.27, 0.28), 0.4, "clear"),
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


def _grid(tex_h, tex_w, x0, y0, ppm):
    xs = x0 + (np.arange(tex_w) + 0.5) / ppm
    ys = y0 + (np.arange(tex_h) + 0.5) / ppm
    return np.meshgrid(xs.astype(np.float32), ys.astype(np.float32))


def background_texture(scene, rng, bounds, ppm) -> Texture:
    """Table, clutter, rig frame and clamp ring (albedo). bounds = (x0, y0, x1, y1) mm."""
    import cv2

    x0, y0, x1, y1 = bounds
    W = max(8, int(math.ceil((x1 - x0) * ppm)))
    H = max(8, int(math.ceil((y1 - y0) * ppm)))
    X, Y = _grid(H, W, x0, y0, ppm)
    base = np.asarray(TABLE_ALBEDO[scene.look.table], np.float32)
    look = scene.look.table
    # Texture at physical scales (mm), whatever the texture resolution: broad stains, then
    # mid-scale structure, then the finest detail the texture can hold.
    broad = smooth_noise(rng, (H, W), max(1.0, 120 * ppm))
    mid = smooth_noise(rng, (H, W), max(0.7, 6 * ppm))
    fine = smooth_noise(rng, (H, W), 0.7)
    if look == "wood":
        ang = rng.uniform(0, np.pi)
        u = X * math.cos(ang) + Y * math.sin(ang)
        v2 = -X * math.sin(ang) + Y * math.cos(ang)
        warp = 3.0 * smooth_noise(rng, (H, W), max(1.0, 40 * ppm)) + 0.8 * mid
        period = rng.uniform(2.5, 6.0)
        rings = np.sin(2 * np.pi * (v2 + warp) / period)
        v = 1.0 + 0.10 * rings + 0.06 * broad + 0.05 * mid + 0.04 * fine
        img = base[None, None] * v[..., None]
        # Planks: seams along the grain, a different tone per plank.
        pw = rng.uniform(90, 180)
        k = np.floor(v2 / pw)
        tone = (1.0 + 0.12 * np.sin(12.9898 * k + 78.233 * (k * k % 7))).astype(np.float32)
        img *= tone[..., None]
        seam = np.abs(((v2 / pw) % 1.0) - 0.5) > 0.5 - 0.6 / pw
        img[seam] *= 0.4
        del u
    else:
        amp = {"grey-bench": (0.03, 0.05, 0.05), "dark-cloth": (0.05, 0.15, 0.12),
               "white-paper": (0.02, 0.015, 0.02), "green-mat": (0.03, 0.03, 0.04)}[look]
        v = 1.0 + amp[0] * broad + amp[1] * mid + amp[2] * fine
        img = base[None, None] * v[..., None]
        if look == "green-mat":  # a cutting mat's 10 mm grid
            lw = max(0.3, 0.5 / ppm)
            g = (np.abs(((X / 10.0) % 1.0) - 0.5) > 0.5 - lw / 10) | (np.abs(((Y / 10.0) % 1.0) - 0.5) > 0.5 - lw / 10)
            img[g] = img[g] * 0.5 + np.float32([0.3, 0.35, 0.3]) * 0.5
    n1 = broad
    img = img.astype(np.float32)
    ext = rig_half_extent_mm(scene)
    a = scene.radius_mm

    def to_px(x, y):
        return int(round((x - x0) * ppm * 16)), int(round((y - y0) * ppm * 16))

    # Clutter: pens, papers, a phone, a cable, a mug, screws.
    for _ in range(int(scene.look.clutter)):
        for _try in range(20):
            rr = ext * rng.uniform(1.15, 2.6)
            tt = rng.uniform(0, 2 * np.pi)
            cx, cy = rr * math.cos(tt), rr * math.sin(tt)
            if x0 < cx < x1 and y0 < cy < y1:
                break
        kind = rng.choice(["paper", "pen", "phone", "cable", "mug", "screw", "tape"])
        col = tuple(float(c) for c in rng.uniform(0.02, 0.7, 3))
        ang = rng.uniform(0, 180)
        if kind in ("paper", "phone", "pen", "tape"):
            size = {"paper": (210, 297), "phone": (72, 150), "pen": (9, 140), "tape": (50, 50)}[kind]
            if kind == "paper":
                col = PAPER
            box = cv2.boxPoints(((cx, cy), size, ang))
            pts = np.array([to_px(*p) for p in box], np.int32)
            cv2.fillPoly(img, [pts], col, cv2.LINE_AA, 4)
            if kind == "phone":
                inner = cv2.boxPoints(((cx, cy), (size[0] * 0.9, size[1] * 0.92), ang))
                cv2.fillPoly(img, [np.array([to_px(*p) for p in inner], np.int32)], (0.02, 0.02, 0.025),
                             cv2.LINE_AA, 4)
        elif kind in ("mug", "tape", "screw"):
            rad = {"mug": 45, "screw": 4, "tape": 30}[kind]
            cv2.circle(img, to_px(cx, cy), int(rad * ppm * 16), col, -1, cv2.LINE_AA, 4)
            if kind == "mug":
                cv2.circle(img, to_px(cx, cy), int(rad * 0.85 * ppm * 16),
                           tuple(0.6 * c for c in col), -1, cv2.LINE_AA, 4)
        else:  # cable: a smooth random curve
            t = np.linspace(0, 1, 60)
            pts = np.column_stack([cx + 200 * (t - 0.5) * math.cos(ang) + 30 * np.sin(6 * t + ang),
                                   cy + 200 * (t - 0.5) * math.sin(ang) + 30 * np.cos(5 * t)])
            cv2.polylines(img, [np.array([to_px(*p) for p in pts], np.int32)], False, col,
                          max(1, int(5 * ppm)), cv2.LINE_AA, 4)
    # Rig frame: a board the tags are fixed to, as big as the tag square.
    rig = scene.rig
    if rig is not None and rig.markers is not None:
        fe = ext * 1.02
        fcol = np.asarray(FRAME_ALBEDO[scene.look.frame], np.float32)
        inside = (np.abs(X) < fe) & (np.abs(Y) < fe)
        tex = 1.0 + 0.04 * n1[inside]
        img[inside] = fcol[None] * tex[:, None]
    # Shadow of the plate (raised on its driver) or of the drum shell; soft, offset from the light.
    outer = a + ring_width_mm(scene)
    d = scene.degrade
    la = math.radians(d.light_angle_deg)
    sx, sy = -math.cos(la) * 0.05 * a, -math.sin(la) * 0.05 * a
    rs = np.hypot(X - sx, Y - sy)
    if scene.is_square:
        rs = np.maximum(np.abs(X - sx), np.abs(Y - sy))
    shadow = 1.0 - 0.55 * np.clip((outer * 1.05 - rs) / (0.08 * a) + 0.5, 0, 1)
    img *= shadow[..., None]
    rw = ring_width_mm(scene)
    if rw > 0 and not scene.is_square:
        r = np.hypot(X, Y)
        ring = (r >= a - 2.0) & (r <= a + rw)
        metal = np.float32([0.30, 0.30, 0.31]) if rng.random() < 0.6 else np.float32([0.05, 0.05, 0.05])
        th = np.arctan2(Y, X)
        shade = 1.0 + 0.25 * np.cos(th - la) + 0.04 * n1
        img[ring] = metal[None] * shade[ring, None]
        # Bolts of the tension ring.
        nb = int(rng.choice([6, 8, 10, 12]))
        off = rng.uniform(0, 2 * np.pi)
        for k in range(nb):
            bt = off + 2 * np.pi * k / nb
            bx, by = (a + 0.5 * rw) * math.cos(bt), (a + 0.5 * rw) * math.sin(bt)
            cv2.circle(img, to_px(bx, by), int(0.25 * rw * ppm * 16), tuple(float(c) * 1.6 for c in metal),
                       -1, cv2.LINE_AA, 4)
            cv2.circle(img, to_px(bx, by), int(0.12 * rw * ppm * 16), tuple(float(c) * 0.5 for c in metal),
                       -1, cv2.LINE_AA, 4)
    elif not scene.is_square:
        # The plate's edge face, seen at grazing light as a thin bright line just outside r = a.
        r = np.hypot(X, Y)
        lip = np.clip(1 - np.abs(r - a - 0.6) / 0.8, 0, 1)
        img += lip[..., None] * np.float32([0.12, 0.12, 0.12])
    return Texture(img, x0, y0, ppm)


def plate_texture(scene, rng, ppm) -> Texture:
    """The plate surface (albedo) over [-a', a']^2, extended past the rim so edges stay exact."""
    a = scene.radius_mm * (1.0 if not scene.is_square else 1.0)
    L = a * 1.05
    G = max(16, min(2048, int(math.ceil(2 * L * ppm))))
    ppm_eff = G / (2 * L)
    X, Y = _grid(G, G, -L, -L, ppm_eff)
    col, gloss, kind = PLATE_ALBEDO[scene.plate_look]
    col = np.asarray(col, np.float32)
    n1 = smooth_noise(rng, (G, G), G * 0.08).astype(np.float32)
    fine = smooth_noise(rng, (G, G), 0.6).astype(np.float32)
    if kind == "brushed":
        from scipy import ndimage

        streak = ndimage.gaussian_filter1d(rng.standard_normal((G, G)), G * 0.05, axis=1)
        streak = (streak / (streak.std() + 1e-12)).astype(np.float32)
        ang = rng.uniform(0, 180)
        M = cvrot(ang, G)
        import cv2

        streak = cv2.warpAffine(streak, M, (G, G), borderMode=cv2.BORDER_REFLECT)
        v = 1.0 + 0.06 * n1 + 0.07 * streak + 0.02 * fine
    elif kind == "paint":
        v = 1.0 + 0.12 * n1 + 0.08 * fine
    elif kind == "rubber":
        v = 1.0 + 0.15 * n1 + 0.12 * fine
    elif kind == "coated":
        v = 1.0 + 0.04 * n1 + 0.06 * fine
    else:  # clear drum head: see the shell's inside darkly, a faint logo-free sheen
        v = 1.0 + 0.2 * n1 + 0.04 * fine
    img = col[None, None] * v[..., None]
    return Texture(img.astype(np.float32), -L, -L, ppm_eff)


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
