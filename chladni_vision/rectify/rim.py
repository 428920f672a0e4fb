"""Rim path: find the plate's rim (an ellipse in the photo) and rectify it to a circle.

find_rim works on a reduced, median-filtered copy (sand grains vanish, the rim stays; about
640 px on the long side, so a 24 MP photo costs little more than a 1 MP one). Canny edges are
split at junctions into arcs; single long arcs and pairs of arcs propose ellipses, each grown
over the edge pixels met along its normals whose gradient is normal to it. Candidates are scored
by the fraction of their perimeter the edges cover and by polarity consistency, and must be a
STEP between two regions (a sand line is equally dark on both sides). The rim is the largest
strong candidate.

Clamp rings (membranes): the vibrating skin begins at the ring's INNER edge. Radial profiles
are read inward from the chosen outer edge; where a uniform band (the ring's level at each
angle) ends at a consistent, concentric radius and the inside stays different from the band,
that end is the rim. The first departure from the band is taken, not the strongest edge, so
sand piled against the ring (bright) or a dark skin both end the band at the ring's edge.
The chosen ellipse is then refined at full resolution along its normals (profiles sampled
directly, no full-image filtering) and fitted robustly (RANSAC with an explicit seed, then
trimmed least squares).

rectify_rim: the rim's conic and the camera give the plane's orientation (conic.circle_poses).
Of its two solutions, the one that also makes a crisp concentric circle (the ring's outer
edge) concentric is taken; without such evidence, the one whose optical axis meets the plate
nearest its centre (the photographer aimed at the plate), reported as ambiguous in
``details``. Without a camera file a pinhole with the principal point at the image centre is
assumed; its focal length is estimated from the two edges of a clamp ring when there is one,
else f = max(w, h) (docs/rectification.md gives the error this implies).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..formats import Camera
from ._core import (Rectification, apply_h, as_grey8, camera_for, distort_px, failed, finish, has_distortion,
                    undistort_px)
from .conic import circle_poses, ellipse_distance, ellipse_from_conic, fit_conic

_MAX_SIDE = 640          # px: long side of the reduced image for the search
_MIN_COVERAGE = 0.55     # fraction of the visible perimeter with edge support, to be credible
_MIN_AXIS_RATIO = 0.4    # b / a: tilts up to ~65 deg


@dataclass
class RimFit:
    """The plate rim in the photo. Falsy on failure (``reason``).

    ellipse: (xc, yc, a, b, theta_deg) in input photo px (a >= b semi-axes);
    points_px (N, 2) the full-resolution edge points it was fitted to, inliers (N,) bool;
    residual_px: RMS distance of the inliers to the ellipse; coverage: fraction of the visible
    perimeter with edge support; polarity: +1 when the plate is darker than its surroundings
    (0 for a clamp ring's inner edge, whose contrast may change sign along it);
    concentric: other ellipses sharing its centre, each (ellipse, kind, residual_px) with kind
    "ring-outer" (a clamp ring's outer edge, refined at full resolution) or "inner" (a
    concentric edge inside, from the reduced image).
    """

    ok: bool
    reason: str | None = None
    ellipse: tuple | None = None
    points_px: np.ndarray | None = None
    inliers: np.ndarray | None = None
    residual_px: float | None = None
    coverage: float = 0.0
    polarity: int = 0
    concentric: list = field(default_factory=list)
    details: dict = field(default_factory=dict)
    #: the reduced (INTER_AREA) copy of the photo the search ran on, and its scale (photo px per
    #: reduced px): the pose check by symmetry reads the pattern from it.
    reduced: np.ndarray | None = field(default=None, repr=False)
    reduced_scale: float = 1.0

    def __bool__(self) -> bool:
        return bool(self.ok)


# ----------------------------------------------------------------- helpers on ellipses


def _in_image(P, shape) -> np.ndarray:
    """Whether each point (x, y) of P (..., 2) lies inside an image of this (h, w) shape."""
    h, w = shape[:2]
    return (P[..., 0] >= 0) & (P[..., 0] <= w - 1) & (P[..., 1] >= 0) & (P[..., 1] <= h - 1)


def _ellipse_points(e, n: int):
    """n points on an ellipse, their outward unit normals and parameters t."""
    xc, yc, a, b, th = e
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    c, s = math.cos(math.radians(th)), math.sin(math.radians(th))
    ca, sa = np.cos(t), np.sin(t)
    x = xc + a * ca * c - b * sa * s
    y = yc + a * ca * s + b * sa * c
    nx, ny = b * ca * c - a * sa * s, b * ca * s + a * sa * c   # outward normal (gradient of the implicit form)
    L = np.hypot(nx, ny)
    return np.column_stack((x, y)), np.column_stack((nx / L, ny / L)), t


def _sample(img, pts):
    """Bilinear samples of a float32 (or uint8, returned as float) image at (..., 2) points."""
    import cv2

    pts = np.asarray(pts)
    shp = pts.shape[:-1]
    m = int(np.prod(shp))
    cols = 1024                                   # remap wants maps under 32767 px per side
    rows = max(1, -(-m // cols))
    if rows > 1:
        p = np.zeros((rows * cols, 2), np.float32)   # padded in place, one cast
        p[:m] = pts.reshape(-1, 2)
    else:
        p = pts.reshape(-1, 2).astype(np.float32)
    p = p.reshape(rows, -1, 2)
    out = cv2.remap(img, p[..., 0], p[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return out.reshape(-1)[:m].reshape(shp).astype(np.float32)


def _scale_ellipse(e, s):
    """Ellipse in an image scaled by s (pixel-centre convention)."""
    xc, yc, a, b, th = e
    return ((xc + 0.5) * s - 0.5, (yc + 0.5) * s - 0.5, a * s, b * s, th)


def _cv_ellipse(pts):
    import cv2

    p = np.asarray(pts, np.float64).reshape(-1, 2)
    if len(p) < 6:
        return None
    o = p.mean(axis=0)
    (x, y), (w, h), ang = cv2.fitEllipseAMS((p - o).astype(np.float32).reshape(-1, 1, 2))
    if not (np.isfinite([x, y, w, h, ang]).all() and w > 0 and h > 0):
        return None
    a, b, th = 0.5 * w, 0.5 * h, ang
    if b > a:
        a, b, th = b, a, ang + 90
    return (float(x + o[0]), float(y + o[1]), float(a), float(b), float(th % 180))


def _credible_shape(e, shape):
    h, w = shape
    xc, yc, a, b, _ = e
    return (b >= 0.06 * min(h, w) and a <= 1.5 * max(h, w) and b / a >= _MIN_AXIS_RATIO
            and -0.5 * w < xc < 1.5 * w and -0.5 * h < yc < 1.5 * h)


def _same(e1, e2, frac=0.03):
    s = max(e1[2], e2[2])
    return (math.hypot(e1[0] - e2[0], e1[1] - e2[1]) < frac * s and abs(e1[2] - e2[2]) < frac * s
            and abs(e1[3] - e2[3]) < frac * s)


def _concentric_with(e, ref, *, centre_frac=0.03, ratio_tol=0.04):
    """Shares ref's centre and shape (a coplanar concentric circle seen from the same camera
    has nearly the same axis ratio)."""
    return (math.hypot(e[0] - ref[0], e[1] - ref[1]) <= centre_frac * ref[2]
            and abs(e[3] / e[2] - ref[3] / ref[2]) <= ratio_tol)


# ----------------------------------------------------------------- search on the reduced image


class _Edges:
    """Canny edges of the reduced image and the unit gradient field."""

    def __init__(self, sm):
        import cv2

        f = sm.astype(np.float32)
        gx = cv2.Sobel(f, cv2.CV_32F, 1, 0, ksize=3) / 8.0
        gy = cv2.Sobel(f, cv2.CV_32F, 0, 1, ksize=3) / 8.0
        mag = cv2.magnitude(gx, gy)
        hi = float(max(6.0, np.percentile(mag[::2, ::2], 90)))
        self.edges = cv2.Canny(sm, 0.4 * hi * 8, hi * 8, L2gradient=True)
        inv = 1.0 / np.maximum(mag, 1e-6)
        self.ux, self.uy = gx * inv, gy * inv
        self.img = f
        self.shape = sm.shape


#: Offsets (px) searched along the normals when gathering support, nearest first.
_OFFS = np.array([0.0, -0.5, 0.5, -1.0, 1.0, -1.5, 1.5, -2.0, 2.0, -2.5, 2.5, -3.0, 3.0, -3.5, 3.5, -4.0, 4.0])


def _support(E: _Edges, e, tol: float):
    """Edge pixels met along the normals of e within tol px whose gradient is normal to e.

    Returns (points (K, 2), signs (K,) of gradient . outward normal, coverage, visible fraction).
    """
    h, w = E.shape
    n = int(np.clip(2 * math.pi * math.sqrt(0.5 * (e[2] ** 2 + e[3] ** 2)), 90, 480))
    pts, nrm, _ = _ellipse_points(e, n)
    vis = (pts[:, 0] >= 1) & (pts[:, 0] <= w - 2) & (pts[:, 1] >= 1) & (pts[:, 1] <= h - 2)
    offs = _OFFS[np.abs(_OFFS) <= tol]
    P = pts[:, None, :] + offs[None, :, None] * nrm[:, None, :]
    xi = np.clip(np.rint(P[..., 0]).astype(np.intp), 0, w - 1)
    yi = np.clip(np.rint(P[..., 1]).astype(np.intp), 0, h - 1)
    lin = yi * w + xi                            # one flat index for the three lookups
    cos = E.ux.ravel()[lin] * nrm[:, None, 0] + E.uy.ravel()[lin] * nrm[:, None, 1]
    hit = (E.edges.ravel()[lin] > 0) & (np.abs(cos) > 0.85) & vis[:, None]
    any_hit = hit.any(axis=1)
    j = np.argmax(hit, axis=1)                   # the nearest hit (offsets are sorted by |o|)
    r = np.flatnonzero(any_hit)
    q = np.column_stack((xi[r, j[r]], yi[r, j[r]])).astype(np.float64)
    sg = np.sign(cos[r, j[r]])
    nv = int(vis.sum())
    return q, sg, (len(r) / nv if nv else 0.0), float(vis.mean())


def _grow(E: _Edges, e, rounds=4):
    """Gather support around e and refit, with a shrinking tolerance."""
    for tol in np.linspace(4.0, 1.5, rounds):
        q, _, _, _ = _support(E, e, tol)
        if len(q) < 12:
            return None
        e2 = _cv_ellipse(q)
        if e2 is None or not _credible_shape(e2, E.shape):
            return None
        e = e2
    return e


def _step_contrast(img32, e, delta_frac=0.06):
    """(far, near): signed median contrast across the ellipse at +-delta_frac of its size (outside minus
    inside), and the median absolute contrast right at the edge (+-1.5 px)."""
    pts, nrm, _ = _ellipse_points(e, 360)
    dd = max(3.0, delta_frac * e[3])
    far = _sample(img32, pts + dd * nrm) - _sample(img32, pts - dd * nrm)
    near = _sample(img32, pts + 1.5 * nrm) - _sample(img32, pts - 1.5 * nrm)
    return float(np.median(far)), float(np.median(np.abs(near)))


def _arcs(E: _Edges, min_len: int, max_arcs: int):
    """Edge curves split at their junctions (sand lines crossing the rim, a sheet's corner on it),
    longest first, each subsampled to at most 200 points."""
    import cv2

    b = (E.edges > 0).astype(np.uint8)
    nb = cv2.filter2D(b, -1, np.ones((3, 3), np.float32), borderType=cv2.BORDER_CONSTANT)
    junction = (b > 0) & (nb >= 4)                      # the pixel and >= 3 neighbours
    junction = cv2.dilate(junction.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    b[junction] = 0
    n, lab, stats, _ = cv2.connectedComponentsWithStats(b, connectivity=8)
    area = stats[1:, cv2.CC_STAT_AREA]
    keep = np.flatnonzero(area >= min_len) + 1
    if len(keep) == 0:
        return []
    keep = keep[np.argsort(-area[keep - 1], kind="stable")][:max_arcs]
    rank = np.full(n, -1)
    rank[keep] = np.arange(len(keep))
    ys, xs = np.nonzero(rank[lab] >= 0)
    ll = rank[lab[ys, xs]]
    order = np.argsort(ll, kind="stable")
    xs, ys, ll = xs[order], ys[order], ll[order]
    cuts = np.flatnonzero(np.diff(ll)) + 1
    arcs = []
    for x, y in zip(np.split(xs, cuts), np.split(ys, cuts)):
        st = max(1, len(x) // 200)
        arcs.append(np.column_stack((x[::st], y[::st])).astype(np.float64))
    return arcs


def _p90(v) -> float:
    """np.percentile(v, 90) (linear interpolation) without its per-call overhead."""
    v = np.sort(v)
    pos = 0.9 * (len(v) - 1)
    i = int(pos)
    j = min(i + 1, len(v) - 1)
    return float(v[i] + (v[j] - v[i]) * (pos - i))


def _fits(e, parts, tol=2.0) -> bool:
    for q in parts:
        if _p90(np.abs(ellipse_distance(e, q[:: max(1, len(q) // 40)]))) > tol:
            return False
    return True


def _candidates(E: _Edges, max_arcs=20, max_hyp=12):
    """Ellipse hypotheses from single long edge arcs and from pairs of them."""
    h, w = E.shape
    min_len = max(20, int(0.02 * min(h, w)))
    arcs = _arcs(E, min_len, max_arcs)
    hyps = []
    solo = []
    for a in arcs:
        e = _cv_ellipse(a)
        ok = e is not None and _credible_shape(e, (h, w)) and _fits(e, [a])
        solo.append(e if ok else None)
        if ok:
            hyps.append((len(a), e))
    boxes = [(a.min(axis=0), a.max(axis=0)) for a in arcs]
    big = 0.5 * max(h, w)
    for i in range(len(arcs)):
        for j in range(i + 1, len(arcs)):
            # A pair already explained by one arc's own ellipse adds nothing.
            if solo[i] is not None and _fits(solo[i], [arcs[j]]):
                continue
            # Arcs of one rim are at most its diameter apart.
            lo = np.minimum(boxes[i][0], boxes[j][0])
            hi = np.maximum(boxes[i][1], boxes[j][1])
            if np.max(hi - lo) > 3 * big:
                continue
            pts = np.vstack([arcs[i], arcs[j]])
            e = _cv_ellipse(pts)
            if e is None or not _credible_shape(e, (h, w)) or not _fits(e, [arcs[i], arcs[j]]):
                continue
            hyps.append((len(pts), e))
    out = []
    for _, e in sorted(hyps, key=lambda t: -t[0]):   # best supported first; duplicates grown once
        if not any(_same(e, q, 0.05) for q in out):
            out.append(e)
    return out[:max_hyp]


def _radial_profiles(img, e, s_lo, n, step_px=0.5, s_hi=1.0):
    """Profiles along the lines from e's centre to n points of e, for s from s_hi down to s_lo.

    Returns (s (m,), profiles (n, m), px per unit s (n,), points on e (n, 2))."""
    pts, _, _ = _ellipse_points(e, n)
    c = np.array(e[:2])
    L = np.hypot(*(pts - c).T)
    ds = step_px / float(L.min())
    s = np.arange(s_hi, s_lo, -ds)
    P = s[None, :, None] * (pts - c)[:, None, :]
    P += c                                        # in place: one (n, m, 2) temporary less
    return s, _sample(img, P), L, pts


def _first_departure(prof, ref, tau, allowed):
    """Index along each profile (where ``allowed``) of the first of two consecutive samples that
    depart from ``ref`` by more than ``tau``; -1 where none."""
    dep = (np.abs(prof - ref[:, None]) > tau) & allowed
    two = dep[:, :-1] & dep[:, 1:]
    j = np.argmax(two, axis=1)
    j[~two.any(axis=1)] = -1
    return j


def _row_medians(prof, mask):
    """np.median(prof[i][mask[i]]) for every row at once (NaN for an empty row): the masked
    values sorted to the front of each row (the rest set to +inf), the middle one or two taken."""
    k = mask.sum(axis=1)
    v = np.sort(np.where(mask, prof, np.inf), axis=1)
    lo = np.take_along_axis(v, np.maximum((k - 1) // 2, 0)[:, None], axis=1)[:, 0]
    hi = np.take_along_axis(v, np.maximum(k // 2, 0)[:, None], axis=1)[:, 0]
    med = np.where(k % 2 == 1, lo, (lo + hi) / 2)
    return np.where(k > 0, med, np.nan)


#: A clamp ring's inner edge is a clean circle: its band ends on it at most angles (sand or wear
#: on a plate ends a "band" raggedly, on half of them).
_MIN_RING_INLIERS = 0.55
#: ... or, from this fraction up, when the edge read again as a region border (its own gradient
#: peak) fits >= _MIN_RING_INLIERS.
_MIN_RING_RETRY = 0.35


def _ring_inner(img, outer, n=180, centre_frac=0.03):
    """The inner edge of a clamp ring bounded by ``outer`` (reduced image), or None.

    Returns (inner ellipse, tau (grey levels), details) when the band inside ``outer`` is uniform
    at each angle, ends at a concentric ellipse (robust fit, most angles) and what lies inside
    differs from the band (a step into the membrane, not a sand line on a plate).
    """
    s, prof, L, pts = _radial_profiles(img, outer, 0.55, n)
    px = (1.0 - s)[None, :] * L[:, None]              # px inside the outer edge
    band = (px >= 2.0) & (px <= 5.0)                  # just inside the outer edge: clear of blur and bolts
    if band.sum(axis=1).min() < 3:
        return None
    ref = _row_medians(prof, band)
    dev = np.abs(prof - ref[:, None])
    sig = 1.4826 * float(np.median(dev[band]))      # row-major: the same values as row by row
    tau = max(8.0, 4.0 * sig)
    j = _first_departure(prof, ref, tau, px > 5.0)
    good = j > 0
    if good.mean() < 0.5:
        return None
    k = np.where(good, s[np.maximum(j, 0)], np.nan)
    c = np.array(outer[:2])
    q = c + k[:, None] * (pts - c)
    fit = _robust_ellipse(q[good], 1.5, np.random.default_rng(0), iters=60)
    if fit is None:
        return None
    e, inl = fit
    if not (_concentric_with(e, outer, centre_frac=centre_frac) and 0.6 <= e[2] / outer[2] <= 0.985):
        return None
    if _MIN_RING_RETRY * n <= inl.sum() < _MIN_RING_INLIERS * n:
        # A faint step (a translucent skin about as grey as its ring: 10 grey levels, tau 9)
        # ends the band by the first-departure rule on too few angles, yet the fit is the
        # skin's edge (dev2 rim0032 / rim0034: 0.42 of the angles, ratio 0.91, right to 1 %).
        # Read again as a region border within +-3 % of it (the ring's bolts lie further out):
        # a real edge has its own gradient peak there on most angles (0.70 on both), a band of
        # wear or sand ends raggedly. Only a check: the first departures place the edge (the
        # outermost-peak read sat 2 % out on the ring's shading), and the tests below stand.
        b2 = _boundary(img, e, np.random.default_rng(0), rounds=2, reach=0.03)
        if (b2 is None or b2[1] < _MIN_RING_INLIERS or not _same(b2[0], e, 0.03)
                or not _concentric_with(b2[0], outer, centre_frac=centre_frac)):
            return None
    elif inl.sum() < _MIN_RING_INLIERS * n:
        return None
    # What lies inside must stay unlike the band (a membrane), not return to it (a sand line
    # on a plate, whose level on both sides is the plate's): a STEP, unlike the band both just
    # inside the edge and beyond a line's width (5-18 % of the local radius in). Either window
    # alone passes lines: the near one starts on the line (quick grid0059, black steel, a white
    # nodal circle at 0.89 a: 0.61), the far one reads wear and sand (quick rim0013: 0.83).
    frac = k[:, None] - s[None, :]                    # fraction of the local radius inside the edge
    depth = frac * L[:, None]                         # px inside the found edge
    near = (depth >= max(2.0, 0.03 * e[3])) & (depth <= 0.15 * e[3])
    far = (depth >= 2.0) & (frac >= 0.05) & (frac <= 0.18)
    sustained = min(float(np.nanmean(np.where(good, np.abs(_row_medians(prof, win) - ref) > tau, np.nan)))
                    for win in (near, far))
    if not sustained >= 0.6:
        return None
    return e, tau, {"ring_inner_over_outer": float(e[2] / outer[2]), "ring_sustained": float(sustained),
                    "ring_inlier_fraction": float(inl.sum() / n)}


#: An edge is crisp when its peak gradient is this many times its mean gradient over
#: +-_SHARP_HALF_PX (photo px) around the peak: a plate's or a clamp ring's edge (blur of a few
#: px) against a shadow's penumbra (tens of px), whose ratio is ~1.
_SHARP_RATIO = 1.8
_SHARP_HALF_PX = 8.0


def _soft_fraction(small, e, sx, n=90, crisp_points=False):
    """Fraction of the visible angles where the edge across ellipse e is soft: its peak
    gradient under _SHARP_RATIO x its mean gradient over +-_SHARP_HALF_PX (photo px) about the
    peak. Read on the reduced image ``small`` (INTER_AREA only, so no blur is added; ``sx``
    photo px per reduced px). A plate's or a clamp ring's edge: ~0; a shadow's penumbra all
    round: ~1; the outline of a plate and its offset shadow: the shadow's side."""
    pts, nrm, _ = _ellipse_points(e, n)
    half = max(3.0, _SHARP_HALF_PX / sx)
    offs = np.arange(-2 * half, 2 * half + 0.25, 0.5)
    P = pts[:, None, :] + offs[None, :, None] * nrm[:, None, :]
    vis = np.all(_in_image(P, small.shape), axis=1)
    if vis.sum() < 10:
        return (0.0, pts[:0]) if crisp_points else 0.0
    prof = _sample(small, P[vis])
    ga = np.abs(np.gradient(prof, axis=1))
    mid = np.abs(offs) <= half                        # the peak within the inner half of the window
    j = np.argmax(np.where(mid[None, :], ga, -1.0), axis=1)
    k = int(round(half / 0.5))
    r = np.arange(len(j))
    lo, hi = np.clip(j - k, 0, len(offs) - 1), np.clip(j + k, 0, len(offs) - 1)
    mean_grad = np.abs(prof[r, hi] - prof[r, lo]) / np.maximum(hi - lo, 1)
    soft = ga[r, j] < _SHARP_RATIO * np.maximum(mean_grad, 1e-6)
    if crisp_points:
        return float(np.mean(soft)), pts[vis][~soft]
    return float(np.mean(soft))


_SHARP_STEP_RATIO = 1.8   # the same on the smoothed search image (rule "sharp" of _boundary)
_MIN_SHARP_INLIERS = 0.4   # of the visible angles: the plate's edge may vanish in its shadow
_MAX_SOFT = 0.35    # soft fraction of a border above which a shadow is looked for inside it
#: Soft fraction of a plate's or clamp ring's own edge (crisp all round: the 68 rims found in
#: both bench rim groups read 0-0.08, median 0); a border that runs along a shadow over part of
#: its length reads that part.
_MAX_SOFT_OWN_EDGE = 0.15
#: The plate found inside a soft halo on a crisp step alone is at least this share of the halo's size.
_MIN_HALO_RATIO = 0.88
#: Border fit of a sharp read inside a soft outline that is taken without running along the
#: outline's crisp side (a clean region border of its own: rims fit 0.8-1.0, sand-broken ones less).
_STRONG_SHARP_FIT = 0.8


def _sharp_steps(prof, step_px, half_px):
    """(n, m) bool: where a profile's gradient is steep against its mean over +-half_px (an
    edge's step), not a ramp as wide as that (a shadow's penumbra)."""
    k = max(1, int(round(half_px / step_px)))
    ga = np.abs(np.gradient(prof, axis=1))
    pad = np.pad(prof, ((0, 0), (k, k)), mode="edge")
    return ga > _SHARP_STEP_RATIO * np.abs(pad[:, 2 * k:] - pad[:, :-2 * k]) / (2 * k)


def _outermost_peak(grad_abs, thresh, sharp=None):
    """Index of the first local maximum above ``thresh`` along each row (rows run from outside
    inward), with its sub-sample offset; -1 where none. With ``sharp``, only sharp ones."""
    g0, g1, g2 = grad_abs[:, :-2], grad_abs[:, 1:-1], grad_abs[:, 2:]
    peak = (g1 >= g0) & (g1 > g2) & (g1 > np.asarray(thresh).reshape(-1, 1))
    if sharp is not None:
        # Sharp peaks at least half as strong as the line's strongest sharp one (a shadow's
        # ramp has small crisp wiggles of the table's texture).
        sg = np.where(sharp[:, 1:-1], g1, 0.0)
        # No fallback: on a shadow's side the plate may be as dark as the shadow, its edge unseen.
        peak = peak & sharp[:, 1:-1] & (sg >= 0.5 * sg.max(axis=1, keepdims=True))
    has = peak.any(axis=1)
    j = np.argmax(peak, axis=1) + 1
    r = np.arange(len(j))
    a, b, c = grad_abs[r, j - 1], grad_abs[r, j], grad_abs[r, np.minimum(j + 1, grad_abs.shape[1] - 1)]
    den = a - 2 * b + c
    with np.errstate(divide="ignore", invalid="ignore"):
        sub = np.where(den < 0, 0.5 * (a - c) / den, 0.0)
    return np.where(has, j, -1), np.clip(np.nan_to_num(sub), -0.5, 0.5)


def _boundary(img, e, rng, n=180, rounds=3, reach=0.12, frac=0.35, rule="outer", sx=1.0):
    """The outer boundary of the region that ``e`` approximates (reduced image), or None.

    Along radial lines from s = 1 + reach down to 1 - reach (of e), the OUTERMOST gradient peak
    stronger than ``frac`` of the line's strongest (and than the noise) is taken, whatever its
    sign: the plate ends where the table begins, so a bright band of sand piled against a
    clamped rim (whose inner edge is often the stronger step, of the same sign as the rim's)
    and a dark plate both end there. Refitted robustly and re-centred ``rounds`` times.
    rule "sharp": the outermost SHARP peak where a line has one (inside a soft shadow; ``sx``
    photo px per px of ``img``).
    Returns (ellipse, inlier fraction of the visible angles, sustained contrast, tau).
    """
    for _ in range(rounds):
        s, prof, L, pts = _radial_profiles(img, e, 1.0 - reach, n, 0.5, s_hi=1.0 + reach)
        c = np.array(e[:2])
        P_out = c + (1.0 + reach) * (pts - c)
        vis = _in_image(P_out, img.shape)
        if vis.sum() < 0.5 * n:
            return None
        ga = np.abs(np.gradient(prof, axis=1))
        thr = np.maximum(frac * ga.max(axis=1), 1.5)    # grey levels per half px
        if rule in ("outer", "sharp"):
            sharp = _sharp_steps(prof, 0.5, max(3.0, _SHARP_HALF_PX / sx)) if rule == "sharp" else None
            j, sub = _outermost_peak(ga, thr, sharp)
        else:       # the strongest step (a hard shadow beside the plate is outermost)
            j = np.clip(np.argmax(ga, axis=1), 1, ga.shape[1] - 2)
            r_ = np.arange(len(j))
            a_, b_, c_ = ga[r_, j - 1], ga[r_, j], ga[r_, j + 1]
            den = a_ - 2 * b_ + c_
            with np.errstate(divide="ignore", invalid="ignore"):
                sub = np.clip(np.nan_to_num(np.where(den < 0, 0.5 * (a_ - c_) / den, 0.0)), -0.5, 0.5)
        good = (j > 0) & vis
        if good.sum() < 20:
            return None
        ds = s[0] - s[1]
        k = s[np.maximum(j, 0)] - sub * ds
        q = (c + k[:, None] * (pts - c))[good]
        fit = _robust_ellipse(q, 1.5, rng, iters=40, trim_rounds=2)
        if fit is None or not _credible_shape(fit[0], img.shape):
            return None
        e_new = fit[0]
        still = _same(e_new, e, 0.005)
        e = e_new
        if still:
            break
    inl_frac = float(np.sum(np.abs(ellipse_distance(e, q)) < 1.5) / max(1, vis.sum()))
    st = _border_stats(img, e, n)
    return None if st is None else (e, inl_frac) + st


def _border_stats(img, e, n=180):
    """(sustained, tau): the fraction of the visible angles where the inside of e (3-15 % of its
    size in) differs from just outside it (2-7 %) by more than tau (4 sigma of the outside's
    variation, >= 8 grey levels). A sand line returns to the plate's level on its inner side, a
    plate does not."""
    s, prof, L, pts = _radial_profiles(img, e, 0.85, n, 0.5, s_hi=1.08)
    c = np.array(e[:2])
    P_out = c + 1.07 * (pts - c)
    vis = _in_image(P_out, img.shape)
    if vis.sum() < 0.3 * n:
        return None
    # Windows in units of e's size along each line (>= 2 px from the edge for small ellipses).
    m = max(2.0 / float(L.min()), 0.02)
    out_w = (s >= 1.0 + m) & (s <= 1.07)
    in_w = (s >= 0.85) & (s <= 1.0 - max(m, 0.03))
    if out_w.sum() < 2 or in_w.sum() < 2:
        return None
    ref = np.median(prof[:, out_w], axis=1)
    ins = np.median(prof[:, in_w], axis=1)
    dev = np.abs(prof[:, out_w] - ref[:, None])
    tau = max(8.0, 4.0 * 1.4826 * float(np.median(dev)))
    sustained = float(np.mean((np.abs(ins - ref) > tau)[vis]))
    return sustained, tau


_MIN_BORDER_INLIERS = 0.5   # fraction of the visible angles on the fitted border (reduced image)
_MIN_SUSTAINED = 0.6        # fraction of the angles where the inside differs from the outside
_MIN_BIG_FIT = 0.6          # border fit of a border much larger than the best-fitting one to compete
# ... or a border that parts two different regions nearly all round, with a fit that only
# credibility asks: sand piled on a clamped plate's rim breaks its edge (fit 0.5) while inside
# and outside differ everywhere (0.99); a lid beside it fits 1.0 with 1/11 of its area.
_MIN_BIG_SUSTAINED = 0.9
_MIN_BESIDE_AREA = 2.0      # area over the best-fitting border's, when that one lies outside it
# A border broken over much of its length (sand heaped on a clamped plate's rim: fit 0.39-0.46
# on renders whose ellipse is right to 1 px) is still credible when it parts two different
# regions almost all round; a square plate's inscribed ellipse fits <= 0.32.
_MIN_BROKEN_FIT, _MIN_BROKEN_SUSTAINED = 0.35, 0.95


def _sand_region(img):
    """The outline (an ellipse, reduced-image px) of the largest grainy region: grain-scale
    texture (|img - blur 1.5 px|, smoothed over 6 px) above Otsu's threshold, closed over 15 px;
    None when there is none."""
    import cv2

    f = img.astype(np.float32)
    t = cv2.GaussianBlur(np.abs(f - cv2.GaussianBlur(f, (0, 0), 1.5)), (0, 0), 6.0)
    t8 = cv2.normalize(t, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    _, bw = cv2.threshold(t8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    bw = cv2.morphologyEx(bw, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (15, 15)))
    n, lab, st, _ = cv2.connectedComponentsWithStats(bw)
    if n < 2:
        return None
    k = 1 + int(np.argmax(st[1:, cv2.CC_STAT_AREA]))
    cs, _ = cv2.findContours((lab == k).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    c = max(cs, key=len)
    if len(c) < 5:
        return None
    (x, y), (A, B), th = cv2.fitEllipse(c)
    if B > A:           # the convention of _cv_ellipse: a >= b
        A, B, th = B, A, th + 90.0
    return (float(x), float(y), 0.5 * float(A), 0.5 * float(B), float(th) % 180.0)


def _holds(e, region) -> bool:
    """Whether the grainy region's outline ``region`` is about e's: the sand lies on the plate,
    so no larger than it (the outline is closed over 15 px: up to 10 % more area), and centred
    on it to 10 % of its minor axis."""
    return (region[2] * region[3] <= 1.1 * e[2] * e[3]
            and math.hypot(region[0] - e[0], region[1] - e[1]) <= 0.1 * e[3])


def _encloses_a_fair_border(b, borders) -> bool:
    """Whether broken border ``b`` (fit below _MIN_BORDER_INLIERS) holds a border that fits
    fairly, of at least a quarter of its area: then that one is the plate and ``b`` the outline
    of the plate with its shadow or surroundings. A border that fits fairly itself: never."""
    if b[1] >= _MIN_BORDER_INLIERS:
        return False
    (cx, cy, A, B, _), area = b[0], b[0][2] * b[0][3]
    return any(o[1] >= _MIN_BORDER_INLIERS and o[0][2] * o[0][3] >= 0.25 * area
               and math.hypot(o[0][0] - cx, o[0][1] - cy) < min(A, B) for o in borders if o is not b)


def _credible_border(b) -> bool:
    """A region border (ellipse, fit, sustained, ...) that may be the plate's rim."""
    return (b[1] >= _MIN_BORDER_INLIERS and b[2] >= _MIN_SUSTAINED) or (
        b[1] >= _MIN_BROKEN_FIT and b[2] >= _MIN_BROKEN_SUSTAINED) or (len(b) > 4 and b[4] == "sand rim")


def _region_borders(starts, img, rng, max_expand=6):
    """Borders of regions (``_boundary``) from candidate ellipses, deduplicated.

    The best borders are expanded by 1.2x steps until a region's border is met: a nodal
    circle's sand (plate on both sides, or a band like a clamp ring) is concentric with the
    rim, so this reaches a rim whose own edge was too broken to propose it.
    """
    out = []

    def add(b):
        if b is None or any(_same(b[0], o[0], 0.01) for o in out):
            return False
        out.append(b)
        return True

    lines = []
    for rule in ("outer",):
        done = []
        for e in starts:
            if any(_same(e, o, 0.06) for o in done):
                continue            # it would converge to a border already found
            b = _boundary(img, e, rng, rule=rule)
            if b is None:
                continue
            done.append(b[0])
            if add(b) and b[1] >= _MIN_BORDER_INLIERS:
                lines.append(b)
    h, w = img.shape
    for b in sorted(lines, key=lambda b: -b[1])[:3]:
        e = b[0]
        for _ in range(max_expand):
            e = (e[0], e[1], 1.2 * e[2], 1.2 * e[3], e[4])
            if e[3] > 0.75 * max(h, w):
                break
            nb = _boundary(img, e, rng)
            if nb is None:
                continue
            add(nb)
            e = nb[0]
            if nb[2] >= _MIN_SUSTAINED and nb[1] >= _MIN_BORDER_INLIERS:
                break
    return out


_MAX_RING_ROUGHNESS = 2.5   # band / outside texture ratio above which a "ring" is a band of sand


def _inside_shadow(img, small, e, sx, seed, borders=()):
    """(soft fraction of border e, the plate's border inside it or None).

    A border soft on > _MAX_SOFT of its angles is the penumbra of the plate's shadow (all round
    for a diffuse light, on one side for a lamp): the plate's edge is the outermost sharp step
    inside it (``_boundary`` rule "sharp", reach 0.2). Taken when smaller, itself crisp, on
    >= _MIN_SHARP_INLIERS of the angles (>= _MIN_BORDER_INLIERS without a crisp side) and running
    along e's crisp (lit) side, where e is the plate's edge or a clamp ring's outer edge round it.
    When that sharp border fails, the largest credible region border (``borders``, the
    outermost-peak rule) inside e that passes the same tests and is crisp all round
    (_MAX_SOFT_OWN_EDGE) is taken: the sharp rule reads out to 1.2x e, where a hard shadow's
    far side and clutter end some lines first (held rim0017: a clamp ring's outer edge, a 0.71
    border, read 0.34 by it; quick grid0043: the plate, 0.83, read 0.27). Crisp all round, as
    a plate's or ring's own edge is: a border that follows the shadow over an arc is soft on
    that arc's share (held rim0012: 0.33).
    """
    soft, crisp = _soft_fraction(small, e, sx, crisp_points=True)
    if soft <= _MAX_SOFT:
        return soft, None
    lit = len(crisp) >= 9

    def plate_edge(b, min_fit, max_soft=_MAX_SOFT):
        return (b is not None and b[1] >= min_fit and b[0][3] < e[3] and (not lit or _runs_along(b[0], crisp))
                and _soft_fraction(small, b[0], sx) < min(max_soft, soft))

    def narrow(b, rule):
        # The sharp read reaches out to 1.2x e, where the shadow's ramp and clutter beyond it
        # (sheet edges, bolts) end lines first, so its ellipse is a rough one. Read again within
        # +-3 % of it: the plate's (or ring's) own edge, crisp all round, is a credible border
        # there and fits more lines (dev rim0008, the sharp read 22 px off a clamp ring's outer
        # edge, 0.5 -> 0.77 on it).
        b2 = _boundary(img, b[0], np.random.default_rng(seed), reach=0.03, rule=rule, sx=sx)
        ok = (b2 is not None and _same(b2[0], b[0], 0.05) and b2[1] > b[1] and _credible_border(b2)
              and plate_edge(b2, _MIN_BORDER_INLIERS, _MAX_SOFT_OWN_EDGE))
        return b2 if ok else None

    nb = _boundary(img, e, np.random.default_rng(seed), rule="sharp", sx=sx, reach=0.2)
    if plate_edge(nb, _MIN_SHARP_INLIERS if lit else _MIN_BORDER_INLIERS):
        return soft, narrow(nb, "sharp") or nb
    if (nb is not None and nb[1] >= _STRONG_SHARP_FIT and nb[2] >= _MIN_BIG_SUSTAINED and nb[0][3] < e[3]
            and _soft_fraction(small, nb[0], sx) <= _MAX_SOFT_OWN_EDGE):
        # A sharp read that is itself a clean region border (fits most lines, parts two regions
        # nearly all round) and crisp all round is the plate's own edge, even when e's crisp
        # side does not run along it: under a hard lamp the shadow's far edge on a light sheet
        # is as crisp as the plate's (dev2 rim0042, black steel half on white card: the sharp
        # read fit 0.95, sustained 0.98, soft 0.0, to 0.5 px; e's crisp points on the shadow).
        # A nodal circle is a line (not sustained), a shadow's edge is soft somewhere.
        return soft, nb
    for b in sorted(borders, key=lambda b: -b[0][2] * b[0][3]):
        if not _same(b[0], e) and plate_edge(b, _MIN_BORDER_INLIERS, _MAX_SOFT_OWN_EDGE):   # not e read again
            return soft, b
    if nb is not None and plate_edge(nb, 0.0, _MAX_SOFT_OWN_EDGE):
        # A crisp sharp read along the lit side on too few lines may still be on the edge, where
        # the plate's own step is no sharp one on many lines (against its shadow): read as a
        # region border there (dev rim0044, brass in a soft crescent on white paper: sharp 0.31,
        # narrow sharp 0.34, narrow region border 0.72).
        nb2 = narrow(nb, "sharp") or narrow(nb, "outer")
        if nb2 is not None:
            return soft, nb2
    if nb is not None and nb[0][3] < e[3] and _soft_fraction(small, nb[0], sx) <= _MAX_SOFT_OWN_EDGE:
        # Under a soft shadow the plate can be as grey as the shadow beside it (brushed aluminium
        # in a halo on white paper: inside and just outside alike on 60-75 % of the angles), so
        # its edge parts no regions there, and the outline's few crisp points may lie on either.
        # What is left of it is a crisp step: a crisp sharp read that, read again as a region
        # border within +-3 %, finds an edge on most lines and stays crisp all round is the
        # plate (dev2 rim0005 / rim0041 / rim0048: sharp reads 0.17-0.34 right to 1 px, the
        # narrow reads 0.58-0.72, soft 0.03-0.04; the halo's outline 14-48 px off). A penumbra
        # is soft; a blur that softens the plate's edge softens whatever lies inside it too.
        # A halo reaches a few % past the plate (0.94-0.95 in those photos); a crisp ring much
        # further in is a nodal circle of sand inside a plate whose own edge is soft (a contact
        # shadow right at the edge: 0.78 in an independent render of a clamped membrane).
        b2 = _boundary(img, nb[0], np.random.default_rng(seed), reach=0.03, rule="outer", sx=sx)
        if (b2 is not None and _same(b2[0], nb[0], 0.05) and b2[1] >= _MIN_BORDER_INLIERS
                and _MIN_HALO_RATIO * e[3] <= b2[0][3] < e[3] and _soft_fraction(small, b2[0], sx) <= _MAX_SOFT_OWN_EDGE):
            return soft, b2
    return soft, None


def _inside_hard_shadow(img, small, e, sx, borders):
    """The plate's (or clamp ring's) border inside a border e that is it and its HARD shadow, or
    None. A lamp's shadow as crisp as the plate's edge gives no softness to tell it by; what
    tells it: e follows a credible border b inside it on the lit side and leaves it in a
    crescent, b is crisp all round (_MAX_SOFT_OWN_EDGE) and fits better than e, and the
    crescent is darker than the table beyond e (a shadow darkens what it falls on) and unlike
    the plate just inside b. A nodal circle or a ring's inner edge is concentric with e, not a
    crescent against it."""
    n = 180
    pts, nrm, _ = _ellipse_points(e, n)
    tol = max(1.5, 0.01 * e[3])
    for b in sorted(borders, key=lambda b: -b[0][2] * b[0][3]):
        if (b[0][3] >= e[3] or _same(b[0], e) or _concentric_with(b[0], e) or b[1] <= e_fit_of(borders, e)
                or _soft_fraction(small, b[0], sx) > _MAX_SOFT_OWN_EDGE):
            continue
        d = ellipse_distance(b[0], pts)                  # > 0: outside b
        on, cres = np.abs(d) <= tol, d > max(3.0, 0.02 * e[3])
        if on.mean() < 0.25 or cres.mean() < 0.2 or d.max() < 0.04 * e[3]:
            continue
        far = max(3.0, 0.04 * e[3])
        q_in = pts[cres] - 0.5 * d[cres, None] * nrm[cres]
        q_out = pts[cres] + far * nrm[cres]
        okv = _in_image(q_out, img.shape)
        if okv.sum() < 10:
            continue
        q_plate = pts[cres] - (d[cres, None] + max(3.0, 0.03 * e[3])) * nrm[cres]   # just inside b
        table, crescent = _sample(img, q_out[okv]), _sample(img, q_in[okv])
        plate = _sample(img, q_plate[okv])
        tau = max(8.0, 4.0 * 1.4826 * float(np.median(np.abs(np.diff(table)))))
        # A shadow is the table darkened, unlike the plate beside it all along (>= 0.8); a dark
        # clamp ring's own band between two of its borders is like the ring (quick rim0026,
        # black rubber, no lamp: 0.61; the shadows 1.0).
        if float(np.mean(table - crescent > tau)) >= 0.6 and float(np.mean(np.abs(crescent - plate) > tau)) >= 0.8:
            return b
    return None


def _fit_ellipse(q):
    """Fitzgibbon's direct ellipse fit (conditioned), as (xc, yc, a, b, theta_deg) or None."""
    C = fit_conic(q)
    return None if C is None else ellipse_from_conic(C)


def _shadow_shift(P, q, tol):
    """The shift v that best moves ellipse P onto points q (least squares, soft L1), and the
    fraction of q within tol of P + v."""
    from scipy.optimize import least_squares

    def res(v):
        return ellipse_distance((P[0] + v[0], P[1] + v[1], P[2] * v[2], P[3] * v[2], P[4]), q)

    d0 = ellipse_distance(P, q)
    v0 = np.median((q - np.array(P[:2])) / np.maximum(np.hypot(*(q - np.array(P[:2])).T), 1e-9)[:, None]
                   * d0[:, None], axis=0)
    r = least_squares(res, [v0[0], v0[1], 1.0], loss="soft_l1", f_scale=tol, max_nfev=60,
                      bounds=([-np.inf, -np.inf, 0.97], [np.inf, np.inf, 1.12]))
    return r.x, float(np.mean(np.abs(res(r.x)) < tol))


def _crescent_plate(img, e, fit_e, n=180):
    """The plate's border inside a border e that is the outline of the plate AND its shadow:
    ((ellipse, fit, sustained, tau), shadow shift (2,) px) or None.

    A lamp casts the plate's shadow as a copy of its outline moved away from the lamp, so e
    follows the plate on the lit side and the shadow's far edge on the other, where the plate's
    own edge (plate against shadow) is a weaker step inside e. No single edge rule reads it: the
    outermost step is the shadow's, the strongest may be sand. Every gradient peak along 180
    radial lines (1.03 -> 0.8 of e) is a candidate point; ellipses are started from contiguous
    arcs of e's outermost points (the lit side, 35-65 % of the angles) and grown over the peak
    nearest them on each line. A hypothesis P is the plate with its shadow when e's outermost
    points lie on P (>= 20 % of the lines: the lit side), none inside it (a shadow lies outside
    the plate), and those outside it (>= 10 %) lie on a SHIFTED COPY of P (>= 70 % of them, the
    shift >= 2 px): an object beside the plate, a sheet's edge or a clamp ring's band (a scaled,
    concentric copy) do not. The one on most lines wins if it explains more of them than e's own
    border fit ``fit_e`` by _MIN_CRESCENT_GAIN and its crescent is darker than the table."""
    s, prof, L, pts = _radial_profiles(img, e, 0.8, n, 0.5, s_hi=1.03)
    c = np.array(e[:2])
    P_out = c + 1.03 * (pts - c)
    vis = _in_image(P_out, img.shape)
    if vis.sum() < 0.6 * n:
        return None
    ga = np.abs(np.gradient(prof, axis=1))
    thr = np.maximum(0.25 * ga.max(axis=1), 1.5)
    g0, g1, g2 = ga[:, :-2], ga[:, 1:-1], ga[:, 2:]
    pk = np.zeros_like(ga, bool)
    pk[:, 1:-1] = (g1 >= g0) & (g1 > g2) & (g1 > thr[:, None])
    pk &= vis[:, None]
    if not pk.any():
        return None
    ii, jj = np.nonzero(pk)
    Q = c + s[jj, None] * (pts[ii] - c)                 # all peaks, line index ii
    has = pk.any(axis=1)
    j_out = np.argmax(pk, axis=1)                       # rows run from outside inward
    O = (c + s[j_out, None] * (pts - c))[has]           # outermost peak per line
    io = np.flatnonzero(has)
    b_tol = max(1.5, 0.01 * e[3])
    best, seen = None, []
    for width in (0.35, 0.5, 0.65):
        k = int(width * n)
        for start in range(0, n, n // 12):
            sel = np.isin(io, (start + np.arange(k)) % n)
            if sel.sum() < 20:
                continue
            P = _fit_ellipse(O[sel])
            for tol in (0.05 * e[3], 0.025 * e[3], 3.0, 1.5):
                if P is None or not _credible_shape(P, img.shape) or P[3] >= e[3]:
                    P = None
                    break
                d = np.abs(ellipse_distance(P, Q))
                # The peak nearest P on each line, where within tol.
                order = np.lexsort((d, ii))
                first = order[np.r_[True, np.diff(ii[order]) != 0]]
                first = first[d[first] < tol]
                if len(first) < 20:
                    P = None
                    break
                P = _fit_ellipse(Q[first])
            if P is None or any(_same(P, o, 0.005) for o in seen):
                continue
            seen.append(P)
            do = ellipse_distance(P, O)
            off = do > 2 * b_tol
            if np.mean(np.abs(do) <= b_tol) < 0.2 or np.mean(do < -2 * b_tol) > 0.05 or off.sum() < 0.1 * n:
                continue
            d = np.abs(ellipse_distance(P, Q))
            fit = float(np.unique(ii[d < 1.5]).size / vis.sum())
            if fit < fit_e + _MIN_CRESCENT_GAIN or (best is not None and fit <= best[1]):
                continue
            v, on_copy = _shadow_shift(P, O[off], 2 * b_tol)
            if (on_copy >= 0.7 and math.hypot(v[0], v[1]) >= 2 * b_tol
                    and _crescent_is_shadow(img, P, v) >= _MIN_SHADOW_DARK):
                best = (P, fit, v)
    if best is None:
        return None
    st = _border_stats(img, best[0], n)
    return None if st is None else ((best[0], best[1]) + st, best[2])


#: How many more of the lines the plate inside a shadow's outline must explain than the outline.
_MIN_CRESCENT_GAIN = 0.1
#: Fraction of a shadow's crescent darker than the table beyond it (a shadow darkens the table).
_MIN_SHADOW_DARK = 0.6


def _crescent_is_shadow(img, P, v, n=180) -> float:
    """Fraction of the crescent between plate P and its shadow (P moved by v[:2], scaled by
    v[2]; where wider than 3 px) that is darker than the table just beyond the shadow."""
    pts, nrm, _ = _ellipse_points(P, n)
    S = (P[0] + v[0], P[1] + v[1], P[2] * v[2], P[3] * v[2], P[4])
    d = ellipse_distance(S, pts)              # < 0: P's point lies inside the shadow's outline
    cres = d < -3.0
    if cres.sum() < 10:
        return 0.0
    far = max(3.0, 0.04 * P[3])
    q_in = pts[cres] - 0.5 * d[cres, None] * nrm[cres]
    q_out = pts[cres] - (d[cres, None] - far) * nrm[cres]
    ok = _in_image(q_out, img.shape)
    if ok.sum() < 10:
        return 0.0
    table, crescent = _sample(img, q_out[ok]), _sample(img, q_in[ok])
    tau = max(8.0, 4.0 * 1.4826 * float(np.median(np.abs(np.diff(table)))))
    return float(np.mean(table - crescent > tau))


def _crescent_roughness(g, P, v, sx, n=1440) -> float:
    """How grainy the crescent between plate P and its shadow (P moved by v[:2], scaled by
    v[2]; reduced-image px, ``sx`` photo px per px) is against the table just beyond it, read on
    the full-resolution photo ``g`` along the crescent's middle (as ``_band_roughness``). A
    shadow is the table darkened: as smooth as the table (<= ~1.5); a crescent of sand heaped
    on the plate's rim is grains (>> 1). inf when the crescent is too thin to read."""
    Pf = _scale_ellipse(P, sx)
    S = _scale_ellipse((P[0] + v[0], P[1] + v[1], P[2] * v[2], P[3] * v[2], P[4]), sx)
    pts, nrm, _ = _ellipse_points(Pf, n)
    d = ellipse_distance(S, pts)
    cres = d < -3.0 * sx
    if cres.sum() < 40:
        return float("inf")
    far = max(3.0 * sx, 0.04 * Pf[3])
    q_in = pts[cres] - 0.5 * d[cres, None] * nrm[cres]
    q_out = pts[cres] - (d[cres, None] - far) * nrm[cres]
    ok = _in_image(q_out, g.shape)
    if ok.sum() < 40:
        return float("inf")

    def spread(q):
        return 1.4826 * float(np.median(np.abs(np.diff(_sample(g, q))))) + 1.0

    return spread(q_in[ok]) / spread(q_out[ok])


def e_fit_of(borders, e):
    """The fit of border e among ``borders`` (0 when it is not one of them)."""
    return max((b[1] for b in borders if b[0] is e or _same(b[0], e, 0.001)), default=0.0)


def _runs_along(e, pts) -> bool:
    """The points lie on ellipse e or at a constant distance outside it (up to 15 % of its
    size: a clamp ring's width)."""
    d = ellipse_distance(e, pts)
    med = float(np.median(d))
    tol = max(1.5, 0.01 * e[3])
    return -tol <= med <= 0.15 * e[3] and float(np.median(np.abs(d - med))) <= max(1.5, 0.02 * e[3])


def _band_roughness(g, outer, inner, n=1440):
    """How grainy the band between two concentric ellipses is (full-resolution photo), relative
    to what lies just outside it: the robust spread of differences between neighbouring samples
    along the band's middle over the same just outside. A clamp ring is smooth like the table
    (metal, plastic, wood), sand is grains: ratios ~1 against >> 1."""
    def mid(e1, e2, f):
        return tuple(e1[i] + f * (e2[i] - e1[i]) for i in range(4)) + (e1[4],)

    width = outer[3] - inner[3]
    out = (outer[0], outer[1], outer[2] + 0.5 * width, outer[3] + 0.5 * width, outer[4])

    def spread(e):
        pts, _, _ = _ellipse_points(e, n)
        v = _sample(g, pts)
        return 1.4826 * float(np.median(np.abs(np.diff(v)))) + 1.0

    return spread(mid(outer, inner, 0.5)) / spread(out)


def _ring_past_a_bevel(small, g, outer, soft_end, borders, sx):
    """A clamp ring's inner edge beyond a soft end of its band, or None.

    A bevelled or rounded ring is shaded across its width, so its band's first departure from
    the level at its outer edge can be a soft ramp mid-ring (``soft_end``) rather than the
    skin's edge. The skin's edge is then a region border of its own further in: concentric with
    the ring's outer edge, crisp all round (_MAX_SOFT_OWN_EDGE), credible (the inside unlike the
    outside on most angles: a step into the skin, not a sand line), 0.6-0.985 of the outer size,
    and the band out to it is smooth like the table (not sand). Returns (ellipse, tau, details)
    as ``_ring_inner`` does, or None."""
    for b in sorted(borders, key=lambda b: -b[0][2]):
        e = b[0]
        if (e[2] >= soft_end[0][2] or not 0.6 <= e[2] / outer[2] <= 0.985 or not _credible_border(b)
                or not _concentric_with(e, outer) or _soft_fraction(small, e, sx) > _MAX_SOFT_OWN_EDGE):
            continue
        if _band_roughness(g, _scale_ellipse(outer, sx), _scale_ellipse(e, sx)) > _MAX_RING_ROUGHNESS:
            continue
        return e, soft_end[1], {"ring_inner_over_outer": float(e[2] / outer[2]), "ring_sustained": float(b[2]),
                                "ring_inlier_fraction": float(b[1])}
    return None


def find_rim(grey, *, hint=None, seed: int = 0, max_side: int = _MAX_SIDE) -> RimFit:
    """Find the plate rim as an ellipse in a grey (or BGR) photo.

    ``hint``: an approximate rim ellipse (xc, yc, a, b, theta_deg) in photo px to refine instead
    of searching. ``seed``: the RANSAC generator's seed. Returns a falsy RimFit with a reason
    ("not circular: ...") when no credible circular rim is found. For a membrane in a clamp
    ring the rim is the ring's inner edge (``details["ring_outer_px"]`` holds the outer one).
    """
    import cv2

    g = as_grey8(grey, "grey")
    h, w = g.shape
    s = max(1.0, max(h, w) / float(max_side))
    ws, hs = max(8, int(round(w / s))), max(8, int(round(h / s)))
    sx = w / ws
    small = g if (ws, hs) == (w, h) else cv2.resize(g, (ws, hs), interpolation=cv2.INTER_AREA)
    sm = cv2.GaussianBlur(cv2.medianBlur(small, 5), (0, 0), 1.0)
    E = _Edges(sm)
    details = {"reduced_scale": float(sx)}
    concentric = []      # (ellipse in the reduced image, kind)
    mode, tau = "step", None
    crescent_shadow = None   # the shadow's outline when the plate was found inside it (reduced px)
    bounds = []              # region borders found by the search (none when refining a hint)
    if hint is not None:
        e0 = _scale_ellipse(tuple(float(v) for v in hint), 1.0 / sx)
        best = _grow(E, e0) or e0
        _, sg, cov, _ = _support(E, best, 2.0)
        pol = int(np.sign(np.sum(sg))) if len(sg) else 0
    else:
        scored = []
        cands = _candidates(E)
        for e in cands:
            e = _grow(E, e)
            if e is None or any(_same(e, q[0]) for q in scored):
                continue
            _, sg, cov, vis = _support(E, e, 1.5)
            pol = float(abs(np.mean(sg))) if len(sg) else 0.0
            far, near = _step_contrast(E.img, e)
            step_ok = abs(far) >= max(6.0, 0.3 * near)
            # The sign to refine with: none when the contrast flips along the rim (a grey ring on
            # a table of about its brightness, lit from one side).
            sign = int(np.sign(np.sum(sg))) if len(sg) and pol >= 0.8 else 0
            scored.append((e, cov, vis, pol, far, near, step_ok, sign))
        details["candidates"] = len(scored)
        starts = [c[0] for c in scored] + [e for e in cands if not any(_same(e, c[0], 0.05) for c in scored)]
        bounds = _region_borders(starts, E.img, np.random.default_rng(seed))
        if not any(_credible_border(b) for b in bounds):
            # The plate is where the sand lies: when the edge arcs lead to no credible border (a
            # rim broken all round by sand heaped on it proposes no arc of its own), the grainy
            # region's outline starts a border search.
            sr = _sand_region(small)
            if sr is not None and _credible_shape(sr, small.shape):
                sand_bounds = _region_borders([sr], E.img, np.random.default_rng(seed))
                bounds += sand_bounds
                details["sand_region_start"] = True
                if not any(_credible_border(b) for b in bounds):
                    # The border the sand led to, broken by the sand heaped on the rim and
                    # parting plate from table nearly all round (>= 0.9: at 30 deg the near
                    # side's heap may hide the step), that holds the grainy region: the plate.
                    sand_rim = [b for b in sand_bounds if b[1] >= _MIN_BROKEN_FIT and b[2] >= _MIN_BIG_SUSTAINED
                                and _holds(b[0], sr)]
                    if sand_rim:
                        details["sand_region_rim"] = True
                        bounds = [b + ("sand rim",) if any(b is o for o in sand_rim) else b for b in bounds]
        # Edges the old way (coverage by edge pixels, consistent polarity) that are region borders
        # too: a clamp ring's outer edge on a table of about its brightness is too weak for the
        # outermost-peak rule of _boundary, yet clean.
        for c in scored:
            if (c[1] >= _MIN_COVERAGE and c[2] >= 0.6 and c[6] and (c[3] >= 0.5 or c[1] >= 0.85)
                    and not any(_same(c[0], b[0], 0.01) for b in bounds)):
                st = _border_stats(E.img, c[0])
                if st is not None:
                    bounds.append((c[0], c[1]) + st)
        details["borders"] = len(bounds)
        # A clamp ring as bright as the table is no step at the ring's outer edge, yet the
        # border of a region: the ring, found by _ring_inner.
        # A ring inside the border of a larger region is sand on a plate (a nodal circle's line
        # looks like a band too): a clamp ring's outer edge is the outermost border.
        regions = [b for b in bounds if _credible_border(b)]
        for i, b in enumerate(bounds):
            inside = any(o[0][3] > 1.05 * b[0][3] and math.hypot(o[0][0] - b[0][0], o[0][1] - b[0][1])
                         < 0.5 * o[0][3] for o in regions)
            if b[1] >= _MIN_BORDER_INLIERS and b[2] < _MIN_SUSTAINED and not inside:
                rg = _ring_inner(E.img, b[0])
                if rg is not None and _band_roughness(g, _scale_ellipse(b[0], sx), _scale_ellipse(
                        rg[0], sx)) <= _MAX_RING_ROUGHNESS:
                    bounds[i] = (b[0], b[1], max(b[2], rg[2]["ring_sustained"]), b[3])
        credible = [b for b in bounds if _credible_border(b)]
        if not credible:
            top = max(bounds, key=lambda b: b[1] * b[2], default=None)
            why = ("no elliptic edge was found" if top is None else
                   f"the best elliptic border fits {100 * top[1]:.0f} % of its perimeter"
                   + ("" if top[2] >= _MIN_SUSTAINED else " and is a line, not the border of a region"))
            return RimFit(False, f"not circular: no circular plate rim found ({why})", details=details,
                          reduced=small, reduced_scale=sx)
        best_fit = max(b[1] for b in credible)
        strong = [b for b in credible if b[1] >= 0.75 * best_fit]
        # Small clutter (a lid, a tape roll) gives the cleanest circles in a photo; the plate, its
        # edge broken by sand, is the big one: a fair border of >= 4x the area joins.
        top_area = max(b[0][2] * b[0][3] for b in credible if b[1] == best_fit)
        strong += [b for b in credible if b[1] < 0.75 * best_fit
                   and (b[1] >= _MIN_BIG_FIT or b[2] >= _MIN_BIG_SUSTAINED)
                   and b[0][2] * b[0][3] >= 4.0 * top_area and not _encloses_a_fair_border(b, credible)]
        # A lid or tape roll BESIDE the plate (outside it) is no part of it: a border parting two
        # regions nearly all round with >= 2x its area joins too (dev2 rim0050: a 0.82 disc
        # beside the plate, whose edge broken by sand fits 0.54 with 3.6x the area).
        tops = [b[0] for b in credible if b[1] == best_fit]
        strong += [b for b in credible if b[1] < 0.75 * best_fit and b[2] >= _MIN_BIG_SUSTAINED
                   and b[0][2] * b[0][3] >= _MIN_BESIDE_AREA * top_area and not any(b is o for o in strong)
                   and all(ellipse_distance(b[0], np.array([t[:2]]))[0] > 0 for t in tops)
                   and not _encloses_a_fair_border(b, credible)]
        # A weaker border concentric with a strong one and enclosing it is the plate around its
        # nodal circles (a rim broken by sand piled on it), not clutter.
        strong += [b for b in credible if b[1] < 0.75 * best_fit and any(
            b[0][3] > 1.1 * o[0][3] and _concentric_with(o[0], b[0], centre_frac=0.05, ratio_tol=0.06)
            for o in strong)]
        chosen = max(strong, key=lambda b: b[0][2] * b[0][3])
        best = chosen[0]
        soft, nb = _inside_shadow(E.img, small, best, sx, seed, credible)
        details["border_soft_fraction"] = soft
        if nb is not None:
            details["shadow_outer_px"] = _scale_ellipse(best, sx)
            details["shadow"] = "soft border"
            chosen = nb
            best = nb[0]
        else:
            hb = _inside_hard_shadow(E.img, small, best, sx, credible)
            # A hard shadow only (crisp: a soft outline is a penumbra or a halo, for the rules above
            # and the soft band's; quick grid0062, brass in a grey halo, soft on 0.7 of it).
            if hb is None and chosen[1] < 1.0 - _MIN_CRESCENT_GAIN - 0.1 and soft <= _MAX_SOFT:
                # The plate's edge inside its shadow's outline may be no region border of its
                # own (too weak a step on the lit side to be proposed): search for it from e.
                found = _crescent_plate(E.img, best, chosen[1])
                # A shadow is the table darkened, smooth like it; a grainy crescent is sand heaped
                # on a clamped plate's rim, inside the outline: the outline is the plate.
                rough = _crescent_roughness(g, *found[0][:1], found[1], sx) if found is not None else 0.0
                if found is not None:
                    details["crescent_roughness"] = rough
                if found is not None and _credible_border(found[0]) and rough <= _MAX_RING_ROUGHNESS:
                    cb, v = found
                    details["crescent_shadow"] = {"fit": cb[1], "shift_px": [float(x * sx) for x in v[:2]],
                                                  "scale": float(v[2]), "roughness": rough}
                    hb = cb
                    P = cb[0]
                    crescent_shadow = (P[0] + v[0], P[1] + v[1], P[2] * v[2], P[3] * v[2], P[4])
            if hb is not None:
                details["shadow_outer_px"] = _scale_ellipse(best, sx)
                details["shadow"] = "hard crescent"
                chosen, best = hb, hb[0]
        _, sg, cov, _ = _support(E, best, 1.5)
        pol = int(np.sign(np.sum(sg))) if len(sg) and abs(np.mean(sg)) >= 0.8 else 0
        mode = "outer"
        details.update(border_fit=chosen[1], border_sustained=chosen[2])
        concentric = [(b[0], "inner") for b in bounds
                      if b is not chosen and b[0][2] < 0.97 * best[2] and _concentric_with(b[0], best)]
    # The clamp-ring rule (membranes: the rim is the ring's inner edge).
    # Where a shadow was cut off the outline, what is left of it may keep a sliver of the shadow
    # (a few % of the size off-centre): the ring's inner edge need only be roughly concentric.
    ring = _ring_inner(E.img, best, centre_frac=0.07 if details.get("shadow") else 0.03)
    outer_small = None
    if ring is not None:
        rough = _band_roughness(g, _scale_ellipse(best, sx), _scale_ellipse(ring[0], sx))
        details["ring_roughness"] = rough
        if rough > _MAX_RING_ROUGHNESS:
            # A grainy band: sand piled against a clamped plate's rim, not a clamp ring.
            details["band_is_sand"] = True
            ring = None
    end_soft = _soft_fraction(small, ring[0], sx) if ring is not None else 0.0
    if end_soft > 0.5:
        # The band ends in a soft ramp: shading or wear on the plate, not the skin's edge - or
        # a ring's bevel, shaded across, with the skin's crisp edge further in.
        details["band_end_soft"] = True
        ring = _ring_past_a_bevel(small, g, best, ring, bounds, sx)
        if ring is not None:
            details["ring_past_bevel"] = True
    elif end_soft > _MAX_SOFT_OWN_EDGE:
        # Soft over part of it: a skin's edge is crisp all round (0-0.08), so the band's end ran
        # onto a bevel's ramp there (dev2 rim0038, a grey ring with bolts round a black skin:
        # 0.51, the first departure 5 % out of the skin's edge, a 0.99 border). The skin's edge
        # further in is taken when there is one; else the band's end stays the ring's edge.
        past = _ring_past_a_bevel(small, g, best, ring, bounds, sx)
        if past is not None:
            ring = past
            details["ring_past_bevel"] = True
    if ring is not None and _soft_fraction(small, best, sx) > 0.5:
        # A smooth band with a SOFT outer edge: the plate's shadow on the table (a clamp ring's
        # edge is as crisp as the plate's). Its inner end is the plate's border, where a real
        # clamp ring may begin: look for one inside it.
        details["shadow_outer_px"] = _scale_ellipse(best, sx)
        details["shadow"] = "soft band"
        shadow, best = ring, ring[0]
        ring = _ring_inner(E.img, best)
        if ring is not None and _band_roughness(g, _scale_ellipse(best, sx), _scale_ellipse(
                ring[0], sx)) > _MAX_RING_ROUGHNESS:
            ring = None
        if ring is None:
            # The plate's edge: the first departure from the shadow's level, going inward.
            tau, mode, pol = shadow[1], "first", 0
            concentric = [c for c in concentric if c[0][2] < 0.97 * best[2]]
    if ring is not None:
        outer_small, outer_pol = best, pol
        best, tau, rd = ring
        details.update(rd)
        mode, pol = "first", 0
        concentric = [c for c in concentric if c[0][2] < 0.97 * best[2]]
    # ---- refine at full resolution along the normals
    e_full = _scale_ellipse(best, sx)
    shadow_full = None if crescent_shadow is None or ring is not None or "soft band" == details.get("shadow") \
        else _scale_ellipse(crescent_shadow, sx)
    # Inside a soft shadow the penumbra's ramp outside the plate can be the outermost strong
    # step at full resolution: only crisp steps are the plate's edge there.
    fit = _refine_full(g, e_full, pol, sx, seed, mode=mode, tau=tau, shadow=shadow_full,
                       sharp=mode == "outer" and details.get("shadow") == "soft border")
    if fit is None:
        return RimFit(False, "not circular: the rim's edge could not be followed at full resolution",
                      details=details)
    e_fit, pts, inl, resid = fit
    details["inlier_fraction"] = float(inl.mean())
    conc = []
    if outer_small is not None:
        of = _refine_full(g, _scale_ellipse(outer_small, sx), outer_pol, sx, seed)
        if of is not None and _concentric_with(of[0], e_fit):
            details["ring_outer_px"] = of[0]
            details["ring_outer_residual_px"] = of[3]
            conc.append((of[0], "ring-outer", of[3]))
    for ce, kind in concentric:
        conc.append((_scale_ellipse(ce, sx), kind, None))
    return RimFit(True, None, e_fit, pts, inl, resid, float(cov), int(pol), conc, details,
                  reduced=small, reduced_scale=sx)


def _ransac_conics(q, tol, rng, iters):
    """Batched RANSAC (MSAC) on 6-point conics (explicit rng): the inlier mask of the best ellipse
    hypothesis (|Sampson distance| < tol px), or None. All hypotheses are fitted and scored at
    once (SVD null vectors of the 6 x 6 design matrices on conditioned points)."""
    o = q.mean(axis=0)
    sc = math.sqrt(np.mean(np.sum((q - o) ** 2, axis=1)))
    if not sc > 0:
        return None
    x, y = ((q - o) / sc).T
    D = np.column_stack((x * x, x * y, y * y, x, y, np.ones_like(x)))   # (N, 6)
    idx = np.argpartition(rng.random((iters, len(q))), 6, axis=1)[:, :6]   # 6 distinct points each
    _, _, Vt = np.linalg.svd(D[idx])                                # (iters, 6, 6)
    A, B, C, Dd, E, F = Vt[:, -1, :].T                              # conic coefficients
    ok = B * B - 4 * A * C < 0                                      # ellipses only
    if not ok.any():
        return None
    f = D @ Vt[:, -1, :].T                                          # (N, iters) algebraic
    gx = 2 * A[None] * x[:, None] + B[None] * y[:, None] + Dd[None]
    gy = B[None] * x[:, None] + 2 * C[None] * y[:, None] + E[None]
    d = np.abs(f) / np.maximum(np.hypot(gx, gy), 1e-12) * sc          # px
    # MSAC: truncated quadratic cost, so a tight fit beats a loose one with a few more inliers.
    cost = np.where(ok, np.minimum(d * d, tol * tol).sum(axis=0), np.inf)
    k = int(np.argmin(cost))
    return d[:, k] < tol


def _robust_ellipse(q, tol, rng, iters=80, trim_rounds=3):
    """RANSAC on 6-point conics (explicit rng), then trimmed least squares: (ellipse, inliers) or None."""
    if len(q) < 20:
        return None
    inl = _ransac_conics(q, tol, rng, iters)
    if inl is None or inl.sum() < 12:
        return None
    for _ in range(trim_rounds):
        C = fit_conic(q[inl])
        e2 = None if C is None else ellipse_from_conic(C)
        if e2 is None:
            return None
        d = ellipse_distance(e2, q)
        mad = 1.4826 * np.median(np.abs(d[inl]))
        inl = np.abs(d) < max(3.0 * mad, 0.5)
        if inl.sum() < 12:
            return None
    C = fit_conic(q[inl])
    e2 = None if C is None else ellipse_from_conic(C)
    if e2 is None or e2[3] / e2[2] < _MIN_AXIS_RATIO * 0.8:
        return None
    return e2, inl


def _refine_full(g, e, polarity, sx, seed, n=720, *, mode="step", tau=None, shadow=None, sharp=False):
    """Edge points along the normals of e at full resolution and a robust ellipse fit.

    mode "step": the gradient peak of the given polarity (0: either) in the search window.
    mode "first" (a clamp ring's inner edge): the ring's level is read at the outer end of the
    window; the edge is the first departure from it by more than ``tau`` going inward, located
    at the gradient peak of that step. Profiles are sampled from ``g`` directly (averaged over
    three parallel normals, smoothed along them), so no full-image filter is paid.
    ``shadow``: the outline of the plate's shadow (a hard crescent); normals where its far edge
    lies inside the search window outside e are left out (the outermost step there is the
    shadow's, not the plate's). ``sharp`` (mode "outer", the plate found inside a soft shadow):
    the outermost SHARP strong peak (a penumbra's ramp is no edge); lines without one are left out.
    Returns (ellipse, points (N, 2), inliers (N,) bool, residual_px) or None.
    """
    import cv2

    h, w = g.shape
    pts, nrm, _ = _ellipse_points(e, n)
    tan = np.c_[-nrm[:, 1], nrm[:, 0]]
    half = 2.0 * sx + 4.0
    step = 0.5
    offs = np.arange(-half, half + step / 2, step)
    P = pts[:, None, :] + offs[None, :, None] * nrm[:, None, :]
    inside = np.all((P[..., 0] >= 1) & (P[..., 0] <= w - 2) & (P[..., 1] >= 1) & (P[..., 1] <= h - 2), axis=1)
    dt = max(1.0, 0.5 * sx)
    prof = sum(_sample(g, P + k * dt * tan[:, None, :]) for k in (-1, 0, 1)) / 3.0
    sigma = max(0.8, 0.5 * sx) / step
    prof = cv2.GaussianBlur(prof, (0, 0), sigmaX=sigma, sigmaY=1e-3, borderType=cv2.BORDER_REPLICATE)
    grad = np.gradient(prof, step, axis=1)
    r = np.arange(n)
    if mode == "first":
        # Ring level: the outer end of the window (offsets > +half - sx - 1, i.e. in the ring).
        far = offs >= half - max(2.0, sx)
        ref = np.median(prof[:, far], axis=1)
        dep = np.abs(prof - ref[:, None]) > tau
        dep[:, far] = False
        two = dep[:, 1:] & dep[:, :-1]
        two = two[:, ::-1]                           # search inward: from the outer end
        has = two.any(axis=1)
        j0 = len(offs) - 2 - np.argmax(two, axis=1)  # first departing sample going inward
        sgn = np.sign(ref - prof[r, np.clip(j0, 0, len(offs) - 1)])   # + when inside is darker
        gs = grad * sgn[:, None]
        # The step's gradient peak within a blur width of the departure, on its outer side first.
        win = np.abs(offs[None, :] - offs[np.clip(j0, 0, len(offs) - 1)][:, None]) <= 1.5 * sx + 1.0
        gs_w = np.where(win, gs, -np.inf)
        j = np.clip(np.argmax(gs_w, axis=1), 1, len(offs) - 2)
        valid_mode = has
    elif mode == "outer":
        # The outermost strong step of either sign (the plate's border, not the strongest edge:
        # sand piled inside a clamped rim makes a stronger step of the same sign).
        gs = np.abs(grad)
        sh = _sharp_steps(prof, step, _SHARP_HALF_PX)[:, ::-1] if sharp else None
        jr, _ = _outermost_peak(gs[:, ::-1], np.maximum(0.35 * gs.max(axis=1), 0.5), sh)
        valid_mode = jr > 0
        j = np.clip(len(offs) - 1 - jr, 1, len(offs) - 2)
    else:
        gs = grad * polarity if polarity != 0 else np.abs(grad)
        j = np.clip(np.argmax(gs, axis=1), 1, len(offs) - 2)
        valid_mode = np.ones(n, bool)
    g0, g1, g2 = gs[r, j - 1], gs[r, j], gs[r, j + 1]
    den = g0 - 2 * g1 + g2
    with np.errstate(divide="ignore", invalid="ignore"):
        sub = np.where(den < 0, 0.5 * (g0 - g2) / den, 0.0)
    off = offs[j] + np.clip(np.nan_to_num(sub), -0.5, 0.5) * step
    ok = inside & valid_mode & np.isfinite(g1)
    strong = ok & (g1 > 0.3 * np.median(g1[ok])) if ok.any() else ok
    valid = strong & (np.abs(off) < half - step)
    if shadow is not None:
        width = -ellipse_distance(shadow, pts)         # the crescent's width outside e
        valid &= ~((width > 1.0) & (width < half + 2.0))
    q = (pts + off[:, None] * nrm)[valid]
    if len(q) < 20:
        return None
    # Three RANSAC starts (one generator, explicit seed): the tightest fit that keeps >= 80 % of
    # the largest inlier set (a start may settle on the edge and sand piled against it).
    rng = np.random.default_rng(seed)
    fits = []
    for _ in range(3):
        fit = _robust_ellipse(q, max(1.0, 0.4 * sx), rng)
        if fit is not None and fit[1].sum() >= 20:
            e2, inl = fit
            fits.append((e2, inl, float(np.sqrt(np.mean(ellipse_distance(e2, q[inl]) ** 2)))))
    if not fits:
        return None
    n_max = max(int(f[1].sum()) for f in fits)
    e2, inl, resid = min((f for f in fits if f[1].sum() >= 0.8 * n_max), key=lambda f: f[2])
    return e2, q, inl, resid


# ----------------------------------------------------------------- rectification


def assumed_camera(size, focal_px: float | None = None) -> Camera:
    """The pinhole assumed without a camera file: f = max(w, h) px (or ``focal_px``), principal
    point at the image centre."""
    w, h = size
    f = float(max(w, h)) if focal_px is None else float(focal_px)
    K = np.array([[f, 0, (w - 1) / 2.0], [0, f, (h - 1) / 2.0], [0, 0, 1.0]])
    return Camera((int(w), int(h)), K, np.zeros(5), None, {"assumed": True})


def _concentric_misfit(H, conics_pts) -> float:
    """How far the other circles are from concentric circles after H (in plate radii)."""
    worst = 0.0
    for pts in conics_pts:
        q = apply_h(H, pts)
        # Algebraic circle fit (x^2 + y^2 + D x + E y + F = 0): the points are evenly spaced in
        # the photo, not on the mapped circle, so their mean is not its centre.
        A = np.c_[q, np.ones(len(q))]
        D, E, F = np.linalg.lstsq(A, -(q ** 2).sum(axis=1), rcond=None)[0]
        c = np.array([-D / 2, -E / 2])
        r = np.hypot(*(q - c).T)
        worst += float(np.hypot(*c)) + float(np.std(r))
    return worst


def _best_pose(C, K, others):
    """(solutions, index of the chosen one, misfits or None)."""
    sols = circle_poses(C, K)
    if len(sols) < 2 or not others:
        return sols, 0, None
    mis = [_concentric_misfit(s["H_circle_from_img"], others) for s in sols]
    return sols, int(np.argmin(mis)), mis


def _estimate_focal(C, K0, others, size):
    """Focal length (px) that makes the crisp concentric circles concentric, or None when the
    photo does not constrain it (near-frontal views, where it also matters least)."""
    w, h = size
    f0 = float(max(w, h))

    def cost(f):
        K = K0.copy()
        K[0, 0] = K[1, 1] = f
        sols, k, mis = _best_pose(C, K, others)
        return min(mis) if mis else np.inf

    fs = f0 * np.exp(np.linspace(math.log(0.4), math.log(2.5), 25))
    costs = np.array([cost(f) for f in fs])
    i = int(np.argmin(costs))
    if not np.isfinite(costs[i]):
        return None, None
    from scipy.optimize import minimize_scalar

    lo, hi = fs[max(0, i - 1)], fs[min(len(fs) - 1, i + 1)]
    res = minimize_scalar(lambda lf: cost(math.exp(lf)), bounds=(math.log(lo), math.log(hi)),
                          method="bounded", options={"xatol": 1e-3})
    f = float(math.exp(res.x))
    # Constrained only if the cost rises clearly away from the minimum (a factor 1.25 in f).
    rise = min(cost(f / 1.25), cost(f * 1.25)) / max(float(res.fun), 1e-12)
    return (f if rise > 3.0 else None), float(rise)


def _h_with_normal(n, K, pts_u):
    """Undistorted px -> circle frame (radii) for a plane of normal n through the rim points."""
    from .conic import _rotation_to_z

    Rv = _rotation_to_z(n)
    M = Rv @ np.linalg.inv(K)
    v = apply_h(M, pts_u)
    A = np.c_[v, np.ones(len(v))]
    D, E, F = np.linalg.lstsq(A, -(v ** 2).sum(axis=1), rcond=None)[0]
    u0, v0 = -D / 2, -E / 2
    rho = math.sqrt(max(u0 * u0 + v0 * v0 - F, 1e-300))
    S = np.array([[1 / rho, 0, -u0 / rho], [0, 1 / rho, -v0 / rho], [0, 0, 1.0]])
    H = S @ M
    return H / H[2, 2]


#: Systematic error of a rim edge (light, bevels, sand; px): a tilt that flattens the rim's image
#: by less than this is taken as frontal. 0.5 px took tilts of 1-2.5 deg as frontal, 2.5-5.4 px
#: of centre with a close camera (bench rim sets); at 0.25 px the views at tilt < 0.3 deg kept
#: their 0.2-0.6 px.
_EDGE_SYSTEMATIC_PX = 0.25


#: Focal lengths of real phones and compacts span about 0.8-1.2 x the long side (wider for some
#: ultra-wide and tele modules): the range an assumed focal length is uncertain by.
_FOCAL_RANGE = (0.8, 1.2)


def _pose_for(C, K, others, pp_rule=True):
    """The chosen circle pose for camera matrix K (the rule of rectify_rim), or None."""
    sols, k, mis = _best_pose(C, K, others)
    if not sols:
        return None
    if len(sols) == 2 and mis is None and pp_rule:
        pp = np.array([[K[0, 2], K[1, 2]]])
        k = int(np.argmin([float(np.hypot(*apply_h(s_["H_circle_from_img"], pp)[0])) for s_ in sols]))
    return sols[k]


#: Top-view radius (px) at which the pattern's point symmetry is read; and the margins of the
#: decision (normalised correlations): the two views' evidence summed, and how far one view may
#: contradict it.
_SYM_R = 128
_SYM_MIN_VOTE = 0.05
_SYM_MAX_CONTRA = 0.02
_SYM_CLIP = 2.0   # robust sigmas at which the high-passed top view is clipped


def _symmetry_votes(rim: RimFit, cam, sols, size):
    """Which of the conic's two poses puts the plate centre where the sand pattern's centre is.

    Every single mode's nodal set on a circular plate (cos(m theta) f(r): the lines, the
    circles, a centre bolt, mounds of light powder) is unchanged by a half turn about the
    plate's centre, and in a top view that centre is the origin only for the right pose (the
    other pose maps the true centre elsewhere, by its ``alternative_center_shift``). In each
    pose's top view (read from the reduced photo, high-passed, rim excluded) the correlation of
    the view with its half turn is compared at the two candidate centres: z_k = (that view's
    correlation at candidate 0) - (at candidate 1). Returns (z0, z1, m0, m1): the votes,
    positive favouring pose 0, and each view's local margin (its own centre's correlation over
    the best of 7 points as far from it as the other candidate, in the other directions); None
    when there is no reduced image.
    """
    import cv2

    small = rim.reduced
    if small is None or len(sols) != 2:
        return None
    w, h = size
    sx, sy = w / small.shape[1], h / small.shape[0]
    R = _SYM_R
    u = (np.arange(2 * R + 1, dtype=np.float64) - R) / R
    X, Y = np.meshgrid(u, u)
    r = np.hypot(X, Y)
    win = np.clip((0.88 - r) / 0.15, 0.0, 1.0) ** 2        # inside the rim (and sand piled on it)
    grid = np.column_stack((X.ravel(), Y.ravel()))
    nc = 2 * R // 8 + 1
    uc = u[::8]
    coarse = np.column_stack([v.ravel() for v in np.meshgrid(uc, uc)])
    fine = np.broadcast_to(np.arange(2 * R + 1, dtype=np.float32)[None, :] / 8.0, X.shape).copy()
    img = small.astype(np.float32)
    centres = [apply_h(np.linalg.inv(s_["H_circle_from_img"]), [[0.0, 0.0]])[0] for s_ in sols]
    z, local = [], []
    for k, s_ in enumerate(sols):
        H = s_["H_circle_from_img"]
        q = apply_h(np.linalg.inv(H), grid)
        if has_distortion(cam):
            # The lens's displacement is smooth: exact on an 8 px grid, bilinear between.
            cq = apply_h(np.linalg.inv(H), coarse)
            dq = (distort_px(cq, cam) - cq).reshape(nc, nc, 2).astype(np.float32)
            q = q + cv2.remap(dq, fine, fine.T.copy(), cv2.INTER_LINEAR).reshape(-1, 2)
        mx = ((q[:, 0] + 0.5) / sx - 0.5).reshape(X.shape).astype(np.float32)
        my = ((q[:, 1] + 0.5) / sy - 0.5).reshape(X.shape).astype(np.float32)
        T = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        hp = T - cv2.GaussianBlur(T, (0, 0), 0.08 * R)      # the lines, not the light's gradient
        # Clipped at +-2 robust sigma: the vote counts WHERE the pattern is, not how bright its
        # brightest parts are; a glare streak or highlight across the plate (not point
        # symmetric) outweighed faint powder mounds (dev rim0025: votes 0.011 / -0.022, the
        # aim rule 94 px off; clipped -0.032 / -0.045, 0.35 px).
        hv = hp[win > 0.5]
        med = float(np.median(hv))
        sd = 1.4826 * float(np.median(np.abs(hv - med)))
        hp = np.clip(hp, med - _SYM_CLIP * sd, med + _SYM_CLIP * sd)
        a = hp * win
        a -= (a.sum() / win.sum()) * win
        e = float((a * a).sum())
        if not e > 0:
            return None
        # Correlation of a with its half turn about a point c, sum_x a(x) a(2c - x): largest at
        # the pattern's centre. Read at this view's origin and at the other pose's centre.
        p_other = apply_h(H, [centres[1 - k]])[0]           # the other pose's centre, this view
        idx = np.arange(2 * R + 1, dtype=np.float32)
        rx = np.broadcast_to((2 * R + 2 * R * p_other[0]) - idx[None, :], a.shape)
        ry = np.broadcast_to((2 * R + 2 * R * p_other[1]) - idx[:, None], a.shape)
        turned = cv2.remap(a, np.ascontiguousarray(rx, np.float32), np.ascontiguousarray(ry, np.float32),
                           cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        at_other = float((a * turned).sum()) / e
        at_own = float((a * a[::-1, ::-1]).sum()) / e
        z.append(at_own - at_other if k == 0 else at_other - at_own)
        # The vote compares two points only; a pattern's centre is a local MAXIMUM of the
        # half-turn correlation. Against 7 points as far from this view's centre as the other
        # candidate, in the other directions: how much the centre beats the best of them (< 0
        # where there is no pattern to read, only texture: fresh rim0023, d' 0.4, votes
        # 0.083 / 0.085 for the wrong pose, 61 px; its margins -0.12 / -0.16).
        d = float(np.hypot(*p_other))
        phi0 = math.atan2(p_other[1], p_other[0])
        near = []
        for j in range(1, 8):
            px_, py_ = d * math.cos(phi0 + j * math.pi / 4), d * math.sin(phi0 + j * math.pi / 4)
            rx = np.broadcast_to((2 * R + 2 * R * px_) - idx[None, :], a.shape)
            ry = np.broadcast_to((2 * R + 2 * R * py_) - idx[:, None], a.shape)
            tq = cv2.remap(a, np.ascontiguousarray(rx, np.float32), np.ascontiguousarray(ry, np.float32),
                           cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
            near.append(float((a * tq).sum()) / e)
        local.append(at_own - max(near))
    return float(z[0]), float(z[1]), float(local[0]), float(local[1])


def _symmetry_choice(z):
    """The pose index the symmetry votes (z0, z1, local margin 0, local margin 1) decide (None:
    undecided). The chosen pose's centre must also beat, in its own view, the points around it
    as far away as the other candidate (a local maximum: a pattern, not texture)."""
    if z is None:
        return None
    tot = z[0] + z[1]
    if abs(tot) < _SYM_MIN_VOTE or min(z[0] * np.sign(tot), z[1] * np.sign(tot)) < -_SYM_MAX_CONTRA:
        return None
    k = 0 if tot > 0 else 1
    return k if z[2 + k] > 0 else None


def _affine_h(ellipse_u) -> np.ndarray:
    """Undistorted px -> circle frame (radii): the affine map of the rim's ellipse onto the unit
    circle (x along the ellipse's major axis). Exact only for a fronto-parallel plate."""
    xc, yc, a, b, th = ellipse_u
    c, s_ = math.cos(math.radians(th)), math.sin(math.radians(th))
    A = np.diag([1.0 / a, 1.0 / b, 1.0]) @ np.array([[c, s_, 0], [-s_, c, 0], [0, 0, 1.0]]) \
        @ np.array([[1, 0, -xc], [0, 1, -yc], [0, 0, 1.0]])
    return A


def _chroma_views(colour):
    """Grey-like views of a BGR photo's colour alone, for plates as bright as their surroundings
    (green paint on a green mat, black steel on a dark green mat): CIELAB (a, b) projected on
    its dominant direction (from a sparse sample), then the chroma |(a, b)|, each stretched over
    its 1-99 % range so that find_rim's grey-level thresholds apply."""
    import cv2

    img = np.asarray(colour)
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    lab = cv2.cvtColor(img, cv2.COLOR_BGR2LAB)
    ab = lab[..., 1:].astype(np.float32) - 128.0
    sub = ab[::17, ::17].reshape(-1, 2)
    direction = np.linalg.eigh(np.cov(sub.T))[1][:, -1]
    for ch in (ab @ direction.astype(np.float32), np.hypot(ab[..., 0], ab[..., 1])):
        lo, hi = np.percentile(ch[::7, ::7], [1.0, 99.0])
        if hi - lo < 2.0:          # no colour to speak of (a grey plate on a grey bench)
            continue
        yield np.clip((ch - lo) * (255.0 / (hi - lo)), 0, 255).astype(np.uint8)


def find_rim_colour(colour, *, seed: int = 0, grey_fit: RimFit | None = None) -> RimFit:
    """find_rim on the colour-only views of a BGR photo (``_chroma_views``): the first credible
    rim, with ``details["rim_search"] = "colour"``, else a falsy RimFit (``grey_fit``'s reason
    when given). ``grey_fit``: the failed grey search; its reduced grey copy is kept for the
    pose's symmetry vote (the sand pattern reads in grey)."""
    img = np.asarray(colour)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"colour must be a BGR image (H, W, 3), got shape {img.shape}")
    for view in _chroma_views(img):
        fit = find_rim(view, seed=seed)
        if fit:
            fit.details["rim_search"] = "colour"
            if grey_fit is not None and grey_fit.reduced is not None:
                fit.reduced, fit.reduced_scale = grey_fit.reduced, grey_fit.reduced_scale
            return fit
    if grey_fit is not None:
        return grey_fit
    return RimFit(False, "not circular: no circular plate rim found in colour")


def rectify_rim(grey, camera: Camera | None = None, radius_mm: float | None = None, hint=None, *,
                rim: RimFit | None = None, seed: int = 0, focal_px: float | None = None,
                model: str = "auto", colour=None) -> Rectification:
    """Rectify the plate plane from its rim alone.

    ``radius_mm``: the plate radius; without it the plate frame is in plate radii
    (``units == "radius"``). ``camera``: undistorts the rim and gives the true K; without one a
    pinhole is assumed (``details["camera_assumed"]``, ``details["focal_px"]``). ``focal_px``:
    the focal length in px of THIS photo when known without a calibration (e.g. from EXIF:
    ``focal_px_from_exif``); ignored when ``camera`` is given. ``model``: "auto" (perspective
    pose from the conic, the affine map when the conic gives none), "pinhole" or "affine"
    (ellipse -> circle; exact only for a frontal view). ``rim``: a RimFit already found. Falsy
    with a reason when no circular rim is found.

    ``details["centre_uncertainty_mm"]`` (plate radii without ``radius_mm``): how far the plate
    centre may be off, from the rim fit and, without a camera, from the focal length's range
    (0.8-1.2 x the long side when assumed, +-5 % when given or estimated), given the pose
    choice; ``pose_ambiguous`` / ``alternative_center_shift`` say whether the other solution of
    the conic is also possible. ``colour``: the photo in BGR, or a zero-argument callable that
    returns it (or None), looked at only when the grey search finds no rim
    (``find_rim_colour``; ``details["rim_search"] == "colour"``).
    """
    if model not in ("auto", "pinhole", "affine"):
        raise ValueError(f"model must be 'auto', 'pinhole' or 'affine', got {model!r}")
    if focal_px is not None and not (np.isfinite(focal_px) and focal_px > 0):
        raise ValueError(f"focal_px must be a positive number of px, got {focal_px!r}")
    g = as_grey8(grey, "grey")
    h, w = g.shape
    cam = camera_for(camera, (w, h))
    if rim is None:
        rim = find_rim(g, hint=hint, seed=seed)
        if not rim and colour is not None:
            # Grey found no rim: the plate may differ from its surroundings in colour only.
            img = colour() if callable(colour) else colour
            if img is not None:
                if np.asarray(img).shape[:2] != g.shape:
                    raise ValueError(f"colour is {np.asarray(img).shape[:2]}, the grey photo {g.shape}")
                rim = find_rim_colour(img, seed=seed, grey_fit=rim)
    if not rim:
        return failed("rim", rim.reason, **rim.details)
    pts_u = undistort_px(rim.points_px[rim.inliers], cam)
    C = fit_conic(pts_u)
    if C is None:
        return failed("rim", "the rim ellipse gives no plane orientation (degenerate conic)", **rim.details)
    details = dict(rim.details)
    # Only crisp, full-resolution concentric edges (a ring's outer edge) arbitrate the pose; a
    # ragged sand circle from the reduced image would decide it by its noise.
    others = [undistort_px(_ellipse_points(ce, 180)[0], cam)
              for ce, kind, res in rim.concentric if kind == "ring-outer" and res is not None and res < 1.0]
    focal_rel = None             # relative range of the focal length (None: calibrated camera)
    if cam is not None:
        K = cam.K
    else:
        K = assumed_camera((w, h)).K
        f_est = None
        if focal_px is not None:
            f_est, src, focal_rel = float(focal_px), "given", (0.95, 1.05)
        elif others:
            f_est, rise = _estimate_focal(C, K, others, (w, h))
            details["focal_constraint"] = rise
            src, focal_rel = "clamp ring", (0.95, 1.05)
        if f_est is not None:
            K = assumed_camera((w, h), f_est).K
        else:
            src, focal_rel = "assumed max(w, h)", _FOCAL_RANGE
        details["focal_px"] = float(K[0, 0])
        details["focal_source"] = src
    scale = float(radius_mm) if radius_mm else 1.0
    sols, k, mis = ([], 0, None) if model == "affine" else _best_pose(C, K, others)
    if not sols:
        if model == "pinhole":
            return failed("rim", "the rim ellipse gives no plane orientation (degenerate conic)", **rim.details)
        return _finish_affine(C, pts_u, cam, rim, radius_mm, scale, details, K)
    if len(sols) == 2:
        if mis is not None:
            details["pose_choice"] = "concentric circles"
            details["pose_misfit"] = [float(m) for m in mis]
            ambiguous = not (min(mis) < 0.5 * max(mis))
        else:
            z = _symmetry_votes(rim, cam, sols, (w, h))
            k_sym = _symmetry_choice(z)
            if z is not None:
                details["pose_symmetry"] = [round(v, 4) for v in z]
            if k_sym is not None:
                k = k_sym
                details["pose_choice"] = "point symmetry of the pattern"
                ambiguous = False
            else:
                pp = np.array([[K[0, 2], K[1, 2]]])
                hits = [float(np.hypot(*apply_h(s["H_circle_from_img"], pp)[0])) for s in sols]
                k = int(np.argmin(hits))
                details["pose_choice"] = "optical axis nearest the plate centre"
                ambiguous = True
        other, sol = sols[1 - k], sols[k]
        # How different the rejected solution is: where it puts the plate centre, in this frame.
        c_alt = apply_h(np.linalg.inv(other["H_circle_from_img"]), [[0.0, 0.0]])
        shift = float(np.hypot(*apply_h(sol["H_circle_from_img"], c_alt)[0]))
        details["alternative_center_shift"] = shift * (radius_mm or 1.0)
        # Ambiguous only if the alternative matters (> 1 mm, or 1/150 radius without a scale).
        details["pose_ambiguous"] = bool(ambiguous and shift * (radius_mm or 150.0) > 1.0)
        details["alternative_tilt_deg"] = other["tilt_deg"]
    else:
        sol = sols[0]
    H_circle = sol["H_circle_from_img"]
    if others:
        # The plane's orientation from both edges (mean of the two normals: the ring's outer edge
        # is crisper, the rim is the plate's own), and the plate's centre too: the two edges are
        # concentric circles, so their centres under that plane are two estimates of one point,
        # with errors of their own (sand piled on the skin's edge, a bevel or shadow on the
        # ring's), and their mean is the better one on average (session 5, the rectify-only rim
        # photos of dev, dev2, quick, held and the quick grid with a crisp ring: 15 nearer, 3
        # farther; dev2 rim0034 2.6 -> 1.4 px, held rim0015 1.7 -> 0.9 px). The radius is the rim's.
        C_out = fit_conic(others[0])
        outs = [] if C_out is None else circle_poses(C_out, K)
        if outs:
            n_out = max(outs, key=lambda o: float(o["normal"] @ sol["normal"]))["normal"]
            nrm = sol["normal"] + n_out
            H_circle = _h_with_normal(nrm / np.linalg.norm(nrm), K, pts_u)
            details["tilt_from_ring_outer_deg"] = math.degrees(math.acos(min(1.0, n_out[2])))
            H_out = _h_with_normal(nrm / np.linalg.norm(nrm), K, others[0])
            c_o = apply_h(H_circle, apply_h(np.linalg.inv(H_out), [[0.0, 0.0]]))[0]   # rim radii
            details["ring_outer_centre_offset"] = float(np.hypot(*c_o))
            H_circle = np.array([[1, 0, -0.5 * c_o[0]], [0, 1, -0.5 * c_o[1]], [0, 0, 1.0]]) @ H_circle
    # Near-frontal views: a tilt theta flattens the rim's image by ~theta^2 / 2, so tilts below
    # sqrt(2 * _EDGE_SYSTEMATIC_PX / b) are within the edge's systematic error and
    # a noisy tilt would move the centre by ~R (R / D) theta. Such a view is taken as frontal.
    b_px = float(rim.ellipse[3])
    tilt_noise = math.degrees(math.sqrt(2 * _EDGE_SYSTEMATIC_PX / max(b_px, 1.0)))
    details["tilt_noise_deg"] = tilt_noise
    # The centre's sensitivity to that noise: how far a frontal plane would put it, scaled to
    # the noise (all of it for a view taken as frontal).
    H_front = _h_with_normal(np.array([0.0, 0.0, 1.0]), K, pts_u)
    c_front = apply_h(np.linalg.inv(H_front), [[0.0, 0.0]])
    n_in = int(np.sum(rim.inliers)) if rim.inliers is not None else 1
    sig = 0.2 + (rim.residual_px or 0.0) / math.sqrt(max(n_in, 1))     # px: 0.2 px systematic
    th = math.radians(sol["tilt_deg"])
    dth = min(math.sqrt(2 * sig / max(b_px, 1.0)), sig / max(b_px * math.sin(th), 1e-9))
    tilt_term = scale * float(np.hypot(*apply_h(H_circle, c_front)[0])) * (
        1.0 if sol["tilt_deg"] < tilt_noise else min(1.0, dth / max(th, 1e-9)))
    if sol["tilt_deg"] < tilt_noise:
        H_circle = H_front
        sol = {**sol, "tilt_deg": 0.0}
        details["frontal"] = True
        details["pose_ambiguous"] = False
    H = np.diag([scale, scale, 1.0]) @ H_circle
    details.update(tilt_deg=sol["tilt_deg"], camera_assumed=cam is None, rim_coverage=rim.coverage,
                   rim_residual_px=rim.residual_px, model="pinhole")
    # How far the centre moves over the focal length's range (same pose rule), in plate units.
    focal_term = 0.0
    if focal_rel is not None and not details.get("frontal"):
        # Given the pose choice: under each focal length the solution nearest the chosen one (the
        # aim rule here took the OTHER solution of near-frontal views whose pattern had chosen,
        # 7-9 mm of "focal" term that was the pose ambiguity, reported apart).
        c_sel = apply_h(np.linalg.inv(H), [[0.0, 0.0]])[0]
        for fr in focal_rel:
            Kf = K.copy()
            Kf[0, 0] *= fr
            Kf[1, 1] *= fr
            sols_f, k_f, mis_f = _best_pose(C, Kf, others)
            if sols_f:
                cfs = [apply_h(np.linalg.inv(s_["H_circle_from_img"]), [[0.0, 0.0]])[0] for s_ in sols_f]
                cf = cfs[k_f] if mis_f is not None else min(cfs, key=lambda c_: float(np.hypot(*(c_ - c_sel))))
                focal_term = max(focal_term, float(np.hypot(*apply_h(H, [cf])[0])))
        details["centre_uncertainty_focal"] = focal_term
    details["centre_uncertainty_tilt"] = tilt_term
    # Edge errors along whole arcs (sand heaped on the rim, a shadow, a bevel) move the centre
    # far more than independent noise would: the spread over sector-wise refits says how much.
    # Edge errors that follow the rim over whole arcs (sand heaped on part of it, a one-sided
    # shadow, the plate's edge face) are absorbed by the ellipse, not seen in its residual:
    # taken as low harmonics as large as the residual, grown as the traced share shrinks.
    sens = _low_harmonic_sensitivity(pts_u, K, H, None if details.get("frontal") else sol["normal"])
    inl_frac = float(np.mean(rim.inliers)) if rim.inliers is not None and len(rim.inliers) else 1.0
    arc_term = sens * (rim.residual_px or 0.0) / max(inl_frac, 0.25)
    details["centre_uncertainty_arcs"] = arc_term
    focal_term = math.hypot(focal_term, tilt_term, arc_term)
    rect = _rim_rectification(H, cam, rim, radius_mm, details)
    _uncertainty(rect, rim, scale, focal_term)
    return rect


def _low_harmonic_sensitivity(pts_u, K, H, normal):
    """How far the plate centre moves (plate units of H: undistorted px -> plate) per px of a
    rim edge error that follows the rim's first two harmonics (an edge pushed out on one side, or
    on two opposite sides: sand heaped on part of the rim, a one-sided shadow or light, a
    bevel): the four perturbations cos/sin(phi), cos/sin(2 phi) of 1 px along the radius, each
    refitted with its pose (the conic's solution nearest ``normal``; frontal when None), their
    centre shifts added in quadrature. The ellipse fit absorbs such errors whole, so the
    residual does not show them; the pose amplifies them with the tilt. 0.0 when it cannot be
    computed."""
    C = fit_conic(pts_u)
    e = None if C is None else ellipse_from_conic(C)
    if e is None:
        return 0.0
    d = pts_u - np.array(e[:2])
    r = np.hypot(d[:, 0], d[:, 1])
    if np.any(r < 1e-9):
        return 0.0
    unit = d / r[:, None]
    phi = np.arctan2(d[:, 1], d[:, 0])

    def centre(q):
        if normal is None:
            Hk = _h_with_normal(np.array([0.0, 0.0, 1.0]), K, q)
        else:
            Ck = fit_conic(q)
            poses = [] if Ck is None else circle_poses(Ck, K)
            if not poses:
                return None
            Hk = max(poses, key=lambda o: float(o["normal"] @ normal))["H_circle_from_img"]
        return apply_h(H, apply_h(np.linalg.inv(Hk), [[0.0, 0.0]]))[0]

    c0 = centre(pts_u)
    if c0 is None:
        return 0.0
    total = 0.0
    for k in (1, 2):
        for f in (np.cos, np.sin):
            ck = centre(pts_u + unit * f(k * phi)[:, None])
            if ck is None:
                return 0.0
            total += float(np.sum((ck - c0) ** 2))
    return math.sqrt(total)


def _rim_rectification(H, cam, rim, radius_mm, details):
    """The finished rim Rectification for H (undistorted px -> plate), with its residual in mm."""
    rect = finish(Rectification(ok=True, method="rim", H_plate_from_img=H / H[2, 2], camera=cam,
                                residual_px=rim.residual_px, rim_ellipse_px=rim.ellipse,
                                radius_mm=float(radius_mm) if radius_mm else None,
                                units="mm" if radius_mm else "radius", details=details))
    if rect.plate_radius_px and rim.residual_px is not None and radius_mm:
        rect.residual_mm = float(rim.residual_px * radius_mm / rect.plate_radius_px)
    return rect


def _uncertainty(rect, rim, scale, focal_term):
    """details["centre_uncertainty_mm"] (plate units): the rim fit's centre error (its residual
    over sqrt(inliers) plus a 0.3 px systematic edge bias, from light, bevels and sand) and
    the focal term, added in quadrature."""
    n = int(np.sum(rim.inliers)) if rim.inliers is not None else 1
    per_px = scale / rect.plate_radius_px if rect.plate_radius_px else 0.0
    fit = (0.3 + (rim.residual_px or 0.0) / math.sqrt(max(n, 1))) * per_px
    rect.details["centre_uncertainty_mm"] = float(math.hypot(fit, focal_term))


def _finish_affine(C, pts_u, cam, rim, radius_mm, scale, details, K):
    """The affine rectification: the rim's ellipse (undistorted px) -> the plate's circle."""
    e_u = ellipse_from_conic(C)
    if e_u is None:
        return failed("rim", "the rim is no ellipse (degenerate conic)", **rim.details)
    H = np.diag([scale, scale, 1.0]) @ _affine_h(e_u)
    # The perspective shift of the centre it ignores, estimated with the (assumed) pinhole.
    sol = _pose_for(C, K, [])
    shift = 0.0
    if sol is not None:
        cf = apply_h(np.linalg.inv(sol["H_circle_from_img"]), [[0.0, 0.0]])
        shift = float(np.hypot(*apply_h(H, cf)[0]))
    details.update(model="affine", tilt_deg=math.degrees(math.acos(min(1.0, e_u[3] / e_u[2]))),
                   camera_assumed=cam is None, rim_coverage=rim.coverage, rim_residual_px=rim.residual_px,
                   affine_perspective_shift=shift, pose_ambiguous=False)
    rect = _rim_rectification(H, cam, rim, radius_mm, details)
    _uncertainty(rect, rim, scale, 1.25 * shift)
    return rect
