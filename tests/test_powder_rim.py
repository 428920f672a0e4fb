"""Light powder at the rim: a free edge is an antinode (powder against the rim), a clamped or
supported rim a node (bare). geometry.powder_evidence's two readings of the rim band,
geometry.mound_field_score that judges them on the powder itself, and the pipeline's choice."""
from __future__ import annotations

import types

import numpy as np
import pytest

import chladni_vision.pipeline as P
from chladni_vision import physics
from chladni_vision.geometry import mound_field_score, powder_evidence, radial_profile
from chladni_vision.segment import SandMask, plate_mask

SIZE, R = 401, 180.0
C = ((SIZE - 1) / 2, (SIZE - 1) / 2)
DETAILS = {"width_over_a": 0.08, "threshold": 0.3}


def _polar():
    yy, xx = np.mgrid[:SIZE, :SIZE]
    return np.hypot(xx - C[0], yy - C[1]) / R, np.arctan2(yy - C[1], xx - C[0])


def _powder(model, m, n, phi_deg=0.0, power=6, hub=None):
    """Powder density |w|^power of a mode (one law for every lobe: stronger lobes hold more)."""
    r, th = _polar()
    mode = physics.get_mode(model, m, n, **({} if hub is None else {"hub_ratio": hub}))
    w = np.abs(physics.mode_shape(mode, np.minimum(r, 1.0), th, phi_deg))
    return (w / w[r < 1].max()) ** power


def _profile(e, plate):
    rr, p = radial_profile(e, C, R, valid=plate)
    return np.asarray(rr), np.asarray(p)


def test_faint_density_at_the_rim_makes_no_ridge_inside_it():
    # One mound ring at 0.6 a, then bare plate out to the rim, where a faint band below the mound
    # threshold shows (a clamped plate's edge, a bevel, its blur). The outer band must stay open
    # to the rim, with no ridge ~0.1 a inside it that would read as a free edge's outer nodal
    # circle (the evidence used to be lowered by the faint density beyond 0.9 a).
    r, _ = _polar()
    plate = plate_mask((SIZE, SIZE), C, R)
    d = (np.exp(-((r - 0.6) / 0.05) ** 2) + 0.2 * (r > 0.95)).astype(np.float32) * plate
    sel = (r > 0.7) & (r < 0.984) & plate
    near_rim = (r > 0.97) & (r < 0.984) & plate
    for det in (DETAILS, {**DETAILS, "rim_antinode": False}):
        e = powder_evidence(d, plate, det)
        assert e[near_rim].mean() > 0.97 * e[sel].max()


def test_rim_read_as_a_node_takes_no_mound_against_it():
    # Powder (or the edge's step) above the threshold against the rim: as a free edge's antinode
    # it is a mound, and the outer circle is a ridge midway to it; read as a node it is no mound.
    r, _ = _polar()
    plate = plate_mask((SIZE, SIZE), C, R)
    d = np.clip(np.exp(-((r - 0.6) / 0.05) ** 2) + np.exp(-((r - 1.0) / 0.02) ** 2), 0, 1)
    d = d.astype(np.float32) * plate
    sel = (r > 0.7) & (r < 0.984) & plate
    near_rim = (r > 0.97) & (r < 0.984) & plate
    free = powder_evidence(d, plate, DETAILS)
    node = powder_evidence(d, plate, {**DETAILS, "rim_antinode": False})
    assert free[near_rim].mean() < 0.6 * free[sel].max()
    assert node[near_rim].mean() > 0.95 * node[sel].max()
    # the default (no key) is the free-edge reading
    assert np.array_equal(powder_evidence(d, plate, {**DETAILS, "rim_antinode": True}), free)


@pytest.mark.parametrize("truth,other", [
    (("free-plate", 3, 1), ("clamped-plate", 3, 1)),
    (("clamped-plate", 3, 1), ("free-plate", 3, 2)),
    (("simply-supported-plate", 0, 2), ("free-membrane", 0, 3)),
])
def test_mound_field_prefers_the_mode_that_drew_the_powder(truth, other):
    plate = plate_mask((SIZE, SIZE), C, R)
    d = (_powder(*truth, phi_deg=20.0) * plate).astype(np.float32)
    right = mound_field_score(d, plate, C, R, *truth, 20.0)
    assert right > 0.5
    assert right > mound_field_score(d, plate, C, R, *other, 20.0) + 0.05
    # the wrong orientation scores less (m >= 1)
    if truth[1] >= 1:
        assert right > mound_field_score(d, plate, C, R, *truth, 20.0 + 90.0 / truth[1]) + 0.2
    # any law that grows with |w| scores alike (a rank correlation)
    assert mound_field_score(np.sqrt(d), plate, C, R, *truth, 20.0) == pytest.approx(right, abs=0.02)
    # no such mode: -1
    assert mound_field_score(d, plate, C, R, "free-plate", 0, 0) == -1.0


def _sand(d, plate):
    return SandMask(ok=True, reason=None, density=d, mask=d > 0.3, plate_mask=plate,
                    particles="antinodes", coverage=float((d > 0.3).mean()),
                    details=dict(DETAILS, width_over_a=0.07))


@pytest.mark.parametrize("model,m,n", [("simply-supported-plate", 4, 0), ("clamped-membrane", 3, 1)])
def test_pipeline_reads_a_bright_edge_at_a_nodal_rim_as_no_mound(model, m, n):
    # No interior circle, one ring of 2m mounds, the rim a node; the plate's edge shows as a band
    # of density above the threshold in the last 0.01 a of the analysed disc (a bright bevel).
    # Read as a free edge's rim powder it bounds the outer band and makes an outer circle that is
    # not there; the nodal-rim reading explains the powder's mound field better and is kept.
    top = types.SimpleNamespace(center_px=C, radius_px=R)
    r, _ = _polar()
    plate = plate_mask((SIZE, SIZE), C, R)
    d = np.clip(_powder(model, m, n) + 0.5 * (r > 0.975), 0, 1).astype(np.float32) * plate
    free = P._read_once(_sand(d, plate), top, None, None, None)
    assert [c.radius_over_a for c in free.geometry.circles if c.radius_over_a > 0.8]
    rd = P._read(_sand(d, plate), top, None, None, None)
    ident = rd.identification
    assert (ident.status, ident.model, ident.m, ident.n) == ("ok", model, m, n)
    fi = free.identification
    if (fi.model, fi.m, fi.n) != (model, m, n):
        # the free-edge reading's mode is wrong: the nodal-rim reading must have replaced it
        assert rd.rim is not None and rd.rim["kept"] == "nodal_rim", rd.rim
        assert rd.rim["nodal_rim"] > rd.rim["free_edge"] + 0.1
        assert rd.geometry.circles == []
    else:
        # identify's look at the powder's own map (identify.MOUND_WEIGHT) already took the outer
        # circle for clutter: the two readings then explain the powder alike
        assert rd.rim is not None and abs(rd.rim["nodal_rim"] - rd.rim["free_edge"]) < 0.01, rd.rim


def test_pipeline_keeps_a_free_edge_with_powder_against_the_rim():
    # Free plate (4, 1): the rim is an antinode, its powder against the rim bounds the outer band,
    # and the outer nodal circle midway to it is kept.
    top = types.SimpleNamespace(center_px=C, radius_px=R)
    plate = plate_mask((SIZE, SIZE), C, R)
    truth = physics.get_mode("free-plate", 4, 1).circle_radii_over_a
    d = (_powder("free-plate", 4, 1, power=4) * plate).astype(np.float32)
    rd = P._read(_sand(d, plate), top, None, None, None)
    assert rd.rim is None or rd.rim["kept"] == "free_edge", rd.rim
    got = [c.radius_over_a for c in rd.geometry.circles]
    assert len(got) == len(truth) and np.max(np.abs(np.subtract(got, truth))) < 0.04, (got, truth)
    assert rd.identification.m == 4


def test_pipeline_keeps_the_free_edge_reading_when_the_mound_fields_tie(monkeypatch):
    # Two readings whose modes explain the powder equally (0.414 against 0.417: an independent
    # render of a free plate (3, 3) whose outer circle the nodal-rim reading drops) are no
    # evidence for the nodal rim: the first reading stands unless the other beats it by
    # RIM_NODE_MARGIN.
    import chladni_vision.geometry as G

    top = types.SimpleNamespace(center_px=C, radius_px=R)
    r, _ = _polar()
    plate = plate_mask((SIZE, SIZE), C, R)
    d = np.clip(_powder("simply-supported-plate", 4, 0) + 0.5 * (r > 0.975), 0, 1).astype(np.float32) * plate
    scores = iter([0.414, 0.417])
    monkeypatch.setattr(G, "mound_field_score", lambda *a, **k: next(scores))
    rd = P._read(_sand(d, plate), top, None, None, None)
    assert P.RIM_NODE_MARGIN >= 0.005
    assert rd.rim == {"free_edge": 0.414, "nodal_rim": 0.417, "kept": "free_edge"}
