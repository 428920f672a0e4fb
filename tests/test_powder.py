"""Light powder on the antinodes: the nodal evidence between the mounds (geometry.powder_evidence)
and the readings built on it."""
from __future__ import annotations

import numpy as np
import pytest

from chladni_vision.geometry import measure, nodal_evidence, powder_evidence, radial_profile
from chladni_vision.segment import SandMask, plate_mask, segment

from sandbed import sand_top_view

SIZE, R = 401, 180.0
C = ((SIZE - 1) / 2, (SIZE - 1) / 2)
DETAILS = {"width_over_a": 0.08, "threshold": 0.3}


def _r():
    yy, xx = np.mgrid[:SIZE, :SIZE]
    return np.hypot(xx - C[0], yy - C[1]) / R


def _ring(r, r0, half_width):
    return np.exp(-((r - r0) / half_width) ** 2)


def _profile(e, plate):
    r, p = radial_profile(e, C, R, valid=plate)
    return np.asarray(r), np.asarray(p)


def test_ridge_is_midway_between_mound_rings_and_ignores_thin_texture():
    # Mound rings at 0.35 a and 0.65 a (the nodal circle midway, at 0.5 a) and a thin bright ring
    # of plate texture (a turned groove, 0.03 a wide) right on the node: the opening says it is no
    # mound, and the evidence peaks once, at the node.
    r = _r()
    plate = plate_mask((SIZE, SIZE), C, R)
    d = _ring(r, 0.35, 0.05) + _ring(r, 0.65, 0.05) + 0.9 * _ring(r, 0.5, 0.015)
    d = np.clip(d, 0, 1).astype(np.float32) * plate
    rr, p = _profile(powder_evidence(d, plate, {**DETAILS, "width_over_a": 0.12}), plate)
    sel = (rr > 0.38) & (rr < 0.62)
    assert abs(rr[sel][np.nanargmax(p[sel])] - 0.5) < 0.01
    at_node = p[np.argmin(np.abs(rr - 0.5))]
    assert at_node > 0.97 * np.nanmax(p[sel])
    # a tent: well below its ridge halfway to a mound
    assert p[np.argmin(np.abs(rr - 0.43))] < 0.8 * at_node


def test_free_edge_powder_against_the_rim_closes_the_outer_band():
    # A free edge is an antinode: its powder hugs the rim. Faint as the rim margin leaves it, it
    # lowers the evidence there, so the outer nodal circle (midway between the ring at 0.6 a and
    # the rim) is a ridge that falls off toward the rim.
    r = _r()
    plate = plate_mask((SIZE, SIZE), C, R)
    d = _ring(r, 0.6, 0.05) + _ring(r, 1.0, 0.02)
    d = np.clip(d, 0, 1).astype(np.float32) * plate
    rr, p = _profile(powder_evidence(d, plate, DETAILS), plate)
    sel = (rr > 0.7) & (rr < 0.97)
    peak = rr[sel][np.nanargmax(p[sel])]
    assert 0.76 < peak < 0.86
    assert p[np.argmin(np.abs(rr - 0.975))] < 0.8 * np.nanmax(p[sel])
    # a clamped edge (a node: no powder at the rim) leaves the band open up to the rim
    d2 = np.clip(_ring(r, 0.6, 0.05), 0, 1).astype(np.float32) * plate
    rr, p2 = _profile(powder_evidence(d2, plate, DETAILS), plate)
    assert p2[np.argmin(np.abs(rr - 0.975))] > 0.95 * np.nanmax(p2[(rr > 0.7) & (rr < 0.985)])


def test_thin_powder_is_a_mound_only_against_the_rim():
    # A ring thinner than the opening: plate texture inside the plate, but the rim margin's cut of
    # a free edge's rim powder beyond POWDER_RIM_BAND_OVER_A, where it stays a mound (evidence 0).
    from chladni_vision.geometry import POWDER_RIM_BAND_OVER_A

    r = _r()
    plate = plate_mask((SIZE, SIZE), C, R)
    wide = {**DETAILS, "width_over_a": 0.12}
    rim_r = 0.5 * (POWDER_RIM_BAND_OVER_A + 0.985)
    d = _ring(r, 0.5, 0.008) + _ring(r, 0.2, 0.08) + _ring(r, rim_r, 0.008)
    d = np.clip(d, 0, 1).astype(np.float32) * plate
    rr, p = _profile(powder_evidence(d, plate, wide), plate)
    assert p[np.argmin(np.abs(rr - 0.5))] > 0.5
    assert p[np.argmin(np.abs(rr - rim_r))] < 0.1


def _rim_profile(d_full):
    """segment's rim_profile (0.80-0.995 a in 0.005 a rings) of the density before the rim margin."""
    rr = _r()
    r = 0.8025 + 0.005 * np.arange(39)
    prof = [d_full[(rr >= a - 0.0025) & (rr < a + 0.0025)].mean() for a in r]
    return np.vstack([r, prof])


def test_free_edge_rim_mound_cut_off_by_the_rim_margin_bounds_the_outer_band():
    # A free edge's rim mound lies beyond the analysed disc (0.985 a): only its foot (0.96-0.985
    # a) and segment's rim_profile show it. The outer nodal circle, midway between the last
    # mound ring (0.72 a) and the rim mound, must be a ridge. The foot's density (< 0.2) is far
    # below the threshold.
    r = _r()
    plate = plate_mask((SIZE, SIZE), C, R) & (r < 0.985)
    full = np.clip(_ring(r, 0.72, 0.06) + 0.25 * _ring(r, 1.02, 0.035), 0, 1).astype(np.float32)
    d = full * plate
    det = {**DETAILS, "width_over_a": 0.07, "rim_profile": _rim_profile(full)}
    rr, p = _profile(powder_evidence(d, plate, det), plate)
    sel = (rr > 0.8) & (rr < 0.983)
    peak = rr[sel][np.nanargmax(p[sel])]
    assert 0.86 < peak < 0.92, peak
    assert p[np.argmin(np.abs(rr - 0.98))] < 0.6 * np.nanmax(p[sel])
    # A clamped rim (a node): the rim profile shows only the edge's step within the last
    # 0.01 a (the rim itself, a bevel): no mound, the band stays open to the rim.
    edge = (0.6 * (r > 0.988)).astype(np.float32)
    full2 = np.clip(_ring(r, 0.72, 0.06), 0, 1).astype(np.float32) + edge
    d2 = full2 * plate
    rr, p2 = _profile(powder_evidence(d2, plate, {**det, "rim_profile": _rim_profile(full2)}), plate)
    assert p2[np.argmin(np.abs(rr - 0.98))] > 0.95 * np.nanmax(p2[sel])


def test_rim_mound_stands_only_where_its_foot_shows():
    # A free plate (m = 2): w ~ cos 2 theta at the rim, so the rim mound is four arcs and the
    # rim is bare where the nodal diameters (45 and 135 deg) meet it: there the evidence of the
    # diameters must run on up to the analysed disc's edge.
    r = _r()
    yy, xx = np.mgrid[:SIZE, :SIZE]
    th = np.arctan2(yy - C[1], xx - C[0])
    plate = plate_mask((SIZE, SIZE), C, R) & (r < 0.985)
    lobes = np.abs(np.cos(2 * th)) ** 2
    full = np.clip((_ring(r, 0.55, 0.12) + 0.3 * _ring(r, 1.02, 0.035)) * lobes, 0, 1).astype(np.float32)
    det = {**DETAILS, "width_over_a": 0.07, "rim_profile": _rim_profile(full)}
    e = powder_evidence(full * plate, plate, det)
    at = lambda deg, rad: e[int(round(C[1] + rad * R * np.sin(np.deg2rad(deg)))),
                            int(round(C[0] + rad * R * np.cos(np.deg2rad(deg))))]
    assert at(45, 0.97) > 0.9 and at(135, 0.97) > 0.9
    assert at(0, 0.975) < 0.3 and at(90, 0.975) < 0.3


def test_nodal_evidence_dispatches_on_the_particles():
    plate = plate_mask((SIZE, SIZE), C, R)
    d = (np.clip(_ring(_r(), 0.5, 0.05), 0, 1) * plate).astype(np.float32)
    sand = SandMask(ok=True, reason=None, density=d, mask=d > 0.3, plate_mask=plate, particles="nodes",
                    coverage=0.1, details=dict(DETAILS))
    assert nodal_evidence(sand) is d
    powder = SandMask(**{**sand.__dict__, "particles": "antinodes"})
    e = nodal_evidence(powder)
    assert e.shape == d.shape and e.dtype == np.float32
    assert e[~plate].max() == 0.0 and e[plate].max() == pytest.approx(1.0, abs=1e-3)
    # one evidence per reading, shared read-only by its callers; another reading gets its own
    assert nodal_evidence(powder) is e and not e.flags.writeable
    other = SandMask(**{**powder.__dict__, "density": np.ascontiguousarray(d[::-1])})
    assert np.abs(nodal_evidence(other) - e[::-1]).max() < 0.05 and nodal_evidence(other) is not e
    # no segment details (a hand-made SandMask): the radius comes from the plate's area
    bare = SandMask(**{**sand.__dict__, "particles": "antinodes", "details": {}})
    assert np.abs(nodal_evidence(bare) - e).mean() < 0.05


def _turned_texture(img, c, R, period_over_a=0.03, amplitude=14.0):
    """Concentric grooves of a turned plate (bright, thin), as on brass or aluminium discs."""
    yy, xx = np.mgrid[:img.shape[0], :img.shape[1]]
    r = np.hypot(xx - c[0], yy - c[1]) / R
    grooves = np.clip(np.cos(2 * np.pi * r / period_over_a), 0.7, 1.0) - 0.7
    return np.clip(img + amplitude / 0.3 * grooves * (r < 1), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("model,m,n", [("clamped-plate", 3, 2), ("clamped-plate", 1, 2)])
def test_powder_circles_on_a_turned_plate(model, m, n):
    # Powder on a plate with turned grooves: the grooves pass the density threshold between the
    # mounds; the circles must still be the nodal ones, midway between the mound rings.
    img, c, R_px, truth = sand_top_view(model, m, n, 12.0, size=400, particles="antinodes",
                                        n_grains=60000, seed=3)
    img = _turned_texture(img, c, R_px)
    sand = segment(img, c, R_px, particles="antinodes")
    geom = measure(sand, c, R_px)
    got = [ci.radius_over_a for ci in geom.circles]
    assert len(got) == len(truth["circles"]), (got, truth["circles"])
    # (powder circles on the benchmark renders: p90 error 0.023-0.028 a; the clamped (1, 2)
    # outer circle here is 0.035 a off, 0.024 a while faint density near the rim still lowered
    # the evidence, which made spurious outer circles on clamped rims: geometry.powder_evidence)
    assert np.max(np.abs(np.subtract(got, truth["circles"]))) < 0.04
    assert geom.m == m


def _peak_over_a(e, plate, lo, hi):
    rr, p = radial_profile(e, C, R, valid=plate)
    rr, p = np.asarray(rr), np.asarray(p)
    sel = (rr > lo) & (rr < hi)
    return float(rr[sel][np.nanargmax(p[sel])])


# The faint powder heap at the centre of an m = 0 mode (a mound only when bare plate rings it).
def test_a_faint_heap_at_the_centre_is_a_mound():
    # m = 0 powder: a heap at the centre (J_0's antinode) half as dense as the threshold, a bare
    # nodal circle round it, and a strong mound ring at 0.5 a. The heap, ringed all round by bare
    # plate, counts as a mound: the inner nodal circle is a ridge between it and the ring
    # (without it the distance from the ring alone peaks at the centre).
    r = _r()
    plate = plate_mask((SIZE, SIZE), C, R)
    d = 0.15 * np.exp(-(r / 0.06) ** 2) + np.exp(-((r - 0.5) / 0.05) ** 2)
    d = (np.clip(d, 0, 1) * plate).astype(np.float32)
    e = powder_evidence(d, plate, DETAILS)
    assert e[int(C[1]), int(C[0])] < 0.1
    assert 0.2 < _peak_over_a(e, plate, 0.02, 0.42) < 0.32


def test_a_centre_spot_inside_sector_mounds_is_no_heap():
    # m = 4 powder: 8 sector mounds from 0.1 a to 0.45 a, and a faint spot at the centre (a node
    # of every m >= 1 mode; stray grains). No radius round the spot is bare all round, so it is
    # no mound: the evidence at the centre stays high (the diameters meet there).
    r = _r()
    yy, xx = np.mgrid[:SIZE, :SIZE]
    th = np.arctan2(yy - C[1], xx - C[0])
    plate = plate_mask((SIZE, SIZE), C, R)
    sectors = np.abs(np.cos(4 * th)) ** 2 * np.exp(-((r - 0.3) / 0.12) ** 2)
    d = 0.15 * np.exp(-(r / 0.06) ** 2) + sectors
    d = (np.clip(d, 0, 1) * plate).astype(np.float32)
    e = powder_evidence(d, plate, DETAILS)
    assert e[int(C[1]), int(C[0])] > 0.5


def test_a_bright_washer_at_the_centre_is_no_heap():
    # A centre-held plate: its centre is held (a node), and a washer there shines at its edge
    # (a ring at 0.06 a, dimmer inside), below the threshold, with bare plate round it and a
    # mound ring at 0.5 a. A heap is densest at its middle; the washer is no mound, so the
    # distance from the ring alone peaks at the centre.
    r = _r()
    plate = plate_mask((SIZE, SIZE), C, R)
    d = 0.25 * np.exp(-((r - 0.06) / 0.02) ** 2) + 0.1 * (r < 0.06) + np.exp(-((r - 0.5) / 0.05) ** 2)
    d = (np.clip(d, 0, 1) * plate).astype(np.float32)
    e = powder_evidence(d, plate, DETAILS)
    assert e[int(C[1]), int(C[0])] > 0.9
