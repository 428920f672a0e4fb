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
             legacy=None) -> dict:
    """The raw evidence of one reading (JSON scalars; None = not measured). ident: the kept
    identify.Identification; contrast: segment's details["contrast"]; switched: the other
    polarity's reading won; polarity: pipeline's details["polarity"] (None when only one
    reading was made); colour: the colour segmentation was used; legacy: the old product of
    hand-set factors (kept for comparison)."""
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
    return ev
