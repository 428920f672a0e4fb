"""The reported confidence: a calibrated P(the (m, n) read is right | evidence seen at inference).

``evidence()`` gathers, for one analysed photo, the raw numbers the confidence rests on
(identify's label posterior and fit, the pattern check, segmentation contrast, the polarity and
colour decisions, the rectification method); ``features()`` turns them into the model's inputs;
``predict()`` is a small logistic regression fitted by benchmarks/fit_confidence.py on the
benchmark sets and stored in data/confidence_model.json. Nothing here uses the truth.
"""
from __future__ import annotations

import functools
import json
import math
from pathlib import Path

MODEL_FILE = Path(__file__).with_name("data") / "confidence_model.json"


def _num(v):
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def evidence(ident, *, contrast=None, switched=False, polarity=None, colour=False, rect_method=None,
             legacy=None, rect_details=None) -> dict:
    """The raw evidence of one reading (JSON scalars; None = not measured). ident: the kept
    identify.Identification; contrast: segment's details["contrast"]; switched: the other
    polarity's reading won; polarity: pipeline's details["polarity"] (None when only one
    reading was made); colour: the colour segmentation was used; legacy: the old product of
    hand-set factors (kept for comparison); rect_details: the rectification's details (a
    rim-only pose: how it was chosen, the pattern's point-symmetry votes, a shadow outline)."""
    ev = {k: (v.item() if hasattr(v, "item") else v) for k, v in (getattr(ident, "evidence", None) or {}).items()}
    ev.update(contrast=_num(contrast), polarity_switched=bool(switched), polarity_checked=polarity is not None,
              colour=bool(colour), rect_method=rect_method, legacy_confidence=_num(legacy))
    margin = None
    readings = (polarity or {}).get("readings") or []
    if len(readings) == 2:
        kept = (polarity or {}).get("kept")
        sc = {r.get("particles"): _num(r.get("pattern_score")) for r in readings}
        other = [p for p in sc if p != kept]
        if other and sc.get(kept) is not None:
            margin = sc[kept] - (sc[other[0]] if sc[other[0]] is not None else -1.0)
    ev["polarity_margin"] = margin
    rd = rect_details or {}
    sym = rd.get("pose_symmetry")
    # (z0, z1, local margin 0, local margin 1): the vote for the kept pose (signed toward it)
    ev.update(rim_pose_choice=rd.get("pose_choice"), rim_shadow=rd.get("shadow"),
              rim_search=rd.get("rim_search"),
              rim_pose_vote=_num(abs(sym[0] + sym[1])) if sym is not None and len(sym) >= 2 else None)
    return ev


def _logit(p, eps: float = 1e-4) -> float:
    p = min(1.0 - eps, max(eps, float(p)))
    return math.log(p / (1.0 - p))


def _get(ev, key, default=0.0) -> float:
    v = _num(ev.get(key))
    return default if v is None else v


def _clip(x, lo, hi) -> float:
    return min(hi, max(lo, float(x)))


#: Candidate features: name -> f(evidence) -> float. Every input is bounded so that one odd
#: photo cannot swing the logit beyond what the fitted sets showed. The model file names the
#: ones it uses (benchmarks/fit_confidence.py chooses them by leave-one-set-out validation).
FEATURES = {
    # identify's posterior of the reported (m, n) and its lead over the runner-up label
    "logit_label": lambda ev: _logit(_get(ev, "label_posterior")),
    "log_label_lead": lambda ev: _clip(math.log(max(_get(ev, "label_posterior"), 1e-6))
                                       - math.log(max(_get(ev, "second_label_posterior"), 1e-6)), 0.0, 12.0),
    "logit_counts": lambda ev: _logit(_get(ev, "counts_posterior")),
    # log P(counts): 0 for a sure label, so (unlike the logit) a near-certain posterior cannot
    # outvote a bad fit
    "log_counts": lambda ev: _clip(math.log(max(_get(ev, "counts_posterior"), 1e-4)), -9.2, 0.0),
    "log_label": lambda ev: _clip(math.log(max(_get(ev, "label_posterior"), 1e-4)), -9.2, 0.0),
    # the same below a posterior of 0.95 only (above it the label is as sure as the rest allows)
    "counts_doubt": lambda ev: _clip(3.0 - _logit(_get(ev, "counts_posterior")), 0.0, 9.0) / 3.0,
    "logit_model": lambda ev: _logit(_get(ev, "model_posterior")),
    # identify's hand-set fit factors, as one product (log) and the old overall confidence
    "log_fit": lambda ev: _clip(math.log(max(_get(ev, "fit_factor", 1.0), 1e-4)), -9.2, 0.0),
    # the fit's loss beyond x0.37 (log_fit < -1), counted again: a reading that several
    # factors doubt at once is wrong far more often than one doubted a little by each
    "bad_fit": lambda ev: _clip(-1.0 - math.log(max(_get(ev, "fit_factor", 1.0), 1e-4)), 0.0, 4.0),
    "logit_legacy": lambda ev: _logit(_get(ev, "legacy_confidence")),
    # how well the image looks like the mode (verify.pattern_scores correlation)
    "pattern_score": lambda ev: _clip(_get(ev, "pattern_score"), -0.5, 1.0),
    # sand told from the bare plate: log of segment's contrast (sand side over mirror side)
    "log_contrast": lambda ev: _clip(math.log(max(_get(ev, "contrast", 10.0), 1.0)), 0.0, math.log(30.0)),
    "weak_contrast": lambda ev: _clip((1.8 - _get(ev, "contrast", 10.0)) / 0.5, 0.0, 1.0),
    # the circle fit
    "n_missed_inner": lambda ev: _clip(_get(ev, "n_missed_inner"), 0, 3),
    "n_strong_extra": lambda ev: _clip(_get(ev, "n_strong_extra"), 0, 3),
    "max_z_over3": lambda ev: _clip(_get(ev, "max_z") / 3.0, 0.0, 3.0),
    "residual_excess_pct": lambda ev: _clip(100.0 * _get(ev, "residual_excess_over_a"), 0.0, 3.0),
    "low_coverage": lambda ev: _clip(1.0 - _get(ev, "mean_coverage", 1.0), 0.0, 1.0),
    "no_circles": lambda ev: float(_get(ev, "n_predicted") == 0),
    "n_predicted": lambda ev: _clip(_get(ev, "n_predicted"), 0, 6),
    # no nodal line read but the rim itself (m = 0, no interior circle): the label rests on the
    # rim cue alone
    "rim_only_pattern": lambda ev: float(_get(ev, "m") == 0 and _get(ev, "n_predicted") == 0),
    # share of the measured circles that the mode leaves unexplained
    "unmatched_share": lambda ev: _clip(1.0 - _get(ev, "n_matched") / max(1.0, _get(ev, "n_measured")), 0.0, 1.0),
    "logit_edge": lambda ev: _logit(_get(ev, "edge_posterior")),
    # the diameters
    "m_score_margin": lambda ev: _clip(_get(ev, "m_score_margin"), -1.0, 1.0),
    "m_uncounted": lambda ev: float(_get(ev, "m") >= 1 and _get(ev, "counted_m", -1) >= 1
                                    and _get(ev, "counted_m", -1) != _get(ev, "m")),
    "m_unseen": lambda ev: float(_get(ev, "m") >= 1 and _get(ev, "counted_m", -1) == 0),
    "m_zero": lambda ev: float(_get(ev, "m") == 0),
    # few diameters (m = 0: 1, m = 1: 0.5, m >= 2: 0): an angular order read from one line or
    # from none is confirmed by nothing else (right 81-82 % of the time against 92-98 % for
    # m >= 2 on the five benchmark sets)
    "few_diameters": lambda ev: _clip((2.0 - _get(ev, "m")) / 2.0, 0.0, 1.0),
    "lone_doubt": lambda ev: _clip(_get(ev, "lone_doubt"), 0.0, 1.0),
    "order_lead": lambda ev: _clip(_get(ev, "order_lead"), 0.0, 0.3) / 0.1,
    "low_symmetry": lambda ev: _clip(0.8 - _get(ev, "point_symmetry", 1.0), 0.0, 0.5) / 0.3,
    "low_purity": lambda ev: _clip(0.5 - _get(ev, "angular_purity", 1.0), 0.0, 0.5) / 0.3,
    # a second mode, a non-round circle
    "two_mode_gain": lambda ev: _clip(_get(ev, "two_mode_gain"), 0.0, 0.14) / 0.07,
    "ellipticity": lambda ev: _clip(_get(ev, "ellipticity_max"), 0.0, 0.2) / 0.05,
    # the reading's decisions
    "antinodes": lambda ev: float(ev.get("particles") == "antinodes"),
    "polarity_switched": lambda ev: float(bool(ev.get("polarity_switched"))),
    "polarity_checked": lambda ev: float(bool(ev.get("polarity_checked"))),
    "polarity_margin": lambda ev: _clip(_get(ev, "polarity_margin", 1.0), -0.5, 1.0),
    "colour": lambda ev: float(bool(ev.get("colour"))),
    "rim_only": lambda ev: float(ev.get("rect_method") == "rim"),
    # session 5: what the misreads leave. The runner-up counts (m, interior circles): its
    # posterior when it differs from the reading by circles only (a circle missed or one too
    # many) and when it differs in m (a diameter too many or too few)
    "log_counts_lead": lambda ev: _clip(math.log(max(_get(ev, "counts_posterior"), 1e-6))
                                        - math.log(max(_get(ev, "second_counts_posterior"), 1e-6)), 0.0, 12.0),
    "circle_rival": lambda ev: _clip(_get(ev, "second_counts_posterior"), 0.0, 0.5) / 0.5
    * float(ev.get("second_counts_m") is not None and _get(ev, "second_counts_m", -1) == _get(ev, "m")),
    "m_rival": lambda ev: _clip(_get(ev, "second_counts_posterior"), 0.0, 0.5) / 0.5
    * float(ev.get("second_counts_m") is not None and _get(ev, "second_counts_m", -1) != _get(ev, "m")),
    # the weakest circle the label counts, against the pattern's strong lines (a spurious
    # circle is usually the faintest), and the least complete one
    "weak_circle": lambda ev: 0.0 if ev.get("min_matched_rel_strength") is None
    else _clip((0.5 - _get(ev, "min_matched_rel_strength")) / 0.5, 0.0, 1.0),
    "partial_circle": lambda ev: 0.0 if ev.get("min_matched_coverage") is None
    else _clip((0.8 - _get(ev, "min_matched_coverage")) / 0.5, 0.0, 1.0),
    # the strongest circle the label leaves unexplained (a missed nodal circle of the truth)
    "extra_circle": lambda ev: _clip(_get(ev, "max_extra_rel_strength"), 0.0, 1.0),
    # the diameters' own comb score for the reported m (m >= 1): a lone or faint diameter
    "weak_diameters": lambda ev: 0.0 if _get(ev, "m") < 1 or ev.get("m_score") is None
    else _clip((0.5 - _get(ev, "m_score")) / 0.5, 0.0, 1.0),
    # the radii fit another m better than the reported one (log-likelihood, bounded)
    "radii_other_m": lambda ev: _clip(-_get(ev, "radii_lead"), 0.0, 6.0) / 3.0,
    # another counts' nodal pattern looks as much like the sand as the reading's own
    "pattern_rival": lambda ev: 0.0 if ev.get("pattern_rival") is None
    else _clip(_get(ev, "pattern_rival") + 0.1, 0.0, 0.2) / 0.1,
    # ... and scores better than it: the sand looks more like a mode of other counts than
    # like the one read (right in 5 of 22 such readings of the five benchmark sets)
    "rival_pattern_wins": lambda ev: 0.0 if ev.get("pattern_rival") is None
    else _clip(_get(ev, "pattern_rival") / 0.05, 0.0, 1.0),
    # powder: another counts' mode explains the powder's own map about as well (verify.mound_scores)
    "mound_rival": lambda ev: 0.0 if ev.get("mound_rival") is None
    else _clip(_get(ev, "mound_rival") + 0.05, 0.0, 0.1) / 0.1,
    # a rim-only pose the pattern's symmetry did not decide (the optical-axis guess), a rim
    # found as a shadow's outline or in colour only
    "rim_pose_guess": lambda ev: float(ev.get("rect_method") == "rim"
                                       and ev.get("rim_pose_choice") == "optical axis nearest the plate centre"),
    "rim_shadow": lambda ev: float(ev.get("rect_method") == "rim" and bool(ev.get("rim_shadow"))),
    "rim_colour": lambda ev: float(ev.get("rect_method") == "rim" and ev.get("rim_search") == "colour"),
}


#: The sign each feature's coefficient may take (+1: evidence for the reading, -1: against it,
#: 0: either). The fit is held to these signs so that no feature can learn a quirk of the
#: training renders backwards (a better pattern score never lowers the confidence).
SIGNS = {"logit_label": 1, "log_label_lead": 1, "logit_counts": 1, "log_counts": 1, "log_label": 1, "counts_doubt": -1, "logit_model": 1, "log_fit": 1, "bad_fit": -1,
         "logit_legacy": 1, "pattern_score": 1, "log_contrast": 1, "weak_contrast": -1,
         "n_missed_inner": -1, "n_strong_extra": -1, "max_z_over3": -1, "residual_excess_pct": -1,
         "low_coverage": -1, "no_circles": 0, "n_predicted": 0, "rim_only_pattern": -1,
         "unmatched_share": -1, "logit_edge": 1, "m_score_margin": 1, "m_uncounted": -1, "m_unseen": -1,
         "m_zero": 0, "few_diameters": -1, "lone_doubt": -1, "order_lead": -1, "low_symmetry": -1, "low_purity": -1,
         "two_mode_gain": -1, "ellipticity": -1, "antinodes": -1, "polarity_switched": -1,
         "polarity_checked": -1, "polarity_margin": 1, "colour": -1, "rim_only": -1,
         "log_counts_lead": 1, "circle_rival": -1, "m_rival": -1, "weak_circle": -1, "partial_circle": -1,
         "extra_circle": -1, "weak_diameters": -1, "radii_other_m": -1, "pattern_rival": -1, "rival_pattern_wins": -1, "mound_rival": -1, "rim_pose_guess": -1, "rim_shadow": -1, "rim_colour": -1}


def features(ev: dict, names=None) -> dict:
    """{name: value} of the candidate features (or of ``names``) for one evidence dict."""
    return {k: float(FEATURES[k](ev or {})) for k in (names or FEATURES)}


class ModelFileError(ValueError):
    """The confidence model file is missing a field or names an unknown feature."""


@functools.lru_cache(maxsize=4)
def load_model(path=MODEL_FILE) -> dict:
    """The fitted model: {"features": [...], "mean": [...], "scale": [...], "coef": [...],
    "intercept": b, ...}; ModelFileError naming the file and field when malformed."""
    try:
        d = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise ModelFileError(f"{path}: cannot read the confidence model ({exc})") from exc
    for key in ("features", "mean", "scale", "coef", "intercept"):
        if key not in d:
            raise ModelFileError(f"{path}: field {key!r} is missing")
    names = list(d["features"])
    for key in ("mean", "scale", "coef"):
        if len(d[key]) != len(names):
            raise ModelFileError(f"{path}: field {key!r} has {len(d[key])} values for {len(names)} features")
    unknown = [n for n in names if n not in FEATURES]
    if unknown:
        raise ModelFileError(f"{path}: field 'features' names unknown features {unknown}")
    return d


def predict(ev: dict, model: dict | None = None) -> float:
    """P(the reported (m, n) is right | evidence), the model's logistic output in (0, 1)."""
    d = model or load_model()
    f = features(ev, d["features"])
    z = float(d["intercept"]) + sum(c * (f[n] - mu) / s for n, c, mu, s in
                                    zip(d["features"], d["coef"], d["mean"], d["scale"]))
    return 1.0 / (1.0 + math.exp(-_clip(z, -30.0, 30.0)))
