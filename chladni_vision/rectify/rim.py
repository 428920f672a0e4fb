"""Rim path: find the plate's rim (an ellipse in the photo) and rectify it to a circle.

find_rim: on a reduced, median-filtered image (sand grains vanish, the rim stays) Canny edges
are traced into contours; every long contour that is an elliptic arc proposes an ellipse, which
then gathers all edge points near it whose gradient is normal to it (a few grow-and-refit
rounds). Candidates are scored by the fraction of their perimeter the edges cover and by
polarity consistency; a candidate must also be a STEP between two regions (plate vs
surroundings), not a ridge (a sand line has the same darkness on both sides). The rim is the
largest credible candidate; if a concentric inner candidate bounds a uniform band that differs
from what it encloses, that band is a clamp ring and the inner edge is the rim (a membrane's
vibrating edge). The chosen ellipse is refined at full resolution along its normals and fitted
robustly (RANSAC with an explicit seed, then trimmed least squares).

rectify_rim: the rim's conic and the camera give the plane's orientation (conic.circle_poses);
of its two solutions, the one that also makes the other concentric circles found (ring edges,
bolt, sand circles) concentric circles is taken; without such evidence, the one whose optical
axis meets the plate nearest its centre (the photographer aimed at the plate), reported as
ambiguous in ``details``. Without a camera file a pinhole with f = max(w, h) and the principal
point at the image centre is assumed (docs/rectification.md gives the error this implies).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..formats import Camera
from ._core import Rectification, as_grey8, camera_for, failed, finish, undistort_px
from .conic import circle_poses, conic_from_ellipse, ellipse_distance, ellipse_from_conic, fit_conic

_MAX_SIDE = 800          # px: long side of the reduced image for the search
_N_BINS = 90             # angular bins for the coverage of a candidate
_MIN_COVERAGE = 0.55     # fraction of the visible perimeter with edge support, to be credible
_MIN_AXIS_RATIO = 0.4    # b / a: tilts up to ~65 deg


@dataclass
class RimFit:
    """The plate rim in the photo. Falsy on failure (``reason``).

    ellipse: (xc, yc, a, b, theta_deg) in input photo px (a >= b semi-axes);
    points_px (N, 2) the full-resolution edge points it was fitted to, inliers (N,) bool;
    residual_px: RMS distance of the inliers to the ellipse; coverage: fraction of the visible
    perimeter with edge support; polarity: +1 when the plate is darker than its surroundings;
    concentric: other credible ellipses sharing its centre (ring edges, bolt, sand circles),
    each (ellipse, kind) with kind "ring-outer", "inner" or "outer".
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

    def __bool__(self) -> bool:
        return bool(self.ok)


# ----------------------------------------------------------------- helpers on ellipses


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
    return np.c_[x, y], np.c_[nx / L, ny / L], t


def _param_angle(e, pts):
    xc, yc, a, b, th = e
    c, s = math.cos(math.radians(th)), math.sin(math.radians(th))
    d = np.asarray(pts, float) - (xc, yc)
    u = (d[:, 0] * c + d[:, 1] * s) / a
    v = (-d[:, 0] * s + d[:, 1] * c) / b
    return np.arctan2(v, u) % (2 * np.pi)


def _sample(img32, pts):
    import cv2

    p = np.asarray(pts, np.float32).reshape(1, -1, 2)
    return cv2.remap(img32, p[..., 0], p[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT).ravel()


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


# ----------------------------------------------------------------- search on the reduced image


class _Edges:
    """Edge points of the reduced image with their unit gradients."""

    def __init__(self, sm):
        import cv2

        f = sm.astype(np.float32)
        gx = cv2.Sobel(f, cv2.CV_32F, 1, 0, ksize=3) / 8.0
        gy = cv2.Sobel(f, cv2.CV_32F, 0, 1, ksize=3) / 8.0
        mag = np.hypot(gx, gy)
        hi = float(max(6.0, np.percentile(mag, 90)))
        edges = cv2.Canny(sm, 0.4 * hi * 8, hi * 8, L2gradient=True)
        ys, xs = np.nonzero(edges)
        self.edges = edges
        self.pts = np.c_[xs, ys].astype(np.float64)
        g = np.c_[gx[ys, xs], gy[ys, xs]].astype(np.float64)
        self.gmag = np.hypot(g[:, 0], g[:, 1])
        self.gdir = g / np.maximum(self.gmag, 1e-9)[:, None]
        self.img = f
        self.shape = sm.shape


def _support(E: _Edges, e, tol: float):
    """Edge points within tol px of ellipse e whose gradient is normal to it; and their signed polarity."""
    xc, yc, a, b, _ = e
    near = np.abs(E.pts[:, 0] - xc) < a + tol + 1
    near &= np.abs(E.pts[:, 1] - yc) < a + tol + 1
    idx = np.flatnonzero(near)
    if len(idx) == 0:
        return idx, np.zeros(0)
    p = E.pts[idx]
    d = ellipse_distance(e, p)
    C = conic_from_ellipse(e)
    ph = np.c_[p, np.ones(len(p))]
    nrm = 2 * (ph @ C)[:, :2]
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1), 1e-12)[:, None]
    cosang = np.sum(nrm * E.gdir[idx], axis=1)
    ok = (np.abs(d) <= tol) & (np.abs(cosang) > 0.85)
    return idx[ok], np.sign(cosang[ok])


def _coverage(e, pts, shape):
    """Fraction of the ellipse's in-image perimeter bins that hold at least one support point."""
    h, w = shape
    ring, _, t = _ellipse_points(e, _N_BINS * 4)
    inside = (ring[:, 0] >= 1) & (ring[:, 0] <= w - 2) & (ring[:, 1] >= 1) & (ring[:, 1] <= h - 2)
    vis = np.zeros(_N_BINS, bool)
    np.logical_or.at(vis, (t / (2 * np.pi) * _N_BINS).astype(int) % _N_BINS, inside)
    if not vis.any():
        return 0.0, 0.0
    hit = np.zeros(_N_BINS, bool)
    if len(pts):
        hit[(_param_angle(e, pts) / (2 * np.pi) * _N_BINS).astype(int) % _N_BINS] = True
    return float((hit & vis).sum() / vis.sum()), float(vis.mean())


def _grow(E: _Edges, e, rounds=4):
    """Gather support around e and refit, with a shrinking tolerance."""
    for tol in np.linspace(4.0, 1.5, rounds):
        idx, _ = _support(E, e, tol)
        if len(idx) < 12:
            return None
        e2 = _cv_ellipse(E.pts[idx])
        if e2 is None:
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


def _arcs(E: _Edges, min_len: int):
    """Edge curves split at their junctions (sand lines crossing the rim, a sheet's corner on it)."""
    import cv2

    b = (E.edges > 0).astype(np.uint8)
    nb = cv2.filter2D(b, -1, np.ones((3, 3), np.float32), borderType=cv2.BORDER_CONSTANT)
    junction = (b > 0) & (nb >= 4)                      # the pixel and >= 3 neighbours
    junction = cv2.dilate(junction.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    b[junction] = 0
    n, lab, stats, _ = cv2.connectedComponentsWithStats(b, connectivity=8)
    keep = np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] >= min_len) + 1
    if len(keep) == 0:
        return []
    ys, xs = np.nonzero(np.isin(lab, keep))
    ll = lab[ys, xs]
    order = np.argsort(ll, kind="stable")
    xs, ys, ll = xs[order], ys[order], ll[order]
    cuts = np.flatnonzero(np.diff(ll)) + 1
    arcs = [np.c_[x, y].astype(np.float64) for x, y in zip(np.split(xs, cuts), np.split(ys, cuts))]
    return sorted(arcs, key=len, reverse=True)


def _candidates(E: _Edges, max_arcs=24, max_hyp=16):
    """Ellipse hypotheses from single long edge arcs and from pairs of them."""
    h, w = E.shape
    min_len = max(20, int(0.02 * min(h, w)))
    arcs = _arcs(E, min_len)[:max_arcs]
    hyps = []

    def consider(pts, parts):
        e = _cv_ellipse(pts)
        if e is None or not _credible_shape(e, (h, w)):
            return
        for q in parts:
            if np.percentile(np.abs(ellipse_distance(e, q)), 90) > 2.0:
                return
        hyps.append((len(pts), e))

    for a in arcs:
        consider(a, [a])
    for i in range(len(arcs)):
        for j in range(i + 1, len(arcs)):
            consider(np.vstack([arcs[i], arcs[j]]), [arcs[i], arcs[j]])
    # Duplicates (the same rim from many pairs) are grown once.
    out = []
    for _, e in sorted(hyps, key=lambda t: -t[0]):   # best supported first
        if not any(_same(e, q, 0.05) for q in out):
            out.append(e)
    return out[:max_hyp]


def _credible_shape(e, shape):
    h, w = shape
    xc, yc, a, b, _ = e
    return (b >= 0.06 * min(h, w) and a <= 1.5 * max(h, w) and b / a >= _MIN_AXIS_RATIO
            and -0.5 * w < xc < 1.5 * w and -0.5 * h < yc < 1.5 * h)


def _same(e1, e2, frac=0.03):
    s = max(e1[2], e2[2])
    return (math.hypot(e1[0] - e2[0], e1[1] - e2[1]) < frac * s and abs(e1[2] - e2[2]) < frac * s
            and abs(e1[3] - e2[3]) < frac * s)


def _band_is_ring(img32, outer, inner):
    """A clamp ring: the band between two concentric edges is uniform and unlike what the inner encloses."""
    k = inner[2] / outer[2]
    mid = (outer[0], outer[1], 0.5 * (outer[2] + inner[2]), 0.5 * (outer[3] + inner[3]), outer[4])
    band = _sample(img32, _ellipse_points(mid, 360)[0])
    inside = (inner[0], inner[1], inner[2] * (1 - 0.5 * (1 - k)), inner[3] * (1 - 0.5 * (1 - k)), inner[4])
    ins = _sample(img32, _ellipse_points(inside, 360)[0])
    q1, q3 = np.percentile(band, [25, 75])
    diff = abs(np.median(band) - np.median(ins))
    return bool(diff > 15 and q3 - q1 < 0.4 * diff)


def _inner_ring_edge(E: _Edges, outer, outer_near: float):
    """(ellipse, polarity) of a clamp ring's inner edge inside ``outer``, or None.

    Scans concentric copies of the outer ellipse scaled by 0.70..0.985 for the strongest
    consistent step; accepted when it is strong and the band it bounds passes _band_is_ring.
    """
    ks = np.arange(0.70, 0.985, 0.0025)
    pts, nrm, _ = _ellipse_points(outer, 240)
    c = np.array(outer[:2])
    resp = np.empty(len(ks))
    for i, k in enumerate(ks):
        p = c + k * (pts - c)
        d = _sample(E.img, p + 1.5 * nrm) - _sample(E.img, p - 1.5 * nrm)
        resp[i] = np.median(d)
    i = int(np.argmax(np.abs(resp)))
    if abs(resp[i]) < max(4.0, 0.25 * outer_near):
        return None
    k = float(ks[i])
    inner = (outer[0], outer[1], outer[2] * k, outer[3] * k, outer[4])
    if not _band_is_ring(E.img, outer, inner):
        return None
    return inner, int(np.sign(resp[i]))


def find_rim(grey, *, hint=None, seed: int = 0, max_side: int = _MAX_SIDE) -> RimFit:
    """Find the plate rim as an ellipse in a grey (or BGR) photo.

    ``hint``: an approximate rim ellipse (xc, yc, a, b, theta_deg) in photo px to refine instead
    of searching. ``seed``: the RANSAC generator's seed. Returns a falsy RimFit with a reason
    ("not circular: ...") when no credible circular rim is found.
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
    concentric = []
    if hint is not None:
        e0 = _scale_ellipse(tuple(float(v) for v in hint), 1.0 / sx)
        best = _grow(E, e0) or e0
        idx, sg = _support(E, best, 2.0)
        cov, _ = _coverage(best, E.pts[idx], E.shape)
        pol = int(np.sign(np.sum(sg))) if len(sg) else 0
    else:
        scored = []
        for e in _candidates(E):
            e = _grow(E, e)
            if e is None or not _credible_shape(e, E.shape) or any(_same(e, q[0]) for q in scored):
                continue
            idx, sg = _support(E, e, 1.5)
            cov, vis = _coverage(e, E.pts[idx], E.shape)
            pol = float(abs(np.mean(sg))) if len(sg) else 0.0
            far, near = _step_contrast(E.img, e)
            step_ok = abs(far) >= max(6.0, 0.3 * near)
            scored.append((e, cov, vis, pol, far, near, step_ok, int(np.sign(np.sum(sg))) if len(sg) else 0))
        details["candidates"] = len(scored)
        credible = [c for c in scored if c[1] >= _MIN_COVERAGE and c[2] >= 0.6 and c[3] >= 0.5 and c[6]]
        if not credible:
            top = max(scored, key=lambda c: c[1], default=None)
            why = ("no elliptic edge was found" if top is None else
                   f"the best elliptic edge covers {100 * top[1]:.0f} % of its perimeter"
                   + ("" if top[6] else " and is a line, not the border of a region"))
            return RimFit(False, f"not circular: no circular plate rim found ({why})", details=details)
        best_score = max(c[1] * (0.5 + 0.5 * c[3]) for c in credible)
        strong = [c for c in credible if c[1] * (0.5 + 0.5 * c[3]) >= 0.75 * best_score]
        chosen = max(strong, key=lambda c: c[0][2] * c[0][3])
        best, cov, pol = chosen[0], chosen[1], chosen[7]
        # Concentric evidence, and the clamp-ring rule (membranes: the rim is the ring's inner edge).
        for c in credible:
            e = c[0]
            # Concentric and of the same shape (a coplanar concentric circle seen from the same
            # camera has nearly the same axis ratio), with a step edge of its own.
            if (e is best or math.hypot(e[0] - best[0], e[1] - best[1]) > 0.03 * best[2]
                    or abs(e[3] / e[2] - best[3] / best[2]) > 0.04):
                continue
            concentric.append(c)
        inner = [c for c in concentric if 0.7 <= c[0][2] / best[2] <= 0.97]
        for c in sorted(inner, key=lambda c: -c[0][2]):
            if _band_is_ring(E.img, best, c[0]):
                details["ring_outer_px"] = _scale_ellipse(best, sx)
                concentric = [q for q in concentric if q is not c] + [chosen]
                best, cov, pol = c[0], c[1], c[7]
                break
        else:
            # The ring's inner edge is often broken (sand piles up at a clamped rim, lines cross
            # it): look for it directly, as the strongest step on the concentric scaled copies.
            ring = _inner_ring_edge(E, best, chosen[5])
            if ring is not None:
                details["ring_outer_px"] = _scale_ellipse(best, sx)
                concentric = concentric + [chosen]
                best, pol = ring
    # ---- refine at full resolution along the normals
    e_full = _scale_ellipse(best, sx)
    pts, inl, resid = _refine_full(g, e_full, pol, sx, seed)
    if pts is None:
        return RimFit(False, "not circular: the rim's edge could not be followed at full resolution",
                      details=details)
    e_fit = ellipse_from_conic(fit_conic(pts[inl]))
    if e_fit is None:
        return RimFit(False, "not circular: the rim's edge points do not form an ellipse", details=details)
    details["inlier_fraction"] = float(inl.mean())
    conc = []
    for c in concentric:
        ce = _scale_ellipse(c[0], sx)
        kind = "ring-outer" if c[0][2] > best[2] else "inner"
        conc.append((ce, kind))
    return RimFit(True, None, e_fit, pts, inl, resid, float(cov), int(pol), conc, details)


def _refine_full(g, e, polarity, sx, seed, n=720):
    """Edge points along the normals of e at full resolution and a robust ellipse fit.

    Returns (points (N, 2), inliers (N,) bool, residual_px) or (None, None, None).
    """
    import cv2

    f = g.astype(np.float32)
    sigma = max(0.8, 0.5 * sx)
    f = cv2.GaussianBlur(f, (0, 0), sigma)
    h, w = g.shape
    pts, nrm, _ = _ellipse_points(e, n)
    half = 2.0 * sx + 4.0
    step = 0.5
    offs = np.arange(-half, half + step, step)
    P = pts[:, None, :] + offs[None, :, None] * nrm[:, None, :]
    inside = np.all((P[..., 0] >= 0) & (P[..., 0] <= w - 1) & (P[..., 1] >= 0) & (P[..., 1] <= h - 1), axis=1)
    prof = _sample(f, P.reshape(-1, 2)).reshape(P.shape[:2])
    grad = np.gradient(prof, step, axis=1)
    sgn = polarity if polarity != 0 else 1
    # polarity +1: outside brighter than inside, gradient along the outward normal > 0
    gs = grad * sgn if polarity != 0 else np.abs(grad)
    j = np.clip(np.argmax(gs, axis=1), 1, len(offs) - 2)
    r = np.arange(n)
    g0, g1, g2 = gs[r, j - 1], gs[r, j], gs[r, j + 1]
    den = g0 - 2 * g1 + g2
    with np.errstate(divide="ignore", invalid="ignore"):
        sub = np.where(den < 0, 0.5 * (g0 - g2) / den, 0.0)
    off = offs[j] + np.clip(sub, -0.5, 0.5) * step
    strong = g1 > 0.3 * np.median(g1[inside]) if inside.any() else np.zeros(n, bool)
    valid = inside & strong & (np.abs(off) < half - step)
    q = pts + off[:, None] * nrm
    q = q[valid]
    if len(q) < 20:
        return None, None, None
    # RANSAC (explicit seed) on 5-point conics for the inlier set, then trimmed least squares.
    rng = np.random.default_rng(seed)
    tol = max(1.0, 0.4 * sx)
    best_inl, best_n = None, -1
    for _ in range(150):
        sample = q[rng.choice(len(q), 6, replace=False)]
        C = fit_conic(sample)
        e2 = None if C is None else ellipse_from_conic(C)
        if e2 is None or e2[3] / e2[2] < _MIN_AXIS_RATIO * 0.8:
            continue
        inl = np.abs(ellipse_distance(e2, q)) < tol
        if inl.sum() > best_n:
            best_inl, best_n = inl, int(inl.sum())
    if best_inl is None or best_n < 20:
        return None, None, None
    inl = best_inl
    for _ in range(3):
        C = fit_conic(q[inl])
        e2 = None if C is None else ellipse_from_conic(C)
        if e2 is None:
            return None, None, None
        d = ellipse_distance(e2, q)
        mad = 1.4826 * np.median(np.abs(d[inl]))
        inl = np.abs(d) < max(3.0 * mad, 0.5)
        if inl.sum() < 20:
            return None, None, None
    resid = float(np.sqrt(np.mean(ellipse_distance(e2, q[inl]) ** 2)))
    return q, inl, resid


# ----------------------------------------------------------------- rectification


def assumed_camera(size) -> Camera:
    """The pinhole assumed without a camera file: f = max(w, h) px, principal point at the centre."""
    w, h = size
    f = float(max(w, h))
    K = np.array([[f, 0, (w - 1) / 2.0], [0, f, (h - 1) / 2.0], [0, 0, 1.0]])
    return Camera((int(w), int(h)), K, np.zeros(5), None, {"assumed": True})


def _concentric_misfit(H, conics_pts) -> float:
    """How far the other circles are from concentric circles after H (in plate radii)."""
    from ._core import apply_h

    worst = 0.0
    for pts in conics_pts:
        q = apply_h(H, pts)
        c = q.mean(axis=0)
        r = np.hypot(*(q - c).T)
        worst += float(np.hypot(*c)) + float(np.std(r))
    return worst


def rectify_rim(grey, camera: Camera | None = None, radius_mm: float | None = None, hint=None, *,
                rim: RimFit | None = None, seed: int = 0) -> Rectification:
    """Rectify the plate plane from its rim alone.

    ``radius_mm``: the plate radius; without it the plate frame is in plate radii
    (``units == "radius"``). ``camera``: undistorts the rim and gives the true K; without one a
    pinhole with f = max(w, h) is assumed (``details["camera_assumed"]``). ``rim``: a RimFit
    already found. Falsy with a reason when no circular rim is found.
    """
    g = as_grey8(grey, "grey")
    h, w = g.shape
    cam = camera_for(camera, (w, h))
    if rim is None:
        rim = find_rim(g, hint=hint, seed=seed)
    if not rim:
        return failed("rim", rim.reason, **rim.details)
    K = cam.K if cam is not None else assumed_camera((w, h)).K
    pts_u = undistort_px(rim.points_px[rim.inliers], cam)
    C = fit_conic(pts_u)
    sols = [] if C is None else circle_poses(C, K)
    if not sols:
        return failed("rim", "the rim ellipse gives no plane orientation (degenerate conic)", **rim.details)
    details = dict(rim.details)
    others = []
    for ce, kind in rim.concentric:
        others.append(undistort_px(_ellipse_points(ce, 180)[0], cam))
    if len(sols) == 2:
        if others:
            mis = [_concentric_misfit(s["H_circle_from_img"], others) for s in sols]
            k = int(np.argmin(mis))
            details["pose_choice"] = "concentric circles"
            details["pose_misfit"] = [float(m) for m in mis]
            ambiguous = not (min(mis) < 0.5 * max(mis))
        else:
            pp = np.array([[K[0, 2], K[1, 2]]])
            from ._core import apply_h

            hits = [float(np.hypot(*apply_h(s["H_circle_from_img"], pp)[0])) for s in sols]
            k = int(np.argmin(hits))
            details["pose_choice"] = "optical axis nearest the plate centre"
            ambiguous = True
        other = sols[1 - k]
        sol = sols[k]
        # How different the rejected solution is: where it puts the plate centre, in this frame.
        from ._core import apply_h

        c_alt = apply_h(np.linalg.inv(other["H_circle_from_img"]), [[0.0, 0.0]])
        shift = float(np.hypot(*apply_h(sol["H_circle_from_img"], c_alt)[0]))
        details["alternative_center_shift"] = shift * (radius_mm or 1.0)
        details["pose_ambiguous"] = bool(ambiguous and shift * (radius_mm or 150.0) > 1.0)
        details["alternative_tilt_deg"] = other["tilt_deg"]
    else:
        sol = sols[0]
    scale = float(radius_mm) if radius_mm else 1.0
    H = np.diag([scale, scale, 1.0]) @ sol["H_circle_from_img"]
    details.update(tilt_deg=sol["tilt_deg"], camera_assumed=cam is None, rim_coverage=rim.coverage,
                   rim_residual_px=rim.residual_px)
    rect = Rectification(ok=True, method="rim", H_plate_from_img=H / H[2, 2], camera=cam,
                         residual_px=rim.residual_px, rim_ellipse_px=rim.ellipse,
                         radius_mm=float(radius_mm) if radius_mm else None,
                         units="mm" if radius_mm else "radius", details=details)
    rect = finish(rect)
    if rect.plate_radius_px and rim.residual_px is not None and radius_mm:
        rect.residual_mm = float(rim.residual_px * radius_mm / rect.plate_radius_px)
    return rect
