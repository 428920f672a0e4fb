"""The second polarity reading of run_stages (pipeline.polarity_unsure / better_reading): when the
segmentation's reading of the sand explains the pattern poorly, the other reading (heavy sand on
the nodes <-> powder on the antinodes) is tried and kept when its mode explains it better."""
from __future__ import annotations

import numpy as np
import pytest

from chladni_vision.identify import STATUS_NOT_A_MODE, STATUS_OK, Identification
from chladni_vision.pipeline import (POLARITY_CHECK_BELOW, POLARITY_SWITCH_MARGIN, POLARITY_SWITCH_MARGIN_TO_POWDER,
                                     POLARITY_TRUST, Reading, _other_sand, _read, better_reading, polarity_unsure,
                                     run_stages)
from chladni_vision.segment import SandMask, segment


def _sand(particles="nodes", width_over_a=0.05):
    z = np.zeros((8, 8), np.float32)
    return SandMask(ok=True, reason=None, density=z, mask=z > 0, plate_mask=z == 0, particles=particles,
                    coverage=0.1, details={"width_over_a": width_over_a})


def _reading(particles, status, pattern_score, m=2, n=3):
    ident = None if status is None else Identification(status=status, m=m, n=n, pattern_score=pattern_score,
                                                        label_posterior=0.9)
    return Reading(_sand(particles), geometry=None, identification=ident)


def test_better_reading_keeps_a_clean_mode_unless_clearly_beaten():
    # heavy sand replaces a clean powder reading only by a wide margin ...
    first = _reading("antinodes", STATUS_OK, 0.30)
    assert better_reading(first, _reading("nodes", STATUS_OK, 0.30 + POLARITY_SWITCH_MARGIN - 0.02)) is first
    second = _reading("nodes", STATUS_OK, 0.30 + POLARITY_SWITCH_MARGIN + 0.02)
    assert better_reading(first, second) is second
    # ... powder replaces a clean heavy-sand reading by a little
    assert POLARITY_SWITCH_MARGIN_TO_POWDER < POLARITY_SWITCH_MARGIN
    first = _reading("nodes", STATUS_OK, 0.30)
    assert better_reading(first, _reading("antinodes", STATUS_OK, 0.30 + POLARITY_SWITCH_MARGIN_TO_POWDER - 0.02)) \
        is first
    second = _reading("antinodes", STATUS_OK, 0.30 + POLARITY_SWITCH_MARGIN_TO_POWDER + 0.02)
    assert better_reading(first, second) is second


def test_better_reading_rescues_a_reading_without_a_clean_mode():
    for first in (_reading("antinodes", STATUS_NOT_A_MODE, 0.15), _reading("antinodes", None, None)):
        second = _reading("nodes", STATUS_OK, 0.25)
        assert better_reading(first, second) is second
        # ... but only with a clean mode that reaches the trusted pattern score
        assert better_reading(first, _reading("nodes", STATUS_NOT_A_MODE, 0.6)) is first
        assert better_reading(first, _reading("nodes", STATUS_OK, POLARITY_TRUST - 0.01)) is first
    # a lower score than the failed reading's does not replace it either
    assert better_reading(_reading("nodes", STATUS_NOT_A_MODE, 0.4), _reading("antinodes", STATUS_OK, 0.3)).sand \
        .particles == "nodes"


def test_polarity_unsure_only_for_poor_readings_of_doubtful_polarity():
    good = _reading("nodes", STATUS_OK, POLARITY_CHECK_BELOW + 0.05)
    poor = _reading("nodes", STATUS_NOT_A_MODE, 0.4)
    low = _reading("nodes", STATUS_OK, POLARITY_CHECK_BELOW - 0.05)
    assert not polarity_unsure(_sand("nodes", 0.06), good)
    assert polarity_unsure(_sand("nodes", 0.06), poor)
    assert polarity_unsure(_sand("nodes", 0.06), low)
    assert not polarity_unsure(_sand("nodes", 0.02), poor)     # thin lines: heavy sand beyond doubt
    assert not polarity_unsure(_sand("nodes", 0.02), low)
    # segmentation's "antinodes" is always checked, however good its reading
    for reading in (good, poor, low):
        assert polarity_unsure(_sand("antinodes", 0.06), reading)
        assert polarity_unsure(_sand("antinodes", 0.02), reading)


@pytest.mark.slow
def test_heavy_sand_misread_as_powder_is_recovered():
    """A heavy-sand render read as powder (forced) finds a wrong mode in its bare plate; the
    other reading finds the true (2, 3) and wins."""
    from test_pipeline import _decode, _render

    rend = _render("clamped-membrane", 2, 3)
    st = run_stages(_decode(rend), rig=rend.rig, camera=rend.camera)
    assert "polarity" not in st.result.details         # clear heavy sand: no second reading
    assert (st.result.m, st.result.n, st.result.particles) == (2, 3, "nodes")
    wrong = segment(st.top.image, st.top.center_px, st.top.radius_px, particles="antinodes")
    first = _read(wrong, st.top, st.ring, None, None)
    assert (first.identification.m, first.identification.n) != (2, 3)
    assert first.pattern_score < POLARITY_TRUST + POLARITY_SWITCH_MARGIN
    other = _read(_other_sand(wrong, st.top.image, st.top), st.top, st.ring, None, None)
    kept = better_reading(first, other)
    assert kept.sand.particles == "nodes"
    assert (kept.identification.m, kept.identification.n) == (2, 3)
    assert kept.pattern_score > 0.6


@pytest.mark.slow
def test_always_reports_both_readings_and_keeps_heavy_sand():
    from test_pipeline import _decode, _render

    rend = _render("clamped-membrane", 2, 3)
    st = run_stages(_decode(rend), rig=rend.rig, camera=rend.camera, polarity_check="always")
    pol = st.result.details["polarity"]
    assert (pol["segment"], pol["kept"]) == ("nodes", "nodes")
    assert [r["particles"] for r in pol["readings"]] == ["nodes", "antinodes"]
    assert pol["readings"][0]["pattern_score"] > pol["readings"][1]["pattern_score"] + 0.3
    assert (st.result.m, st.result.n, st.result.particles) == (2, 3, "nodes")
    assert "polarity_check" in st.result.details["timings_ms"]


def test_polarity_check_is_validated():
    with pytest.raises(ValueError, match="polarity_check"):
        run_stages(np.zeros((32, 32), np.uint8), polarity_check="sometimes")


@pytest.mark.slow
def test_run_stages_overrules_a_wrong_polarity_and_records_the_switch(monkeypatch):
    """Segmentation (made to) read heavy sand as powder: run_stages tries the other reading,
    keeps it (the true mode), reports both and carries the doubt into the confidence."""
    import chladni_vision.segment as seg
    from chladni_vision.pipeline import POLARITY_SWITCH_CONFIDENCE
    from test_pipeline import _decode, _render

    real = seg.segment

    def misread(*a, particles=None, **kw):
        return real(*a, particles="antinodes" if particles is None else particles, **kw)

    monkeypatch.setattr(seg, "segment", misread)
    rend = _render("clamped-membrane", 2, 3)
    st = run_stages(_decode(rend), rig=rend.rig, camera=rend.camera)
    res = st.result
    assert (res.status, res.m, res.n, res.particles) == ("ok", 2, 3, "nodes")
    pol = res.details["polarity"]
    assert (pol["segment"], pol["kept"]) == ("antinodes", "nodes")
    first = pol["readings"][0]
    assert first["particles"] == "antinodes" and (first["m"], first["n"]) != (2, 3)
    # the switch is recorded in the confidence's evidence (the old x0.5 in legacy_confidence);
    # the reported confidence is the confidence model's on that evidence
    from chladni_vision.confidence import predict

    ev = res.details["confidence"]["evidence"]
    assert ev["polarity_switched"] is True and ev["polarity_checked"] is True
    assert ev["legacy_confidence"] == pytest.approx(st.identification.confidence * POLARITY_SWITCH_CONFIDENCE,
                                                    abs=1e-9)
    assert res.confidence == pytest.approx(predict(ev), abs=1e-4)
    assert res.confidence > 0.2
