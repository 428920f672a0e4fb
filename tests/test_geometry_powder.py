"""geometry.powder_evidence: the faint powder heap at the centre of an m = 0 mode."""
from __future__ import annotations

import numpy as np

from chladni_vision.geometry import powder_evidence, radial_profile
from chladni_vision.segment import plate_mask

SIZE, R = 401, 180.0
C = ((SIZE - 1) / 2, (SIZE - 1) / 2)
DETAILS = {"width_over_a": 0.08, "threshold": 0.3}


def _r():
    yy, xx = np.mgrid[:SIZE, :SIZE]
    return np.hypot(xx - C[0], yy - C[1]) / R


def _peak_over_a(e, plate, lo, hi):
    rr, p = radial_profile(e, C, R, valid=plate)
    rr, p = np.asarray(rr), np.asarray(p)
    sel = (rr > lo) & (rr < hi)
    return float(rr[sel][np.nanargmax(p[sel])])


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
