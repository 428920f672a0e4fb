"""Check a mode hypothesis against the sand itself: the predicted nodal pattern vs the density.

identify ranks modes from a handful of numbers (m evidence, circle radii, cues); a circle that
geometry missed, a spurious one or a second mode mixed in leaves those numbers plausible but
the picture wrong. Here each hypothesis (model, m, n) is drawn as the sand it would collect and
correlated with the measured nodal evidence on a polar grid:

    u(r, theta) = R(r) cos(m (theta - phi))         (physics.radial_shape)
    d = |u| / |grad u|                              (first-order distance to the nearest nodal line)
    T = exp(-d^2 / (2 s^2)),  s = line width / 2.5 (a sand line of the measured width)

and the score is the area-weighted Pearson correlation of T with the evidence, maximised over
the orientation phi (an FFT along theta). The distance form gives lines of even width whatever
the local slope of u, and sand piling where u is flat (the dead centre of high-m modes, a nodal
rim) comes out of it. A superposition of two modes matches no single template well, and the
true mode scores above its neighbours, so the score both re-ranks identify's hypotheses and
says whether the pattern is one mode at all.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from . import physics

#: Polar grid of the check (angles x radii over [0, 1] a): coarse, it is a shape comparison.
N_THETA, N_R = 360, 160
#: Candidates per block of two_mode_fit (its arrays then fit in a core's cache).
CHUNK = 2
#: Radii left out: the dead centre (a bolt, a hub, a sand blob) and the last rim band.
R_MIN, R_MAX = 0.06, 0.985


@dataclass
class PolarEvidence:
    """Nodal evidence (sand density, or the valleys between powder mounds) on a polar grid:
    values[i, j] at theta_deg[i] and r_over_a[j]; valid marks samples on the analysed plate."""

    values: np.ndarray
    valid: np.ndarray
    r_over_a: np.ndarray
    theta_deg: np.ndarray
    width_over_a: float = 0.03


def polar_evidence(evidence, plate_mask, center_px, radius_px, width_over_a: float = 0.03) -> PolarEvidence:
    """Resample a top-view evidence map (geometry.nodal_evidence) onto the check's grid."""
    from .geometry import polar_warp

    p = polar_warp(evidence, center_px, radius_px, valid=plate_mask, n_r=N_R, n_theta=N_THETA)
    return PolarEvidence(p.values.astype(np.float32), p.valid, p.r_over_a, p.theta_deg,
                         float(width_over_a))


@functools.lru_cache(maxsize=4096)
def _radial(model: str, m: int, n: int, hub_ratio, nu: float, n_r: int, step: int = 1):
    """R and dR/dr on the grid r_j = j / n_r, every step-th sample (j = 0, step, 2 step, ...: the
    columns a reduced grid keeps); cached, the same modes come back photo after photo."""
    kw = {} if model in physics.MEMBRANE_MODELS else {"nu": nu}
    if hub_ratio is not None:
        kw["hub_ratio"] = hub_ratio
    mode = physics.get_mode(model, m, n, **kw)
    r = np.arange(0, n_r, step) / n_r
    h = 0.25 / n_r
    R = physics.radial_shape(mode, r)
    dR = (physics.radial_shape(mode, r + h) - physics.radial_shape(mode, np.maximum(r - h, 0.0))) \
        / (r + h - np.maximum(r - h, 0.0))
    return R, dR


def template(model: str, m: int, n: int, r_over_a, theta_rad, *, width_over_a: float = 0.03,
             hub_ratio=None, nu: float = 0.3, phi_deg: float = 0.0) -> np.ndarray:
    """The sand a mode collects, in [0, 1], on the grid r_over_a (j / n_r) x theta_rad (phi = 0
    puts an antinode on theta = 0): exp(-d^2 / 2 s^2) of the distance to its nodal lines."""
    r = np.asarray(r_over_a, float)
    n_r = len(r)
    R, dR = _radial(model, int(m), int(n), hub_ratio, float(nu), n_r)
    th = np.asarray(theta_rad, float)[:, None] - math.radians(phi_deg)
    c, s = np.cos(m * th), np.sin(m * th)
    u = R[None, :] * c
    rr = np.maximum(r, 0.5 / n_r)[None, :]
    grad = np.sqrt((dR[None, :] * c) ** 2 + (m * R[None, :] / rr * s) ** 2)
    d = np.abs(u) / np.maximum(grad, 1e-9)
    sig = max(width_over_a, 0.01) / 2.5
    return np.exp(-0.5 * (d / sig) ** 2)


def _template_cols(model, m, n, r, theta_rad, cols, width_over_a, hub_ratio, nu) -> np.ndarray:
    """template(...)[:, cols] at phi = 0, computed on those columns only and in squares
    (d^2 = u^2 / |grad u|^2: no square root): the pattern check's inner loop."""
    n_r = len(r)
    R, dR = _radial(model, int(m), int(n), hub_ratio, float(nu), n_r)
    R, dR, rr = R[cols], dR[cols], np.maximum(r, 0.5 / n_r)[cols]
    c2, s2 = np.cos(m * theta_rad) ** 2, np.sin(m * theta_rad) ** 2
    g2 = c2[:, None] * (dR * dR)[None, :] + s2[:, None] * ((m * R / rr) ** 2)[None, :]
    k = -0.5 / (max(width_over_a, 0.01) / 2.5) ** 2
    x = c2[:, None] * (k * R * R)[None, :]
    np.divide(x, np.maximum(g2, 1e-18, out=g2), out=x)
    return np.exp(x, out=x)


def pattern_scores(pe: PolarEvidence, hypotheses, *, nu: float = 0.3) -> list:
    """[(score, phi_deg)] per hypothesis (model, m, n, hub_ratio): the best Pearson correlation
    over orientations of the mode's template with the evidence (area-weighted, valid samples,
    R_MIN <= r <= R_MAX). phi_deg is the orientation reached (None for m = 0)."""
    r = pe.r_over_a
    th = np.deg2rad(pe.theta_deg)
    sel = (r >= R_MIN) & (r <= R_MAX)
    w = (pe.valid[:, sel] & np.isfinite(pe.values[:, sel])).astype(np.float64) * r[sel][None, :]
    if w.sum() <= 0:
        return [(0.0, None) for _ in hypotheses]
    E = np.where(w > 0, pe.values[:, sel], 0.0).astype(np.float64)
    W = w.sum()
    e_mean = (w * E).sum() / W
    Ec = (E - e_mean) * w
    e_norm = math.sqrt(float((Ec * (E - e_mean)).sum()))
    if e_norm <= 0:
        return [(0.0, None) for _ in hypotheses]
    FE = np.fft.rfft(Ec, axis=0)
    out = []
    for model, m, n, hub in hypotheses:
        T = _template_cols(model, m, n, r, th, sel, pe.width_over_a, hub, nu)
        # Weighted mean and norm of T over the valid samples barely change with a rotation
        # (the invalid samples are few): take them at phi = 0.
        t_mean = (w * T).sum() / W
        Tc = T - t_mean
        t_norm = math.sqrt(float((w * Tc * Tc).sum()))
        if t_norm <= 0:
            out.append((0.0, None))
            continue
        if m == 0:
            out.append((float((Ec * Tc).sum() / (e_norm * t_norm)), None))
            continue
        # corr(k) = sum_i Ec[i] Tc[i - k]: template rotated by k samples
        cc = np.fft.irfft((FE * np.conj(np.fft.rfft(Tc, axis=0))).sum(axis=1), n=len(th))
        k = int(np.argmax(cc))
        phi = (pe.theta_deg[k] if k < len(th) else 0.0) % (360.0 / m)
        out.append((float(cc[k] / (e_norm * t_norm)), float(phi % (180.0 / m))))
    return out


# ------------------------------------------------------------------------------ powder mounds

def _average_ranks(x: np.ndarray) -> np.ndarray:
    """Ranks of ``x`` scaled to [0, 1], ties sharing their average rank (a bare plate is one big
    tie at zero density: ordinal ranks would scatter it at random). scipy.stats.rankdata's
    "average" ranks up to scale; not imported for them: scipy.stats costs ~0.5 s to import, and
    only powder whose rim band is in doubt loads it (geometry.mound_field_score)."""
    _, inv, cnt = np.unique(x, return_inverse=True, return_counts=True)
    ends = np.cumsum(cnt)
    avg = ends - 0.5 * (cnt + 1)
    return (avg[inv] / max(len(x) - 1, 1)).astype(np.float64)


def mound_scores(pd: PolarEvidence, hypotheses, *, nu: float = 0.3) -> list:
    """[(score, phi_deg)] per hypothesis (model, m, n, hub_ratio): how well the mode's amplitude
    |w| = |R(r) cos m(theta - phi)| explains light powder on the antinodes.

    Powder gathers where the plate moves most, so its density grows with |w| by a law that
    depends on the powder, the amplitude and the light: the score is the area-weighted Pearson
    correlation of the density's ranks with |w| over the valid samples from R_MIN out to the rim
    (a free edge's powder hugs it, a clamped edge leaves it bare), maximised over phi (an FFT along
    theta). Unlike pattern_scores, which correlates each reading's own nodal evidence (the
    valleys between the mounds a reading drew), this judges every hypothesis on the same map of
    the powder itself (geometry.mound_field_score is its rank-correlation twin on the top view).
    ``pd``: the powder density (segment's density) on the polar grid (:func:`polar_evidence`).
    """
    r = pd.r_over_a
    th = np.deg2rad(pd.theta_deg)
    sel = r >= R_MIN
    ok = pd.valid[:, sel] & np.isfinite(pd.values[:, sel])
    if ok.sum() < 50:
        return [(0.0, None) for _ in hypotheses]
    X = np.zeros(ok.shape)
    X[ok] = _average_ranks(pd.values[:, sel][ok])
    w = ok * r[sel][None, :]
    W = w.sum()
    Xd = X - (w * X).sum() / W
    Xc = Xd * w                             # sums to zero: the template's mean drops out
    x_norm = math.sqrt(float((Xc * Xd).sum()))
    if x_norm <= 0:
        return [(0.0, None) for _ in hypotheses]
    out = []
    for model, m, n, hub in hypotheses:
        try:
            R, _ = _radial(model, int(m), int(n), hub, float(nu), len(r))
        except (ValueError, KeyError):
            out.append((-1.0, None))
            continue
        A = np.abs(R[sel])
        c = np.abs(np.cos(int(m) * th)) if m else np.ones(len(th))
        F0 = c[:, None] * A[None, :]
        f_norm = math.sqrt(float((w * (F0 - (w * F0).sum() / W) ** 2).sum()))
        if f_norm <= 0:
            out.append((0.0, None))
            continue
        G = Xc @ A                              # (n_theta,): sum over r of Xc |R|
        if not m:
            out.append((float(G.sum() / (x_norm * f_norm)), None))
            continue
        cc = np.fft.irfft(np.fft.rfft(G) * np.conj(np.fft.rfft(c)), n=len(th))
        k = int(np.argmax(cc))
        out.append((float(cc[k] / (x_norm * f_norm)), float(pd.theta_deg[k] % (180.0 / m))))
    return out


# ------------------------------------------------------------------------------ two modes

@dataclass
class TwoModeFit:
    """Best single mode vs best pair: single, pair = correlations (as pattern_scores);
    second = (m, n) of the mode mixed in (same model), weight = its amplitude relative to the
    first, phase_deg = temporal phase between them, phi_deg = its orientation."""

    single: float
    pair: float
    second: tuple | None = None
    weight: float | None = None
    phase_deg: float | None = None
    phi_deg: float | None = None

    @property
    def gain(self) -> float:
        return self.pair - self.single


def _fields(model, m, n, hub, nu, r, th, phi_deg, *, n_r=None, step=1):
    """u, du/dr, (1/r) du/dtheta of one mode on the grid r x th, where r = r_over_a[::step] of a
    full grid r_over_a = j / n_r (n_r defaults to len(r): the full grid itself)."""
    n_r = len(r) if n_r is None else int(n_r)
    R, dR = _radial(model, int(m), int(n), hub, float(nu), n_r, int(step))
    a = m * (th[:, None] - math.radians(phi_deg))
    c, s = np.cos(a), np.sin(a)
    rr = np.maximum(r, 0.5 / n_r)[None, :]
    return R[None, :] * c, dR[None, :] * c, -m * R[None, :] / rr * s


def _has_mode(model, m, n, hub, nu) -> bool:
    try:
        _radial(model, int(m), int(n), hub, float(nu), 8)
    except ValueError:
        return False
    return True


@functools.lru_cache(maxsize=4)
def _neighbour_fields(model, m1, n1, hub, nu, n_phi, n_full, step, r_bytes, th_bytes):
    """two_mode_fit's neighbour candidates of (m1, n1): [(m2, n2, phi2_deg)] and their fields
    u2, du2/dr, (1/r) du2/dtheta, each (candidates, samples) over the R_MIN..R_MAX columns of
    the grid r x th (given as bytes: a hashable key); cached (~7 MB an entry, read only): a
    series of photos of one mode asks for the same ones."""
    r, th = np.frombuffer(r_bytes), np.frombuffer(th_bytes)
    sel = (r >= R_MIN) & (r <= R_MAX)
    groups = []         # (m2, n2, [phi2, ...]) in the order the candidates are tried
    # Not m1 itself: (m1, n1 +- 1) is never near one frequency with (m1, n1) (a family's radial
    # roots lie ~pi apart), so no drive excites both, while the pair imitates a single mode's
    # lines shifted off the exact radii (sand heaping to one side of a nodal circle); the
    # degenerate partner (m1, n1) is two_mode_fit's own candidate.
    for m2 in (m1 - 1, m1 + 1):
        for n2 in (n1 - 1, n1, n1 + 1):
            if m2 < 0 or not _has_mode(model, m2, n2, hub, nu):
                continue
            groups.append((m2, n2, [0.0] if m2 == 0 else [k * 360.0 / m2 / n_phi for k in range(n_phi)]))
    cand = [(m2, n2, p) for m2, n2, phis in groups for p in phis]
    if not cand:
        return [], None, None, None
    rr = np.maximum(r, 0.5 / n_full)[sel]
    Rs, dRs, Rt = [], [], []
    for m2, n2, phis in groups:
        R, dR = _radial(model, int(m2), int(n2), hub, float(nu), n_full, step)
        Rs += [R[sel]] * len(phis)
        dRs += [dR[sel]] * len(phis)
        Rt += [-m2 * R[sel] / rr] * len(phis)
    ang = np.array([m2 for m2, n2, p in cand], float)[:, None] \
        * (th[None, :] - np.array([math.radians(p) for m2, n2, p in cand])[:, None])
    c, s = np.cos(ang)[:, :, None], np.sin(ang)[:, :, None]
    K = len(cand)
    out = [(c * np.array(Rs)[:, None, :]).reshape(K, -1),
           (c * np.array(dRs)[:, None, :]).reshape(K, -1),
           (s * np.array(Rt)[:, None, :]).reshape(K, -1)]
    for x in out:
        x.flags.writeable = False
    return cand, *out


def two_mode_fit(pe: PolarEvidence, hypothesis, phi_deg=None, *, step: int = 3, n_phi: int = 6,
                 weights=(0.3, 0.6), phases_deg=(0.0, 90.0), nu: float = 0.3) -> TwoModeFit:
    """Does a second mode mixed in explain the sand better than ``hypothesis`` (model, m, n,
    hub) alone at orientation ``phi_deg`` (pattern_scores' phi)?

    Two modes driven together at one frequency give a time-averaged amplitude
    A^2 = u1^2 + w^2 u2^2 + 2 w u1 u2 cos(phase); the sand collects where A is small. The
    template is exp(-d^2 / 2 s^2) with d = A / |grad| (the single-mode distance when w = 0,
    the gradient of the in-phase and quadrature parts combined). Candidates: the same model's
    neighbours (m +- 1, n - 1 .. n + 1) at n_phi orientations (not (m, n +- 1): never near one
    frequency, see _neighbour_fields) and the degenerate partner (m, n)
    rotated by 90 / m degrees; weights w and phases as given. On a grid reduced by ``step``
    (120 x 54 at 3), every mix as a linear combination of three field products: ~10-15 ms.
    """
    model, m1, n1, hub = hypothesis
    r = pe.r_over_a[::step]
    th = np.deg2rad(pe.theta_deg[::step])
    V = pe.values[::step, ::step].astype(np.float64)
    ok = pe.valid[::step, ::step] & np.isfinite(V)
    sel = (r >= R_MIN) & (r <= R_MAX)
    w = ok[:, sel] * r[sel][None, :]
    if w.sum() <= 0:
        return TwoModeFit(0.0, 0.0)
    E = np.where(ok, V, 0.0)[:, sel]
    W = w.sum()
    Ec = E - (w * E).sum() / W
    e_norm = math.sqrt(float((w * Ec * Ec).sum()))
    if e_norm <= 0:
        return TwoModeFit(0.0, 0.0)
    k_exp = -0.5 / (max(pe.width_over_a, 0.01) / 2.5) ** 2
    wf, wEc = w.ravel(), (w * Ec).ravel()
    sum_wEc = float(wEc.sum())
    wv = np.stack([wf, wEc], axis=1)

    def corr_many(x):
        """Weighted Pearson correlation with the evidence of each template exp(x) (x = -d^2 /
        2 s^2, a stack (K, samples), overwritten): three dot products each, no centred copies."""
        T = np.exp(x, out=x)
        s13 = T @ wv
        s1, s3 = s13[:, 0], s13[:, 1]
        s2 = np.square(T, out=T) @ wf
        t_norm = np.sqrt(np.maximum(s2 - s1 * s1 / W, 0.0))
        num = s3 - s1 / W * sum_wEc
        return np.where(t_norm > 0, num / (e_norm * np.where(t_norm > 0, t_norm, 1.0)), 0.0)

    phi1 = float(phi_deg or 0.0)
    # The mode's radial functions on the reduced grid's own radii (3 j / 160 at step 3, not j / 54:
    # evaluating them on j / len(r) drew every line 1.2 % too far out, which a second mode mixed
    # in "corrected", so clean single modes were read as pairs).
    n_full = len(pe.r_over_a)
    u1, g1r, g1t = (x[:, sel].ravel()
                    for x in _fields(model, m1, n1, hub, nu, r, th, phi1, n_r=n_full, step=step))
    G1 = g1r ** 2 + g1t ** 2
    single = float(corr_many((k_exp * u1 ** 2 / np.maximum(G1, 1e-18))[None])[0])
    best = TwoModeFit(single, single)
    # A^2 = u1^2 + 2 w cos u1 u2 + w^2 u2^2 and |grad|^2 likewise: per candidate three products
    # of the fields, then every (phase, weight) mix of it as a linear combination of them.
    combos = [(ph, wt) for ph in phases_deg for wt in weights]
    kc = [wt * math.cos(math.radians(ph)) for ph, wt in combos]
    # rows: coefficients of (u1^2, u1 u2, u2^2) in A^2 (times -1 / 2 s^2) and of the like
    # gradient products in |grad|^2
    ca = k_exp * np.array([[1.0, 2 * k, wt * wt] for k, (ph, wt) in zip(kc, combos)])
    cg = np.array([[1.0, 2 * k, wt * wt] for k, (ph, wt) in zip(kc, combos)])
    # The neighbours' fields (cached: they depend on the mode and the grid, not the photo),
    # then the degenerate partner (m1, n1) rotated by 90 / m1 (it follows phi1).
    cand, u2, g2r, g2t = _neighbour_fields(model, int(m1), int(n1), hub, float(nu), int(n_phi),
                                           n_full, int(step), r.tobytes(), th.tobytes())
    blocks = [(u2, g2r, g2t)] if cand else []
    if m1 > 0:
        phi2 = phi1 + 90.0 / m1
        cand = cand + [(m1, n1, phi2)]
        blocks.append(tuple(x[:, sel].reshape(1, -1)
                            for x in _fields(model, m1, n1, hub, nu, r, th, phi2, n_r=n_full, step=step)))
    if not cand:
        return best
    u1sq = u1 ** 2
    cs = np.empty((len(cand), len(combos)))
    j0 = 0
    for u2, g2r, g2t in blocks:
        K = len(u2)
        for j in range(0, K, CHUNK):          # chunks small enough to stay in the cache
            k = slice(j, min(K, j + CHUNK))
            basis = np.empty((3, k.stop - j, u2.shape[1]))
            basis[0] = u1sq
            np.multiply(u1, u2[k], out=basis[1])
            np.multiply(u2[k], u2[k], out=basis[2])
            x = (ca @ basis.reshape(3, -1)).reshape(len(combos) * (k.stop - j), -1)
            basis[0] = G1
            basis[1] = g1r * g2r[k] + g1t * g2t[k]
            basis[2] = g2r[k] * g2r[k] + g2t[k] * g2t[k]
            g2 = (cg @ basis.reshape(3, -1)).reshape(len(combos) * (k.stop - j), -1)
            np.maximum(g2, 1e-18, out=g2)
            np.divide(x, g2, out=x)
            cs[j0 + j:j0 + k.stop] = corr_many(x).reshape(len(combos), k.stop - j).T
        j0 += K
    cs = cs.ravel()                                         # in the order (candidate, combo)
    # first of the best (within rounding: mirror-image mixes tie exactly)
    i = int(np.argmax(cs >= cs.max() - 1e-12))
    if cs.max() > single:
        m2, n2, phi2 = cand[i // len(combos)]
        ph, wt = combos[i % len(combos)]
        best = TwoModeFit(single, float(cs[i]), (int(m2), int(n2)), float(wt), float(ph),
                          float(phi2 % 360.0))
    return best
