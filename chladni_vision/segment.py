"""Sand segmentation on a rectified top view: background, sand polarity, density, mask.

Pure functions on numpy arrays. The input is a top view (grey uint8/uint16/float or BGR) with
the plate centre and rim radius in top-view pixels; the output is a :class:`SandMask` of the
same size: a sand *density* in [0, 1] (what the geometry stage measures), a boolean mask, the
analysed plate area, and the particle polarity ("nodes": heavy sand on the nodal lines,
"antinodes": light powder on the amplitude maxima).

How (docs/analysis.md, "Segmentation"):

1. Colour -> one channel: the projection on the colour axis along which the fine-scale colour
   deviations are most one-sided after whitening (sparse sand, not the plate's texture), so
   coloured sand on a textured plate of the same brightness still stands out.
2. Work at ~``WORK_RADIUS_PX`` px per plate radius (INTER_AREA averages grains and JPEG noise).
3. Which of brighter/darker is sand: the heavier tail of the fine-scale residual (sand is the
   structured minority; light is smooth). Specular streaks (long, straight, smooth bright
   bands) are found by a Hough transform and subtracted. Then the background from a low (or
   high) block percentile, hole-filled and smoothed: uneven light, vignetting and broad glare
   go into it.
4. Residual relative to the background (multiplicative light), then blurred into a density,
   normalised by its own high percentile (sparse grains give a low but usable density).
5. Smooth highlights (glare, specular streaks) are removed where the residual lacks the grain
   texture that the rest of the sand shows.
6. Polarity of the particles from the physics (sand runs along the diameters and piles in the
   centre; powder mounds alternate with empty nodal circles along each ray and leave the
   centre of an m >= 1 mode bare, but heap on it for m = 0), confirmed by the shape.
7. Powder: the density again over the plate's lower envelope over ~0.35 a (the block
   background rides up on mounds that wide).

Speed: statistics are percentiles of strided subsamples, streaks are found at half the work
scale, and maps that are smooth anyway (texture damping, shapes) live on the half grid. What
depends on the geometry alone (plate masks, the Hough chord lengths, ring bins, polar cells) is
cached: the pipeline's top views all share one size, centre and radius.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

#: Working resolution: plate radius in px at which the statistics are computed. 0.005 a is
#: then 1.6 px, and a 1200 x 1200 top view shrinks 4x in area.
WORK_RADIUS_PX = 320.0

PARTICLES = ("nodes", "antinodes")
#: A straight band whose line passes this close to the centre (plate radii) may be a nodal
#: diameter: the specular-streak test treats it with suspicion (_find_streaks).
CENTRE_BAND_OVER_A = 0.03
#: Rings narrower than this fraction of their spacing are heavy-sand nodal circles, never
#: powder mounds (measured on renders: sand rings 0.07-0.22, powder mounds mostly >= 0.25).
RING_DUTY_NODES = 0.23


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


def _sphere_directions(n: int = 200) -> np.ndarray:
    """``n`` unit vectors spread evenly over the sphere (a Fibonacci lattice), (n, 3)."""
    i = np.arange(n) + 0.5
    polar, azim = np.arccos(1.0 - 2.0 * i / n), np.pi * (1.0 + np.sqrt(5.0)) * i
    return np.c_[np.cos(azim) * np.sin(polar), np.sin(azim) * np.sin(polar), np.cos(polar)]


_SPHERE = _sphere_directions(64)     # ~25 deg apart: a start for the fixed-point iteration
_GREY_AXIS = np.full(3, 1.0 / np.sqrt(3.0))


def _sand_colour_axis(d: np.ndarray) -> tuple[np.ndarray, float, float]:
    """The colour axis on which fine-scale deviations ``d`` (N, 3) are most one-sided.

    Sand is a sparse minority on one side of the plate's colour; the plate's texture (brushed
    metal, wood grain, film) is dense and about symmetric, and often holds most of the
    variance, along grey or the plate's own hue. So: whiten by the deviations' covariance
    (the texture's, mostly), take the direction of largest third moment there (a coarse
    sphere, then the fixed-point iteration w <- E[z (w.z)^2] for that moment, as in ICA) and
    map it back: the axis is then about C^-1 (sand - plate), the Fisher direction that sets
    the sand against the texture. Returns (unit axis in channel space, oriented so that sand
    is positive; the skew along it; the skew along grey), skews as m3 / m2^1.5.
    """
    d = d - d.sum(axis=0) / len(d)
    C = d.T @ d / len(d)
    # A variance floor (COLOUR_WHITEN_FLOOR of the mean channel variance): whitening must not
    # blow up the chroma of a grey scene (JPEG chroma blocks, colour fringes round dark
    # grains) to unit variance, where its heavy tails would beat grey sand's.
    ev, V = np.linalg.eigh(C + COLOUR_WHITEN_FLOOR * np.trace(C) / 3.0 * np.eye(3))
    keep = ev > 1e-6 * max(float(ev[-1]), 1e-12)    # channels that are copies add nothing
    W = np.where(keep, V / np.sqrt(np.where(keep, ev, 1.0)), 0.0)
    z = d @ W
    n = float(len(z))
    # The start: the best of the sphere's directions on every third sample (as products, not
    # a BLAS call: threads cost more than this tiny product). No clipping of the tails:
    # strong sparse sand is itself the far tail.
    zs = z[::3]
    P = zs[:, :1] * _SPHERE[:, 0] + zs[:, 1:2] * _SPHERE[:, 1] + zs[:, 2:3] * _SPHERE[:, 2]
    P2 = P * P
    m2, m3 = P2.sum(axis=0), (P2 * P).sum(axis=0)       # (sums: the same argmax)
    w = _SPHERE[int(np.argmax(m3 / np.maximum(m2, 1e-12) ** 1.5))]
    for _ in range(8):
        u = np.square(z @ w) @ z / n
        nu = float(np.linalg.norm(u))
        if nu < 1e-12:
            break
        w = u / nu
    a = W @ w

    def skew(p):
        s2 = float(p @ p) / n
        return float((p * p) @ p) / n / s2 ** 1.5 if s2 > 0 else 0.0

    na = float(np.linalg.norm(a))
    a = a / na if na > 0 else _GREY_AXIS.copy()
    s_axis = skew(d @ a)
    if s_axis < 0:
        a, s_axis = -a, -s_axis
    return a, s_axis, skew(d @ _GREY_AXIS)


def _colour_deviations(img: np.ndarray, mask, sigma_px: float, max_n: int = 6000):
    """Fine-scale deviations (image minus its Gaussian blur) of a float32 colour image at
    <= ``max_n`` pixels spread over ``mask`` (None: everywhere): ((N, 3) float64 deviations,
    (N, 3) the pixels themselves). The middle of the mask (within COLOUR_HUB_OVER_R of its
    equivalent radius from its centroid) is left out: a centre bolt, hub or clamp has a colour
    of its own, and it is not sand."""
    import cv2

    H, W = img.shape[:2]
    idx = np.flatnonzero(np.ones(H * W, bool) if mask is None else np.asarray(mask, bool))
    n_all = len(idx)
    idx = idx[::max(1, n_all // max_n)]
    ys, xs = np.divmod(idx, W)
    r2 = (xs - xs.mean()) ** 2 + (ys - ys.mean()) ** 2
    idx = idx[r2 >= COLOUR_HUB_OVER_R ** 2 * n_all / np.pi]
    px = img.reshape(-1, 3)[idx]
    hp = px - cv2.GaussianBlur(img, (0, 0), float(sigma_px)).reshape(-1, 3)[idx]
    return hp.astype(np.float64), px


def to_grey(image: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """One float32 channel in which sand contrasts with the plate.

    Grey input is returned as float32. For colour, the channels are projected on the axis on
    which their fine-scale deviations (difference from a blurred copy, on a subsample) are
    most one-sided (:func:`_sand_colour_axis`): sparse sand lies on one side of the plate's
    colour whatever its hue, while the plate's own texture is about symmetric and smooth light
    changes act on all channels alike (grey sand gives about the grey axis). ``mask``
    (bool, the image's shape): measure the axis there only (the plate: the table, the rim's
    edge and the markers around it have colours of their own). The projection is offset to
    the plate's median grey level, so the relative residuals segment takes stay finite.
    """
    import cv2

    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[..., 0]
    if img.ndim == 2:
        return img.astype(np.float32, copy=False)
    img = np.ascontiguousarray(img[..., :3], dtype=np.float32)
    step = max(1, int(round(max(img.shape[:2]) / 400)))
    sub = np.ascontiguousarray(img[::step, ::step])
    sel = None
    if mask is not None:
        sel = np.asarray(mask, bool)[::step, ::step]
        if np.count_nonzero(sel) < 100:
            sel = None
    d, px = _colour_deviations(sub, sel, 4.0)
    axis = _sand_colour_axis(d)[0].astype(np.float32)
    grey_axis = _GREY_AXIS.astype(np.float32)
    out = cv2.transform(img, axis.reshape(1, 3))
    out += float(np.median(px @ grey_axis) - np.median(px @ axis))
    return out


#: Variance floor of the colour whitening, over the mean channel variance (on the quick set's
#: truth top views the axis keeps >= 0.7 of the best linear d' on 45 of the 61 hard photos
#: at 0.02, 26 without a floor (grey sand lost to chroma noise), 41 at 0.05 (coloured sand
#: losing to the plate texture)).
COLOUR_WHITEN_FLOOR = 0.02

#: Centre of the plate (over its radius) left out of the colour statistics: bolt, hub, clamp.
COLOUR_HUB_OVER_R = 0.12

#: Colour is worth a decode when the fine-scale deviations on the plate are this many times
#: more one-sided (skew) along their best colour axis than along grey (1.0 for grey sand on a
#: grey plate; red, blue or green sand on metal, brass or film photos of weak grey contrast
#: 1.3-24 on the benchmark renders; the contrast test in pipeline.run_stages then decides).
COLOUR_GAIN_MIN = 1.3

#: Skew floor of colour_gain's ratio: a grey skew near zero (no sand seen in grey at all)
#: must not make chroma noise look like a large gain.
COLOUR_SKEW_FLOOR = 0.2


def colour_gain(image: np.ndarray, mask: np.ndarray, sigma_px: float) -> float:
    """How much more one-sided (sand-like) the fine-scale deviations (image minus its Gaussian
    blur of ``sigma_px``) over ``mask`` are along their best colour axis
    (:func:`_sand_colour_axis`) than along grey: (s_axis + f) / (|s_grey| + f), f =
    COLOUR_SKEW_FLOOR. Meant for a small reduced colour decode (sand lines a few px wide); 1.0
    for a grey image, NaN for too few pixels."""
    img = np.asarray(image, np.float32)
    if img.ndim != 3 or img.shape[2] < 3:
        return 1.0
    m = np.asarray(mask, bool)
    if np.count_nonzero(m) < 100:
        return float("nan")
    d = _colour_deviations(np.ascontiguousarray(img[..., :3]), m, sigma_px)[0]
    _, s_axis, s_grey = _sand_colour_axis(d)
    f = COLOUR_SKEW_FLOOR
    return float(max(s_axis + f, abs(s_grey) + f) / (abs(s_grey) + f))


def _block_percentiles(img: np.ndarray, valid: np.ndarray, b: int, qs):
    """Per-block percentiles of ``img`` over ``valid`` pixels: list of (Hb, Wb) arrays, NaN where
    fewer than a quarter of a block's pixels are valid. Blocks of >= 12 px are sampled every
    second pixel in each direction (>= 36 samples, 4x less to sort; the background is a smooth
    surface through these values anyway)."""
    H, W = img.shape
    Hb, Wb = -(-H // b), -(-W // b)
    st = 2 if b >= 12 else 1
    bs = -(-b // st)
    if b % st == 0:
        # the samples are every st-th pixel: take them by slicing, not from a padded copy of the
        # whole image (past the image's edge: not valid, as the padding was)
        vs, xs = valid[::st, ::st], img[::st, ::st]
        v = np.zeros((Hb * bs, Wb * bs), bool)
        v[:vs.shape[0], :vs.shape[1]] = vs
        x = np.full(v.shape, np.inf, np.result_type(img.dtype, np.float32))
        np.copyto(x[:xs.shape[0], :xs.shape[1]], xs, where=vs)
        v = v.reshape(Hb, bs, Wb, bs)
        x = x.reshape(Hb, bs, Wb, bs)
    else:
        pad = ((0, Hb * b - H), (0, Wb * b - W))
        v = np.pad(valid, pad, constant_values=False).reshape(Hb, b, Wb, b)[:, ::st, :, ::st]
        x = np.pad(img, pad, mode="edge").reshape(Hb, b, Wb, b)[:, ::st, :, ::st]
        x = np.where(v, x, np.float32(np.inf))
    x = x.transpose(0, 2, 1, 3).reshape(Hb, Wb, bs * bs)
    n = v.sum(axis=(1, 3))
    x.sort(axis=-1)
    out = []
    for q in qs:
        k = np.clip(np.round(q * (n - 1)).astype(np.int64), 0, bs * bs - 1)
        p = np.take_along_axis(x, k[..., None], axis=-1)[..., 0].astype(np.float32)
        p[n < 0.25 * bs * bs] = np.nan
        out.append(p)
    return out


def _pct(a: np.ndarray, sel: np.ndarray, q, step: int = 3):
    """Percentile(s) ``q`` of ``a`` over ``sel`` on a strided subsample (every ``step``-th pixel in
    each direction: 9x fewer values to copy and partition; at the work scale that still leaves
    ~35 000 plate pixels, and the maps it is used on are smooth at that scale)."""
    v = a[::step, ::step][sel[::step, ::step]]
    if v.size < 50:
        v = a[sel]
    return np.percentile(v, q)


def _block_median(grid: np.ndarray, k: int) -> np.ndarray:
    """``ndimage.median_filter(grid, size=k, mode="nearest")`` for odd ``k`` on a small block grid
    without NaN, the same values ~2x faster (one partition of the k x k windows)."""
    w = np.lib.stride_tricks.sliding_window_view(np.pad(grid, k // 2, mode="edge"), (k, k))
    w = w.reshape(*grid.shape, k * k)
    return np.partition(w, k * k // 2, axis=-1)[..., k * k // 2]


def _replace_sand_blocks(grid: np.ndarray, sign: float, rounds: int = 2) -> np.ndarray:
    """Block background values that sit toward the sand's side (``sign`` +1: brighter) of their
    3 x 3 neighbourhood's median by more than 3 robust deviations take that median; NaN kept."""

    x = np.asarray(grid, np.float64).copy()
    ok = np.isfinite(x)
    if ok.sum() < 9:
        return x
    for _ in range(rounds):
        f = np.where(np.isfinite(x), x, np.nanmedian(x))
        med = _block_median(f, 3)
        dev = sign * (x - med)
        dd = dev[ok]
        scale = 1.4826 * float(np.median(np.abs(dd - np.median(dd)))) + 1e-9
        bad = ok & (dev > 3.0 * scale)
        if not bad.any():
            break
        x[bad] = med[bad]
    return x


def _fill_smooth_upsample(grid: np.ndarray, b: int, shape, smooth_blocks: float = 1.0,
                          step: int = 1) -> np.ndarray:
    """Fill NaN blocks from the nearest valid block, smooth, and resize to ``shape`` so that a
    block's value sits at its centre pixel. ``step`` 2: on the half grid (pixel i = work pixel
    2 i, to within half a work pixel), ``shape`` still the work shape."""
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
    if step > 1:
        up = cv2.resize(grid, (-(-Wb * b // step), -(-Hb * b // step)),
                        interpolation=cv2.INTER_LINEAR)
        return up[: -(-shape[0] // step), : -(-shape[1] // step)]
    up = cv2.resize(grid, (Wb * b, Hb * b), interpolation=cv2.INTER_LINEAR)
    return up[: shape[0], : shape[1]]


def plate_mask(shape, center_px, radius_px, *, rim_margin: float = 0.015,
               bolt_radius_over_a: float | None = None) -> np.ndarray:
    """Bool mask of the analysed plate area: r < (1 - rim_margin) a and r > bolt radius."""
    return _plate_mask_ro(tuple(int(v) for v in shape), tuple(float(v) for v in center_px),
                          float(radius_px), float(rim_margin),
                          None if bolt_radius_over_a is None else float(bolt_radius_over_a)).copy()


@functools.lru_cache(maxsize=8)
def _plate_mask_ro(shape, center_px, radius_px, rim_margin, bolt_radius_over_a) -> np.ndarray:
    """plate_mask, cached and read-only: the pipeline's top views all share one geometry
    (same size, centre and radius), so the masks are the same from photo to photo."""
    m = _plate_mask(shape, center_px, radius_px, rim_margin, bolt_radius_over_a)
    m.flags.writeable = False
    return m


@functools.lru_cache(maxsize=8)
def _outside_ro(shape, center_px, radius_px, rim_margin, bolt_radius_over_a) -> np.ndarray:
    """~_plate_mask_ro(...), cached and read-only."""
    m = ~_plate_mask_ro(shape, center_px, radius_px, rim_margin, bolt_radius_over_a)
    m.flags.writeable = False
    return m


def _plate_mask(shape, center_px, radius_px, rim_margin, bolt_radius_over_a) -> np.ndarray:
    H, W = shape
    cx, cy = center_px
    yy, xx = np.ogrid[:H, :W]
    ir = np.float32(1.0 / float(radius_px))
    dx = (xx.astype(np.float32) - np.float32(cx)) * ir
    dy = (yy.astype(np.float32) - np.float32(cy)) * ir
    r2 = dx * dx + dy * dy
    m = r2 < (1.0 - rim_margin) ** 2
    if bolt_radius_over_a:
        m &= r2 > float(bolt_radius_over_a) ** 2
    return m


def _components_shape(mask: np.ndarray, min_area: int):
    """Area-weighted compactness (area / bbox-side^2, 0.79 for a disc, ~0 for lines and rings) and
    the area-weighted 90th percentile half-width (px) of the mask's components."""
    import cv2

    m8 = mask.astype(np.uint8)
    n, lab, st, _ = cv2.connectedComponentsWithStats(m8, connectivity=8)
    if n <= 1:
        return 0.0, 0.0, 0
    area = st[1:, cv2.CC_STAT_AREA].astype(float)
    side = np.maximum(st[1:, cv2.CC_STAT_WIDTH], st[1:, cv2.CC_STAT_HEIGHT]).astype(float)
    keep = area >= min_area
    if not keep.any():
        return 0.0, 0.0, 0
    compact = area[keep] / side[keep] ** 2
    w = area[keep] / area[keep].sum()
    dt = cv2.distanceTransform(m8, cv2.DIST_L2, 3)
    half_w = float(_pct(dt, mask, 90)) if mask.any() else 0.0
    return float((compact * w).sum()), half_w, int(keep.sum())


def _grain_highpass(g):
    """Grain-scale high-pass of the work image (1-2 px grains)."""
    import cv2

    return g - cv2.GaussianBlur(g, (0, 0), 1.2)


def _grain_energy_h(g, hp=None):
    """The grain high-pass's energy averaged on the half grid (pyrDown: 2x2-area mean, no grain
    energy lost); ``hp``: that high-pass if already at hand."""
    import cv2

    if hp is None:
        hp = _grain_highpass(g)
    return cv2.pyrDown(hp * hp)


def _texture_excess(g, scale, plate, sigma_d, hp=None, e2=None):
    """Grain-scale texture (local RMS of the fine high-pass, relative to the light level) above
    the plate's own (30th percentile): grains make it, smooth light does not. Returned at half
    the work scale (pixel (i, j) is work pixel (2i, 2j)): it is a local RMS over >= 2 sigma_d,
    and it only steers a smooth damping factor."""
    import cv2

    if e2 is None:
        e2 = _grain_energy_h(g, hp)
    tex = np.sqrt(np.clip(cv2.GaussianBlur(e2, (0, 0), max(0.5, np.sqrt(max(
        (2.0 * sigma_d) ** 2 - 1.0, 0.0)) / 2)), 0, None))
    h, w = tex.shape
    tex /= scale[:2 * h:2, :2 * w:2][:h, :w]
    ph = plate[:2 * h:2, :2 * w:2]
    t_plate = float(_pct(tex, ph, 30, 2))
    return np.sqrt(np.clip(tex * tex - t_plate * t_plate, 0, None))


def _median5(a, b, c, d, e):
    """Element-wise median of five arrays, exactly (it selects one of them), by min/max: the
    smaller of two pairs' minima has three values above it and the larger of their maxima three
    below, so neither is the median, which is then the median of the other two and ``e``."""
    x = np.maximum(np.minimum(a, b), np.minimum(c, d))
    y = np.minimum(np.maximum(a, b), np.maximum(c, d))
    return np.maximum(np.minimum(x, y), np.minimum(np.maximum(x, y), e))


def _running_median_cols(S: np.ndarray, chunk: int, n_chunks: int) -> np.ndarray:
    """Running median of each row of S over ~``n_chunks * chunk`` columns, fast: medians of
    chunks, a running median of those, linear interpolation back to every column."""
    from scipy import ndimage

    ns, nt = S.shape
    nch = max(1, -(-nt // chunk))
    Sp = np.empty((ns, nch * chunk), S.dtype)          # edge-padded to whole chunks
    Sp[:, :nt] = S
    Sp[:, nt:] = S[:, -1:]
    X = np.sort(Sp.reshape(ns, nch, chunk), axis=2)  # short rows: sorting beats np.median
    h = chunk // 2
    M = X[..., h] if chunk % 2 else (X[..., h - 1] + X[..., h]) / 2    # = np.median, bit for bit
    k = min(n_chunks, nch)
    if k % 2:       # odd window: the middle of each sorted window (= median_filter, "nearest")
        Mp = np.concatenate([np.repeat(M[:, :1], k // 2, 1), M, np.repeat(M[:, -1:], k // 2, 1)],
                            axis=1)
        if k == 5:  # (the strips' window: a min/max network, ~4x faster than sorting windows)
            M = _median5(*(Mp[:, i:i + nch] for i in range(5)))
        else:
            M = np.sort(np.lib.stride_tricks.sliding_window_view(Mp, k, axis=1), axis=2)[..., k // 2]
    else:
        M = ndimage.median_filter(M, size=(1, k), mode="nearest")
    pos = np.clip((np.arange(nt) - 0.5 * (chunk - 1)) / chunk, 0, nch - 1)
    i0 = np.minimum(pos.astype(np.int64), max(nch - 2, 0))
    w = pos - i0
    i1 = np.minimum(i0 + 1, nch - 1)
    # (= M[:, i0] * (1 - w) + M[:, i1] * w, with 3x fewer temporaries)
    M = M.astype(np.float64)
    out = np.take(M, i0, axis=1)
    out *= 1 - w
    hi = np.take(M, i1, axis=1)
    hi *= w
    out += hi
    return out


def _strip(g, plate_u8, center, Rs, a, r0, half, edge, chunk, rows=None):
    """Samples of ``g`` across (rows: s, -half..half) and along (cols: t) the line at angle ``a``
    (normal direction, rad) and offset ``r0`` (px from the centre), on the plate; with the
    running-median profile along the band above the straight baseline between the strip's
    sides (``C``). None when less than half the chord is on the plate. ``rows`` (sorted, the
    first and last ``edge`` rows among them): ``C`` of those rows only (each row's profile is
    its own), the same values as those rows of the whole strip's."""
    import cv2

    sft = np.arange(-half, half + 1.0)
    frac = (sft[:, None] + half) / (2.0 * half)
    nx, ny = np.cos(a), np.sin(a)
    L = np.sqrt(max(Rs * Rs - r0 * r0, 0.0))
    t = np.arange(-L, L + 1.0)
    mx = (center[0] + r0 * nx - t[None, :] * ny + sft[:, None] * nx).astype(np.float32)
    my = (center[1] + r0 * ny + t[None, :] * nx + sft[:, None] * ny).astype(np.float32)
    V = cv2.remap(plate_u8, mx, my, cv2.INTER_NEAREST, borderValue=0) > 0
    cols = V[half - edge: half + edge + 1].all(axis=0)        # the band's core on the plate
    if cols.sum() < 0.5 * len(t):
        return None
    V = V[:, cols]
    mxc, myc = mx[:, cols], my[:, cols]             # (copies)
    # Off the plate (a strip's corners near the rim): the nearest sample on the plate along s.
    # Only the few columns that leave the plate; the samples are taken there (remap is
    # pointwise: the same values as sampling the whole strip and moving them).
    bad = np.flatnonzero(~V.all(axis=0))
    if bad.size:
        Vb = V[:, bad]
        ri = np.arange(len(sft), dtype=np.int32)[:, None]
        first = np.maximum.accumulate(np.where(Vb, ri, -1), axis=0)
        last = np.minimum.accumulate(np.where(Vb, ri, len(sft))[::-1], axis=0)[::-1]
        near = np.clip(np.where(first >= 0, first, last), 0, len(sft) - 1)
        mxc[:, bad] = np.take_along_axis(mxc[:, bad], near, axis=0)
        myc[:, bad] = np.take_along_axis(myc[:, bad], near, axis=0)
    fr = frac
    if rows is not None:
        # only these rows' samples and their profiles (each row's profile is its own)
        mxc, myc, fr = mxc[rows], myc[rows], frac[rows]
    S = cv2.remap(g, mxc, myc, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    P = _running_median_cols(S, chunk, 5)
    lo_side, hi_side = P[:edge].mean(axis=0), P[-edge:].mean(axis=0)
    C = P - (lo_side[None, :] * (1 - fr) + hi_side[None, :] * fr)
    return dict(C=C, cols=cols, t=t, L=L, mx=mx, my=my, nx=nx, ny=ny, sft=sft, rows=rows)


def _median_rows(X: np.ndarray) -> np.ndarray:
    """np.median(X, axis=1), bit for bit, from one partition (np.median's own overhead is
    several times the partition's on a strip of a few hundred columns)."""
    n = X.shape[1]
    h = n // 2
    P = np.partition(X, h if n % 2 else [h - 1, h], axis=1)
    out = P[:, h] if n % 2 else (P[:, h - 1] + P[:, h]) / 2
    bad = np.isnan(X).any(axis=1)
    if bad.any():
        out = np.where(bad, np.nan, out)
    return out


def _band_profile(C, half, edge, min_top):
    """Peak row j (within +-edge of the strip's centre line) of the band's median profile
    across, its height, the rows (lo, hi) above half height and the fraction of the chord
    where the band is seen (> 0.3 of its height); None when too faint or broader than the
    strip (glare, light)."""
    prof = _median_rows(C)
    j = int(np.argmax(prof[half - edge: half + edge + 1])) + half - edge
    top = float(prof[j])
    if top < min_top:
        return None
    lo_, hi_ = j, j
    while lo_ > 0 and prof[lo_ - 1] > 0.5 * top:
        lo_ -= 1
    while hi_ < len(prof) - 1 and prof[hi_ + 1] > 0.5 * top:
        hi_ += 1
    if lo_ == 0 or hi_ == len(prof) - 1:
        return None
    cov = float((C[j] > 0.3 * top).mean())          # a streak runs along its whole chord
    return j, top, lo_, hi_, cov


def _strip_geometry(Rs):
    """Strip half width, side width and running-median chunk (px) for a work radius."""
    return int(round(0.2 * Rs)), max(2, int(round(0.03 * Rs))), max(4, int(round(0.06 * Rs)))


def _hough_peaks(acc, ang, dist, min_dist: int, min_angle: int, threshold: float, num: int):
    """Strongest local maxima of a Hough accumulator (rows: distance, cols: angle) above
    ``threshold``, greedily at least ``min_dist`` rows or ``min_angle`` columns apart (the
    angle axis wraps, with the distance's sign flipped): (angles, distances). Like skimage's
    hough_line_peaks, whose generic peak search is most of this stage's cost."""
    import cv2

    a32 = np.ascontiguousarray(acc, np.float32)
    k = np.ones((2 * min_dist + 1, 2 * min_angle + 1), np.uint8)
    loc = (a32 >= threshold) & (a32 >= cv2.dilate(a32, k, borderType=cv2.BORDER_REPLICATE))
    ii, jj = np.nonzero(loc)
    if ii.size == 0:
        return np.zeros(0), np.zeros(0)
    order = np.argsort(-a32[ii, jj], kind="stable")
    n_a, n_d = acc.shape[1], acc.shape[0]
    keep = []
    for o in order:
        i, j = ii[o], jj[o]
        ok = True
        for (ki, kj) in keep:
            dj = abs(j - kj)
            if dj <= min_angle and abs(i - ki) <= min_dist:
                ok = False
                break
            # the same line seen across the +-90 deg seam: (theta - 180, -rho)
            if n_a - dj <= min_angle and abs(i - (n_d - 1 - ki)) <= min_dist + 1:
                ok = False
                break
        if ok:
            keep.append((i, j))
            if len(keep) >= num:
                break
    ki = np.array([k_[0] for k_ in keep]); kj = np.array([k_[1] for k_ in keep])
    return ang[kj], dist[ki]


@functools.lru_cache(maxsize=4)
def _hough_chords(shape, cx, cy, Rs):
    """The plate's chord length (at least 1 px) along every line of ``hough_line``'s default
    accumulator for an image of ``shape`` (rows: distance, cols: the 180 angles), and where it
    is > 0.6 Rs; read-only and cached (a function of the geometry alone)."""
    thetas = np.linspace(-np.pi / 2, np.pi / 2, 180, endpoint=False)
    off = int(np.ceil(np.sqrt(shape[0] * shape[0] + shape[1] * shape[1])))
    dist = np.linspace(-off, off, 2 * off + 1)                      # as hough_line's
    rho = dist[:, None] - (cx * np.cos(thetas) + cy * np.sin(thetas))[None, :]
    chord = 2.0 * np.sqrt(np.clip(Rs * Rs - rho * rho, 0, None))
    long_, chord1 = chord > 0.6 * Rs, np.maximum(chord, 1)
    long_.flags.writeable = chord1.flags.writeable = False
    return long_, chord1


def _find_streaks(g, plate, center, Rs, ref, sand_brighter, texture, *, max_bands: int = 4):
    """Candidate specular streaks on ``g`` (a reduced work image): (bands, hough_fill_max).

    Bands are peaks of a Hough transform of the bright low-pass residual, normalised by the chord
    length (a streak fills its chord), refined on the band's centroid; each band dict holds its
    angle, offset (px from the centre), width, cover, texture ``ratio`` and whether it is to be
    ``removed`` (smooth: far less texture for its contrast than the sand elsewhere has).
    ``texture(lp, r)`` gives the (excess, rel) maps on this grid, called only when there are
    peaks, from the low pass ``lp`` and its excess ``r`` over ``ref``.
    """
    import cv2
    from skimage.transform import hough_line

    lp = cv2.GaussianBlur(g, (0, 0), max(1.0, 0.008 * Rs))
    r = lp - ref
    rp = r[::2, ::2][plate[::2, ::2]]
    med = float(np.median(rp))
    mad = 1.4826 * float(np.median(np.abs(rp - med))) + 1e-9
    thr = max(float(np.percentile(rp, 92)), med + 3.0 * mad)
    cand = plate & (r > thr)
    thetas = np.linspace(-np.pi / 2, np.pi / 2, 180, endpoint=False)
    acc, ang, dist = hough_line(cand, thetas)
    cx, cy = center
    long_, chord1 = _hough_chords(g.shape, float(cx), float(cy), float(Rs))
    fill = np.divide(acc, chord1, out=np.zeros(acc.shape), where=long_)
    if not (fill >= 0.5).any():
        return [], float(fill.max())
    pa, pd = _hough_peaks(fill, ang, dist, max(3, int(0.06 * Rs)), 6, 0.5, max_bands)
    if len(pa) == 0:
        return [], float(fill.max())
    excess, rel = texture(lp, r)
    H, W = g.shape
    g = np.ascontiguousarray(g, np.float32)
    plate_u8 = plate.astype(np.uint8)
    half, edge, chunk = _strip_geometry(Rs)
    cand_y, cand_x = np.nonzero(cand)
    ri = np.arange(2 * half + 1)
    rows_first = np.flatnonzero((np.abs(ri - half) <= 3 * edge) | (ri < edge)
                                | (ri > 2 * half - edge))
    bands = []
    for a, d in zip(pa, pd):
        r0 = d - (cx * np.cos(a) + cy * np.sin(a))
        a0, r00 = a, r0
        # (this first strip serves the centroid: its core and the sides its baseline needs)
        st = _strip(g, plate_u8, center, Rs, a, r0, half, edge, chunk, rows=rows_first)
        if st is None:
            continue
        # The Hough bin is 1 deg and 1 px: refine the line on the band's centroid along it
        # (a streak's profile is a few px wide over a chord of hundreds).
        C, sft = st["C"], st["sft"]
        tc = st["t"][st["cols"]]
        core = np.abs(sft) <= 3 * edge
        w_ = np.clip(C[core if st["rows"] is None else core[st["rows"]]], 0, None)
        w_ = np.clip(w_ - 0.5 * w_.max(axis=0, keepdims=True), 0, None)
        with np.errstate(invalid="ignore", divide="ignore"):
            cen = (w_ * sft[core][:, None]).sum(axis=0) / w_.sum(axis=0)
        okc = np.isfinite(cen) & (w_.sum(axis=0) > 0)
        if okc.sum() > 20:
            slope, icpt = np.polyfit(tc[okc], cen[okc], 1)
            a, r0 = a + np.arctan(slope), r0 + icpt
            refined = _strip(g, plate_u8, center, Rs, a, r0, half, edge, chunk)
        else:
            refined = None
        if refined is not None:
            st = refined
        elif st["rows"] is not None:                 # the first strip whole, after all
            st = _strip(g, plate_u8, center, Rs, a0, r00, half, edge, chunk)
        C, cols = st["C"], st["cols"]
        bp = _band_profile(C, half, edge, 3.0 * mad)
        if bp is None:
            continue
        j, top, lo_, hi_, cov = bp
        mxb, myb = st["mx"][lo_:hi_ + 1], st["my"][lo_:hi_ + 1]       # the band's rows only
        Xs = cv2.remap(excess, mxb, myb, cv2.INTER_LINEAR)[:, cols]
        Rs_ = cv2.remap(rel, mxb, myb, cv2.INTER_LINEAR)[:, cols]
        ratio = float(np.median(Xs) / max(np.median(Rs_), 1e-9))
        # (only the candidate pixels: the reference below is taken there)
        sd = (cand_x - cx) * st["nx"] + (cand_y - cy) * st["ny"] - r0
        off_band = ~((sd > lo_ - half - edge) & (sd < hi_ - half + edge))
        bands.append(dict(angle_deg=float(np.rad2deg(a)), offset_over_a=float((r0 + j - half) / Rs),
                          width_over_a=float((hi_ - lo_ + 1) / Rs), contrast=top, cover=cov,
                          ratio=ratio, _a=a, _r0=r0, _off=off_band))
    if not bands:
        return [], float(fill.max())
    # reference: the texture ratio of the bright candidates off every band (sand, if bright)
    off = np.ones(cand_y.size, bool)
    for b in bands:
        off &= b.pop("_off")
    ref_pix = (cand_y[off], cand_x[off]) if sand_brighter else plate & (r < 2 * med - thr)
    n_ref = ref_pix[0].size if sand_brighter else int(ref_pix.sum())
    rest = float(np.percentile(excess[ref_pix] / np.maximum(rel[ref_pix], 1e-9), 70)) \
        if n_ref > 50 else 0.0
    # Nodal diameters all cross at the centre, specular streaks lie wherever the lights are: two
    # or more bands through the centre are diameters, however smooth (a dense line of white
    # sand is a flat white band, motion blur smears the grains of any line).
    n_centre = sum(abs(b["offset_over_a"]) < CENTRE_BAND_OVER_A for b in bands)
    for b in bands:
        # Smooth: far less texture for its contrast than the sand has (or, when the sand shows
        # no texture to compare with, hardly any texture at all). A band through the centre is
        # what a nodal diameter looks like, and a dense sand line has less texture per contrast
        # than the scattered grains of the reference (0.23-1.0 of it on 190 renders, where
        # off-centre glare reaches 0.45): it must be far smoother to go, and cannot go on
        # smoothness alone when no sand texture exists to compare with (soft, defocused sand).
        through_centre = abs(b["offset_over_a"]) < CENTRE_BAND_OVER_A
        if through_centre:
            b["smooth"] = bool(n_centre < 2 and rest > 0.05 and b["ratio"] < 0.12 * rest)
        else:
            b["smooth"] = bool(b["ratio"] < (0.4 * rest if rest > 0.05 else 0.02))
        b["reference_ratio"] = rest
        b["removed"] = bool(b["smooth"] and b["cover"] > 0.6)
    return bands, float(fill.max())


def _destreak(g, plate, center, Rs, ref_h, sand_brighter, details, *, hp=None, e2h=None,
              gh=None, max_bands: int = 4):
    """Remove specular streaks (reflected tube lights, a window edge) from the work image ``g``.

    A streak is a long, straight, bright band across the plate, smooth (no grain texture) and
    usually off-centre; sand lines of a circular plate are radial or circular and grainy, and the
    straight lines of square plates are grainy too, so smoothness is what condemns a band. The
    bands are found and judged at half the work scale (``_find_streaks``: a streak is >= 0.01 a
    wide and hundreds of px long, and this is most of the cost); a smooth band's running-median
    profile across it is then taken at the work scale and subtracted, so the sand that crosses it
    survives and the plate beside it is not mistaken for dark sand.
    ``ref_h``: the plate's smooth light level on the half grid; ``gh``, ``e2h``: ``pyrDown(g)``
    and the grain energy on the half grid, if at hand. Returns the corrected image
    (or ``g`` itself).
    """
    import cv2

    # pyrDown: half size, pixel (x, y) -> (x / 2, y / 2), smoothed before decimation
    if gh is None:
        gh = cv2.pyrDown(np.ascontiguousarray(g, np.float32))
    ph = plate[::2, ::2]
    hh = min(gh.shape[0], ph.shape[0], ref_h.shape[0])
    wh = min(gh.shape[1], ph.shape[1], ref_h.shape[1])

    def texture(lp, r):
        """Grain-scale texture relative to the light level (``lp``, the half-scale low pass),
        above the plate's own, and the low-pass contrast ``r``. The high-pass is taken at the
        work scale (grains are 1-2 px there; at half scale a brushed or rubber texture looks
        like grain), its energy then averaged on the half grid."""
        e2 = cv2.GaussianBlur(_grain_energy_h(g, hp) if e2h is None else e2h, (0, 0),
                              0.87)[:hh, :wh]
        lvl = np.abs(lp) + 1e-6
        tex = np.sqrt(np.clip(e2, 0, None)) / lvl
        t_plate = float(_pct(tex, ph[:hh, :wh], 30))
        excess = np.sqrt(np.clip(tex * tex - t_plate * t_plate, 0, None)).astype(np.float32)
        return excess, (np.abs(r) / lvl).astype(np.float32)

    bands, fmax = _find_streaks(gh[:hh, :wh], ph[:hh, :wh], (center[0] / 2, center[1] / 2),
                                Rs / 2, ref_h[:hh, :wh], sand_brighter, texture,
                                max_bands=max_bands)
    details["streak_hough"] = [fmax]
    todo = []
    if any(b["smooth"] for b in bands):
        g = np.ascontiguousarray(g, np.float32)
        plate_u8 = plate.astype(np.uint8)
        half, edge, chunk = _strip_geometry(Rs)
    for b in bands:
        if not b["smooth"]:
            continue
        # A smooth band: its profile (peak, width, cover along the chord) at the work scale,
        # where the correction is taken.
        st = _strip(g, plate_u8, center, Rs, b["_a"], 2.0 * b["_r0"], half, edge, chunk)
        bp = None if st is None else _band_profile(st["C"], half, edge, 0.0)
        if bp is None:
            b["removed"] = False
            continue
        j, top, lo_, hi_, cov = bp
        b.update(offset_over_a=float((2.0 * b["_r0"] + j - half) / Rs),
                 width_over_a=float((hi_ - lo_ + 1) / Rs), cover=cov, removed=bool(cov > 0.6))
        if b["removed"]:
            # A reflection's profile across the band is a smooth bump (an extended, defocused
            # light); dark sand running inside the band along it (a nodal diameter a few
            # degrees off the streak) is a dip in it, which the running median along the band
            # takes in, and subtracting it would erase the line. A grey closing across the
            # band over its width fills such dips and leaves a bump as it is (it has no
            # interior minimum). (Bright sand on a bright band is a peak on the bump, which no
            # such filter tells from the bump's own top.)
            if not sand_brighter and hi_ - lo_ >= 2:
                # (OpenCV's, ~7x faster than ndimage.grey_closing, the same values)
                st = dict(st, C=cv2.morphologyEx(st["C"].astype(np.float32), cv2.MORPH_CLOSE,
                                                 np.ones((hi_ - lo_ + 1, 1), np.uint8)))
            todo.append((b, st))
    found = [{kk: float(v) for kk, v in b.items() if not kk.startswith("_")} for b in bands]
    if found:
        details["streaks"] = found
    if not todo:
        return g
    H, W = g.shape
    yy, xx = np.ogrid[:H, :W]
    xx = xx.astype(np.float32) - np.float32(center[0])
    yy = yy.astype(np.float32) - np.float32(center[1])
    out = g.copy()
    for b, st in todo:
        C, cols, t, nx, ny = st["C"], st["cols"], st["t"], st["nx"], st["ny"]
        # only the pixels of the strip: every one takes its (s, t) sample of C
        sd = xx * np.float32(nx) + yy * np.float32(ny) - np.float32(2.0 * b["_r0"])
        ys, xs = np.nonzero(np.abs(sd) < half)
        if ys.size == 0:
            continue
        s_pix = sd[ys, xs]
        tt = np.full(len(t), np.nan)
        tt[cols] = np.arange(cols.sum())
        tt = np.interp(np.arange(len(t)), np.nonzero(cols)[0], tt[cols])   # fill plate gaps
        tpos = -xx[0, xs] * ny + yy[ys, 0] * nx + st["L"]
        n = ys.size
        npad = -(-n // 1024) * 1024                 # remap maps: < 32767 columns, so 2-D
        mapx = np.zeros(npad, np.float32)
        mapy = np.zeros(npad, np.float32)
        mapx[:n] = np.interp(tpos, np.arange(len(t)), tt)
        mapy[:n] = s_pix + half
        # Crossing streaks add up, and so do their corrections (each band's running median
        # ignores the short stretch where another crosses it).
        corr = cv2.remap(C.astype(np.float32), mapx.reshape(-1, 1024), mapy.reshape(-1, 1024),
                         cv2.INTER_LINEAR, borderValue=0)
        out[ys, xs] -= corr.ravel()[:n]
    return out


def _suppress_smooth_highlights(dens, excess_h, plate, sigma_d, details):
    """Damp density that lacks grain texture: glare and specular streaks are bright but smooth.

    Sand shows texture in proportion to its brightness excess, a highlight barely any. The
    reference is the texture ratio of the better-textured part of this plate's candidate sand
    (a streak can outshine all the sand, so the brightest pixels are no reference), so sand
    that is smooth everywhere (a soft renderer, defocus) is left alone. The damping factor is
    computed at half scale (``excess_h`` from :func:`_texture_excess`): it is dilated and
    blurred over >= 0.04 a anyway.
    """
    import cv2

    h, w = excess_h.shape
    dh = np.ascontiguousarray(dens[:2 * h:2, :2 * w:2])    # (used 6 times: one compact copy)
    ph = plate[:2 * h:2, :2 * w:2]
    hi = float(_pct(dh, ph, 99.5, 2))
    cand = ph & (dh > 0.2 * hi)
    if hi <= 0 or cand.sum() < 50:
        return dens
    ratio = excess_h / np.maximum(dh, 1e-6)
    rho = float(_pct(ratio, cand, 70, 2))
    details["texture_ratio"] = rho
    if rho <= 1e-3:
        return dens
    f = ratio / rho
    f -= 0.15
    f /= 0.25
    np.clip(f, 0.0, 1.0, out=f)
    # Faint density (noise level) is not judged: its ratio is meaningless.
    # (its median and MAD from every second half-grid pixel: ~20 000 values, 4x less to sort)
    dp = dh[::2, ::2][ph[::2, ::2]]
    if dp.size < 50:
        dp = dh[ph]
    med = float(np.median(dp))
    mad = 1.4826 * float(np.median(np.abs(dp - med)))
    np.copyto(f, 1.0, where=~(dh > med + 3.0 * mad))
    f = f.astype(np.float32, copy=False)
    details["smooth_fraction"] = float(np.mean(f[cand] < 0.5))
    if details["smooth_fraction"] == 0.0 and f.min() >= 1.0:
        return dens
    # A dense (even saturated) band is smooth inside but grainy at its edges: textured sand
    # within ~ a wide line's half width vouches for its neighbours. A streak's smooth interior
    # is out of reach unless sand crosses it.
    k = max(3, int(round(0.02 * details["work_radius_px"])) * 2 + 1)
    f = cv2.dilate(f, np.ones((k, k), np.uint8))   # a square kernel is separable: fast
    f = cv2.GaussianBlur(f, (0, 0), 0.5 * sigma_d)
    H, W = dens.shape
    f = cv2.resize(f, (2 * w, 2 * h), interpolation=cv2.INTER_LINEAR)
    if f.shape != dens.shape:
        f = np.pad(f, ((0, max(0, H - f.shape[0])), (0, max(0, W - f.shape[1]))),
                   mode="edge")[:H, :W]
    return np.multiply(dens, f, out=f)


def _polar_valid(plate, c, Rs):
    """The cells of _polarity_features's polar grid that lie wholly on the plate."""
    import cv2

    flags = cv2.WARP_POLAR_LINEAR | cv2.INTER_LINEAR | cv2.WARP_FILL_OUTLIERS
    V = cv2.warpPolar(plate.astype(np.float32), (100, 360), c, Rs, flags) > 0.5
    return V.reshape(72, 5, 50, 2).all(axis=(1, 3))


@functools.lru_cache(maxsize=8)
def _polar_valid_ro(shape, center_px, radius_px, rim_margin, bolt_radius_over_a):
    """_polar_valid of a plate_mask (a function of the geometry alone: cached, read-only)."""
    V = _polar_valid(_plate_mask_ro(shape, center_px, radius_px, rim_margin, bolt_radius_over_a),
                     center_px, radius_px)
    V.flags.writeable = False
    return V


def _polarity_features(dens, plate, center, Rs, valid=None) -> dict:
    """Polar statistics of the sand that tell nodal lines from antinodal mounds.

    On a coarse polar grid (5 deg x 0.02 a, 0.12..0.94 a): ``angular_fraction``, the share of
    the variance explained by angle alone (m >= 1 patterns); ``ray_continuity``, along each ray
    the 15th over the 90th percentile of the density (angles smoothed over 15 deg), weighted by
    the ray's mean squared (a sand line is continuous along a diameter, mounds alternate with
    empty nodal circles); ``centre_ratio``, the density within 0.06 a of the centre over the
    grid's mean; and the angular spectrum of :func:`_angular_harmonics` (1 deg x 0.01 a).
    """
    import cv2
    from scipy.ndimage import uniform_filter1d

    flags = cv2.WARP_POLAR_LINEAR | cv2.INTER_LINEAR | cv2.WARP_FILL_OUTLIERS
    c = (float(center[0]), float(center[1]))
    P = cv2.warpPolar(np.ascontiguousarray(dens, np.float32), (100, 360), c, Rs, flags)
    out_h = _angular_harmonics(P)
    out_h["centre_anisotropy"] = _centre_anisotropy(P)
    P = P.reshape(72, 5, 50, 2).mean(axis=(1, 3))
    V = _polar_valid(plate, c, Rs) if valid is None else valid
    r = (np.arange(50) + 0.5) / 50
    cols = (r > 0.12) & (r < 0.94) & V.all(axis=0)
    out = {"angular_fraction": 0.0, "ray_continuity": 1.0, "centre_ratio": 0.0, **out_h}
    if cols.sum() < 10:
        return out
    Q = P[:, cols]
    tot = float(((Q - Q.mean()) ** 2).sum())
    if tot <= 0:
        return out
    out["angular_fraction"] = float(((Q.mean(axis=1) - Q.mean()) ** 2).sum() * Q.shape[1] / tot)
    Qs = uniform_filter1d(Q, 3, axis=0, mode="wrap")
    lo, hi = np.percentile(Qs, [15, 90], axis=1)       # (one partition for both)
    w = Qs.mean(axis=1) ** 2
    out["ray_continuity"] = float((w * lo / np.maximum(hi, 1e-9)).sum() / max(w.sum(), 1e-12))
    centre = V[:, :3]
    if centre.any():
        out["centre_ratio"] = float(P[:, :3][centre].mean() / max(Q.mean(), 1e-9))
    return out


#: Annuli (r/a) whose angular power spectra _angular_harmonics sums (incoherently: a pattern a
#: little off the top view's centre shifts its lines' phase from one annulus to the next).
HARMONIC_BANDS_OVER_A = tuple((round(0.3 + 0.05 * i, 2), round(0.35 + 0.05 * i, 2)) for i in range(12))
#: Smooth mounds (powder): the 2m-th angular harmonic holds at least this share of the angular
#: power above the first harmonic ...
MOUND_HARMONIC_SHARE = 0.3
#: ... and its overtones (4m, 6m) at most this much of its power ...
MOUND_OVERTONE_RATIO = 0.3
#: ... at one angular phase at every radius (|sum of the annuli's k-th Fourier coefficients| over
#: the sum of their moduli): a circular plate's mode is R(r) cos(m (theta - phi)), so its lines
#: and mounds lie on the same rays in every annulus (benchmark powder photos 0.83-1.0), while
#: lines that cross the annuli obliquely (a square plate's pattern: real photos 0.1-0.6) make
#: the phase drift and can look smooth within each annulus.
MOUND_HARMONIC_COHERENCE = 0.75


def _angular_harmonics(P) -> dict:
    """The angular spectrum of the density on a (360 angle x 100 radius) polar warp.

    Both kinds of particles follow cos(m theta): 2m lines or 2m mounds round every annulus, so
    the strongest harmonic k (``angular_harmonic``, 2..24) is 2m, even, for both. What differs
    is the profile's shape: heavy-sand lines are narrow against their spacing, a comb whose
    overtones 2k, 3k are about as strong as k (their angular width w / r rad, a few degrees); a
    powder mound fills the gap between two lines and its density grows smoothly with |u| (about
    |cos m theta|: overtones ~1/5 in amplitude, 1/25 in power). ``harmonic_share``: the power
    at k over all the power from harmonic 2 on; ``overtone_ratio``: (P(2k) + P(3k)) / P(k);
    ``harmonic_coherence``: how far the annuli agree on the phase of harmonic k (1: the same ray).
    The annuli are thin (0.05 a) so that a line crossing one obliquely still spans few degrees.
    """
    n = P.shape[1]
    F = np.fft.rfft(np.stack([P[:, int(a * n):int(b * n)].mean(axis=1)
                              for a, b in HARMONIC_BANDS_OVER_A]), axis=1)
    F[:, 0] = 0.0
    sums = (np.abs(F) ** 2).sum(axis=0)
    k = int(np.argmax(sums[2:25])) + 2
    tot = float(sums[2:].sum())
    if tot <= 0:
        return {"angular_harmonic": 0, "harmonic_share": 0.0, "overtone_ratio": 1.0,
                "harmonic_coherence": 0.0}
    return {"angular_harmonic": k, "harmonic_share": float(sums[k] / tot),
            "overtone_ratio": float((sums[2 * k] + sums[3 * k]) / max(sums[k], 1e-12)),
            "harmonic_coherence": float(np.abs(F[:, k].sum()) / max(np.abs(F[:, k]).sum(), 1e-12))}


#: m = 0 powder (segment's radial_mounds test): a pattern with little angular structure
#: (angular_fraction below RADIAL_ANGULAR_FRACTION, ray_continuity below RADIAL_RAY_CONTINUITY:
#: no diameter runs from the centre to the rim), a heap at the centre (centre_ratio at least
#: CENTRE_MOUND_RATIO) that is round (centre_anisotropy below CENTRE_MOUND_ANISOTROPY: not the
#: stripe of a nodal diameter through the centre), and, the centre heap counted as a ring, rings
#: no wider than CENTRE_RING_DUTY_MAX of their spacing (mounds with bare nodal circles between).
RADIAL_ANGULAR_FRACTION = 0.15
RADIAL_RAY_CONTINUITY = 0.1
CENTRE_MOUND_RATIO = 1.5
CENTRE_MOUND_ANISOTROPY = 0.25
CENTRE_RING_DUTY_MAX = 0.6
#: _ring_duty(with_centre=True) pools the radial profile within this radius (over a).
CENTRE_POOL_OVER_A = 0.05
#: Annulus (r/a) round the centre whose angular profile _centre_anisotropy reads.
CENTRE_DISC_OVER_A = (0.02, 0.10)


def _centre_anisotropy(P) -> float:
    """|2nd angular harmonic| over the mean of the density in the annulus CENTRE_DISC_OVER_A of a
    (360 angle x 100 radius) polar warp: how far the sand at the centre is a stripe rather than a
    round heap. A nodal diameter through the centre (heavy sand, m >= 1) is two opposite pulses
    round the annulus (0.5 for a line 0.05 a wide; 0.25-0.6 on the benchmarks' heavy-sand m = 1
    photos); powder's centre mound of an m = 0 mode (J_0 has its maximum there) and the blob
    where high-m lines merge are round (~0-0.1)."""
    n = P.shape[1]
    prof = P[:, int(CENTRE_DISC_OVER_A[0] * n):int(CENTRE_DISC_OVER_A[1] * n)].mean(axis=1)
    F = np.fft.rfft(prof)
    return float(np.abs(F[2]) / max(abs(F[0].real), 1e-12))


def smooth_mounds(feats: dict) -> bool:
    """Whether an angular pattern's profile is powder's smooth mounds (:func:`_angular_harmonics`):
    an even k >= 4 (m >= 2: with m = 1 a lopsided light or an uneven ring also makes k = 2), a
    share >= MOUND_HARMONIC_SHARE, overtones <= MOUND_OVERTONE_RATIO and one phase at every
    radius (>= MOUND_HARMONIC_COHERENCE). Measured on the dev, quick and held-out renders (575
    single modes): no heavy-sand photo passes (the nearest: overtones 0.45 or more), nor any of
    the ten real square-plate photos; 38 of 83 powder photos do."""
    k = feats.get("angular_harmonic", 0)
    return bool(k >= 4 and k % 2 == 0 and feats.get("harmonic_share", 0.0) >= MOUND_HARMONIC_SHARE
                and feats.get("overtone_ratio", 1.0) <= MOUND_OVERTONE_RATIO
                and feats.get("harmonic_coherence", 0.0) >= MOUND_HARMONIC_COHERENCE)


def _ring_duty(dens, plate, center, R, step: float = 0.005, *, with_centre: bool = False):
    """Width over spacing of the rings of the radial density profile: (duty, rings).

    The profile is the mean density in rings 0.005 a wide (0.04..0.95 a, every second pixel);
    its peaks (prominence >= 1/4 of its range, >= 0.04 a apart) are the rings. ``duty`` is the
    median half-height width (above each peak's base) over the median spacing of neighbours,
    NaN with fewer than two rings. A heavy-sand nodal circle is as narrow as the sand makes it
    (0.1-0.2 of the spacing), a powder mound fills a large part of the gap between two nodal
    circles (>= 0.25): the physical difference between the two kinds of ring.

    ``with_centre``: the profile starts at the centre and is mirrored about it, so that a heap
    at the centre (powder's mound of an m = 0 mode) counts as a ring at r = 0 with its full
    width (both sides), spaced from the next ring by that ring's radius; NaN when the centre
    is no peak of the profile.
    """
    from scipy.signal import find_peaks

    d = dens[::2, ::2]
    ok = plate[::2, ::2]
    yy, xx = np.nonzero(ok)
    r = np.hypot(xx * 2.0 - center[0], yy * 2.0 - center[1]) / R
    nb = int(round(1.0 / step))
    k = np.minimum((r / step).astype(np.int64), nb - 1)
    cnt = np.bincount(k, minlength=nb)
    tot = np.bincount(k, weights=d[ok], minlength=nb)
    lo, hi = (0 if with_centre else int(0.04 / step)), int(0.95 / step)
    cnt, tot = cnt[lo:hi], tot[lo:hi]
    if (cnt > 0).sum() < 0.5 * len(cnt):
        return float("nan"), 0
    prof = np.interp(np.arange(len(cnt)), np.flatnonzero(cnt > 0), tot[cnt > 0] / cnt[cnt > 0])
    span = float(prof.max() - prof.min())
    if span <= 0:
        return float("nan"), 0
    n0 = len(prof) if with_centre else 0
    if with_centre:
        # (the innermost rings hold a handful of pixels: pooled within CENTRE_POOL_OVER_A, so
        # that grain noise does not split a heap into two peaks either side of the centre)
        c0 = max(1, int(round(CENTRE_POOL_OVER_A / step)))
        prof[:c0] = tot[:c0].sum() / max(cnt[:c0].sum(), 1)
        prof = np.r_[prof[::-1], prof]          # bin centres at +-(i + 0.5) step
    pk, pr = find_peaks(prof, prominence=0.25 * span, distance=int(round(0.04 / step)), width=0,
                        rel_height=0.5)
    if with_centre:
        # the right half's peaks, and a centre one (which find_peaks puts at n0 - 1 of its
        # two-bin plateau) at r = 0
        keep = pk >= n0 - 1
        pos = np.where(pk[keep] <= n0, 0.0, pk[keep] - n0 + 0.5)
        if not (len(pos) and pos[0] == 0.0):
            return float("nan"), int(len(pos))     # no heap at the centre
        pk, widths = pos, pr["widths"][keep]
    else:
        widths = pr["widths"]
    if len(pk) < 2:
        return float("nan"), int(len(pk))
    return float(np.median(widths) / np.median(np.diff(pk))), int(len(pk))


@functools.lru_cache(maxsize=4)
def _rim_bins(shape, center, R, r0, r1, step):
    """The ring bins of _rim_profile (a function of the geometry alone: cached, read-only)."""
    H, W = shape
    # rows/cols of the annulus only, every second one (a ring 0.005 a wide still holds hundreds)
    y0, y1 = max(0, int(center[1] - r1 * R)), min(H, int(center[1] + r1 * R) + 2)
    x0, x1 = max(0, int(center[0] - r1 * R)), min(W, int(center[0] + r1 * R) + 2)
    yy, xx = np.ogrid[y0:y1:2, x0:x1:2]
    r = np.hypot((xx - center[0]).astype(np.float32), (yy - center[1]).astype(np.float32)) / R
    sel = (r >= r0) & (r < r1)
    k = ((r[sel] - r0) / step).astype(np.int64)
    nb = int(round((r1 - r0) / step))
    cnt = np.bincount(k, minlength=nb)[:nb]
    for a in (sel, k, cnt):
        a.flags.writeable = False
    return (slice(y0, y1, 2), slice(x0, x1, 2)), sel, k, cnt, nb


def _rim_profile(dens, center, R, r0: float = 0.80, r1: float = 0.995, step: float = 0.005):
    """(2, N): radius over a and mean density in thin rings from r0 to r1 (work scale)."""
    win, sel, k, cnt, nb = _rim_bins(dens.shape, (float(center[0]), float(center[1])), float(R),
                                     r0, r1, step)
    tot = np.bincount(k, weights=dens[win][sel], minlength=nb)[:nb]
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
    # the colour axis from the plate only (0.9 a: not the rim's edge)
    grey = to_grey(img, _plate_mask_ro(img.shape[:2], (cx, cy), R, 0.1, None)
                   if img.ndim == 3 else None)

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
    bolt = None if bolt_radius_over_a is None else float(bolt_radius_over_a)
    plate_full = _plate_mask_ro((H, W), (cx, cy), R, float(rim_margin), bolt)
    plate = _plate_mask_ro(g.shape, (cxs, cys), Rs, float(rim_margin), bolt)
    details: dict = {"work_scale": float(0.5 * (sx + sy)), "work_radius_px": float(Rs)}
    geo = (g.shape, (cxs, cys), Rs, float(rim_margin), bolt)     # the work-scale plate's key
    n_plate = int(np.count_nonzero(plate))
    if n_plate < 200:
        return _empty(H, W, plate_full, "the plate area is too small to analyse", details)

    # --- background and brightness polarity
    b = max(4, int(round(0.05 * Rs)))           # block ~ 0.05 a: wider than most sand lines
    lo, med, hi = _block_percentiles(g, plate, b, (0.15, 0.5, 0.85))
    med_h = _fill_smooth_upsample(med, b, g.shape, step=2)
    fine = cv2.GaussianBlur(g, (0, 0), max(0.8, 0.003 * Rs))
    sub = plate[::2, ::2]
    res0 = (fine[::4, ::4] - med_h[::2, ::2])[sub[::2, ::2]]     # every 4th pixel
    p = np.percentile(res0, [0.5, 50.0, 99.5])
    tail_skew = float((p[2] + p[0] - 2 * p[1]) / max(p[2] - p[0], 1e-9))
    # Grains are small dots: at grain scale they skew the high-pass toward their side, while
    # glare, streaks, light gradients (smooth) and brushed or rubber textures (symmetric) do not.
    # (sampled on the half grid: a 2-px blur of g there is pyrDown's ~1 px and 0.87 more)
    g = np.ascontiguousarray(g, np.float32)
    gh = cv2.pyrDown(g)                  # (the streak search works on this half-size copy too)
    hp = (g[::4, ::4] - cv2.GaussianBlur(gh, (0, 0), 0.87)[::2, ::2])[sub[::2, ::2]]
    q = np.percentile(hp, [0.5, 50.0, 99.5])
    grain_skew = float((q[2] + q[0] - 2 * q[1]) / max(q[2] - q[0], 1e-9))
    if sand_brighter is None:
        # The grain cue decides when it is clear; else the heavier tail of the residual.
        vote = grain_skew if abs(grain_skew) > 0.08 else grain_skew + tail_skew
        sand_brighter = bool(vote >= 0)
    details.update(tail_skew=tail_skew, grain_skew=grain_skew, sand_brighter=sand_brighter)
    # Specular streaks out first: the background cannot follow a band this narrow.
    from scipy import ndimage
    medf = np.where(np.isfinite(med), med, np.nanmedian(med))
    ref_h = _fill_smooth_upsample(_block_median(medf, 5), b, g.shape,
                                  step=2)
    e2_g = _grain_energy_h(g)       # (shared by the streak and the highlight texture tests)
    g2 = _destreak(g, plate, (cxs, cys), Rs, ref_h, sand_brighter, details, e2h=e2_g, gh=gh)
    if g2 is not g:
        g = g2.astype(np.float32)
        e2_g = _grain_energy_h(g)
        lo, med, hi = _block_percentiles(g, plate, b, (0.15, 0.5, 0.85))
        fine = cv2.GaussianBlur(g, (0, 0), max(0.8, 0.003 * Rs))
    sign = 1.0 if sand_brighter else -1.0

    def density_for(bg):
        """Density (blurred residual above the noise, smooth highlights damped) for a
        background: (dens, floor, top, contrast, noise)."""
        # --- residual relative to the light level
        level = float(_pct(bg, plate, 50, 4))
        scale = np.maximum(bg, 0.0)
        scale += 0.5 * abs(level)
        scale += 1e-6
        resid = fine - bg if sign > 0 else bg - fine        # (in place: these are big maps)
        resid /= scale
        # Noise floor from the side of the histogram that has no sand.
        rp = resid[::3, ::3][plate[::3, ::3]]
        # (floats: keep float32 maps; the median too, from the same partition)
        q10, q30, q50 = (float(v) for v in np.percentile(rp, [10, 30, 50]))
        noise = max(float(q30 - q10) / 0.77, 1e-6)  # (z30 - z10) of a normal = 0.77 sigma
        details["noise_rel"] = noise

        # --- density: blurred positive residual, normalised by its high percentile
        grains = resid - q30
        np.clip(grains, 0, None, out=grains)
        frac_grain = float(np.mean(rp - q30 > 4 * noise))
        sigma_d = 0.006 * Rs if frac_grain > 0.03 else 0.010 * Rs   # sparse grains need more blur
        dens = cv2.GaussianBlur(grains, (0, 0), sigma_d)
        excess = _texture_excess(g, scale, plate, sigma_d, e2=e2_g)
        dens = _suppress_smooth_highlights(dens, excess, plate, sigma_d, details)
        floor, top = (float(v) for v in _pct(dens, plate, [20, 99.5]))
        details.update(frac_grain=frac_grain, sigma_density_px=float(sigma_d / s), density_top=top)
        # Sand lies on one side of the background; noise, texture and JPEG on both. The mirror
        # image of the density (the other side) is what no sand looks like.
        med = q50
        # (at half scale: a ratio of high percentiles of blurred maps)
        rh, ph = resid[::2, ::2], plate[::2, ::2]
        mirror = cv2.GaussianBlur(np.clip(med - rh, 0, None), (0, 0), 0.5 * sigma_d)
        side = cv2.GaussianBlur(np.clip(rh - med, 0, None), (0, 0), 0.5 * sigma_d)
        contrast = float(_pct(side, ph, 99.5, 2) / max(_pct(mirror, ph, 99.5, 2), 1e-9))
        details["contrast"] = contrast
        return dens, floor, top, contrast, noise

    def finish(dens, floor, top):
        """Normalised density (0 off the plate), Otsu threshold and mask."""
        from skimage.filters import threshold_otsu

        dens = (dens - floor).astype(np.float32, copy=False)
        dens /= max(top - floor, 1e-9)
        np.clip(dens, 0.0, 1.0, out=dens)
        # Sand against the rim (clamped edges) lies in the rim margin: keep its radial profile.
        details["rim_profile"] = _rim_profile(dens, (cxs, cys), Rs)
        np.copyto(dens, 0.0, where=_outside_ro(*geo))
        # --- mask: Otsu on the density, kept within sane bounds
        t = float(np.clip(threshold_otsu(dens[::2, ::2][plate[::2, ::2]]), 0.15, 0.6))
        details["threshold"] = t
        return dens, t, dens > t                   # (t > 0: on the plate only)

    for variant in ("median", "minmax"):
        # A few blocks can be all sand (dense bands, mounds). First such blocks (outliers toward
        # the sand's side from their neighbours' median) take that median, which leaves smooth glare
        # alone; when that finds no sand (strong curved glare makes too many outliers), the plain
        # min (max) over neighbours.
        grid = lo if sand_brighter else hi
        if variant == "median":
            filled = _replace_sand_blocks(grid, 1.0 if sand_brighter else -1.0)
        elif sand_brighter:
            filled = ndimage.minimum_filter(np.where(np.isfinite(grid), grid, np.inf), size=3)
        else:
            filled = ndimage.maximum_filter(np.where(np.isfinite(grid), grid, -np.inf), size=3)
        filled[~np.isfinite(filled)] = np.nan
        bg = _fill_smooth_upsample(filled, b, g.shape, smooth_blocks=1.5)
        dens, floor, top, contrast, _ = density_for(bg)
        details["background"] = variant
        if top > 0 and contrast >= 1.3:
            break
    if top <= 0 or contrast < 1.3:
        return _empty(H, W, plate_full, "no sand found on the plate (no contrast above the noise)",
                      details, wants_color=img.ndim == 2)
    dens, t, mask = finish(dens, floor, top)
    min_area = max(4, int(round((0.01 * Rs) ** 2 * np.pi)))

    # --- particle polarity from the shape of the sand
    # (on the half grid: areas and widths of mounds and lines >= 0.01 a, 3 px there)
    compact, half_w, n_comp = _components_shape(mask[::2, ::2], max(1, min_area // 4))
    half_w *= 2.0
    n_mask = int(np.count_nonzero(mask))
    coverage = float(n_mask / n_plate)
    width_over_a = 2.0 * half_w / Rs
    details.update(compactness=compact, width_over_a=width_over_a, n_components=n_comp)
    if particles is None:
        feats = _polarity_features(dens, plate, (cxs, cys), Rs, valid=_polar_valid_ro(*geo))
        details.update(feats)
        # Physics first (the nodal set is diameters through the centre plus circles):
        # - an angular pattern (m >= 1): heavy sand runs along the diameters from the centre
        #   (where high-m lines merge into a blob) to the rim; powder sits in mounds between
        #   them, so along its rays it comes and goes, and the dead centre (a node of every
        #   m >= 1 mode) stays clean;
        # - a radial pattern (m = 0): the centre is an antinode, powder heaps a mound there,
        #   sand leaves it bare (unless a bolt holds the plate there: the shape test below).
        #   Rays that are almost nowhere continuous (< 0.06) mean no diameter at all: mounds,
        #   whatever the centre shows (a centre bolt or clamp is bright on either kind).
        # - rings (nodal circles, or the mound rings of powder) say it in their width: a
        #   heavy-sand circle is narrow against the spacing of its neighbours, a powder mound
        #   fills a large part of the gap between two nodal circles (m = 0 sand rings are
        #   never continuous along a ray, so the ray test cannot tell them from mounds).
        # - round every annulus the 2m mounds make a smooth angular profile, 2m narrow lines a
        #   comb with strong overtones (smooth_mounds): the mounds' own shape, which noise and
        #   stray grains leave in the spectrum when they break up the mask (the shape test below
        #   sees 50-150 grain-sized pieces there, so it is not asked).
        mounds = feats["angular_fraction"] > 0.05 and smooth_mounds(feats)
        if feats["angular_fraction"] > 0.05:
            rc = feats["ray_continuity"]
            physics_says = (rc < 0.08 and feats["centre_ratio"] < 1.5) or rc < 0.06
        else:
            physics_says = feats["centre_ratio"] > 1.0
        # ... and the shape agrees: mounds are compact or wide, nodal lines thin.
        particles = "antinodes" if mounds or (physics_says and (compact > 0.2 or width_over_a > 0.055)) \
            else "nodes"
        details["smooth_mounds"] = mounds
        if particles == "nodes" and feats["angular_fraction"] < RADIAL_ANGULAR_FRACTION \
                and feats["ray_continuity"] < RADIAL_RAY_CONTINUITY \
                and feats["centre_ratio"] >= CENTRE_MOUND_RATIO \
                and feats["centre_anisotropy"] < CENTRE_MOUND_ANISOTROPY:
            # m = 0 powder (radial_mounds) whose uneven heaping or stray grains gave it some
            # angular variance: a round heap at the centre, where J_0 has its maximum, heavy
            # sand leaves an m = 0 plate bare and every m >= 1 mode has a node. The shape must
            # be a mound's on both counts, compact and wide (the evidence is weaker than the ray
            # test's: quick grid0061, heavy sand (8, 5) round a bolt, compactness 0.08, width
            # 0.063 a), and the heap and the rings round it mounds of one mode, with a bare
            # nodal circle between each two (a sand cloud merging with a centre bolt is not:
            # dev bolted0024, heavy sand, duty 0.8). Narrow rings still overrule (below).
            cd, cn = _ring_duty(dens, plate, (cxs, cys), Rs, with_centre=True)
            details.update(centre_ring_duty=cd, centre_n_rings=cn)
            if compact > 0.2 and width_over_a > 0.055 and not (cn >= 2 and cd > CENTRE_RING_DUTY_MAX):
                particles = "antinodes"
                details["radial_mounds"] = True
        if particles == "antinodes":    # (only then can the rings overrule: ~2 ms spared)
            duty, n_rings = _ring_duty(dens, plate, (cxs, cys), Rs)
            details.update(ring_duty=duty, n_rings=n_rings)
            if n_rings >= 2:
                # distance from the ring test's boundary: small means identify might try
                # the other polarity too
                details["polarity_margin"] = float(abs(duty - RING_DUTY_NODES))
                if duty < RING_DUTY_NODES:
                    particles = "nodes"
    if particles == "antinodes":
        # Powder mounds are wide (up to ~0.3 a): the block background above rides up on them.
        # Here the background is the plate's lower (upper, for dark powder) envelope over
        # ~0.35 a (a grey opening of the block grid), which light gradients and vignetting
        # still pass, so the mounds come out whole and the bare nodal bands between them flat.
        k = max(3, int(round(0.35 * Rs / b)) | 1)
        okf = np.isfinite(filled)
        ff = np.where(okf, filled, np.nanmedian(filled))
        env = (ndimage.grey_opening if sand_brighter else ndimage.grey_closing)(ff, size=k)
        bg = _fill_smooth_upsample(np.where(okf, env, np.nan), b, g.shape, smooth_blocks=1.5)
        d2, f2, t2, c2, _ = density_for(bg)
        if t2 > 0 and c2 >= 1.3:
            dens, t, mask = finish(d2, f2, t2)
            n_mask = int(np.count_nonzero(mask))
            coverage = float(n_mask / n_plate)
            details["background"] = "envelope"

    # --- back to the top view's size
    if s < 1.0:
        dens_full = cv2.resize(dens, (W, H), interpolation=cv2.INTER_LINEAR)
        np.copyto(dens_full, 0.0, where=_outside_ro((H, W), (cx, cy), R, float(rim_margin), bolt))
    else:
        dens_full = dens
    # (t > 0: zero density is off the plate; at s = 1 the work plate is the full one up to
    # rounding of the centre)
    mask_full = dens_full > t if s < 1.0 else (dens_full > t) & plate_full
    ok = bool(n_mask >= min_area)
    return SandMask(ok=ok, reason=None if ok else "no sand found on the plate",
                    density=dens_full, mask=mask_full, plate_mask=plate_full.copy(),
                    particles=particles, coverage=coverage, details=details)


def _empty(H, W, plate_full, reason, details, *, wants_color: bool = False) -> SandMask:
    return SandMask(ok=False, reason=reason, density=np.zeros((H, W), np.float32),
                    mask=np.zeros((H, W), bool), plate_mask=plate_full.copy(), particles="nodes",
                    coverage=0.0, details=details, status="no_pattern", wants_color=wants_color)
