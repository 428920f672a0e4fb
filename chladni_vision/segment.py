"""Sand segmentation on a rectified top view: background, sand polarity, density, mask.

Pure functions on numpy arrays. The input is a top view (grey uint8/uint16/float or BGR) with
the plate centre and rim radius in top-view pixels; the output is a :class:`SandMask` of the
same size: a sand *density* in [0, 1] (what the geometry stage measures), a boolean mask, the
analysed plate area, and the particle polarity ("nodes": heavy sand on the nodal lines,
"antinodes": light powder on the amplitude maxima).

How (docs/analysis.md, "Segmentation"):

1. Colour -> one channel: the projection of the pixels' fine-scale colour deviations on their
   principal axis, so coloured sand on a plate of the same brightness still stands out.
2. Work at ~``WORK_RADIUS_PX`` px per plate radius (INTER_AREA averages grains and JPEG noise).
3. Which of brighter/darker is sand: the heavier tail of the fine-scale residual (sand is the
   structured minority; light is smooth), then the background from a low (or high) block
   percentile, hole-filled and smoothed: uneven light, vignetting and broad glare go into it.
4. Residual relative to the background (multiplicative light), then blurred into a density,
   normalised by its own high percentile (sparse grains give a low but usable density).
5. Smooth highlights (glare, specular streaks) are removed where the residual lacks the grain
   texture that the rest of the sand shows.
6. Polarity of the particles from the shape of the sand: thin, elongated networks are nodal
   lines; compact, wide mounds are antinodes.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Working resolution: plate radius in px at which the statistics are computed. 0.005 a is
#: then 1.6 px, and a 1200 x 1200 top view shrinks 4x in area.
WORK_RADIUS_PX = 320.0

PARTICLES = ("nodes", "antinodes")


@dataclass
class SandMask:
    """Sand on a top view; falsy (``ok`` False, ``reason`` set) when there is no usable sand.

    All arrays have the top view's shape (rows, cols). ``density`` is float32 in [0, 1]
    (background-normalised sand amount, 0 outside ``plate_mask``); ``mask`` is bool;
    ``plate_mask`` is the analysed area (rim / clamp ring, centre bolt masked out).
    ``coverage`` is the fraction of ``plate_mask`` covered by ``mask``.
    """

    ok: bool
    reason: str | None
    density: np.ndarray
    mask: np.ndarray
    plate_mask: np.ndarray
    particles: str
    coverage: float
    details: dict = field(default_factory=dict)
    status: str | None = None       # machine word when not ok (e.g. "no_pattern")
    wants_color: bool = False       # grey showed no sand: a colour decode might (coloured sand)

    def __bool__(self) -> bool:
        return bool(self.ok)


# ------------------------------------------------------------------------------- helpers

def _check_inputs(top_image, center_px, radius_px):
    img = np.asarray(top_image)
    if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] not in (1, 3, 4)):
        raise ValueError(f"top_image: expected a grey (H, W) or colour (H, W, 3) array, got shape {img.shape}")
    if img.shape[0] < 16 or img.shape[1] < 16:
        raise ValueError(f"top_image: too small ({img.shape[1]} x {img.shape[0]} px)")
    try:
        cx, cy = (float(v) for v in center_px)
    except (TypeError, ValueError):
        raise ValueError(f"center_px: expected (x, y), got {center_px!r}") from None
    R = float(radius_px)
    if not (np.isfinite(cx) and np.isfinite(cy)):
        raise ValueError(f"center_px: not finite: {center_px!r}")
    if not (np.isfinite(R) and R >= 8):
        raise ValueError(f"radius_px: must be a finite radius >= 8 px, got {radius_px!r}")
    return img, (cx, cy), R


def to_grey(image: np.ndarray) -> np.ndarray:
    """One float32 channel in which sand contrasts with the plate.

    Grey input is returned as float32. For colour, the channels are projected on the principal
    axis of their fine-scale deviations (difference from a blurred copy), measured on a
    subsample: that axis is the sand-vs-plate colour difference whatever its hue, while smooth
    light changes (which act on all channels alike) do not steer it.
    """
    import cv2

    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[..., 0]
    if img.ndim == 2:
        return img.astype(np.float32, copy=False)
    img = img[..., :3].astype(np.float32)
    step = max(1, int(round(max(img.shape[:2]) / 400)))
    sub = img[::step, ::step]
    hp = sub - cv2.GaussianBlur(sub, (0, 0), 4.0)
    d = hp.reshape(-1, 3)
    cov = d.T @ d / max(len(d), 1)
    w, v = np.linalg.eigh(cov)
    axis = v[:, -1]
    if axis.sum() < 0:        # keep "brighter" meaning brighter when the axis is near grey
        axis = -axis
    # Never lose plain luminance contrast: blend in a little grey.
    axis = axis / np.linalg.norm(axis) + 0.05 * np.ones(3) / np.sqrt(3)
    return (img @ axis.astype(np.float32)).astype(np.float32)


def _block_percentiles(img: np.ndarray, valid: np.ndarray, b: int, qs):
    """Per-block percentiles of ``img`` over ``valid`` pixels: list of (Hb, Wb) arrays, NaN where
    fewer than a quarter of a block's pixels are valid."""
    H, W = img.shape
    Hb, Wb = -(-H // b), -(-W // b)
    pad = ((0, Hb * b - H), (0, Wb * b - W))
    v = np.pad(valid, pad, constant_values=False)
    x = np.pad(img, pad, mode="edge")
    x = np.where(v, x, np.inf).reshape(Hb, b, Wb, b).transpose(0, 2, 1, 3).reshape(Hb, Wb, b * b)
    n = v.reshape(Hb, b, Wb, b).sum(axis=(1, 3))
    x.sort(axis=-1)
    out = []
    for q in qs:
        k = np.clip(np.round(q * (n - 1)).astype(np.int64), 0, b * b - 1)
        p = np.take_along_axis(x, k[..., None], axis=-1)[..., 0].astype(np.float32)
        p[n < 0.25 * b * b] = np.nan
        out.append(p)
    return out


def _fill_smooth_upsample(grid: np.ndarray, b: int, shape, smooth_blocks: float = 1.0) -> np.ndarray:
    """Fill NaN blocks from the nearest valid block, smooth, and resize to ``shape`` so that a
    block's value sits at its centre pixel."""
    import cv2
    from scipy import ndimage

    bad = ~np.isfinite(grid)
    if bad.all():
        return np.zeros(shape, np.float32)
    if bad.any():
        idx = ndimage.distance_transform_edt(bad, return_distances=False, return_indices=True)
        grid = grid[tuple(idx)]
    if smooth_blocks > 0:
        grid = cv2.GaussianBlur(grid.astype(np.float32), (0, 0), smooth_blocks,
                                borderType=cv2.BORDER_REPLICATE)
    Hb, Wb = grid.shape
    up = cv2.resize(grid, (Wb * b, Hb * b), interpolation=cv2.INTER_LINEAR)
    return up[: shape[0], : shape[1]]


def plate_mask(shape, center_px, radius_px, *, rim_margin: float = 0.015,
               bolt_radius_over_a: float | None = None) -> np.ndarray:
    """Bool mask of the analysed plate area: r < (1 - rim_margin) a and r > bolt radius."""
    H, W = shape
    cx, cy = center_px
    yy, xx = np.ogrid[:H, :W]
    r2 = ((xx - cx) ** 2 + (yy - cy) ** 2) / float(radius_px) ** 2
    m = r2 < (1.0 - rim_margin) ** 2
    if bolt_radius_over_a:
        m &= r2 > float(bolt_radius_over_a) ** 2
    return m


def _components_shape(mask: np.ndarray, min_area: int):
    """Area-weighted compactness (area / bbox-side^2, 0.79 for a disc, ~0 for lines and rings) and
    the area-weighted 90th percentile half-width (px) of the mask's components."""
    import cv2

    n, lab, st, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n <= 1:
        return 0.0, 0.0, 0
    area = st[1:, cv2.CC_STAT_AREA].astype(float)
    side = np.maximum(st[1:, cv2.CC_STAT_WIDTH], st[1:, cv2.CC_STAT_HEIGHT]).astype(float)
    keep = area >= min_area
    if not keep.any():
        return 0.0, 0.0, 0
    compact = area[keep] / side[keep] ** 2
    w = area[keep] / area[keep].sum()
    dt = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 3)
    half_w = float(np.percentile(dt[mask], 90)) if mask.any() else 0.0
    return float((compact * w).sum()), half_w, int(keep.sum())


def _suppress_smooth_highlights(g, dens, scale, plate, sigma_d, details):
    """Damp density that lacks grain texture: glare and specular streaks are bright but smooth.

    Texture = local RMS of the fine-scale residual (grain scale) above the plate's own noise;
    sand shows texture in proportion to its brightness excess, a highlight barely any. The
    reference is the texture ratio of the better-textured part of this plate's candidate sand
    (a streak can outshine all the sand, so the brightest pixels are no reference), so sand
    that is smooth everywhere (a soft renderer, defocus) is left alone.
    """
    import cv2

    hp = g - cv2.GaussianBlur(g, (0, 0), 1.2)
    tex = np.sqrt(cv2.GaussianBlur(hp * hp, (0, 0), 2.0 * sigma_d)) / scale
    t_plate = float(np.percentile(tex[::2, ::2][plate[::2, ::2]], 30))
    excess = np.sqrt(np.clip(tex * tex - t_plate * t_plate, 0, None))
    hi = float(np.percentile(dens[plate], 99.5))
    cand = plate & (dens > 0.2 * hi)
    if hi <= 0 or cand.sum() < 50:
        return dens
    ratio = excess / np.maximum(dens, 1e-6)
    rho = float(np.percentile(ratio[cand], 70))
    details["texture_ratio"] = rho
    if rho <= 1e-3:
        return dens
    f = np.clip((ratio / rho - 0.15) / 0.25, 0.0, 1.0)
    # Faint density (noise level) is not judged: its ratio is meaningless.
    dp = dens[::2, ::2][plate[::2, ::2]]
    med = float(np.median(dp))
    mad = 1.4826 * float(np.median(np.abs(dp - med)))
    f = np.where(dens > med + 3.0 * mad, f, 1.0).astype(np.float32)
    details["smooth_fraction"] = float(np.mean(f[cand] < 0.5))
    # A dense (even saturated) band is smooth inside but grainy at its edges: textured sand
    # within ~ a wide line's half width vouches for its neighbours. A streak's smooth interior
    # is out of reach unless sand crosses it.
    k = max(3, int(round(0.04 * details["work_radius_px"])) * 2 + 1)
    f = cv2.dilate(f, np.ones((k, k), np.uint8))   # a square kernel is separable: fast
    f = cv2.GaussianBlur(f, (0, 0), sigma_d)
    return dens * f


def _rim_profile(dens, center, R, r0: float = 0.80, r1: float = 0.995, step: float = 0.005):
    """(2, N): radius over a and mean density in thin rings from r0 to r1 (work scale)."""
    H, W = dens.shape
    yy, xx = np.ogrid[:H, :W]
    r = np.hypot(xx - center[0], yy - center[1]) / R
    sel = (r >= r0) & (r < r1)
    k = ((r[sel] - r0) / step).astype(np.int64)
    nb = int(round((r1 - r0) / step))
    cnt = np.bincount(k, minlength=nb)[:nb]
    tot = np.bincount(k, weights=dens[sel], minlength=nb)[:nb]
    with np.errstate(invalid="ignore", divide="ignore"):
        prof = np.where(cnt > 0, tot / np.maximum(cnt, 1), np.nan)
    return np.vstack([r0 + (np.arange(nb) + 0.5) * step, prof])


# ------------------------------------------------------------------------------- main entry

def segment(top_image, center_px, radius_px, *, rim_margin: float = 0.015,
            bolt_radius_over_a: float | None = None, particles: str | None = None,
            sand_brighter: bool | None = None) -> SandMask:
    """Segment the sand on a rectified top view.

    top_image: grey (H, W) or BGR (H, W, 3), any numeric dtype; center_px: plate centre (x, y)
    in top-view px; radius_px: rim radius in top-view px. rim_margin: the outer fraction of the
    radius left out (rim, clamp ring); bolt_radius_over_a: radius of a centre bolt to leave out
    (None: none). particles / sand_brighter: force the polarity ("nodes"/"antinodes") or the
    sand's brightness relative to the plate (None: detect).

    Returns a SandMask (falsy with a reason when the plate shows no sand).
    """
    import cv2

    img, (cx, cy), R = _check_inputs(top_image, center_px, radius_px)
    if particles is not None and particles not in PARTICLES:
        raise ValueError(f"particles: expected one of {PARTICLES}, got {particles!r}")
    if not (0.0 <= rim_margin < 0.5):
        raise ValueError(f"rim_margin: must be in [0, 0.5), got {rim_margin!r}")
    if bolt_radius_over_a is not None and not (0.0 <= bolt_radius_over_a < 0.5):
        raise ValueError(f"bolt_radius_over_a: must be in [0, 0.5), got {bolt_radius_over_a!r}")
    H, W = img.shape[:2]
    grey = to_grey(img)

    # --- working scale
    s = min(1.0, WORK_RADIUS_PX / R)
    if s < 1.0:
        ws = (max(8, int(round(W * s))), max(8, int(round(H * s))))
        g = cv2.resize(grey, ws, interpolation=cv2.INTER_AREA)
        sx, sy = ws[0] / W, ws[1] / H
    else:
        g, sx, sy = grey, 1.0, 1.0
    cxs, cys = (cx + 0.5) * sx - 0.5, (cy + 0.5) * sy - 0.5
    Rs = R * 0.5 * (sx + sy)
    plate_full = plate_mask((H, W), (cx, cy), R, rim_margin=rim_margin,
                            bolt_radius_over_a=bolt_radius_over_a)
    plate = plate_mask(g.shape, (cxs, cys), Rs, rim_margin=rim_margin,
                       bolt_radius_over_a=bolt_radius_over_a)
    details: dict = {"work_scale": float(0.5 * (sx + sy)), "work_radius_px": float(Rs)}
    n_plate = int(plate.sum())
    if n_plate < 200:
        return _empty(H, W, plate_full, "the plate area is too small to analyse", details)

    # --- background and brightness polarity
    b = max(4, int(round(0.05 * Rs)))           # block ~ 0.05 a: wider than most sand lines
    lo, med, hi = _block_percentiles(g, plate, b, (0.15, 0.5, 0.85))
    med_up = _fill_smooth_upsample(med, b, g.shape)
    fine = cv2.GaussianBlur(g, (0, 0), max(0.8, 0.003 * Rs))
    sub = plate[::2, ::2]
    res0 = (fine - med_up)[::2, ::2][sub]
    p = np.percentile(res0, [0.5, 50.0, 99.5])
    tail_skew = float((p[2] + p[0] - 2 * p[1]) / max(p[2] - p[0], 1e-9))
    # Grains are small dots: at grain scale they skew the high-pass toward their side, while
    # glare, streaks, light gradients (smooth) and brushed or rubber textures (symmetric) do not.
    hp = (g - cv2.GaussianBlur(g, (0, 0), 2.0))[::2, ::2][sub]
    q = np.percentile(hp, [0.5, 50.0, 99.5])
    grain_skew = float((q[2] + q[0] - 2 * q[1]) / max(q[2] - q[0], 1e-9))
    if sand_brighter is None:
        # The grain cue decides when it is clear; else the heavier tail of the residual.
        vote = grain_skew if abs(grain_skew) > 0.08 else grain_skew + tail_skew
        sand_brighter = bool(vote >= 0)
    details.update(tail_skew=tail_skew, grain_skew=grain_skew, sand_brighter=sand_brighter)
    # A few blocks can be all sand (dense bands, mounds): take the min (max) over neighbours.
    from scipy import ndimage
    grid = lo if sand_brighter else hi
    filled = np.where(np.isfinite(grid), grid, np.nan)
    if sand_brighter:
        filled = ndimage.minimum_filter(np.where(np.isfinite(filled), filled, np.inf), size=3)
    else:
        filled = ndimage.maximum_filter(np.where(np.isfinite(filled), filled, -np.inf), size=3)
    filled[~np.isfinite(filled)] = np.nan
    bg = _fill_smooth_upsample(filled, b, g.shape, smooth_blocks=1.5)

    # --- residual relative to the light level
    sign = 1.0 if sand_brighter else -1.0
    level = float(np.median(bg[plate]))
    scale = np.maximum(bg, 0.0) + 0.5 * abs(level) + 1e-6
    resid = sign * (fine - bg) / scale
    # Noise floor from the side of the histogram that has no sand.
    rp = resid[plate]
    q10, q30 = np.percentile(rp, [10, 30])
    noise = max(float(q30 - q10) / 0.77, 1e-6)  # (z30 - z10) of a normal = 0.77 sigma
    details["noise_rel"] = noise

    # --- density: blurred positive residual, normalised by its high percentile
    grains = np.clip(resid - q30, 0, None)
    frac_grain = float(np.mean(rp - q30 > 4 * noise))
    sigma_d = 0.006 * Rs if frac_grain > 0.03 else 0.010 * Rs   # sparse grains need more blur
    dens = cv2.GaussianBlur(grains, (0, 0), sigma_d)
    dens = _suppress_smooth_highlights(g, dens, scale, plate, sigma_d, details)
    dp = dens[plate]
    top = float(np.percentile(dp, 99.5))
    floor = float(np.percentile(dp, 20))
    details.update(frac_grain=frac_grain, sigma_density_px=float(sigma_d / s), density_top=top)
    # Sand lies on one side of the background; noise, texture and JPEG on both. The mirror
    # image of the density (the other side) is what no sand looks like.
    med = float(np.median(rp))
    mirror = cv2.GaussianBlur(np.clip(med - resid, 0, None), (0, 0), sigma_d)
    side = cv2.GaussianBlur(np.clip(resid - med, 0, None), (0, 0), sigma_d)
    contrast = float(np.percentile(side[plate], 99.5) / max(np.percentile(mirror[plate], 99.5), 1e-9))
    details["contrast"] = contrast
    if top <= 0 or contrast < 1.3:
        return _empty(H, W, plate_full, "no sand found on the plate (no contrast above the noise)",
                      details, wants_color=img.ndim == 2)
    dens = np.clip((dens - floor) / max(top - floor, 1e-9), 0.0, 1.0).astype(np.float32)
    # Sand against the rim (clamped edges) lies in the rim margin: keep its radial profile.
    details["rim_profile"] = _rim_profile(dens, (cxs, cys), Rs)
    dens[~plate] = 0.0

    # --- mask: Otsu on the density, kept within sane bounds
    from skimage.filters import threshold_otsu
    t = float(np.clip(threshold_otsu(dens[plate]), 0.15, 0.6))
    mask = (dens > t) & plate
    min_area = max(4, int(round((0.01 * Rs) ** 2 * np.pi)))
    details["threshold"] = t

    # --- particle polarity from the shape of the sand
    compact, half_w, n_comp = _components_shape(mask, min_area)
    coverage = float(mask.sum() / n_plate)
    width_over_a = 2.0 * half_w / Rs
    details.update(compactness=compact, width_over_a=width_over_a, n_components=n_comp)
    if particles is None:
        particles = "antinodes" if (compact > 0.35 and coverage > 0.05) or width_over_a > 0.14 \
            else "nodes"

    # --- back to the top view's size
    if s < 1.0:
        dens_full = cv2.resize(dens, (W, H), interpolation=cv2.INTER_LINEAR)
        dens_full[~plate_full] = 0.0
    else:
        dens_full = dens
    mask_full = (dens_full > t) & plate_full
    ok = bool(mask.sum() >= min_area)
    return SandMask(ok=ok, reason=None if ok else "no sand found on the plate",
                    density=dens_full, mask=mask_full, plate_mask=plate_full, particles=particles,
                    coverage=coverage, details=details)


def _empty(H, W, plate_full, reason, details, *, wants_color: bool = False) -> SandMask:
    return SandMask(ok=False, reason=reason, density=np.zeros((H, W), np.float32),
                    mask=np.zeros((H, W), bool), plate_mask=plate_full, particles="nodes",
                    coverage=0.0, details=details, status="no_pattern", wants_color=wants_color)
