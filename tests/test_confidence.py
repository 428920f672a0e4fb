"""confidence.py: the fitted model file, its features, and what it says of clear and doubtful
readings (unit evidence, and renders end to end)."""
from __future__ import annotations

import json
import math

import pytest

from chladni_vision import confidence as C

#: Evidence of a clean reading: a sure label, every circle matched, the pattern and the sand clear.
CLEAN = {"label_posterior": 0.99, "second_label_posterior": 0.005, "model_posterior": 0.9,
         "counts_posterior": 0.99, "edge_posterior": 0.98, "fit_factor": 1.0, "m": 2, "n_predicted": 2,
         "n_measured": 2, "n_matched": 2, "n_missed_inner": 0, "n_strong_extra": 0, "max_z": 0.8,
         "mean_coverage": 1.0, "residual_excess_over_a": 0.0, "pattern_score": 0.75, "m_score_margin": 0.5,
         "counted_m": 2, "lone_doubt": None, "point_symmetry": 0.97, "order_lead": -0.4,
         "angular_purity": 0.9, "ellipticity_max": 0.01, "two_mode_gain": 0.0, "particles": "nodes",
         "contrast": 8.0, "polarity_switched": False, "polarity_checked": False, "colour": False,
         "rect_method": "markers", "legacy_confidence": 0.99, "polarity_margin": None}
#: A doubtful one: the label barely leads, a circle missed, the pattern and the sand weak, m
#: read where no diameter was traced.
DOUBTFUL = {**CLEAN, "label_posterior": 0.35, "second_label_posterior": 0.3, "counts_posterior": 0.4,
            "model_posterior": 0.3, "fit_factor": 0.02, "n_missed_inner": 1, "n_matched": 1, "max_z": 4.0,
            "residual_excess_over_a": 0.012, "pattern_score": 0.12, "m_score_margin": -0.4, "counted_m": 0,
            "contrast": 1.45, "legacy_confidence": 0.004, "two_mode_gain": 0.05, "order_lead": 0.05}


def test_model_file_loads_and_says_what_it_was_fitted_on():
    d = C.load_model()
    assert d["features"] and set(d["features"]) <= set(C.FEATURES)
    assert len(d["coef"]) == len(d["mean"]) == len(d["scale"]) == len(d["features"])
    assert all(s > 0 for s in d["scale"])
    sets = d["training_sets"]
    assert len(sets) >= 4 and sum(v["answered"] for v in sets.values()) >= 800


def test_every_feature_is_computed_finite_from_any_evidence():
    for ev in (CLEAN, DOUBTFUL, {}, {k: None for k in CLEAN}):
        f = C.features(ev)
        assert set(f) == set(C.FEATURES)
        assert all(math.isfinite(v) for v in f.values())


def test_clean_evidence_is_confident_and_doubtful_evidence_is_not():
    assert C.predict(CLEAN) >= 0.9
    assert C.predict(DOUBTFUL) <= 0.1


class _Reads(dict):
    """An evidence dict that records which keys a feature reads."""

    def __init__(self, *a):
        super().__init__(*a)
        self.read = set()

    def get(self, key, default=None):
        self.read.add(key)
        return super().get(key, default)


def _tmp_model(tmp_path, **change):
    d = {**C.load_model(), **change}
    p = tmp_path / "model.json"
    p.write_text(json.dumps(d))
    return p


def test_a_model_file_missing_a_feature_or_naming_an_unknown_one_is_an_error(tmp_path):
    d = C.load_model()
    with pytest.raises(C.ModelFileError, match="coef"):
        C.load_model(_tmp_model(tmp_path, coef=d["coef"][:-1]))
    with pytest.raises(C.ModelFileError, match="unknown"):
        C.load_model(_tmp_model(tmp_path, features=d["features"][:-1] + ["no_such_feature"]))
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({k: v for k, v in d.items() if k != "intercept"}))
    with pytest.raises(C.ModelFileError, match="intercept"):
        C.load_model(bad)


def _render_result(**kw):
    from test_pipeline import _decode, _render

    from chladni_vision import analyse

    rend = _render(**kw)
    return analyse(_decode(rend), rig=rend.rig, camera=rend.camera)


@pytest.mark.slow
def test_the_pipeline_records_every_input_of_the_model():
    """Each of the model's features reads only evidence that the pipeline records (a feature
    whose input was renamed or dropped would silently sit at its default)."""
    res = _render_result(model="clamped-membrane", m=2, n=3)
    assert res.status == "ok" and (res.m, res.n) == (2, 3)
    block = res.details["confidence"]
    ev = block["evidence"]
    for name in C.load_model()["features"]:
        tracker = _Reads(ev)
        C.FEATURES[name](tracker)
        assert tracker.read <= set(ev), f"{name} reads {sorted(tracker.read - set(ev))}, not recorded"
    assert res.confidence == pytest.approx(C.predict(ev), abs=1e-4)
    assert set(block["features"]) == set(C.load_model()["features"])
    assert res.confidence >= 0.8


@pytest.mark.slow
def test_a_clear_misreading_gets_a_low_confidence(monkeypatch):
    """Heavy sand forced to be read as powder, with no polarity check: the mode found between
    the lines is wrong, and the confidence says so."""
    import chladni_vision.segment as seg
    from chladni_vision.pipeline import run_stages
    from test_pipeline import _decode, _render

    real = seg.segment
    monkeypatch.setattr(seg, "segment", lambda *a, particles=None, **kw:
                        real(*a, particles=particles or "antinodes", **kw))
    rend = _render("free-membrane", 1, 2)
    res = run_stages(_decode(rend), rig=rend.rig, camera=rend.camera, polarity_check="never").result
    assert res.particles == "antinodes" and (res.m, res.n) != (1, 2)
    assert res.confidence <= 0.2


@pytest.mark.slow
def test_a_superposition_gets_a_low_confidence():
    res = _render_result(model="clamped-plate", m=2, n=2, superposition=(3, 1, 0.8, 40.0, 0.0))
    assert res.confidence <= (0.3 if res.status == "ok" else 0.1)


@pytest.mark.slow
def test_a_blank_plate_gets_no_confidence():
    res = _render_result(model="free-plate", m=2, n=1, grains=0)
    assert res.status != "ok" and res.confidence <= 0.1


def test_the_misread_cues_point_the_way_physics_gives():
    """The session-5 cues: another counts' pattern scoring as well as the reading's own, the
    radii fitting another m, a faint or partial circle, a weak diameter comb and a runner-up
    that differs in m each raise their feature from 0; the clean reading leaves them at 0."""
    clean = {**CLEAN, "pattern_rival": -0.25, "radii_lead": 2.0, "min_matched_coverage": 1.0,
             "m_score": 0.8, "second_counts_posterior": 0.0, "second_counts_m": 2,
             "min_matched_rel_strength": 1.0, "max_extra_rel_strength": 0.0}
    cues = {"pattern_rival": {"pattern_rival": 0.05}, "radii_other_m": {"radii_lead": -2.0},
            "partial_circle": {"min_matched_coverage": 0.4}, "weak_diameters": {"m_score": 0.2},
            "m_rival": {"second_counts_posterior": 0.3, "second_counts_m": 1},
            "circle_rival": {"second_counts_posterior": 0.3}, "extra_circle": {"max_extra_rel_strength": 0.8},
            "weak_circle": {"min_matched_rel_strength": 0.2}}
    f0 = C.features(clean)
    for name, change in cues.items():
        assert f0[name] == 0.0, name
        assert C.features({**clean, **change})[name] > 0.3, name
        assert C.SIGNS[name] == -1, name
    assert C.features({**clean, "radii_lead": None})["radii_other_m"] == 0.0
    assert C.features({**clean, "second_counts_posterior": 0.3})["m_rival"] == 0.0


#: The evidence recorded for dev2 bolted0000 (a centre-held (0, 2) on brass whose specular
#: streak was read as a lone diameter: free plate (1, 2), both circles exact, label posterior
#: 0.998): the centre-held (0, 2) pattern scores 0.09 better on the sand than the reading.
STREAK_MISREAD = {**CLEAN, "label_posterior": 0.99778, "second_label_posterior": 0.00205,
                  "counts_posterior": 0.99778, "fit_factor": 0.39654, "m": 1, "n_predicted": 2, "n_measured": 2,
                  "n_matched": 2, "max_z": 1.93454, "residual_excess_over_a": 0.01038, "pattern_score": 0.70394,
                  "m_score_margin": 0.22459, "counted_m": 1, "lone_doubt": 0.0, "point_symmetry": 0.84229,
                  "two_mode_gain": 0.01428, "contrast": 10.9, "second_counts_m": 0, "second_counts_circles": 2,
                  "second_counts_posterior": 0.00205, "radii_lead": -1.93, "pattern_rival": 0.08591}


def test_a_reading_whose_rival_pattern_fits_the_sand_better_is_not_confident():
    """The stored model doubts a sure label when the pattern check scores another counts'
    mode higher on the same sand (the five-feature model of session 4 gave it 0.94, above
    every set's 5th percentile of right answers)."""
    assert "pattern_rival" in C.load_model()["features"]
    assert C.predict(STREAK_MISREAD) <= 0.75
    # without the rival the same reading is sure, and the rival alone costs it >= 0.1
    # (refitted in session 9: 0.84 -> 0.69)
    no_rival = C.predict({**STREAK_MISREAD, "pattern_rival": -0.2})
    assert no_rival >= 0.8
    assert no_rival - C.predict(STREAK_MISREAD) >= 0.1
