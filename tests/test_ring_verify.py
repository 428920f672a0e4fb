"""ring.clamp_ring_evidence on drawn plates; verify.pattern_scores on drawn mode patterns."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from chladni_vision.rectify import Rectification
from chladni_vision.ring import clamp_ring_evidence
from chladni_vision.verify import PolarEvidence, pattern_scores, template

C, A = (400.0, 300.0), 200.0   # plate centre and radius in a 800 x 600 photo, px


def _rect():
    """A frontal rim-only rectification: plate frame in plate radii."""
    H = np.array([[1 / A, 0, -C[0] / A], [0, 1 / A, -C[1] / A], [0, 0, 1.0]])
    return Rectification(ok=True, method="rim", H_plate_from_img=H, radius_mm=None, units="radius")


def _photo(ring_width_over_a, shadow=False, seed=0):
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:600, 0:800]
    r = np.hypot(xx - C[0], yy - C[1]) / A
    img = np.full((600, 800), 180.0)                       # table
    if shadow:  # a soft shadow halo of the plate on the table (a broad ramp, not a step)
        img -= 70.0 * np.clip(1.0 - (r - 1.0) / 0.1, 0, 1) * (r > 1.0)
    if ring_width_over_a:
        band = (r >= 1.0) & (r < 1.0 + ring_width_over_a)
        img[band] = 90.0 + 20.0 * np.cos((r[band] - 1.0) / ring_width_over_a * np.pi)
    img[r < 1.0] = 60.0                                    # plate
    img += rng.normal(0, 3.0, img.shape)
    return cv2.GaussianBlur(np.clip(img, 0, 255).astype(np.uint8), (0, 0), 1.0)


@pytest.mark.parametrize("width", [0.05, 0.1, 0.2])
def test_ring_is_seen_with_its_outer_edge(width):
    ev = clamp_ring_evidence(_photo(width), _rect())
    assert ev.present is True and ev.probability > 0.8
    assert ev.outer_over_a == pytest.approx(1.0 + width, abs=0.015)


@pytest.mark.parametrize("shadow", [False, True])
def test_plate_on_a_table_has_no_ring(shadow):
    ev = clamp_ring_evidence(_photo(0.0, shadow=shadow), _rect())
    assert ev.present is False and ev.probability < 0.3


def test_ring_outside_the_photo_is_unknown():
    H = np.array([[1 / A, 0, -10.0 / A], [0, 1 / A, -10.0 / A], [0, 0, 1.0]])  # centre at the corner
    rect = Rectification(ok=True, method="rim", H_plate_from_img=H, units="radius")
    assert clamp_ring_evidence(_photo(0.1), rect).present is None


def _pattern(model, m, n, phi, *, width=0.03, noise=0.05, seed=0, mix=None):
    n_t, n_r = 360, 160
    r = np.arange(n_r) / n_r
    th = np.deg2rad(np.arange(n_t) * 360.0 / n_t)
    v = template(model, m, n, r, th, width_over_a=width, phi_deg=phi)
    if mix is not None:
        v = np.maximum(v, template(model, *mix, r, th, width_over_a=width, phi_deg=phi + 13.0))
    v = v + np.random.default_rng(seed).normal(0, noise, v.shape)
    return PolarEvidence(v.astype(np.float32), np.ones(v.shape, bool), r, np.arange(n_t) * 360.0 / n_t, width)


@pytest.mark.parametrize("model,m,n,phi", [("clamped-plate", 2, 2, 20.0), ("free-plate", 4, 1, 7.0),
                                           ("clamped-membrane", 0, 3, 0.0), ("centre-held-plate", 5, 2, 30.0)])
def test_true_mode_scores_highest_and_its_orientation_is_found(model, m, n, phi):
    pe = _pattern(model, m, n, phi)
    hyps = [(model, m, n, None)] + [(model, mm, nn, None) for mm, nn in
                                    [(m + 1, n), (max(0, m - 1), n + 1), (m, n + 1)]]
    sc = pattern_scores(pe, hyps)
    assert sc[0][0] > 0.9
    assert all(sc[0][0] > s + 0.2 for s, _ in sc[1:])
    if m:
        d = (sc[0][1] - phi + 90.0 / m) % (180.0 / m) - 90.0 / m
        assert abs(d) <= 1.0 + 1e-9  # the grid's 1-degree step


def test_superposition_matches_no_single_mode_well():
    clean = pattern_scores(_pattern("clamped-plate", 2, 2, 20.0), [("clamped-plate", 2, 2, None)])[0][0]
    mixed = pattern_scores(_pattern("clamped-plate", 2, 2, 20.0, mix=(3, 1)), [("clamped-plate", 2, 2, None),
                                                                            ("clamped-plate", 3, 1, None)])
    assert max(s for s, _ in mixed) < clean - 0.2


def _two_mode_pattern(model, m1, n1, phi1, m2, n2, phi2, weight, phase_deg, *, width=0.03, noise=0.05, seed=1):
    """Sand of two modes driven together: where A^2 = u1^2 + w^2 u2^2 + 2 w u1 u2 cos(phase) is small."""
    from chladni_vision.verify import _fields

    n_t, n_r = 360, 160
    r = np.arange(n_r) / n_r
    th = np.deg2rad(np.arange(n_t) * 360.0 / n_t)
    u1, a1, b1 = _fields(model, m1, n1, None, 0.3, r, th, phi1)
    u2, a2, b2 = _fields(model, m2, n2, None, 0.3, r, th, phi2)
    c, s = np.cos(np.radians(phase_deg)), np.sin(np.radians(phase_deg))
    amp2 = (u1 + weight * c * u2) ** 2 + (weight * s * u2) ** 2
    g2 = (a1 + weight * c * a2) ** 2 + (b1 + weight * c * b2) ** 2 + (weight * s) ** 2 * (a2 ** 2 + b2 ** 2)
    v = np.exp(-0.5 * amp2 / np.maximum(g2, 1e-18) / (width / 2.5) ** 2)
    v = v + np.random.default_rng(seed).normal(0, noise, v.shape)
    return PolarEvidence(v.astype(np.float32), np.ones(v.shape, bool), r, np.arange(n_t) * 360.0 / n_t, width)


@pytest.mark.parametrize("model,m,n,phi", [("clamped-plate", 2, 2, 20.0), ("free-plate", 4, 1, 7.0),
                                           ("clamped-membrane", 0, 3, 0.0), ("free-membrane", 0, 5, 0.0),
                                           ("free-plate", 0, 3, 0.0), ("simply-supported-plate", 5, 6, 11.0)])
def test_one_mode_is_not_explained_better_by_two(model, m, n, phi):
    """A clean mode: the reduced grid's single-mode correlation is the full grid's (its lines
    drawn at the right radii), and no second mode mixed in explains the sand better."""
    from chladni_vision.identify import TWO_MODE_GAIN
    from chladni_vision.verify import two_mode_fit

    pe = _pattern(model, m, n, phi)
    full, phi_fit = pattern_scores(pe, [(model, m, n, None)])[0]
    fit = two_mode_fit(pe, (model, m, n, None), phi_fit)
    assert abs(fit.single - full) < 0.03, (fit, full)
    assert fit.single > 0.85 and fit.gain < 0.5 * TWO_MODE_GAIN, fit


@pytest.mark.parametrize("second,weight,phase", [((3, 2), 0.45, 0.0), ((1, 3), 0.5, 0.0), ((1, 2), 0.7, 90.0)])
def test_two_modes_mixed_are_explained_better_by_two(second, weight, phase):
    from chladni_vision.identify import TWO_MODE_GAIN
    from chladni_vision.verify import two_mode_fit

    pe = _two_mode_pattern("clamped-plate", 2, 2, 20.0, *second, 47.0, weight, phase)
    phi_fit = pattern_scores(pe, [("clamped-plate", 2, 2, None)])[0][1]
    fit = two_mode_fit(pe, ("clamped-plate", 2, 2, None), phi_fit)
    assert fit.gain >= TWO_MODE_GAIN and fit.second is not None, fit
    # Which neighbour is mixed in is a hint (a coarse search: 6 orientations, 2 weights).
    if second == (3, 2):
        assert fit.second == second, fit


@pytest.mark.parametrize("m,n", [(2, 2), (5, 2), (1, 2)])
def test_no_pair_of_one_order_is_tried(m, n):
    """(m, n) and (m, n + 1) are never near one frequency, so no drive excites both; mixed, they
    only move the lines off the exact radii (as sand heaping to one side of a circle does).
    two_mode_fit leaves such pairs out: the neighbour it reports has another m (or is the
    degenerate partner (m, n) itself)."""
    from chladni_vision.verify import two_mode_fit

    pe = _two_mode_pattern("clamped-plate", m, n, 20.0, m, n + 1, 20.0, 0.4, 0.0)
    phi_fit = pattern_scores(pe, [("clamped-plate", m, n, None)])[0][1]
    fit = two_mode_fit(pe, ("clamped-plate", m, n, None), phi_fit)
    assert fit.second is None or fit.second[0] != m or fit.second == (m, n), fit


def test_two_mode_fit_is_the_best_mix_evaluated_one_at_a_time():
    """The stacked search equals the docstring's formula evaluated mix by mix (a brute-force
    reference on the same reduced grid): same best mix, same correlations to 1e-9."""
    from chladni_vision.verify import R_MAX, R_MIN, _fields, _has_mode, two_mode_fit

    model, m1, n1, phi1 = "clamped-plate", 2, 2, 20.0
    pe = _two_mode_pattern(model, m1, n1, phi1, 1, 2, 47.0, 0.5, 90.0, noise=0.2)
    fit = two_mode_fit(pe, (model, m1, n1, None), phi1)
    r, th = pe.r_over_a[::3], np.deg2rad(pe.theta_deg[::3])
    sel = (r >= R_MIN) & (r <= R_MAX)
    E = pe.values[::3, ::3].astype(float)[:, sel]
    w = np.broadcast_to(r[sel], E.shape)
    Ec = E - (w * E).sum() / w.sum()
    s2 = (pe.width_over_a / 2.5) ** 2

    def corr(d2):
        T = np.exp(-0.5 * d2[:, sel] / s2)
        Tc = T - (w * T).sum() / w.sum()
        return (w * Ec * Tc).sum() / np.sqrt((w * Ec * Ec).sum() * (w * Tc * Tc).sum())

    def fields(m, n, phi):
        # on the full grid's radii, then the reduced grid's columns: an independent reference
        # for where the reduced grid's radii lie (3 j / 160 at step 3)
        return [x[:, ::3] for x in _fields(model, m, n, None, 0.3, pe.r_over_a, th, phi)]

    u1, a1, b1 = fields(m1, n1, phi1)
    assert abs(fit.single - corr(u1 ** 2 / np.maximum(a1 ** 2 + b1 ** 2, 1e-18))) < 1e-9
    found, cands = {}, []
    for m2 in (1, 2, 3):
        for n2 in (1, 2, 3):
            if (m2, n2) == (m1, n1) or not _has_mode(model, m2, n2, None, 0.3):
                continue
            for phi2 in [k * 60.0 / m2 for k in range(6)]:
                cands.append((m2, n2, phi2))
    cands.append((m1, n1, phi1 + 90.0 / m1))      # the degenerate partner
    for m2, n2, phi2 in cands:
        u2, a2, b2 = fields(m2, n2, phi2)
        for ph in (0.0, 90.0):
            c, s = np.cos(np.radians(ph)), np.sin(np.radians(ph))
            for wt in (0.3, 0.6):
                amp2 = (u1 + wt * c * u2) ** 2 + (wt * s * u2) ** 2
                g2 = (a1 + wt * c * a2) ** 2 + (b1 + wt * c * b2) ** 2 + (wt * s) ** 2 * (a2 ** 2 + b2 ** 2)
                found[(m2, n2, phi2 % 360.0, ph, wt)] = corr(amp2 / np.maximum(g2, 1e-18))
    best = max(found.values())
    assert abs(fit.pair - best) < 1e-9
    assert abs(found[(*fit.second, fit.phi_deg, fit.phase_deg, fit.weight)] - best) < 1e-9


def test_two_mode_fit_reuses_the_neighbours_fields_photo_after_photo():
    """The neighbours' fields are cached per mode and grid (not per photo): a second photo of
    the same mode reuses them, read only, and gets the answer a cold cache gives."""
    from chladni_vision.verify import _neighbour_fields, two_mode_fit

    hyp = ("clamped-plate", 2, 2, None)
    pe_a = _two_mode_pattern("clamped-plate", 2, 2, 20.0, 3, 2, 47.0, 0.45, 0.0, seed=1)
    pe_b = _two_mode_pattern("clamped-plate", 2, 2, 35.0, 1, 2, 10.0, 0.7, 90.0, seed=2)
    _neighbour_fields.cache_clear()
    cold_b = two_mode_fit(pe_b, hyp, 35.0)
    _neighbour_fields.cache_clear()
    two_mode_fit(pe_a, hyp, 20.0)
    warm_b = two_mode_fit(pe_b, hyp, 35.0)
    info = _neighbour_fields.cache_info()
    assert (info.misses, info.hits) == (1, 1)
    assert warm_b == cold_b and warm_b.second is not None
    cand, u2, g2r, g2t = _neighbour_fields("clamped-plate", 2, 2, None, 0.3, 6, 160, 3,
                                           pe_a.r_over_a[::3].tobytes(),
                                           np.deg2rad(pe_a.theta_deg[::3]).tobytes())
    assert len(cand) == len(u2) and not (u2.flags.writeable or g2r.flags.writeable or g2t.flags.writeable)
