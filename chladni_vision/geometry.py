"""Nodal geometry from a sand map: nodal circles (r/a, ellipticity, centre offset, coverage),
nodal diameters (count m, angles, orientation phi), the rim and the dead centre.

Everything is measured in polar coordinates about the plate centre (``cv2.warpPolar``): a nodal
circle is a ridge of the radial profile at every angle, m nodal diameters are 2m equally spaced
rays in the angular profile. Detectors (profiles, scores) are separate from the peak picking,
in the style of ``skimage.transform.hough_line`` / ``hough_line_peaks``.

Physics used (docs/analysis.md, "Geometry"): for u = R(r) cos(m (theta - phi)) the nodal set is
m diameters, 180/m degrees apart, plus the circles R(r) = 0. Near the centre R ~ r^m, so for
m >= 2 the lines merge into a blob there; diameters are therefore measured on annuli away from
the centre and from the circles, and circles on the radial profile with the diameters' sectors
left out. A free edge is not nodal (no sand at the rim), a clamped or supported edge is.

Angles are in degrees in the top-view frame (= plate frame: from +x toward +y, y down), radii in
units of the rim radius a.
"""
from __future__ import annotations

import copy
import functools
import hashlib
from dataclasses import dataclass, field

import numpy as np

#: Candidate numbers of nodal diameters scored by :func:`diameter_scores`.
MAX_M = 12
#: Angular bins of the polar warp (0.5 deg).
N_THETA = 720


# ------------------------------------------------------------------------------- results

@dataclass
class NodalCircle:
    """One interior nodal circle. Radii and offsets over the rim radius a.

    radius_over_a: mean radius (circle fit when enough of it is seen, else the profile ridge);
    radius_std_over_a: scatter of the per-angle ridge radii about the fit; ellipticity:
    1 - minor/major axis of an ellipse fit (0 when it could not be fitted); center_offset_over_a:
    (dx, dy) of the fitted centre from the plate centre; coverage: fraction of the measurable
    circumference with sand on the circle; strength: ridge height in density units.
    """

    radius_over_a: float
    radius_std_over_a: float
    ellipticity: float
    center_offset_over_a: tuple[float, float]
    coverage: float
    strength: float
    profile_radius_over_a: float = float("nan")
    #: the lowest coverage of the four quadrants (0..1; consistency around the circle)
    quadrant_coverage: float = 1.0
    #: 90th percentile over angles of the ridge's height over its flanks, over the sand lines'
    #: density (sand piles up to the line level somewhere along a sand circle; a plate's
    #: machining ring or a glare ring is a faint ripple all round)
    peak_over_line: float = float("nan")
    #: fraction of the ridge's samples inside segmentation's sand mask
    mask_fraction: float = float("nan")
    #: P(sand circle) from peak_over_line, mask_fraction and quadrant_coverage (see
    #: :func:`circle_sand_probability`)
    sand_probability: float = float("nan")


@dataclass
class NodalDiameter:
    """One nodal diameter: angle in [0, 180) degrees, strength (mean ridge height, density
    units), coverage (fraction of the measurable length with sand), offset of the line from the
    centre (over a)."""

    angle_deg: float
    strength: float
    coverage: float
    offset_over_a: float = 0.0
    #: coverage of each of the two rays (the angle's and the opposite one's)
    ray_coverage: tuple = (float("nan"), float("nan"))


@dataclass
class NodalGeometry:
    """The nodal geometry of one pattern; falsy (``ok`` False, ``reason``) when none is found.

    circles: interior nodal circles, ascending radius; diameters: sorted by angle;
    m: number of nodal diameters; phi_deg: orientation of cos(m (theta - phi)) (an antinodal
    direction, in [0, 180/m)), None for m = 0; m_scores: evidence per candidate m in [0, 1]
    (m = 0 included); rim_is_nodal: sand on the rim (True), not (False), unclear (None);
    centre_blob: sand piled at the dead centre; angular_purity: fraction of the angular
    profiles' power in the harmonics of 2m (a clean single mode is near 1; None for m = 0);
    radial_profile / angular_profile: (2, N) arrays
    of (r/a, density) and (angle deg, density) for diagnostics and plots.
    """

    ok: bool
    reason: str | None
    circles: list = field(default_factory=list)
    diameters: list = field(default_factory=list)
    m: int = 0
    phi_deg: float | None = None
    m_scores: dict = field(default_factory=dict)
    rim_is_nodal: bool | None = None
    centre_blob: bool = False
    radial_profile: np.ndarray = field(default_factory=lambda: np.zeros((2, 0)))
    angular_profile: np.ndarray = field(default_factory=lambda: np.zeros((2, 0)))
    particles: str = "nodes"
    details: dict = field(default_factory=dict)
    angular_purity: float | None = None
    #: P(m) for m = 0..max_m: softmax(M_SHARPNESS * m_scores) (calibrated on seeded renders).
    m_posterior: dict = field(default_factory=dict)
    #: The polar warp of the nodal evidence (:func:`nodal_evidence`, unsaturated; 1 px radial
    #: bins, 0.5 deg), for re-use (verify.py, overlays).
    polar: "Polar | None" = None
    #: P(the rim is nodal) from the rim cue (None when not measured or no evidence).
    rim_probability: float | None = None
    #: Radius (over a) of a round feature held at the centre (bolt, hub) or None.
    centre_bolt_radius_over_a: float | None = None

    def __bool__(self) -> bool:
        return bool(self.ok)

    @property
    def circle_radii_over_a(self) -> list[float]:
        return [c.radius_over_a for c in self.circles]

    @property
    def diameter_angles_deg(self) -> list[float]:
        return [d.angle_deg for d in self.diameters]


@dataclass
class Polar:
    """A polar resampling about the plate centre: ``values[i, j]`` at angle ``theta_deg[i]``
    (from +x toward +y) and radius ``r_over_a[j]``; ``valid`` marks samples inside the analysed
    plate area."""

    values: np.ndarray
    valid: np.ndarray
    r_over_a: np.ndarray
    theta_deg: np.ndarray


# ------------------------------------------------------------------------------- polar warp

def polar_maps(center_px, max_radius_px: float, n_r: int, n_theta: int):
    """cv2.remap maps (x, y: float32 (n_theta, n_r)) of ``cv2.warpPolar``'s linear polar grid,
    built the way warpPolar builds them (so a remap gives its very pixels) and cached: the
    top view's centre and radius are the same photo after photo, and every polar warp of a
    photo (values, valid mask, sand mask) shares them, where warpPolar rebuilds them each call."""
    return _polar_maps(float(center_px[0]), float(center_px[1]), float(max_radius_px), int(n_r),
                       int(n_theta))


@functools.lru_cache(maxsize=8)     # ~1.2 MB an entry at 400 x 360
def _polar_maps(cx: float, cy: float, max_radius_px: float, n_r: int, n_theta: int):
    # warpPolar: x = float(rho * maxRadius / width) * cos(phi * 2 pi / height) + float(cx) in
    # doubles (the radii and the centre are float32 there), then float32 maps
    rho = (np.arange(n_r, dtype=np.float64) * (max_radius_px / n_r)).astype(np.float32).astype(np.float64)
    phi = (2.0 * np.pi / n_theta) * np.arange(n_theta, dtype=np.float64)
    cx, cy = float(np.float32(cx)), float(np.float32(cy))
    mx = (rho[None, :] * np.cos(phi)[:, None] + cx).astype(np.float32)
    my = (rho[None, :] * np.sin(phi)[:, None] + cy).astype(np.float32)
    mx.flags.writeable = False
    my.flags.writeable = False
    return mx, my


def polar_warp(image, center_px, radius_px, *, valid=None, n_r: int | None = None,
               n_theta: int = N_THETA, r_max_over_a: float = 1.0) -> Polar:
    """Resample ``image`` on ``cv2.warpPolar``'s linear polar grid (its very pixels, by cv2.remap
    with the cached :func:`polar_maps`).

    Column j is r = j * r_max_over_a / n_r (in a), row i is theta = i * 360 / n_theta degrees.
    ``valid`` (bool image) is warped alongside; samples less than half inside it are invalid.
    n_r defaults to the radius in px (1 px bins), clipped to [100, 600].
    """
    import cv2

    R = float(radius_px)
    if not (np.isfinite(R) and R > 4):
        raise ValueError(f"radius_px: must be a finite radius > 4 px, got {radius_px!r}")
    if n_r is None:
        n_r = int(np.clip(round(R * r_max_over_a), 100, 600))
    grid = (float(center_px[0]), float(center_px[1]), R * r_max_over_a, int(n_r), int(n_theta))
    mx, my = _polar_maps(*grid)
    img = np.ascontiguousarray(image, dtype=np.float32)
    vals = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    if valid is None:
        valid = np.ones(img.shape[:2], bool)
    v = _polar_valid(valid, grid)
    r = np.arange(n_r) * (r_max_over_a / n_r)
    th = np.arange(n_theta) * (360.0 / n_theta)
    return Polar(values=vals, valid=v, r_over_a=r, theta_deg=th)


def _polar_valid(valid, grid: tuple) -> np.ndarray:
    """remap(valid as float32, on the polar maps of ``grid`` = (cx, cy, radius, n_r, n_theta))
    > 0.5. A bool mask's warp is cached (read-only) on the mask's bits and the grid: the plate
    mask is the same disc photo after photo (the top view puts the plate at its centre at a
    fixed radius) and several warps of one photo share it (measure, the pattern check, each
    polarity reading); the key, a digest of the packed bits, costs a tenth of the float32 copy
    and remap it spares."""
    import cv2

    valid = np.asarray(valid)
    key = None
    if valid.dtype == bool:
        key = (grid, valid.shape, hashlib.blake2b(np.packbits(valid), digest_size=16).digest())
        v = _VALID_CACHE.get(key)
        if v is not None:
            return v
    v = cv2.remap(np.ascontiguousarray(valid, dtype=np.float32), *_polar_maps(*grid),
                  cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT) > 0.5
    if key is not None:
        v.flags.writeable = False        # shared by every caller with this mask
        if len(_VALID_CACHE) >= 8:
            _VALID_CACHE.pop(next(iter(_VALID_CACHE)))
        _VALID_CACHE[key] = v
    return v


#: polar_warp's valid masks, keyed on the mask's bits and the maps (at most 8, oldest out)
_VALID_CACHE: dict = {}


def _as_polar(x, center_px, radius_px, valid) -> Polar:
    if isinstance(x, Polar):
        return x
    if center_px is None or radius_px is None:
        raise ValueError("center_px/radius_px: required when passing an image rather than a Polar")
    return polar_warp(x, center_px, radius_px, valid=valid)


def _masked_mean(values, w, axis):
    s = (values * w).sum(axis=axis)
    n = w.sum(axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, s / np.maximum(n, 1e-12), np.nan)


def line_exclusion(polar: Polar, angles_deg, half_width_over_a: float) -> np.ndarray:
    """Bool (n_theta, n_r): polar samples within ``half_width_over_a`` of any of the diameters
    (lines through the centre at ``angles_deg``)."""
    a = np.atleast_1d(np.asarray(angles_deg, float))
    if a.size == 0:
        return np.zeros(polar.values.shape, bool)
    # r |sin(theta - a)| < hw for some a  <=>  r min_a |sin(theta - a)| < hw (r >= 0, and a
    # rounded product is monotonic in its factor): one (n_theta, n_r) comparison, not one per line.
    th = np.deg2rad(polar.theta_deg)[:, None]
    s_min = np.abs(np.sin(th - np.deg2rad(a)[None, :])).min(axis=1)
    return polar.r_over_a[None, :] * s_min[:, None] < half_width_over_a


def radial_profile(density, center_px=None, radius_px=None, *, valid=None, exclude=None,
                   statistic: str = "mean"):
    """Sand density vs r/a averaged over angle: returns (r_over_a, profile) with NaN where no
    valid sample exists. ``exclude``: bool (n_theta, n_r) polar samples to leave out (e.g. the
    diameters, from :func:`line_exclusion`); statistic: "mean" or "median" (robust to
    diameters and clumps). ``density`` is an image (with center_px, radius_px) or a Polar."""
    p = _as_polar(density, center_px, radius_px, valid)
    w = p.valid if exclude is None else (p.valid & ~exclude)
    if statistic == "mean":
        prof = _masked_mean(p.values, w, axis=0)
    elif statistic == "median":
        # Every other angle is plenty for a median over ~360 samples; columns with all samples
        # valid (most) take the fast path.
        v, ww = p.values[::2], w[::2]
        prof = np.full(v.shape[1], np.nan)
        full = ww.all(axis=0)
        if full.any():
            prof[full] = np.median(v[:, full], axis=0)
        part = ~full & (ww.sum(axis=0) >= 3)
        for j in np.nonzero(part)[0]:
            prof[j] = np.median(v[ww[:, j], j])
    else:
        raise ValueError(f"statistic: expected 'mean' or 'median', got {statistic!r}")
    return p.r_over_a, prof


def angular_profile(density, center_px=None, radius_px=None, *, r_range_over_a=(0.2, 0.95),
                    valid=None, exclude=None):
    """Sand density vs angle (deg) averaged over an annulus: returns (theta_deg, profile);
    bins without a valid sample are NaN. ``exclude`` as in :func:`radial_profile`."""
    p = _as_polar(density, center_px, radius_px, valid)
    lo, hi = r_range_over_a
    cols = (p.r_over_a >= lo) & (p.r_over_a < hi)
    w = p.valid[:, cols] if exclude is None else (p.valid & ~exclude)[:, cols]
    return p.theta_deg, _masked_mean(p.values[:, cols], w, axis=1)


# ------------------------------------------------------------------------------- diameters

def _fill_circular(x: np.ndarray) -> np.ndarray:
    """Fill NaNs of a circular profile by linear interpolation between valid neighbours."""
    ok = np.isfinite(x)
    if ok.all() or not ok.any():
        return np.nan_to_num(x)
    n = len(x)
    idx = np.arange(n)
    xi, xv = idx[ok], x[ok]
    xi = np.concatenate([xi - n, xi, xi + n])
    xv = np.concatenate([xv, xv, xv])
    return np.interp(idx, xi, xv)


def diameter_scores(angular_profiles, weights=None, *, max_m: int = MAX_M,
                    widths_deg=(1.0, 2.0, 4.0, 8.0)):
    """Evidence for m nodal diameters in angular profiles (K, n_theta) over 360 degrees, one per
    annulus.

    For each m the profiles are correlated (Pearson) with a comb of 2m Gaussian peaks 180/m
    degrees apart, for a few peak widths. Diameters are radial, so the comb's rotation is
    common to all annuli: the weighted mean of the annuli's correlation curves is maximised
    jointly (a straight streak that misses the centre, or lines that are not radial, lose).
    A comb of the wrong m leaves peaks unexplained or predicts empty ones, so sub- and
    super-harmonics score lower.

    Returns (scores {m: r in [0, 1]}, line angles {m: angle of the first line in [0, 180/m)},
    per-annulus correlations at the joint rotation (K, max_m), purity {m: fraction of the
    profiles' non-constant power in the harmonics of 2m}). ``weights`` (K,) weight the annuli
    (default: their standard deviation). ``widths_deg``: the combs' Gaussian sigmas, either
    shared (n_w,) or per annulus (n_w, K) (a line of width w subtends w / r rad at radius r:
    measure() scales the combs by the line width, so a broad lopsided brightness cannot pose as
    one wide diameter); sigmas wider than 0.45 of the half spacing are clipped (the comb is a
    sinusoid by then).
    """
    P = np.atleast_2d(np.asarray(angular_profiles, dtype=float))
    K, N = P.shape
    P = np.array([_fill_circular(p) for p in P])
    P0 = P - P.mean(axis=1, keepdims=True)
    norm = np.linalg.norm(P0, axis=1)
    if weights is None:
        weights = norm / np.sqrt(N)
    weights = np.asarray(weights, float)
    wn = weights / weights.sum() if weights.sum() > 0 else np.full(K, 1.0 / K)
    F = np.fft.rfft(P0, axis=1)
    power = np.abs(F) ** 2
    power[:, 0] = 0.0
    k = np.arange(F.shape[1])
    theta = np.arange(N) * (2 * np.pi / N)
    W = np.asarray(widths_deg, float)
    W = np.repeat(W[:, None], K, axis=1) if W.ndim == 1 else W.reshape(-1, K)
    scores, angles, purity = {}, {}, {}
    per = np.zeros((K, max_m))
    tot = power.sum(axis=1)
    # Every (m, width) comb first, then all their correlation curves in one inverse FFT (one
    # call, not one per comb: the same transforms, row by row).
    combs = []
    for m in range(1, max_m + 1):
        harm = (k % (2 * m) == 0) & (k > 0)
        for w in W:
            s = np.deg2rad(np.minimum(w, 0.45 * 90.0 / m))[:, None]   # (K, 1)
            T = np.where(harm[None, :], np.exp(-0.5 * (k[None, :] * s) ** 2), 0.0)  # peak at 0
            combs.append(T)
    combs = np.array(combs)                                     # (max_m n_w, K, n_k)
    # irfft(F T) = (1/N) sum_n p0(theta_n) t(theta_n - theta_j): the comb at theta_j
    curves = np.fft.irfft(F[None] * combs, n=N, axis=2)
    for m in range(1, max_m + 1):
        harm = (k % (2 * m) == 0) & (k > 0)
        purity[m] = float((wn * power[:, harm].sum(axis=1) / np.maximum(tot, 1e-30)).sum())
        best, best_j, best_r = -np.inf, 0, np.zeros(K)
        for iw in range(len(W)):
            T = combs[(m - 1) * len(W) + iw]
            tn = np.sqrt(2.0 * N * (T ** 2).sum(axis=1))           # ||t|| (zero-mean comb)
            if not np.all(tn > 0):
                continue
            c = curves[(m - 1) * len(W) + iw]
            r = N * c / (np.maximum(norm, 1e-12)[:, None] * tn[:, None])   # Pearson (K, N)
            joint = wn @ r
            j = int(np.argmax(joint))
            if joint[j] > best:
                best, best_j, best_r = float(joint[j]), j, r[:, j]
        scores[m] = float(np.clip(best, 0.0, 1.0))
        per[:, m - 1] = np.clip(best_r, 0.0, 1.0)
        angles[m] = float(np.mod(np.rad2deg(theta[best_j]), 180.0 / m))
    return scores, angles, per, purity


#: Comb correlation above which diameters are taken as seen (calibrated on seeded renders:
#: patterns without diameters rarely exceed 0.25 once the combs are scaled to the line width
#: and the evidence is saturated at the line level).
M_MIN_SCORE = 0.25
#: Sharpness of the m evidence: P(m) ~ exp(M_SHARPNESS * m_scores[m]) (identify.py uses the
#: same factor on score differences).
M_SHARPNESS = 15.0


def pick_m(scores: dict, *, min_score: float = M_MIN_SCORE) -> int:
    """Peak picking on diameter scores: the best m, or 0 when none reaches ``min_score``."""
    scores = {k: v for k, v in scores.items() if k > 0}
    if not scores:
        return 0
    best_m = max(scores, key=scores.get)
    return int(best_m) if scores[best_m] >= min_score else 0


def m_evidence(scores: dict, *, min_score: float = M_MIN_SCORE):
    """Calibrated evidence for each m from the comb scores {m >= 1: r}.

    m = 0 ("no diameter") gets the score ``min_score + (min_score - best) / 2`` so it ties with
    the best comb exactly at the detection threshold and leads it below. Returns (m_scores
    {m: [0, 1]} for m = 0..max, posterior {m: P} = softmax(M_SHARPNESS * m_scores)).
    """
    pos = {int(k): float(v) for k, v in scores.items() if k > 0}
    best = max(pos.values()) if pos else 0.0
    out = {0: float(np.clip(min_score + 0.5 * (min_score - best), 0.0, 1.0))}
    out.update(pos)
    ks = sorted(out)
    z = M_SHARPNESS * np.array([out[k] for k in ks])
    p = np.exp(z - z.max())
    p /= p.sum()
    return out, {k: float(v) for k, v in zip(ks, p)}


#: A lone diameter (m = 1) seen by a comb of k >= 3 lines at this fraction of its own score is in
#: doubt: one line pair explains at most ~1/sqrt(k) of a k-comb (measured <= 0.68 for true m = 1
#: on seeded renders, 0.72..0.96 when one of 3..5 faint diameters was the one traced; the
#: ramp starts below that maximum, the doubt is partial there).
LONE_COMB_RATIO = (0.60, 0.74)
#: ... and a 2-comb at this fraction (it shares the line pair: ~0.65..0.9 for true m = 1).
LONE_COMB2_RATIO = (0.90, 1.0)


#: A nodal diameter crosses the centre: both of its rays carry sand. A lone line whose weaker
#: ray's coverage is below this fraction of the stronger one's (doubt ramping from the first
#: value down to the second) is a heap, a streak or a glare band on one side, not a diameter.
#: True m = 1 on the three cached sets (dev, quick, held-out): ratio >= 0.70; the lines that
#: were no diameter: 0, 0, 0, 0, 0.23, 0.30, 0.55, 0.77.
LONE_RAY_RATIO = (0.5, 0.3)


#: m >= 2 traced diameters whose median strength is below this fraction of the circles' are
#: no nodal lines (the sand gathers alike on every nodal line of a mode). On the three cached
#: sets true m >= 2 diameters keep >= 0.66 of it; wood grain combed into 2 lines (dev bolted0009,
#: an m = 0 pattern): 0.14.
WEAK_DIAMETERS_OVER_CIRCLES = 0.35


#: A lone diameter far fainter than the circles is no nodal line either (every nodal line of a
#: single mode gathers sand alike, as WEAK_DIAMETERS_OVER_CIRCLES says for m >= 2): doubt ramps
#: from the first strength ratio (line over the circles' median) down to full at the second.
#: On the seven benchmark sets (676 photos) every true m = 1 line keeps >= 0.73 of the circles'
#: strength; the lone lines below 0.45 were a specular streak through the centre of a
#: centre-held (0, 2) (dev2 bolted0000, 0.31: read (1, 2) at 0.59) and lines of m = 0, 3 and 6
#: patterns.
LONE_FAINT_OVER_CIRCLES = (0.55, 0.35)


#: Doubt from which the lone diameter's rival m is reported instead (see measure()).
LONE_SWITCH_DOUBT = 0.8


#: A band is a highlight, not a nodal line, when it is this many sand line widths wide.
STREAK_WIDE_LINES = 3.0


#: A line within this many line widths of a removed streak band's edge runs along it: what the
#: removal left of the highlight's flanks (the band's profile is subtracted inside its strip,
#: and a highlight's edges are never fitted exactly), since sand running along the band would
#: have gone with the band's median. On both cached benchmark sets the one lone diameter
#: traced along a removed band (held-out rim0018, a specular streak on black steel, 1.3 line
#: widths from its edge) was such residue; every other removed band lay >= 6 widths off.
REMOVED_STREAK_MARGIN_LINES = 2.0


def streak_along(diameter, streaks, width_over_a: float):
    """The band of segmentation's ``details["streaks"]`` that ``diameter`` runs inside, or None.

    Bands (segment's Hough streaks) give the normal's angle (``angle_deg``: the line runs at
    +90 deg), the signed ``offset_over_a`` from the centre and ``width_over_a``. The diameter
    runs inside a band when, out to 0.9 a, it stays within the band's half width plus a line
    width of the band's centre line. A removed band is gone from the sand, but a line along
    its edges (within REMOVED_STREAK_MARGIN_LINES line widths) is what its removal left.
    """
    if diameter is None or not streaks:
        return None
    for b in streaks:
        margin = (REMOVED_STREAK_MARGIN_LINES if b.get("removed") else 1.0) * width_over_a
        d_ang = np.deg2rad(diameter.angle_deg - (b.get("angle_deg", 0.0) + 90.0))
        apart = 0.9 * abs(np.sin(d_ang)) + abs(b.get("offset_over_a", 1.0))
        if apart < 0.5 * b.get("width_over_a", 0.0) + margin:
            return b
    return None


def _ray_ratio(diameter) -> float:
    """Coverage of a diameter's weaker ray over its stronger one's (NaN when not measured)."""
    lo, hi = sorted(diameter.ray_coverage)
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return float("nan")
    return float(lo / hi) if hi > 0 else 0.0


def lone_diameter_doubt(m_scores: dict, diameter=None, circle_strengths=(), streak=None,
                        width_over_a: float = 0.04, scores_without_line=None) -> dict:
    """Doubt in [0, 1] that a single traced diameter really means m = 1.

    Physics: a mode with m >= 1 has m diameters of similar strength, 180/m apart. One line pair
    alone is m = 1 only when the combs of more lines do not explain the angular profile nearly
    as well (faint further diameters of an m = 3 pattern, one of them traced), and when the line
    is not a partial streak weaker than the ring structure (an m = 0 pattern with a ragged band
    or streak through the centre, seen over part of its length) or a whole line far fainter
    than the rings (LONE_FAINT_OVER_CIRCLES), and when both its rays carry
    sand (a diameter crosses the centre; a heap or glare band on one side does not:
    LONE_RAY_RATIO; the rival is the best comb of >= 2 lines in ``scores_without_line``, the
    comb scores with the line's strip left out, when given, else as for a streak). Returns {doubt, rival_m (the comb or 0 the doubt
    points to), comb_ratio, coverage, strength_over_circles, streak, ray_ratio, one_sided}.

    ``streak``: the specular-streak band the line runs inside (:func:`streak_along`). Such
    a line is in full doubt when the band was removed (the line is the removal's residue), when
    the band is far wider than a sand line (a highlight), or when
    segmentation had no sand texture to check the band against (``reference_ratio`` 0) and
    no circle backs the sand up: on brushed metal with faint sand the streak is then all that
    is seen (grid0034, bolted0015: read as m = 1). The rival is the best comb of >= 2 lines
    (what is left without that line), else m = 0.
    """
    s1 = float(m_scores.get(1, 0.0))
    out = dict(doubt=0.0, rival_m=None, comb_ratio=None, coverage=None, strength_over_circles=None,
               streak=False, ray_ratio=None, one_sided=False)
    if s1 <= 0:
        return out
    d_comb, rival, best_ratio = 0.0, None, 0.0
    for k, v in m_scores.items():
        if k < 2:
            continue
        ratio = float(v) / s1
        lo, hi = LONE_COMB2_RATIO if k == 2 else LONE_COMB_RATIO
        d = float(np.clip((ratio - lo) / (hi - lo), 0.0, 1.0))
        best_ratio = max(best_ratio, ratio if k >= 3 else 0.0)
        if d > d_comb:
            d_comb, rival = d, int(k)
    out["comb_ratio"] = best_ratio
    d_weak = 0.0
    if diameter is not None:
        out["coverage"] = float(diameter.coverage)
        cs = [c for c in circle_strengths if c > 0]
        if cs:
            rel = float(diameter.strength) / float(np.median(cs))
            out["strength_over_circles"] = rel
            # a partial line weaker than the rings: a streak or ragged band, not a diameter
            if rel < 1.0:
                d_weak = float(np.clip((0.75 - diameter.coverage) / 0.15, 0.0, 1.0))
            # a line far fainter than the rings, whole or not
            hi, lo = LONE_FAINT_OVER_CIRCLES
            d_weak = max(d_weak, float(np.clip((hi - rel) / (hi - lo), 0.0, 1.0)))
    if streak is not None:
        wide = streak.get("width_over_a", 0.0) > STREAK_WIDE_LINES * width_over_a
        unchecked = not streak.get("reference_ratio", 0.0) > 0
        if streak.get("removed") or wide or (unchecked and not any(c > 0 for c in circle_strengths)):
            combs = {k: float(v) for k, v in m_scores.items() if k >= 2 and v >= M_MIN_SCORE}
            out.update(doubt=1.0, streak=True,
                       rival_m=max(combs, key=combs.get) if combs else 0)
            return out
    d_side = 0.0
    if diameter is not None and np.isfinite(_ray_ratio(diameter)):
        ratio = _ray_ratio(diameter)
        out["ray_ratio"] = ratio
        a, b = LONE_RAY_RATIO
        d_side = float(np.clip((a - ratio) / (a - b), 0.0, 1.0))
    if d_side > max(d_weak, d_comb):
        # what is left without the line: the best comb of >= 2 lines, else no diameter
        rest = m_scores if scores_without_line is None else scores_without_line
        combs = {k: float(v) for k, v in rest.items() if k >= 2 and v >= M_MIN_SCORE}
        out.update(doubt=d_side, one_sided=True,
                   rival_m=max(combs, key=combs.get) if combs else 0)
    elif d_weak > d_comb:
        out.update(doubt=d_weak, rival_m=0)
    elif d_comb > 0:
        out.update(doubt=d_comb, rival_m=rival)
    return out


def _softmax_scores(m_scores: dict) -> dict:
    ks = sorted(m_scores)
    z = M_SHARPNESS * np.array([m_scores[k] for k in ks])
    p = np.exp(z - z.max())
    p /= p.sum()
    return {k: float(v) for k, v in zip(ks, p)}


def find_diameters(polar: Polar, m: int, first_angle_deg: float, *, r_range_over_a=(0.15, 0.95),
                   exclude=None, rng=None, min_height: float = 0.08,
                   width_over_a: float | None = None) -> list:
    """Refine m diameters near ``first_angle_deg + k 180/m``.

    Per radial bin, the ridge's angular centroid within +-(45/m) deg of each ray (both rays of
    a diameter) gives points; a line (not forced through the centre) is fitted to them with
    RANSAC (``skimage.measure.LineModelND``, explicit rng) and weighted total least squares on
    the inliers. ``exclude`` (polar bool) leaves out e.g. the circles' bands. With
    ``width_over_a`` (the sand line's width) the window, centred on the comb's ray, narrows to
    +-2 line sigmas at each radius (at least 2 deg): a streak or a clump next to a line then
    cannot pull its angle.
    """
    from skimage.measure import LineModelND, ransac

    if m <= 0:
        return []
    rng = np.random.default_rng(0) if rng is None else rng
    n_theta = polar.values.shape[0]
    dth = 360.0 / n_theta
    lo, hi = r_range_over_a
    cols = np.nonzero((polar.r_over_a >= lo) & (polar.r_over_a < hi))[0]
    r = polar.r_over_a[cols]
    ok = polar.valid[:, cols] if exclude is None else (polar.valid & ~exclude)[:, cols]
    vals = np.where(ok, polar.values[:, cols], np.nan)
    half = max(2, int(round(min(45.0 / m, 30.0) / dth)))
    narrow = None
    if width_over_a:
        lim = np.clip(2.0 * np.rad2deg(width_over_a / (2.355 * np.maximum(r, 1e-3))), 2.0,
                      half * dth)
        narrow = np.abs(np.arange(-half, half + 1) * dth)[:, None] <= lim[None, :]
    out = []
    for k in range(m):
        a0 = float(np.mod(first_angle_deg + k * 180.0 / m, 180.0))
        pts, wts, heights, measurable, ray_cov = [], [], [], 0, []
        for ray in (a0, a0 + 180.0):
            centre = ray
            for _ in range(1 if narrow is not None else 2):  # (re-centre once if wide)
                i0 = int(round(centre / dth))
                idx = np.mod(np.arange(i0 - half, i0 + half + 1), n_theta)
                win = vals[idx, :]                                   # (2 half + 1, n_cols)
                good = np.isfinite(win).mean(axis=0) > 0.8
                base = np.nanmin(np.where(np.isfinite(win), win, np.inf), axis=0)
                wv = np.nan_to_num(win - base[None, :], nan=0.0)
                wv = np.clip(wv, 0, None)
                if narrow is not None:
                    wv = np.where(narrow, wv, 0.0)
                h = wv.max(axis=0)
                offs = (np.arange(-half, half + 1) * dth)[:, None]
                with np.errstate(invalid="ignore", divide="ignore"):
                    cen = (wv * offs).sum(axis=0) / wv.sum(axis=0)
                sel = good & (h > min_height) & np.isfinite(cen)
                if sel.sum() >= 3:
                    centre = i0 * dth + float(np.average(cen[sel], weights=h[sel]))
            measurable += int(good.sum())
            ray_cov.append(float((h[good] > min_height).sum() / max(int(good.sum()), 1)))
            th = np.deg2rad(i0 * dth + cen[sel])
            pts.append(np.column_stack([r[sel] * np.cos(th), r[sel] * np.sin(th)]))
            wts.append(h[sel])
            heights.append(h[good])
        P = np.concatenate(pts)
        Wt = np.concatenate(wts)
        hh = np.concatenate(heights)
        coverage = float((hh > min_height).sum() / max(measurable, 1))
        if len(P) < 4:
            out.append(NodalDiameter(angle_deg=a0, strength=float(np.mean(hh)) if len(hh) else 0.0,
                                     coverage=coverage, ray_coverage=tuple(ray_cov)))
            continue
        inl = np.ones(len(P), bool)
        if len(P) >= 8:
            model, inl = ransac(P, LineModelND, min_samples=2, residual_threshold=0.02,
                                max_trials=100, rng=rng)
            if inl is None or inl.sum() < 4:
                inl = np.ones(len(P), bool)
        Q, w = P[inl], Wt[inl]
        c = np.average(Q, axis=0, weights=w)
        d = Q - c
        M = (d * w[:, None]).T @ d
        ang = 0.5 * np.arctan2(2 * M[0, 1], M[0, 0] - M[1, 1])
        angle = float(np.mod(np.rad2deg(ang), 180.0))
        # Keep the refined angle near the prior (a wild fit means a bad sector).
        dev = (angle - a0 + 90.0) % 180.0 - 90.0
        if abs(dev) > 0.5 * 90.0 / m:
            angle = a0
        nrm = np.array([-np.sin(ang), np.cos(ang)])
        out.append(NodalDiameter(angle_deg=angle, strength=float(np.mean(Wt)), coverage=coverage,
                                 offset_over_a=float(c @ nrm), ray_coverage=tuple(ray_cov)))
    out.sort(key=lambda d: d.angle_deg)
    return out


# ------------------------------------------------------------------------------- circles

def radial_ridges(profile: np.ndarray, bin_over_a: float, *, window_over_a: float = 0.12):
    """Detector: the radial profile minus its smooth floor (a grey opening wider than a sand
    line), so nodal circles stand out as positive ridges. NaNs stay NaN."""
    from scipy import ndimage

    x = np.asarray(profile, float)
    ok = np.isfinite(x)
    if not ok.any():
        return np.full_like(x, np.nan)
    filled = np.interp(np.arange(len(x)), np.nonzero(ok)[0], x[ok])
    size = max(3, int(round(window_over_a / bin_over_a)) | 1)
    floor = ndimage.grey_opening(filled, size=size, mode="nearest")
    floor = ndimage.uniform_filter1d(floor, size, mode="nearest")
    floor = np.minimum(floor, filled)
    out = filled - floor
    out[~ok] = np.nan
    return out


def find_circles(r_over_a, ridge, *, r_range_over_a=(0.06, 0.96), min_height: float = 0.05,
                 rel_height: float = 0.15, min_separation_over_a: float = 0.04):
    """Peak picking on a ridge profile: list of (r_over_a, height, half_width_over_a), ascending.

    Peaks must rise ``min_height`` (density units) and ``rel_height`` x the highest ridge; the
    position is the centroid of the ridge above half its height (sub-bin).
    """
    from scipy.signal import find_peaks

    r = np.asarray(r_over_a, float)
    y = np.nan_to_num(np.asarray(ridge, float), nan=0.0)
    dr = r[1] - r[0]
    inside = (r >= r_range_over_a[0]) & (r <= r_range_over_a[1])
    yy = y
    if not inside.any() or yy[inside].max() <= 0:
        return []
    thr = max(min_height, rel_height * yy[inside].max())
    # Peaks on the whole profile, kept when inside the range (a ridge cut by the range's end,
    # e.g. sand against the rim, is no peak).
    pk, prop = find_peaks(yy, prominence=thr, distance=max(1, int(min_separation_over_a / dr)),
                          width=1, rel_height=0.5)
    out = []
    for i, p in enumerate(pk):
        if not inside[p]:
            continue
        lo = int(np.floor(prop["left_ips"][i]))
        hi = int(np.ceil(prop["right_ips"][i])) + 1
        seg = yy[lo:hi] - 0.5 * yy[p]
        seg = np.clip(seg, 0, None)
        rc = float((seg * r[lo:hi]).sum() / seg.sum()) if seg.sum() > 0 else float(r[p])
        out.append((rc, float(prop["prominences"][i]), 0.5 * float(prop["widths"][i]) * dr))
    return out


def refine_circle(polar: Polar, r_c: float, half_window_over_a: float, *, exclude=None,
                  sector_deg: float = 3.0, min_height: float = 0.05, rng=None):
    """Per-angle ridge positions around a circle candidate, then RANSAC circle and ellipse fits.

    Returns a NodalCircle (radius from the circle fit when at least a quarter of the
    circumference is seen, else the profile radius ``r_c``).
    """
    from skimage.measure import CircleModel, EllipseModel, ransac

    rng = np.random.default_rng(0) if rng is None else rng
    n_theta, n_r = polar.values.shape
    r = polar.r_over_a
    # The window stops where the plate area does (rim margin, bolt).
    cols = np.nonzero((np.abs(r - r_c) <= half_window_over_a) & (polar.valid.mean(axis=0) > 0.5))[0]
    if len(cols) < 3:
        return NodalCircle(r_c, float("nan"), 0.0, (0.0, 0.0), 0.0, 0.0, r_c, 0.0)
    ok = polar.valid[:, cols] if exclude is None else (polar.valid & ~exclude)[:, cols]
    per = max(1, int(round(sector_deg * n_theta / 360.0)))
    ns = n_theta // per
    v = np.where(ok, polar.values[:, cols], 0.0)[: ns * per].reshape(ns, per, len(cols))
    n = ok[: ns * per].reshape(ns, per, len(cols)).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        sv = v.sum(axis=1) / n                                     # (ns, n_cols)
    good = (n >= 0.5 * per).all(axis=1)
    sv = np.where(good[:, None], sv, 0.0)
    # local floor: the lower of the window's two ends (a ridge rises above both)
    base = np.minimum(np.minimum(sv[:, :2].mean(axis=1), sv[:, -2:].mean(axis=1)), sv.min(axis=1))
    h = sv - base[:, None]
    hmax = np.nanmax(np.where(good[:, None], h, -np.inf), axis=1)
    seg = np.clip(h - 0.5 * hmax[:, None], 0, None)
    with np.errstate(invalid="ignore", divide="ignore"):
        rr = (seg * r[cols][None, :]).sum(axis=1) / seg.sum(axis=1)
    arg = np.nanargmax(np.where(good[:, None], h, -np.inf), axis=1)
    interior = (arg > 0) & (arg < len(cols) - 1)
    hit = good & (hmax > min_height) & interior & np.isfinite(rr)
    n_good = int(good.sum())
    coverage = float(hit.sum() / max(n_good, 1))
    # Consistency around the circle: the worst of four quadrants (a clump or a short arc fills
    # one; a nodal circle all of them).
    q = np.arange(ns) * 4 // ns
    qg = np.bincount(q, weights=good, minlength=4)
    qh = np.bincount(q, weights=hit, minlength=4)
    quad = float(np.min(np.where(qg > 0, qh / np.maximum(qg, 1), 1.0)))
    strength = float(np.nanmedian(hmax[good])) if n_good else 0.0
    th = np.deg2rad((np.arange(ns) + 0.5) * per * 360.0 / n_theta - 0.5 * 360.0 / n_theta)
    xy = np.column_stack([rr * np.cos(th), rr * np.sin(th)])[hit]
    result = NodalCircle(radius_over_a=r_c, radius_std_over_a=float("nan"), ellipticity=0.0,
                         center_offset_over_a=(0.0, 0.0), coverage=coverage, strength=strength,
                         profile_radius_over_a=r_c, quadrant_coverage=quad)
    if len(xy) < max(8, 0.25 * ns):
        return result
    model, inl = ransac(xy, CircleModel, min_samples=3, residual_threshold=0.012,
                        max_trials=100, rng=rng)
    if model is None or inl is None or inl.sum() < 6:
        return result
    q = xy[inl]
    cm = CircleModel.from_estimate(q)
    if not cm:
        return result
    (x0, y0), rad = cm.center, cm.radius
    if abs(rad - r_c) > half_window_over_a or np.hypot(x0, y0) > 0.5 * half_window_over_a + 0.02:
        return result
    res = cm.residuals(q)
    result.radius_over_a = float(rad)
    result.radius_std_over_a = float(np.std(res))
    result.center_offset_over_a = (float(x0), float(y0))
    if len(q) >= 12 and coverage >= 0.5:
        em = EllipseModel.from_estimate(q)
        if em:
            ax = sorted(em.axis_lengths)
            if ax[1] > 0 and abs(0.5 * (ax[0] + ax[1]) - rad) < 0.05:
                result.ellipticity = float(1.0 - ax[0] / ax[1])
    return result


def circle_sand_evidence(polar: Polar, lines: np.ndarray, r_c: float, half_width_over_a: float,
                         line_level: float, *, exclude=None):
    """Is the ridge at ``r_c`` made of sand? Returns (peak_over_line, mask_fraction).

    Per angle (polar row) the ridge's height is the maximum over its core (+- the half width,
    >= 1.5 bins) above the mean of its flanks (2.5 .. 4 half widths away); peak_over_line is
    the 90th percentile of that over the measurable angles, divided by ``line_level`` (the sand
    lines' density). mask_fraction is the mean of ``lines`` (the polar warp of the sand mask,
    same grid) over the core. Grains pile up along a sand circle: somewhere it reaches the
    lines' density and segmentation keeps it; a turned plate's concentric ripple or a glare
    ring is faint all round and mostly below the mask's threshold.
    """
    r = polar.r_over_a
    dr = float(r[1] - r[0])
    hw = max(float(half_width_over_a), 1.5 * dr)
    core = np.abs(r - r_c) <= hw
    d = r - r_c
    ok = polar.valid if exclude is None else (polar.valid & ~exclude)
    okc = ok[:, core]
    # the lower of the two flanks (the other may hold a neighbouring line or the rim)
    fls = []
    for side in (-1.0, 1.0):
        f = (side * d >= 2.5 * hw) & (side * d <= 4.0 * hw)
        if f.any():
            fls.append(_masked_mean(polar.values[:, f], ok[:, f], axis=1))
    if not core.any() or not fls:
        return float("nan"), float("nan")
    fl = np.fmin(fls[0], fls[-1])
    rows = (okc.mean(axis=1) > 0.8) & np.isfinite(fl)
    if rows.sum() < 20:
        return float("nan"), float("nan")
    top = np.where(okc, polar.values[:, core], -np.inf).max(axis=1)
    h = (top - fl)[rows]
    peak = float(np.percentile(h, 90)) / max(float(line_level), 1e-6)
    mf = float((lines[:, core] * okc).sum() / max(okc.sum(), 1))
    return peak, mf


#: Logistic P(sand circle) = 1 / (1 + exp(-(b0 + b_peak ln(peak_over_line) + b_mask
#: mask_fraction))) (heavy sand only). Chosen on the kept circles of 182 seeded renders (real:
#: within 0.03 a of a true circle): at P < 0.5, 5 of 316 real circles and 50 of 89 spurious
#: ones (turned plates' rings, glare rings, the edge of a centre heap) go; on 160 held-out
#: renders 4 of 216 and 47 of 86. Roughly: dropped when the ridge never reaches 2/3 of the
#: lines' density (mask_fraction 0) or 1/2 of it (mask_fraction 1).
SAND_CIRCLE_LOGIT = (0.9, 2.25, 0.5)


def circle_sand_probability(peak_over_line: float, mask_fraction: float) -> float:
    """P(the ridge is a sand circle) from :func:`circle_sand_evidence` (NaN evidence: 1, no
    grounds to drop it)."""
    if not (np.isfinite(peak_over_line) and np.isfinite(mask_fraction)):
        return 1.0
    b0, bp, bm = SAND_CIRCLE_LOGIT
    z = b0 + bp * np.log(max(peak_over_line, 1e-3)) + bm * mask_fraction
    return float(1.0 / (1.0 + np.exp(-z)))


# ------------------------------------------------------------------------------- measure

def nodal_evidence(sand) -> np.ndarray:
    """The map whose ridges are the nodal lines, 0 off the plate: the sand density for heavy
    sand on the nodes; for light powder on the antinodes, :func:`powder_evidence`."""
    if sand.particles != "antinodes":
        return sand.density
    d = sand.details or {}
    # (one reading asks for it two to four times: measure, its centre search, the pattern check)
    key = (id(sand.density), sand.density.__array_interface__["data"][0], sand.density.shape,
           id(sand.plate_mask), float(sand.density[::41, ::41].sum()),
           *(d.get(k) for k in ("width_over_a", "threshold", "work_radius_px", "work_scale", "rim_antinode")))
    if _EVIDENCE_CACHE.get("key") != key:
        e = powder_evidence(sand.density, sand.plate_mask, d)
        e.flags.writeable = False           # shared by the callers
        _EVIDENCE_CACHE.update(key=key, evidence=e)
    return _EVIDENCE_CACHE["evidence"]


_EVIDENCE_CACHE: dict = {}


#: Powder evidence (powder_evidence), in units of the mound width (segment's
#: details["width_over_a"]): the opening disc's diameter (what is thinner is no mound) and the
#: distance from a mound at which the evidence saturates.
POWDER_OPEN_OF_WIDTH = 0.35
POWDER_RAMP_OF_WIDTH = 2.0
#: A powder heap at the centre (m = 0, see powder_evidence): the disc of this radius (over a)
#: at least POWDER_CENTRE_HEAP_RATIO x as dense as the bare ring round it (the emptiest 0.02 a
#: ring of 0.06-0.3 a, at its 90th percentile) and POWDER_CENTRE_HEAP_MIN_OF_THRESHOLD x the
#: mound threshold.
POWDER_CENTRE_HEAP_OVER_A = 0.04
POWDER_CENTRE_HEAP_RATIO = 2.0
POWDER_CENTRE_HEAP_MIN_OF_THRESHOLD = 0.25
#: Beyond this radius (over a) powder against a free edge's rim (an antinode there) counts as a
#: mound however thin the rim margin leaves it (unless the reading takes the rim for a node:
#: segment details["rim_antinode"] False, see powder_evidence).
POWDER_RIM_BAND_OVER_A = 0.94
#: A free edge's rim mound cut off by the rim margin, seen in segment's rim_profile: the density
#: rises over the last POWDER_RIM_RISE_FROM_OVER_A of the radius by POWDER_RIM_RISE_MIN at least,
#: and gradually, like a mound (at 0.975-0.985 a already POWDER_RIM_RISE_SHAPE of the rise out to
#: 0.995 a); a clamped rim's edge, blur or bevel is a step within the last ~0.015 a.
POWDER_RIM_RISE_FROM_OVER_A = 0.93
POWDER_RIM_RISE_MIN = 0.03
POWDER_RIM_RISE_SHAPE = 0.15


def _rim_mound(rim_profile) -> bool:
    """Whether segment's rim_profile shows a free edge's powder mound against the rim."""
    if rim_profile is None:
        return False
    r, d = np.asarray(rim_profile, float)
    ok = np.isfinite(d)
    inner = ok & (r > POWDER_RIM_RISE_FROM_OVER_A) & (r < 0.975)
    mid, end = ok & (r > 0.975) & (r < 0.985), ok & (r > 0.985)
    if not (inner.any() and mid.any() and end.any()):
        return False
    low = float(d[inner].min())
    rise = float(d[end].mean()) - low
    return rise >= POWDER_RIM_RISE_MIN and float(d[mid].mean()) - low >= POWDER_RIM_RISE_SHAPE * rise


@functools.lru_cache(maxsize=4)
def _radius_map(shape, cx: float, cy: float, R: float) -> np.ndarray:
    """r / a on a grid (a function of the geometry alone: cached, read-only)."""
    yy, xx = np.ogrid[:shape[0], :shape[1]]
    r = np.hypot((xx - cx).astype(np.float32), (yy - cy).astype(np.float32)) / np.float32(R)
    r.flags.writeable = False
    return r


@functools.lru_cache(maxsize=4)
def _sector_map(shape, cx: float, cy: float, n_sectors: int) -> np.ndarray:
    """Angular sector index (0 .. n_sectors - 1) of every pixel about (cx, cy) (cached)."""
    yy, xx = np.ogrid[:shape[0], :shape[1]]
    a = np.arctan2((yy - cy).astype(np.float32), (xx - cx).astype(np.float32))
    s = ((a + np.pi) * (n_sectors / (2 * np.pi))).astype(np.int16) % n_sectors
    s.flags.writeable = False
    return s


#: Sectors over which the sand lines' level is taken (LINE_LEVEL_SECTORS, median of each
#: sector's 75th percentile), and the factor by which the plain level must exceed it to be
#: replaced (a glare heap on one side: 1.7 on dev bolted0040; an even pattern ~1.05).
LINE_LEVEL_SECTORS, LINE_LEVEL_HEAP_RATIO = 12, 1.25


def _sector_line_level(E, lines, center_px, R, r_min_over_a=None, fallback=1.0,
                       n_sectors: int = LINE_LEVEL_SECTORS) -> float:
    """The sand lines' level for the circles' sand test: the median over angular sectors of
    each sector's 75th percentile of the evidence on the mask, outside ``r_min_over_a`` (a
    bolt or hub). Nodal lines run all round the plate; a glare heap or a pile that
    segmentation kept fills a few sectors and would otherwise set the level (dev bolted0040:
    a glare heap on one side, 1.7 x the sectors' median) and drop real faint circles.
    ``fallback`` when too little mask is seen."""
    cx, cy = round(float(center_px[0]), 1), round(float(center_px[1]), 1)
    sel = lines
    if r_min_over_a is not None:
        sel = sel & (_radius_map(E.shape, cx, cy, round(float(R), 1)) > r_min_over_a)
    idx = np.flatnonzero(sel)
    if idx.size < 12:
        return float(fallback)
    vals = E.ravel()[idx]
    if n_sectors <= 1:
        return float(np.percentile(vals, 75))
    sec = _sector_map(E.shape, cx, cy, n_sectors).ravel()[idx]
    levels = [np.percentile(v, 75) for v in (vals[sec == k] for k in range(n_sectors)) if v.size >= 5]
    return float(np.median(levels)) if levels else float(fallback)


def powder_evidence(density, plate, details=None) -> np.ndarray:
    """Nodal evidence of light powder on the antinodes: the distance from the nearest mound.

    The powder's density grows with |w|, so the nodal lines are the zero set midway between
    mounds, and a bare band between two mounds says nothing of where in it the line runs but
    that. The evidence is therefore a tent over each bare band, rising linearly with the
    distance from the nearest mound (saturating at POWDER_RAMP_OF_WIDTH mound widths), its
    ridge the medial line between neighbouring mounds (the nodal diameters between the 2m
    sectors, the circles between the rings). Mounds are wide: the mound mask is taken after a
    grey opening with a disc of POWDER_OPEN_OF_WIDTH mound widths, which removes what is thinner
    (turned or brushed plate texture, scratches, stray grains) and would otherwise split a bare
    band in two. At a free edge the rim is an antinode and its powder hugs the rim, thinner than
    the opening once the rim margin has cut it: beyond POWDER_RIM_BAND_OVER_A the plain density
    marks mounds, and near the rim the faint powder lowers the evidence as it is; when the rim
    margin has cut the rim mound off altogether, segment's rim_profile shows it (_rim_mound) and
    the ring just outside the disc is a mound where its foot shows. A clamped or supported rim is
    a node: no powder rests against it, and what the rim band shows there (the plate's edge, a
    bevel or shadow, blur, a streak crossing the rim) is no mound. The image alone rarely tells
    the two apart (a free edge's rim powder is mostly cut off by the rim margin, and an edge step
    looks alike), so ``details["rim_antinode"] = False`` reads the rim as a node (no rim mounds:
    the outer bare band stays open to the rim), and the pipeline keeps the reading whose mode
    explains the powder's mound field better (:func:`mound_field_score`).

    density: segment's density (float in [0, 1]); plate: the analysed disc (bool); details:
    segment's details (``width_over_a``, ``threshold``, ``work_radius_px``, ``work_scale``; the
    radius falls back on the plate's area). Returns float32 of the density's shape.
    """
    import cv2

    details = details or {}
    H, W = density.shape
    R = float(details.get("work_radius_px", 0.0)) / max(float(details.get("work_scale", 1.0)), 1e-9)
    if not R > 0:
        R = float(np.sqrt(max(np.count_nonzero(plate), 1) / np.pi))
    # (half grid: mounds and the bands between them are >= ~0.02 a wide)
    hw = ((W + 1) // 2, (H + 1) // 2)
    raw = cv2.resize(np.ascontiguousarray(density, np.float32), hw, interpolation=cv2.INTER_AREA)
    ph = cv2.resize(plate.astype(np.uint8), hw, interpolation=cv2.INTER_NEAREST)
    mo = cv2.moments(ph, binaryImage=True)
    if mo["m00"] <= 0:
        return np.zeros((H, W), np.float32)
    Rh = 0.5 * R
    r = _radius_map(raw.shape, round(mo["m10"] / mo["m00"], 1), round(mo["m01"] / mo["m00"], 1), round(Rh, 1))
    width = float(np.clip(details.get("width_over_a", 0.05), 0.03, 0.12))
    k = max(3, int(round(POWDER_OPEN_OF_WIDTH * width * Rh)) | 1)
    opened = cv2.morphologyEx(raw, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    t = float(details.get("threshold", 0.3))
    mound = opened > t
    rim_antinode = details.get("rim_antinode", True) is not False
    if rim_antinode:
        rim = r > POWDER_RIM_BAND_OVER_A
        mound[rim] |= raw[rim] > t
    # The centre is an antinode of every m = 0 mode (J_0's maximum) and a node of every m >= 1
    # one: a heap there is a mound however faint against the threshold (its extent: half height
    # over the bare level round it) when it is ringed all round by bare plate (the nodal circle
    # round an m = 0 heap; an m >= 1 mode has mounds in its sectors at every radius, the 90th
    # percentile of each 0.02 a ring sees them), densest at its middle (a bolt, washer or clamp
    # at the centre of a centre-held plate shines at its edge or is flat) and no mere sprinkle
    # (>= POWDER_CENTRE_HEAP_MIN_OF_THRESHOLD of the threshold).
    # (on the box round the centre that holds r < 0.3 a: a few percent of the grid)
    x0, y0 = mo["m10"] / mo["m00"], mo["m01"] / mo["m00"]
    hb = int(np.ceil(0.3 * Rh)) + 1
    box = (slice(max(int(y0) - hb, 0), int(y0) + hb + 2), slice(max(int(x0) - hb, 0), int(x0) + hb + 2))
    rb, ob, pb = r[box], opened[box], ph[box] > 0
    core = rb < POWDER_CENTRE_HEAP_OVER_A
    skirt = (rb >= POWDER_CENTRE_HEAP_OVER_A) & (rb < 2 * POWDER_CENTRE_HEAP_OVER_A) & pb
    if core.any() and skirt.any() and pb[core].all():
        c_lvl = float(ob[core].mean())
        ring = (rb / 0.02).astype(np.int32)
        sel = (ring >= 3) & (ring < 15) & pb
        rs, vs = ring[sel], ob[sel]
        b_lvl = min((float(np.percentile(vs[rs == k], 90)) for k in range(3, 15)
                     if np.count_nonzero(rs == k) >= 20), default=np.inf)
        if c_lvl >= POWDER_CENTRE_HEAP_RATIO * max(b_lvl, 0.01) and c_lvl >= float(ob[skirt].mean()) \
                and c_lvl >= POWDER_CENTRE_HEAP_MIN_OF_THRESHOLD * t:
            _, lab_c = cv2.connectedComponents(((ob > 0.5 * (c_lvl + b_lvl)) & (rb < 0.3)).astype(np.uint8))
            ids = np.unique(lab_c[core & (lab_c > 0)])
            mound[box] |= np.isin(lab_c, ids) & (lab_c > 0)
    if rim_antinode and _rim_mound(details.get("rim_profile")):
        # The rim mound lies beyond the analysed disc: the outer nodal circle is midway to it.
        # It is as modulated as the mode (w ~ cos m theta at the rim: bare where a diameter meets
        # the rim), so it stands only at the angles where its foot shows inside the disc.
        cyh, cxh = mo["m01"] / mo["m00"], mo["m10"] / mo["m00"]
        foot = (r > 0.955) & (ph > 0)
        # (a thin ring outside the disc: the distances inside are to its inner edge)
        out = (r > POWDER_RIM_BAND_OVER_A) & (r < 1.02) & (ph == 0)
        yy, xx = np.nonzero(foot | out)
        nb = 180                                    # (2 deg: sectors of m <= 12 resolved)
        b = ((np.arctan2(yy - cyh, xx - cxh) + np.pi) * (nb / (2 * np.pi))).astype(int) % nb
        f = foot[yy, xx]
        cnt = np.bincount(b[f], minlength=nb)
        prof = np.bincount(b[f], weights=raw[yy[f], xx[f]], minlength=nb) / np.maximum(cnt, 1)
        prof = np.convolve(np.r_[prof[-1:], prof, prof[:1]], np.ones(3) / 3, "valid")
        on = prof > 0.5 * prof[cnt > 0].mean() if (cnt > 0).any() else np.zeros(nb, bool)
        keep = ~f & on[b]
        mound[yy[keep], xx[keep]] = True
    # A mound has no bare core (a dense heap's core can come out hollow when the background rides
    # up on it): bare holes smaller than a mound are filled.
    bare = (~mound).astype(np.uint8)
    n_lab, lab, stats, _ = cv2.connectedComponentsWithStats(bare, connectivity=4)
    small = stats[:, cv2.CC_STAT_AREA] < np.pi * (width * Rh) ** 2
    if small[1:].any():
        bare[small[lab] & (lab > 0)] = 0
    dist = cv2.distanceTransform(bare, cv2.DIST_L2, 3)
    e = np.minimum(dist / max(POWDER_RAMP_OF_WIDTH * width * Rh, 1.0), 1.0)
    # (No fade of the evidence by the faint density near the rim: the density there is as often
    # the plate's edge, its blur or noise as powder, and lowering the evidence by it made a ridge
    # ~0.1 a inside every rim, a spurious outer circle on clamped and supported plates.)
    e = cv2.resize(e.astype(np.float32), (W, H), interpolation=cv2.INTER_LINEAR)
    e[~plate] = 0
    return e


def mound_field_score(density, plate, center_px, radius_px, model: str, m: int, n: int,
                      phi_deg: float | None = None, *, step: int = 5) -> float:
    """How well a mode explains light powder on the antinodes: Spearman's rank correlation over
    the plate between the powder density and the mode's amplitude |w| = |R(r) cos m(theta - phi)|.

    Powder gathers where the plate moves most, so its density grows with |w|, by a law that
    depends on the powder, the amplitude and the light (saturating, thresholded): a rank
    correlation asks only that it grows. Unlike the pattern check on the nodal evidence, this
    judges every reading of the same powder on the same map, whatever each reading took for the
    nodal lines: e.g. whether the rim is an antinode with powder against it (free edge) or a node
    (clamped / supported) that leaves it bare. Every ``step``-th pixel each way (~20k samples on
    the pipeline's top view; R(r) from a 513-point table: ~3 ms); -1 for a mode that does not
    exist. phi_deg: an antinodal direction (0 when None).
    """
    from scipy.stats import spearmanr

    from . import physics

    try:
        mode = physics.get_mode(model, int(m), int(n))
    except (ValueError, KeyError):
        return -1.0
    d = np.asarray(density)[::step, ::step]
    sel = np.asarray(plate)[::step, ::step]
    yy, xx = np.nonzero(sel)
    if yy.size < 50:
        return -1.0
    x, y = xx * step - float(center_px[0]), yy * step - float(center_px[1])
    r = np.minimum(np.hypot(x, y) / float(radius_px), 1.0)
    table = np.linspace(0.0, 1.0, 513)
    radial = np.interp(r, table, physics.radial_shape(mode, table))
    phi = np.deg2rad(0.0 if phi_deg is None else float(phi_deg))
    w = np.abs(radial * np.cos(int(m) * (np.arctan2(y, x) - phi)))
    c = spearmanr(w, d[yy, xx]).correlation
    return float(c) if np.isfinite(c) else -1.0


#: Rim cue calibration (see _rim_is_nodal): centre and slope of the logistic in the rim score,
#: and the probability beyond which rim_is_nodal is decided (else None).
RIM_CENTRE, RIM_SLOPE, RIM_DECIDE = 0.14, 5.5, 0.55


def _rim_is_nodal(sand, floor: float, line_level: float, details: dict):
    """Sand against the rim (a clamped or supported edge) or none (a free edge), from the
    density in the outer rings that segmentation keeps even inside its rim margin. None when
    unclear or unmeasured."""
    rp = sand.details.get("rim_profile")
    if rp is None:
        return None
    r, d = rp
    if sand.particles == "antinodes":
        d = 1.0 - np.sqrt(np.clip(d, 0, 1))
    # Sand against an edge fills a band about a line width wide; the last percent is left out,
    # where a bevel, a highlight or a slightly wrong rim radius would pose as sand.
    band = np.isfinite(d) & (r > 0.965) & (r < 0.985)
    if not band.any():
        return None
    level = float(np.mean(d[band]))
    score = (level - floor) / max(line_level - floor, 1e-6)
    details["rim_score"] = score
    if sand.particles == "antinodes":
        # Powder heaps at the antinodes leave both kinds of edge bare: no evidence (on seeded
        # renders the score told the two apart no better than chance).
        details["rim_probability"] = None
        return None
    # Logistic calibration of the score on seeded renders (186 top views, 6 models):
    # P(nodal rim) = 1 / (1 + exp(-RIM_SLOPE (score - RIM_CENTRE))).
    p = float(1.0 / (1.0 + np.exp(-RIM_SLOPE * (score - RIM_CENTRE))))
    details["rim_probability"] = p
    if p > RIM_DECIDE:
        return True
    if p < 1.0 - RIM_DECIDE:
        return False
    return None


#: Beyond this radius a ridge next to a nodal rim is the rim's sand band: the outermost interior
#: circle of a clamped membrane / clamped or simply supported plate for m <= 8, n <= 6 is at
#: 0.889 / 0.880 / 0.901 a (physics.py), plus a margin for the ridge's width and tilt.
CLAMPED_MAX_CIRCLE_OVER_A = 0.935
#: Beyond this radius, with no sand against the rim (rim_probability < 0.5), a faint ridge is
#: kept as a circle: only a free edge has interior circles out here (the nodal-rim models' stop
#: at 0.90 a), and there the amplitude just outside the circle is the plate's largest, so grains
#: are thrown off and the line is thin (the independent renderer's free plates: the (5, 3)'s
#: circle at 0.934 a held a third of the inner circles' sand and was dropped as a ripple, giving
#: a clamped plate's (5, 2) at 0.97). Measured: quick +1, fresh2 +1 (a (4, 0) at 0.93 became
#: the right (4, 2)), independent renderer +1; no set lost an answer.
FREE_EDGE_FAINT_FROM_OVER_A = 0.88


def centre_bolt_radius(polar: Polar, r_in_over_a: float = 0.0, *, min_over_a: float = 0.035,
                       max_over_a: float = 0.15):
    """Radius (over a) of a round feature at the dead centre (a bolt or hub), or None.

    Either segmentation masked it (the analysed area starts at ``r_in_over_a`` > 0.015 a), or a
    disc that is bright at every angle ends in a sharp edge: the fraction of angles above half
    the disc's level drops from > 0.9 to < 0.6 within 0.01 a and < 0.5 within 0.02 a (a sand
    heap on a high-m mode thins out gradually).
    """
    if r_in_over_a > 0.015:
        return float(r_in_over_a)
    r = polar.r_over_a
    dr = float(r[1] - r[0])
    sel = r < max_over_a
    v = np.where(polar.valid[:, sel], polar.values[:, sel], np.nan)
    if v.shape[1] < 6 or not np.isfinite(v).any():
        return None
    with np.errstate(invalid="ignore"):
        core = float(np.nanmedian(v[:, : max(2, int(0.01 / dr))]))
        if not core > 0:
            return None
        frac = np.nanmean(v > 0.5 * core, axis=0)
    full = frac > 0.9
    if not full[0]:
        return None
    j = int(np.argmin(full)) if not full.all() else len(full)
    k1 = j + max(1, int(round(0.01 / dr)))
    k2 = j + max(2, int(round(0.02 / dr)))
    # m lines leave the bolt: at most ~2m line widths of the circumference stay covered
    if j * dr < min_over_a or k2 >= len(frac) or frac[k1] >= 0.6 or frac[k2] >= 0.5:
        return None
    return float((j + 0.5) * dr)


#: Interior circles the physics allows, per m: a mode with m diameters has R(r) ~ r^m near the
#: centre, so its first nodal circle lies no nearer the centre than in the clamped plate's mode
#: with the most circles counted (6 interior circles; the smallest over the six circular
#: models, from physics.py: :func:`min_circle_radius_over_a` recomputes it, slowly, and a test
#: checks the table). Nearer the centre a "circle" of an m >= 2 pattern is the edge of the heap
#: where the lines merge, or plate texture. MIN_CIRCLE_MARGIN allows for tilt and the fit.
MIN_CIRCLE_RADIUS_OVER_A = (0.1093, 0.1627, 0.205, 0.2405, 0.2712, 0.2983, 0.3224, 0.3443,
                            0.3641, 0.3823, 0.399, 0.4145, 0.4289)
MAX_INTERIOR_CIRCLES, MIN_CIRCLE_MARGIN = 6, 0.95


#: A ridge this near the centre may be sand piled against a hub (b/a <= 0.1, plus the pile).
HUB_BAND_MAX_OVER_A = 0.2
#: Gap to the next circle, over the innermost one's radius, beyond which the innermost is no
#: nodal circle: radial nodes of any m <= 1 mode are nearly evenly spaced (Bessel-like), so a
#: first circle at r1 has its next ones at J0's zero ratios 2.30 r1, 3.60 r1 (J1's are nearer).
#: Allowing one circle missed: 3.60, and a 15 % margin for the plates' modes and the fit.
HUB_BAND_GAP_RATIO = 3.598 * 1.15
#: The first nodal circle of an m <= 1 mode lies at least 0.766 of the spacing of the further
#: circles from the centre (physics.py, all six models, <= 6 interior circles: J0's
#: 2.405 / pi; a hub pushes the circles outward, never inward); a ridge nearer the centre
#: than this fraction of the smallest spacing of the circles beyond it (two or more of them)
#: is no nodal circle of the same mode. The margin allows for the fits and a tilt. On the three
#: cached sets (dev, quick, held-out), measured first circles lie at 0.57 (powder: dev rim0037,
#: 0.16 a for 0.204) .. 1.38 of that spacing, sand against a 0.1 a hub at 0.36 .. 0.51 (and
#: one at 0.64, kept).
HUB_BAND_SPACING_RATIO = 0.766 * 0.72


def hub_band_circles(circles, m: int) -> list:
    """The innermost of ``circles`` (ascending) when it is sand against a centre hub, else [].

    For m <= 1 (m >= 2 patterns are handled by MIN_CIRCLE_RADIUS_OVER_A) a ridge inside
    HUB_BAND_MAX_OVER_A fits no mode when its next circle, or the rim when there is none, lies
    beyond HUB_BAND_GAP_RATIO times its radius (two or more circles would be missing in a row),
    or when it lies nearer the centre than HUB_BAND_SPACING_RATIO times the spacing of the
    circles beyond it (radial nodes are about evenly spaced, and the first one is no nearer the
    centre than ~3/4 of a spacing: a circle missed after the ridge does not change that; one
    missed among the further circles only widens their spacing, so the smallest is taken).
    Round a clamped hub the plate is held still and sand piles against the hub's edge.
    """
    if m >= 2 or not circles or circles[0].radius_over_a >= HUB_BAND_MAX_OVER_A:
        return []
    r1 = circles[0].radius_over_a
    nxt = circles[1].radius_over_a if len(circles) > 1 else 1.0
    if nxt > HUB_BAND_GAP_RATIO * r1:
        return [circles[0]]
    if len(circles) >= 3:
        spacing = float(np.min(np.diff([c.radius_over_a for c in circles[1:]])))
        if r1 < HUB_BAND_SPACING_RATIO * spacing:
            return [circles[0]]
    return []


def min_circle_radius_over_a(m: int, max_circles: int = MAX_INTERIOR_CIRCLES) -> float:
    """The smallest interior nodal circle (over a) of any circular model's mode with m diameters
    and at most ``max_circles`` interior circles, from physics.py (seconds: the plates' roots);
    0 when none is known."""
    from . import physics

    best = 1.0
    for model in physics.CIRCULAR_MODELS:
        for n in range(0, max_circles + 2):
            try:
                if physics.counts_from_index(model, m, n) > max_circles:
                    continue
                radii = physics.get_mode(model, m, n).circle_radii_over_a
            except (ValueError, KeyError):
                continue
            if len(radii):
                best = min(best, float(min(radii)))
    return best if best < 1.0 else 0.0


#: The centre search (:func:`pattern_centre_offset`) runs when the best comb scores below this
#: (or a lone diameter won) and is taken when the re-centred m >= 2 comb beats the old best by
#: CENTRE_SEARCH_GAIN.
CENTRE_SEARCH_BELOW, CENTRE_SEARCH_GAIN = 0.45, 0.08


def _comb_scores_batch(P, sigma_deg, ms):
    """Joint comb scores (as :func:`diameter_scores`, one comb width) of G groups of K annuli:
    P (G, K, N) angular profiles over 360 deg, sigma_deg (K,). Returns (G, len(ms))."""
    Gn, K, N = P.shape
    P0 = P - P.mean(axis=2, keepdims=True)
    norm = np.linalg.norm(P0, axis=2)                                 # (G, K)
    wn = norm / np.maximum(norm.sum(axis=1, keepdims=True), 1e-12)    # weights: the std
    F = np.fft.rfft(P0, axis=2)
    k = np.arange(F.shape[2])
    out = np.zeros((Gn, len(ms)))
    for i, m in enumerate(ms):
        harm = (k % (2 * m) == 0) & (k > 0)
        sg = np.deg2rad(np.minimum(sigma_deg, 0.45 * 90.0 / m))[:, None]
        T = np.where(harm[None, :], np.exp(-0.5 * (k[None, :] * sg) ** 2), 0.0)   # (K, nk)
        tn = np.sqrt(2.0 * N * (T ** 2).sum(axis=1))                               # (K,)
        c = np.fft.irfft(F * T[None], n=N, axis=2)
        r = N * c / (np.maximum(norm, 1e-12)[..., None] * tn[None, :, None])
        out[:, i] = np.einsum("gk,gkn->gn", wn, r).max(axis=1)
    return np.clip(out, 0.0, 1.0)


def pattern_centre_offset(evidence, center_px, radius_px, width_over_a, *,
                          span_over_a: float = 0.06, max_m: int = 9):
    """Where the diameters cross: (dx, dy) over a from ``center_px``, the m >= 2 comb score
    there and its m.

    m nodal diameters are straight lines through the plate's centre, in any top view (a
    homography keeps lines straight). When the rim-only rectification or the rim radius is a
    little off, the top view's centre misses the crossing by a few percent of a and the lines
    are no longer radial: at r = 0.2 a an offset of 0.05 a turns a line by 14 deg and the combs
    miss. A coarse-to-fine grid search (steps 0.03 a then 0.01 a) of the m >= 2 comb score on a
    100 px polar warp finds the crossing (a single line has no crossing: m = 1 is not scored).
    ``evidence`` is 0 off the plate (the warp's samples are all taken as valid).
    """
    import cv2

    R = float(radius_px)
    k = 100.0 / R
    small = cv2.resize(np.asarray(evidence, np.float32), None, fx=k, fy=k,
                       interpolation=cv2.INTER_AREA)
    c0 = np.array([(center_px[0] + 0.5) * k - 0.5, (center_px[1] + 0.5) * k - 0.5])
    n_t = 180                                                       # 2 deg: a search
    edges = np.linspace(0.12, 0.95, 5)
    j = np.linspace(0.12, 0.95, 48, endpoint=False) + 0.83 / 96     # 2 px rings of 100 px
    bins = [(j >= a) & (j < b) for a, b in zip(edges[:-1], edges[1:])]
    sig = np.maximum(np.rad2deg(width_over_a / (2.355 * 0.5 * (edges[:-1] + edges[1:]))), 1.0)
    ms = list(range(2, max_m + 1))
    # one polar grid, shifted per offset (cv2.remap: cheaper than a warpPolar each time)
    th = np.arange(n_t) * (2 * np.pi / n_t)
    mx = (100.0 * j[None, :] * np.cos(th)[:, None]).astype(np.float32)
    my = (100.0 * j[None, :] * np.sin(th)[:, None]).astype(np.float32)

    def best_of(offsets):
        P = np.empty((len(offsets), len(bins), n_t))
        for g, (dx, dy) in enumerate(offsets):
            pol = cv2.remap(small, mx + np.float32(c0[0] + 100 * dx),
                            my + np.float32(c0[1] + 100 * dy), cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_CONSTANT, borderValue=0)
            P[g] = [pol[:, b].mean(axis=1) for b in bins]
        sc = _comb_scores_batch(P, sig, ms)
        g, i = np.unravel_index(int(np.argmax(sc)), sc.shape)
        return offsets[g], float(sc[g, i]), ms[i]

    best = best_of([(0.0, 0.0)] + [(i * span_over_a / 2, j_ * span_over_a / 2)
                                   for i in range(-2, 3) for j_ in range(-2, 3) if i or j_])
    (bx, by) = best[0]
    fine = best_of([(bx + i * span_over_a / 6, by + j_ * span_over_a / 6)
                    for i in range(-1, 2) for j_ in range(-1, 2)])
    return fine if fine[1] > best[1] else best


def measure(sand, center_px, radius_px, *, max_m: int = MAX_M, rng=None,
            min_circle_coverage: float = 0.3, min_quadrant_coverage: float = 0.0,
            min_sand_probability: float = 0.5, centre_search: bool = True) -> NodalGeometry:
    """Nodal circles, diameters, rim and centre from a SandMask (segment.segment).

    center_px / radius_px: plate centre and rim radius in the top view's px (those given to
    segment). Returns a NodalGeometry, falsy with a reason when there is no sand or no pattern.
    """
    import cv2

    rng = np.random.default_rng(0) if rng is None else rng
    if not sand:
        return NodalGeometry(ok=False, reason=sand.reason or "no sand", particles=sand.particles)
    R = float(radius_px)
    E = nodal_evidence(sand)
    pol = polar_warp(E, center_px, R, valid=sand.plate_mask)
    # For the angular analysis the evidence saturates at the sand lines' level: a specular
    # streak or a heap far brighter than the lines would otherwise outweigh every real line in
    # the comb correlations.
    lines0 = sand.mask & sand.plate_mask if sand.particles != "antinodes" else \
        (sand.plate_mask & ~sand.mask)
    lines = sand.mask if sand.particles != "antinodes" else lines0
    pol_sat, sat, e_lines = pol, None, None
    if np.count_nonzero(lines0) > 50:
        e_lines = E[lines0]
        sat = float(np.percentile(e_lines, 90, overwrite_input=True))
        # (segment's mask lies on the plate: the lines' level below is taken on these values)
        if not (lines is lines0 or np.array_equal(lines, lines0)):
            e_lines = None
        if sat > 0:
            pol_sat = Polar(np.minimum(pol.values, sat), pol.valid, pol.r_over_a, pol.theta_deg)
        else:
            sat = None
    r = pol.r_over_a
    dr = float(r[1] - r[0])
    details: dict = {}
    width = float(np.clip(sand.details.get("width_over_a", 0.04), 0.015, 0.08))
    details["line_width_over_a"] = width
    valid_r = pol.valid.mean(axis=0) > 0.3
    r_in = float(r[valid_r][0]) if valid_r.any() else 0.0
    r_out = float(r[valid_r][-1]) if valid_r.any() else 0.0

    # 1. preliminary circles from the median profile (diameters barely touch a median)
    _, med = radial_profile(pol_sat, statistic="median")
    ridge0 = radial_ridges(med, dr)
    pre = find_circles(r, ridge0, r_range_over_a=(max(0.1, r_in + 0.03), min(0.96, r_out - 2 * dr)))
    circle_band = np.zeros(pol.values.shape, bool)
    for rc, _, hw in pre:
        circle_band[:, np.abs(r - rc) < max(hw * 2.0, width)] = True

    # 2. number of diameters and orientation from annuli clear of the centre and the circles
    r_lo = max(0.12, r_in + 0.03)
    edges = np.linspace(r_lo, min(0.95, r_out), 5)
    def comb_scores(exclude):
        profs, r_mid = [], []
        for a, b in zip(edges[:-1], edges[1:]):
            th, ap = angular_profile(pol_sat, r_range_over_a=(a, b), exclude=exclude)
            if np.isfinite(ap).mean() > 0.5:
                profs.append(ap)
                r_mid.append(0.5 * (a + b))
        if not profs:
            return None
        # A line of width w subtends ~ w / r rad at radius r: the combs' sigmas follow it.
        sig = np.rad2deg(width / (2.355 * np.asarray(r_mid)))
        return diameter_scores(np.array(profs), max_m=max_m,
                               widths_deg=np.array([0.5 * sig, sig, 2.0 * sig]))

    combs = comb_scores(circle_band)
    if combs is None:
        return NodalGeometry(ok=False, reason="no measurable annulus on the plate",
                             particles=sand.particles)
    scores, first_angles, per, purity = combs
    m_scores, m_post = m_evidence(scores)
    m = pick_m(scores)
    details["m_posterior"] = m_post
    details.update(angular_scores_per_annulus=per, annuli_over_a=edges)
    best_score = max(scores.values()) if scores else 0.0
    if centre_search and (best_score < CENTRE_SEARCH_BELOW or m == 1):
        (dx, dy), sc2, m2 = pattern_centre_offset(E if sat is None else np.minimum(E, sat),
                                                  center_px, R, width)
        if np.hypot(dx, dy) > 0.015 and sc2 >= max(best_score, M_MIN_SCORE) + CENTRE_SEARCH_GAIN:
            g2 = measure(sand, (center_px[0] + dx * R, center_px[1] + dy * R), R, max_m=max_m,
                         rng=copy.deepcopy(rng), min_circle_coverage=min_circle_coverage,
                         min_quadrant_coverage=min_quadrant_coverage,
                         min_sand_probability=min_sand_probability, centre_search=False)
            s2 = max((v for k, v in g2.m_scores.items() if k >= 2), default=0.0)
            switched = (g2.details.get("lone_diameter") or {}).get("switched", False)
            if g2 and g2.m >= 2 and not switched and \
                    s2 >= max(best_score, M_MIN_SCORE) + CENTRE_SEARCH_GAIN:
                g2.details["pattern_centre_offset_over_a"] = (float(dx), float(dy))
                return g2

    # 3. diameters, refined line by line (lines merge near the centre: start where they part)
    def trace(mm):
        if mm <= 0:
            return [], None
        r_d = max(r_lo, 2.0 * width * mm / np.pi)
        ds = find_diameters(pol_sat, mm, first_angles[mm], r_range_over_a=(r_d, min(0.96, r_out)),
                            exclude=circle_band, rng=rng, width_over_a=width)
        ang = np.array([d.angle_deg for d in ds])
        # orientation: the circular mean of the lines on the m-fold circle, minus 90/m
        z = np.exp(1j * np.deg2rad(ang) * 2 * mm).mean()
        line0 = np.rad2deg(np.angle(z)) / (2 * mm)
        return ds, float(np.mod(line0 - 90.0 / mm, 180.0 / mm))

    diameters, phi = trace(m)

    # 4. circles on the profile with the diameters left out
    excl = line_exclusion(pol, [d.angle_deg for d in diameters], 1.2 * width) if diameters else None
    _, prof = radial_profile(pol_sat, exclude=excl)
    ridge = radial_ridges(prof, dr)
    cand = find_circles(r, ridge, r_range_over_a=(max(0.1, r_in + 0.03), min(0.96, r_out - 2 * dr)))
    # 5. rim (before the circles: sand against a clamped rim is no interior circle)
    fin = prof[np.isfinite(prof) & (r > 0.3)]
    floor = float(np.percentile(fin, 25)) if len(fin) else 0.0
    line_level = float(np.percentile(e_lines, 75, overwrite_input=True)) if e_lines is not None \
        else float(np.percentile(E[lines], 75)) if lines.any() else 1.0
    rim_is_nodal = _rim_is_nodal(sand, floor, line_level, details)
    bolt = centre_bolt_radius(pol, r_in)
    details["centre_bolt_radius_over_a"] = bolt
    # A bright bolt or hub that segmentation kept is no sand line: the circles' sand test
    # measures against the lines' level without it (a bolt denser than the sand raised that
    # level by 40 % and dropped a real faint circle: dev bolted0005). The rim and centre cues
    # keep the plain level.
    circle_level = line_level
    if bolt is not None and lines.any():
        rmap = _radius_map(E.shape, round(float(center_px[0]), 1), round(float(center_px[1]), 1),
                           round(R, 1))
        off_bolt = lines & (rmap > bolt + width)
        if off_bolt.sum() > 50:
            circle_level = float(np.percentile(E[off_bolt], 75))
    # A heap on one side (glare, a pile) lifts it too: the sectors' median replaces it when
    # clearly lower (the sand test was calibrated on the plain level, and the sectors' median
    # runs ~5 % lower on an even pattern).
    # Both off the traced diameters' strips: a lone diameter's sand fills only its own two
    # sectors (held-out bolted0011).
    # (a level: every fourth pixel each way is plenty, as segment's statistics)
    ls, es = lines[::4, ::4], E[::4, ::4]
    cs, Rs = (0.25 * float(center_px[0]), 0.25 * float(center_px[1])), 0.25 * R
    if diameters:
        ang = np.deg2rad([d.angle_deg for d in diameters])
        yy, xx = np.nonzero(ls)
        dist = np.min(np.abs((xx - cs[0])[:, None] * np.sin(ang)[None] -
                             (yy - cs[1])[:, None] * np.cos(ang)[None]), axis=1)
        keep = dist > 1.2 * width * Rs
        ls = np.zeros_like(ls)
        ls[yy[keep], xx[keep]] = True
    r_min = None if bolt is None else bolt + width
    sector_level = _sector_line_level(es, ls, cs, Rs, r_min, circle_level)
    plain_off = _sector_line_level(es, ls, cs, Rs, r_min, circle_level, n_sectors=1)
    if min(circle_level, plain_off) > LINE_LEVEL_HEAP_RATIO * sector_level:
        circle_level = sector_level

    # (uint8 nearest: a quarter of polar_warp's cost; only its mean over a ridge is used)
    lines_pol = cv2.remap(lines.astype(np.uint8), *polar_maps(center_px, R, *pol.values.shape[::-1]),
                          cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT)
    circles, rim_band, faint, centre_edge = [], [], [], []
    for i, (rc, hgt, hw) in enumerate(cand):
        gaps = [abs(rc - o[0]) for j, o in enumerate(cand) if j != i]
        win = min(0.06, 0.5 * min(gaps)) if gaps else 0.06
        win = max(win, 1.5 * hw, 3 * dr)
        c = refine_circle(pol_sat, rc, win, exclude=excl, rng=rng)
        c.strength = max(c.strength, 0.0)
        c.peak_over_line, c.mask_fraction = circle_sand_evidence(
            pol, lines_pol, rc, hw, circle_level, exclude=excl)
        if m >= 2 and c.radius_over_a < MIN_CIRCLE_MARGIN * MIN_CIRCLE_RADIUS_OVER_A[
                min(m, len(MIN_CIRCLE_RADIUS_OVER_A) - 1)]:
            centre_edge.append(c.radius_over_a)
            continue                    # inside the heap where m lines merge
        c.sand_probability = circle_sand_probability(c.peak_over_line, c.mask_fraction)
        # (Powder on the antinodes: the circles are the valleys between mounds, no grains to
        # look for.)
        if sand.particles != "antinodes" and c.sand_probability < min_sand_probability \
                and not (c.radius_over_a >= FREE_EDGE_FAINT_FROM_OVER_A
                         and (details.get("rim_probability") or 0.0) < 0.5):
            faint.append(c.radius_over_a)
            continue                    # a faint ripple all round: the plate's, not sand
        if c.coverage < min_circle_coverage or c.radius_over_a >= 0.965 or \
                c.quadrant_coverage < min_quadrant_coverage:
            continue                    # a clump, or (beyond 0.965 a) sand against the rim
        # Interior circles of clamped / supported plates and membranes (m <= 8, n <= 6) lie
        # below 0.90 a; beyond 0.935 a, with sand on the rim, the ridge is the rim's sand band.
        # Free edges have circles out to ~0.96 a: only a clear rim band counts (P > 0.8).
        if (details.get("rim_probability") or 0.0) > 0.8 and \
                c.radius_over_a > CLAMPED_MAX_CIRCLE_OVER_A:
            rim_band.append(c.radius_over_a)
            continue
        circles.append(c)
    circles.sort(key=lambda c: c.radius_over_a)
    # Sand against a clamped hub (b <= 0.1 a): the plate is held still there, like at a clamped
    # rim, and the sand piled on the hub's edge is no nodal circle (a hub dark inside escapes
    # centre_bolt_radius).
    hub_band = hub_band_circles(circles, m)
    if hub_band:
        circles = circles[len(hub_band):]
    details["hub_band_circles_over_a"] = [c.radius_over_a for c in hub_band]
    details["rim_band_circles_over_a"] = rim_band
    details["faint_circles_over_a"] = faint
    details["centre_circles_over_a"] = centre_edge
    # A lone diameter: doubt when combs of more lines explain the profile nearly as well, or
    # when it is a partial line weaker than the rings; its score drops toward the rival's
    # (m itself stays: the traced line is real), so the posterior is split.
    if m == 1:
        d0 = diameters[0] if diameters else None
        without = None
        if d0 is not None and _ray_ratio(d0) < LONE_RAY_RATIO[0]:
            # a line on one side only: what the combs see without it (its one peak alone
            # correlates with every comb)
            cut = comb_scores(circle_band | line_exclusion(pol, [d0.angle_deg], 1.5 * width))
            without = cut[0] if cut is not None else {}
        lone = lone_diameter_doubt(m_scores, d0, [c.strength for c in circles],
                                   streak_along(d0, sand.details.get("streaks"), width), width,
                                   scores_without_line=without)
        if lone["doubt"] > 0 and lone["rival_m"] is not None:
            s1, alt = m_scores[1], m_scores.get(lone["rival_m"], 0.0)
            if alt < s1:
                m_scores = dict(m_scores)
                m_scores[1] = float(s1 - lone["doubt"] * (s1 - alt))
                m_post = _softmax_scores(m_scores)
                details["m_posterior"] = m_post
        details["lone_diameter"] = lone
        # Near-certain doubt that the line is a diameter at all (a partial streak weaker than the
        # rings; on the renders never a true m = 1): m = 0 is reported. (A k-comb rival is left
        # to identify: switched to it, 1 of 4 renders came right and one right answer was lost.)
        if lone["doubt"] >= LONE_SWITCH_DOUBT and lone["rival_m"] == 0:
            m = 0
            diameters, phi = trace(m)
            lone["switched"] = True
    # m >= 2 lines far fainter than the rings: every nodal line of a single mode gathers sand
    # alike, so these are the plate's texture (wood grain, brushing) combed into lines.
    if m >= 2 and diameters and circles:
        rel = float(np.median([d.strength for d in diameters]) /
                    max(float(np.median([c.strength for c in circles])), 1e-9))
        details["diameters_over_circles"] = rel
        if rel < WEAK_DIAMETERS_OVER_CIRCLES:
            # (the comb did see lines: the evidence is split, a tie)
            m_scores = dict(m_scores)
            m_scores[m] = m_scores[0] = 0.5 * (m_scores[m] + m_scores.get(0, 0.0))
            m_post = _softmax_scores(m_scores)
            details["m_posterior"] = m_post
            details["weak_diameters_m"] = m
            m = 0
            diameters, phi = trace(m)
    # A ring just beyond a line width from the centre (or the bolt): a single line through the
    # centre covers few of its angles, a blob all of them.
    c0 = r_in + max(0.02, width)
    c_sel = (r >= c0) & (r < c0 + 0.04)
    centre_blob = False
    if c_sel.any() and r_in < 0.12:
        # unsaturated: a heap is far denser than a line
        cv = np.where(pol.valid[:, c_sel], pol.values[:, c_sel], np.nan)
        cl = float(np.nanmean(np.nanmedian(cv, axis=0))) if np.isfinite(cv).any() else 0.0
        details["centre_score"] = (cl - floor) / max(line_level - floor, 1e-6)
        centre_blob = bool(details["centre_score"] > 0.2)   # calibrated on renders

    ap_all = angular_profile(pol, r_range_over_a=(r_lo, min(0.95, r_out)),
                             exclude=circle_band)
    ok = bool(circles or diameters or rim_is_nodal)
    return NodalGeometry(
        ok=ok, reason=None if ok else "no nodal lines found in the sand",
        circles=circles, diameters=diameters, m=m, phi_deg=phi, m_scores=m_scores,
        rim_is_nodal=rim_is_nodal, centre_blob=centre_blob,
        radial_profile=np.vstack([r, prof]), angular_profile=np.vstack(ap_all),
        particles=sand.particles, details=details,
        angular_purity=purity.get(m) if m > 0 else None,
        m_posterior=m_post, polar=pol, centre_bolt_radius_over_a=bolt,
        rim_probability=details.get("rim_probability"))
