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
def _radial(model: str, m: int, n: int, hub_ratio, nu: float, n_r: int):
    """R and dR/dr on the grid r_j = j / n_r (cached: the same modes come back photo after photo)."""
    kw = {} if model in physics.MEMBRANE_MODELS else {"nu": nu}
    if hub_ratio is not None:
        kw["hub_ratio"] = hub_ratio
    mode = physics.get_mode(model, m, n, **kw)
    r = np.arange(n_r) / n_r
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
        T = template(model, m, n, r, th, width_over_a=pe.width_over_a, hub_ratio=hub, nu=nu)[:, sel]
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
