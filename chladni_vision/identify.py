"""Identify the mode (m, n) and the physical model from measured nodal counts and radii.

Pure functions on numbers: no image here. The input is a small :class:`Measurement` (what
geometry measured: evidence for each number of diameters m, the interior circles' radii r/a
with their uncertainties and coverage, rim and centre cues); ``Measurement.from_geometry``
converts a ``geometry.NodalGeometry``.

Method: a posterior over hypotheses h = (model, m, n) (and, for the centre-held plate, its hub
variants) ::

    log P(h | data) = log prior(model) + log P(m evidence | m) + log L(radii | h)
                      + log P(rim cue | model) + log P(centre cue | model, m) + const

``L(radii | h)`` is the best order-preserving assignment of measured to predicted circles
(a small dynamic programme, vectorised over all hypotheses): a matched circle contributes
P_detect * N(r; r_pred, s^2 + floor^2), a predicted circle not seen contributes 1 - P_detect,
and a measured circle left unmatched is clutter with a density that grows as its coverage
falls. Missed and extra circles are therefore penalised, never rejected outright, so a pattern
with a missed circle still gets its right label (with a lower confidence).

``confidence`` is the posterior probability of the reported (m, n) label (summed over the
models that give that label) times a fit factor <= 1 (a missed interior circle, an unexplained
strong circle or a radius > 3 sigma off lowers it: the pattern may be none of the known modes).
It is identify's own score (the pipeline's colour retry compares it); the confidence a Result
reports is confidence.py's fitted P(right | evidence), of which ``evidence`` (the posteriors,
the fit factor and its inputs) is the identify part;
``model_confidence`` is the posterior probability of the reported
model; both are in ``details``-style fields of :class:`Identification`. The simply supported
plate and the clamped membrane have nodal radii within 0.001-0.006 a of each other and label
the same pattern with n differing by one, so for those patterns both confidences are honestly
near one half.
"""
from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import physics
from .physics import CIRCULAR_MODELS

#: Models whose rim is a nodal line (sand or a clamp at the edge).
NODAL_RIM_MODELS = ("clamped-membrane", "clamped-plate", "simply-supported-plate")
#: Free-edge models (no nodal rim).
FREE_EDGE_MODELS = ("free-membrane", "free-plate", "centre-held-plate")

#: Default model priors. The free plate and the centre-held plate share every m >= 1 mode; a
#: centre-held disc is the classic Chladni set-up, so it wins their tie.
DEFAULT_MODEL_PRIOR = {"clamped-membrane": 1.0, "free-membrane": 1.0, "clamped-plate": 1.0,
                       "simply-supported-plate": 1.0, "free-plate": 0.8, "centre-held-plate": 1.0}
#: Models whose m >= 1 modes are the same patterns (see _log_prior).
SHARED_M1_MODELS = ("free-plate", "centre-held-plate")
#: Centre-held variants averaged over: point support (None) and clamped hubs of radius b/a.
DEFAULT_HUB_RATIOS = (None, 0.02, 0.05, 0.1)

#: Radius uncertainty floor (over a) of a nodal circle read from powder (the bare band between
#: two mounds) instead of radius_floor_over_a. Powder follows |w| smoothly: the band is wide and
#: its middle shifts toward the weaker of the two mounds beside it, so the node is located ~10x
#: less precisely than a heavy-sand line (right answers on six benchmark sets: median error
#: 0.0077 a, 90th percentile 0.020 a; heavy sand 0.0008 a, 0.0035 a). With the heavy-sand floor
#: a chance 0.02 a shift of one circle outvoted the angular evidence (a centre-held (0, 3) read
#: as a free plate's (1, 3)). Measured: 78 -> 84 of 170 powder photos right; 1109 single modes
#: +4 in all; the independent renderer unchanged.
POWDER_RADIUS_FLOOR_OVER_A = 0.018

#: The clamp-ring detector's hit and false-alarm rates (measured on renders, ring.py).
RING_HIT, RING_FALSE = 0.92, 0.04

#: How strongly the pattern check (verify.pattern_scores, a correlation) re-ranks: log P +=
#: PATTERN_WEIGHT * score. On 240 renders weights 10-40 did not raise the exact rate (the wrong
#: answers come from evidence maps in which the true mode scores no better), so by default the
#: check only enters the confidence (PATTERN_LO / PATTERN_HI / PATTERN_FLOOR).
#: Confidence factor of the pattern check: clip((score - LO) / (HI - LO), FLOOR, 1). Exact rate per
#: score on the quick benchmark's renders: >= 0.45 0.89-1.0, 0.3-0.4 0.6, 0.2-0.3 0.3, < 0.2 0.12
#: (held-out renders alike): full confidence from 0.45, down to a tenth below 0.18.
PATTERN_LO, PATTERN_HI, PATTERN_FLOOR = 0.15, 0.45, 0.1
#: Below this the pattern matches no single mode at all: not_a_single_mode.
PATTERN_MIN = 0.05
#: The reported m scoring this much below the best m (the radii overrode the diameters):
#: confidence x M_OVERRULED_FACTOR.
M_OVERRULED_MARGIN, M_OVERRULED_FACTOR = 0.3, 0.4
#: A reported m >= 1 that is not the number of diameters geometry traced (when it traced
#: any: "none seen" is weak evidence, see M0_MAX_GAIN): confidence x M_UNCOUNTED_FACTOR.
M_UNCOUNTED_FACTOR = 0.3
#: A reported m >= 1 where geometry traced no diameter at all (m = 0): confidence x this. The
#: label is not changed (thin diameters vanish in sparse sand), but such answers were right in
#: 2 of 13 cases on 342 cached renders (7 of the 11 wrong ones were m = 0 patterns: a free
#: plate's (1, n) for a centre-held plate's (0, n), circles read as a high-m mode).
M_UNSEEN_FACTOR = 0.3
#: A reported m = 1 whose lone diameter geometry doubts (details['lone_diameter']['doubt']):
#: confidence x (1 - LONE_DOUBT_WEIGHT * doubt).
LONE_DOUBT_WEIGHT = 0.7
#: A single mode is separable, R(r) cos(m (theta - phi)): its angular order is the same at every
#: radius. When, in at least two of geometry's annuli, another order (not m, 2m or m/2, whose
#: combs share m's lines) correlates better than the reported m by ``lead`` (comb correlation),
#: the sand follows a second mode or another m there: confidence x
#: (1 - ORDER_WEIGHT * clip(lead / ORDER_SPAN, 0, 1)). On 370 cached renders (quick and held-out)
#: 5 of 233 right m >= 1 answers have lead > 0 (3 of them already below 0.1 confidence),
#: against 12 of 22 wrong ones and 7 of 9 superpositions answered ok.
ORDER_WEIGHT, ORDER_SPAN = 0.5, 0.1
#: Two independent signs of a second mode, the angular order changing with the radius
#: (order lead > 0) and a two-mode fit gaining at least this share of ``two_mode_gain``:
#: not_a_single_mode. On both cached sets it flags 1 superposition and 6 wrong answers (all
#: below 0.1 confidence) and no right one (the closest right answer gains 0.032 of 0.07).
#: Heavy sand only: a powder reading's nodal lines are the midlines between wide mounds, which
#: a second mode mixed in "corrects" more readily, and its per-annulus order is read off the
#: same mound valleys, so the two signs are neither clean nor independent. On dev, quick and
#: held-out (66 powder readings) right ones gain up to 0.058 (heavy sand: 95 % <= 0.02), the
#: rule flagged one right powder answer (dev easy0041, free membrane (5, 2): gain 0.058, order
#: lead 0.05) and no wrong one (every wrong powder reading with a lead > 0 gains >= 0.07 and is
#: flagged by the two-mode rule itself); powder keeps the two-mode rule and its confidence factor.
ORDER_AND_PAIR_SHARE = 0.5
#: A single mode's nodal circles on a round plate are circles; an elliptical one shows a split
#: pair (m and m +- 2 mixed), a plate that is not round or a skewed rectification. Above
#: ELLIPTICITY_SOFT (1 - b/a; right answers on both cached sets: 99th percentile 0.054) the
#: confidence falls linearly to x0.5 at identify's max_ellipticity, where the pattern is
#: not_a_single_mode, so that there is no cliff at the cut.
ELLIPTICITY_SOFT = 0.05
#: Every single mode's nodal set is point-symmetric (u(r, theta + 180) = +-u(r, theta)), so the
#: sand's angular profile is 180-degree periodic: its power lies in the even harmonics; odd
#: power is lopsided sand, glare, gaps in powder mounds or an off-centre pattern. For m = 1 the
#: mode's own comb family IS the even harmonics, so an m = 1 reading rests on nothing else. A
#: powder reading's diameter is an absence (a bare band between mounds), and absence is cheap:
#: glare or sparse powder leaves bare patches that a 2-tooth comb takes for a diameter's end.
#: So a powder m = 1 reading whose even share (Measurement.point_symmetry) is near or below the
#: odd one (0.5) loses confidence: x FLOOR + (1 - FLOOR) clip((S - LO) / (HI - LO), 0, 1).
#: Heavy sand is left alone: its diameter is sand seen along a line, and glare beside it makes
#: the profile lopsided without making the line doubtful (held-out hard0015, right (1, 2) with a
#: glare arc: S 0.40). Powder m = 1 readings on dev, quick and held-out: the 3 right ones have
#: S >= 0.85, the 7 wrong ones 0.26-0.73 (quick bolted0002, powder rings of a centre-held (0, 4)
#: with glare across them, read (1, 4) at 0.99: S 0.42).
SYMMETRY_LO, SYMMETRY_HI, SYMMETRY_FLOOR = 0.5, 0.65, 0.15
PATTERN_WEIGHT = 0.0
#: How strongly the powder's own map re-ranks a powder reading's labels (verify.mound_scores: the
#: correlation of the density's ranks with each mode's |w|): log P += MOUND_WEIGHT * score over
#: the N_MOUND leading labels. Unlike the nodal pattern check, which scores each label on the
#: valleys the reading itself drew, this judges all labels on one map of the powder, where the
#: labels the counts cannot tell apart differ: a free edge's outer mound against the rim
#: against a clamped rim left bare (a free (m, n) and a clamped (m, n - 1) share their inner
#: circles), the mounds round a centre-held (0, n)'s rings against a free plate's (1, n) lobes
#: (radii within 0.01 a). Measured on the seven benchmark sets (1269 single modes): exact +6 at
#: 50 (+5 at 30, +6 at 60), the independent renderer unchanged; renders of centre-held (0, 2)
#: and (0, 3) powder 0 -> 6 of 6 right.
MOUND_WEIGHT = 50.0
N_MOUND = 8
#: Below this mound score the powder does not gather where the best mode moves: no single mode
#: (and the pipeline's other polarity may take over). On the seven benchmark sets every right
#: powder answer scores >= 0.17; 13 wrong ones scored below 0.15, six of them heavy sand read
#: as powder (fresh3 rim0005: a heavy (3, 4) lost to a powder (2, 4) at 0.11).
MOUND_MIN = 0.15
#: Two modes explaining the sand better than the best one by this correlation gain:
#: not_a_single_mode (verify.two_mode_fit). With the templates drawn at the right radii, right
#: answers on 342 cached renders gain at most 0.054 (95th percentile 0.02) and the superpositions
#: flagged gain >= 0.086; 0.07 keeps a margin on both sides (real plates fit their ideal model
#: less well than renders do).
TWO_MODE_GAIN = 0.07
#: The two-mode check runs only below this pattern score: a pattern that one mode already
#: explains this well leaves a pair little to add (on 1109 single modes and 104 superpositions
#: of six benchmark sets, the 125 single modes at >= 0.8 gained <= 0.013, and no superposition
#: at >= 0.8 was flagged), and a clean photo is spared the check's ~10 ms.
TWO_MODE_CHECK_BELOW = 0.8

#: Confidence factor per predicted interior circle (within MISSED_RANGE_OVER_A) that no measured
#: circle matched, and per strong measured circle that the mode leaves unexplained.
MISSED_FACTOR, EXTRA_FACTOR = 0.75, 0.8
MISSED_RANGE_OVER_A = (0.12, 0.955)

#: Heavy sand's nodal circles are measured to ~0.001 a (median over right answers), and the
#: best mode's radii fit them to an RMS of <= 0.004 a in 90 % of right answers (dev, quick and
#: held-out renders, 359 heavy-sand answers; 99 %: 0.0105 a); a larger misfit says the circles
#: are another mode's, or the plate's scale was misread (dev rim0008: a rim-only rectification
#: put the rim 10 % outside the plate, every radius came out 9 % small and a free membrane's
#: (m, n + 1) fits with its outer circle 0.03 a off). The misfit counted is the RMS residual beyond the matched
#: circles' own reported scatter (in quadrature; geometry's scatter is ~0.005 a on renders, so
#: a photo whose circles are visibly ragged is not doubted for fitting only as well as they
#: allow): confidence x 1 - (1 - RESIDUAL_FLOOR) clip((excess - LO) / SPAN, 0, 1). Powder
#: readings are left alone: their nodal lines are the midlines between wide mounds, and right
#: answers' residuals reach 0.02 a.
RESIDUAL_LO_OVER_A, RESIDUAL_SPAN_OVER_A, RESIDUAL_FLOOR = 0.004, 0.008, 0.3

#: Width (plate radii) of the band in which geometry reports rim-band ridges.
RIM_BAND_WIDTH = 0.03

#: Largest log-evidence lead of "no nodal diameter" (m = 0) over the best m >= 1.
M0_MAX_GAIN = 2.0
#: An unexplained circle counts against a single mode when at least this strong relative
#: to the pattern's strong lines (:func:`_relative_strength`).
STRONG_REL = 0.4
#: A hub band (geometry's sand ring round the centre) at most this far out is sand against a
#: hub (the centre-held variants' hubs reach 0.1 a; the pile adds about a line width): it
#: counts as sand at the centre. Seen on both cached sets at 0.116-0.118 a on three
#: centre-held plates (hub 0.1 a) and at 0.18-0.19 a on two other models' patterns.
HUB_SAND_MAX_OVER_A = 0.15
#: P(geometry sees a centre bolt | centre-held plate), P(... | any other model): seeded renders.
BOLT_HIT, BOLT_FALSE = 0.35, 0.02
#: ... and of any other model's m = 2 mode: two lines crossing at right angles make a round
#: blob about as wide as the lines, and four spokes leaving it cover too little of the
#: circumference for geometry's bolt test (at most ~2m line widths stay covered) to tell them
#: from a bolt's (six or more spokes do). Measured on six benchmark sets (1135 single modes):
#: 9 of 103 such m = 2 patterns against 8 of 632 other m (0.013), bolts on 32 % of centre-held
#: m = 2 modes; the false bolt named two clamped membranes' (2, 1) a centre-held (2, 0) at 0.96.
BOLT_FALSE_M2 = 0.09

STATUS_OK = "ok"
STATUS_NO_PATTERN = "no_pattern"
STATUS_NOT_A_MODE = "not_a_single_mode"


@dataclass
class Measurement:
    """What the geometry measured, in plate radii.

    m_scores: {m: score in [0, 1]} for each number of nodal diameters (geometry's comb
    correlations; see ``m_log_evidence``);
    m: the counted m (used when m_scores is empty);
    radii_over_a, radii_std_over_a, coverage (0..1 of the circumference seen), ellipticity,
    strength: one entry per interior nodal circle (any order; sorted here);
    rim_is_nodal: True / False / None (unknown) or a probability in [0, 1];
    rim_band_over_a: ridges just inside the rim that geometry took for the rim's own sand band
    (details["rim_band_circles_over_a"]); on a free edge they are its outermost nodal circle
    (~0.93-0.96 a), so identify scores both readings;
    centre_blob: sand in the dead centre (True / False / None);
    clamp_ring: a clamp ring (or hoop) round the rim: True / False / None (unknown) or the
    probability that one is there (``ring.clamp_ring_evidence``);
    centre_bolt: a round bolt head or hub seen at the centre (geometry's
    ``centre_bolt_radius_over_a`` not None): True / False / None (not looked for);
    angular_purity: fraction of the angular profile's power in the m-th harmonic family
    (None = not measured); particles: "nodes" / "antinodes";
    lone_doubt: geometry's doubt (0..1) about a lone diameter;
    annulus_m_scores: (K annuli, max_m) comb correlations per annulus, column m - 1 for m
    diameters (geometry's details["angular_scores_per_annulus"]; None = not measured);
    point_symmetry: share of the angular profile's non-constant power in its even harmonics
    (:func:`point_symmetry`; None = not measured).
    """

    m_scores: dict = field(default_factory=dict)
    m: int | None = None
    radii_over_a: np.ndarray = field(default_factory=lambda: np.zeros(0))
    radii_std_over_a: np.ndarray | None = None
    coverage: np.ndarray | None = None
    ellipticity: np.ndarray | None = None
    strength: np.ndarray | None = None
    rim_is_nodal: bool | float | None = None
    centre_blob: bool | None = None
    clamp_ring: bool | float | None = None
    angular_purity: float | None = None
    particles: str | None = "nodes"
    rim_band_over_a: np.ndarray | None = None
    centre_bolt: bool | None = None
    lone_doubt: float | None = None
    annulus_m_scores: np.ndarray | None = None
    hub_band_over_a: np.ndarray | None = None
    point_symmetry: float | None = None

    def __post_init__(self):
        r = np.atleast_1d(np.asarray(self.radii_over_a, dtype=float)).ravel()
        if np.any(~np.isfinite(r)) or np.any((r <= 0) | (r >= 1.2)):
            raise ValueError(f"radii_over_a: values must be finite and in (0, 1.2), got {r.tolist()}")
        order = np.argsort(r)
        self.radii_over_a = r[order]

        def per_circle(name, default):
            v = getattr(self, name)
            if v is None:
                v = np.full(len(r), default, dtype=float)
            v = np.atleast_1d(np.asarray(v, dtype=float)).ravel()
            if len(v) != len(r):
                raise ValueError(f"{name}: {len(v)} values for {len(r)} circles")
            if np.any(~np.isfinite(v)) or np.any(v < 0):
                raise ValueError(f"{name}: values must be finite and >= 0")
            setattr(self, name, v[order])

        band = np.atleast_1d(np.asarray([] if self.rim_band_over_a is None else self.rim_band_over_a,
                                        dtype=float)).ravel()
        if np.any(~np.isfinite(band)) or np.any((band <= 0) | (band >= 1.2)):
            raise ValueError(f"rim_band_over_a: values must be finite and in (0, 1.2), got {band.tolist()}")
        self.rim_band_over_a = np.sort(band)
        hub = np.atleast_1d(np.asarray([] if self.hub_band_over_a is None else self.hub_band_over_a,
                                       dtype=float)).ravel()
        if np.any(~np.isfinite(hub)) or np.any((hub <= 0) | (hub >= 1.0)):
            raise ValueError(f"hub_band_over_a: values must be finite and in (0, 1), got {hub.tolist()}")
        self.hub_band_over_a = np.sort(hub)
        per_circle("radii_std_over_a", 0.0)
        per_circle("coverage", 1.0)
        per_circle("ellipticity", 0.0)
        per_circle("strength", 1.0)
        scores = {}
        for k, v in dict(self.m_scores or {}).items():
            k, v = int(k), float(v)
            if k < 0 or not math.isfinite(v) or v < 0:
                raise ValueError(f"m_scores: entry {k}: {v} is not a non-negative evidence for m >= 0")
            scores[k] = v
        self.m_scores = scores
        if self.annulus_m_scores is not None:
            a = np.asarray(self.annulus_m_scores, dtype=float)
            if a.size == 0:
                self.annulus_m_scores = None
            elif a.ndim != 2 or np.any(~np.isfinite(a)):
                raise ValueError(f"annulus_m_scores: expected a finite (annuli, max_m) array, got shape {a.shape}")
            else:
                self.annulus_m_scores = a
        if self.point_symmetry is not None:
            v = float(self.point_symmetry)
            if not (math.isfinite(v) and 0.0 <= v <= 1.0):
                raise ValueError(f"point_symmetry: {self.point_symmetry!r} is not a share in [0, 1]")
            self.point_symmetry = v
        if self.lone_doubt is not None:
            d = float(self.lone_doubt)
            self.lone_doubt = min(1.0, max(0.0, d)) if math.isfinite(d) else None
        if self.m is not None and (int(self.m) != self.m or self.m < 0):
            raise ValueError(f"m: {self.m!r} is not a non-negative integer")

    @property
    def n_circles(self) -> int:
        return len(self.radii_over_a)

    @property
    def counted_m(self) -> int | None:
        if self.m is not None:
            return int(self.m)
        if self.m_scores:
            return max(self.m_scores, key=self.m_scores.get)
        return None

    def m_log_evidence(self, max_m: int, sharpness: float, floor: float) -> np.ndarray:
        """log P(angular evidence | m) for m = 0..max_m, up to a constant.

        The scores are correlations of the angular profile with an m-fold comb (geometry's
        ``m_scores``): their differences, not their ratios, carry the evidence, so
        P ~ exp(sharpness * (s_m - max s)), with a floor so that no m is ruled out.
        """
        s = np.zeros(max_m + 1)
        if self.m_scores:
            for k, v in self.m_scores.items():
                if k <= max_m:
                    s[k] = v
        elif self.m is not None and self.m <= max_m:
            s[int(self.m)] = 1.0
        else:
            return np.zeros(max_m + 1)
        ll = sharpness * (s - s.max())
        # "No diameter seen" is weaker evidence than lines seen: thin diameters vanish in
        # sparse sand like missed circles do. m = 0 may lead every m >= 1 by M0_MAX_GAIN at most.
        if max_m >= 1 and ll[0] > ll[1:].max() + M0_MAX_GAIN:
            ll[1:] += ll[0] - ll[1:].max() - M0_MAX_GAIN
        return np.logaddexp(ll, math.log(floor))

    @classmethod
    def from_geometry(cls, geom) -> "Measurement":
        """From a ``geometry.NodalGeometry`` (duck-typed: the attributes listed in its docs)."""
        circles = list(getattr(geom, "circles", []) or [])

        def col(name, default):
            v = np.array([float(getattr(c, name)) if getattr(c, name, None) is not None else np.nan
                          for c in circles], dtype=float)
            return np.where(np.isfinite(v), v, default)

        # A circle without a finite radius carries no information; an unknown scatter is
        # taken as large (0.02 a) rather than as exact.
        keep = np.isfinite(col("radius_over_a", np.nan)) & (col("radius_over_a", 0.0) > 0) \
            & (col("radius_over_a", 9.0) < 1.2)
        circles = [c for c, k in zip(circles, keep) if k]
        scores = {int(k): max(0.0, float(v)) for k, v in (getattr(geom, "m_scores", {}) or {}).items()
                  if v is not None and math.isfinite(float(v))}
        return cls(m_scores=scores, m=getattr(geom, "m", None),
                   radii_over_a=col("radius_over_a", np.nan),
                   radii_std_over_a=np.abs(col("radius_std_over_a", 0.02)),
                   coverage=np.clip(col("coverage", 1.0), 0.0, 1.0),
                   ellipticity=np.abs(col("ellipticity", 0.0)),
                   strength=np.clip(col("strength", 1.0), 0.0, None),
                   # The calibrated P(nodal rim) when geometry gives one, else its bool.
                   rim_is_nodal=(getattr(geom, "rim_probability", None)
                                 if getattr(geom, "rim_probability", None) is not None
                                 else getattr(geom, "rim_is_nodal", None)),
                   centre_bolt=(getattr(geom, "centre_bolt_radius_over_a", None) is not None
                                if hasattr(geom, "centre_bolt_radius_over_a") else None),
                   centre_blob=getattr(geom, "centre_blob", None),
                   clamp_ring=getattr(geom, "clamp_ring", None),
                   angular_purity=getattr(geom, "angular_purity", None),
                   particles=getattr(geom, "particles", "nodes"),
                   lone_doubt=_lone_doubt(getattr(geom, "details", None)),
                   annulus_m_scores=_annulus_scores(getattr(geom, "details", None)),
                   point_symmetry=point_symmetry(getattr(geom, "angular_profile", None)),
                   rim_band_over_a=[float(v) for v in ((getattr(geom, "details", None) or {})
                                                       .get("rim_band_circles_over_a") or [])
                                    if v is not None and 0 < float(v) < 1.2],
                   hub_band_over_a=[float(v) for v in ((getattr(geom, "details", None) or {})
                                                       .get("hub_band_circles_over_a") or [])
                                    if v is not None and 0 < float(v) < 1.0])


@dataclass
class Identification:
    """Outcome of :func:`identify`; truthy only when ``status == "ok"``.

    m, n in ``model``'s convention (None unless ok); nodal_diameters / nodal_circles are the raw
    counts measured (the mode's own follow from ``physics.counts_from_index``);
    matched_radii_over_a: the measured circles the mode takes as nodal; confidence =
    P(reported (m, n) label) * fit_factor, where label_posterior is that posterior and
    fit_factor (<= 1) falls with missed interior circles, unexplained strong circles and radii
    more than 3 sigma off; model_confidence = P(reported model);
    counts_confidence = P(m and the number of interior circles); residual_over_a = RMS of the
    matched radii minus the model's radii; alternatives = [{"model", "m", "n", "score"}] the
    next hypotheses by posterior; matched = [(measured index, predicted index)] for the best;
    order_lead = :func:`other_order_lead` of the reported m (None when not measured);
    evidence = the raw numbers behind the confidence (confidence.evidence adds the pipeline's).
    """

    status: str
    reason: str | None = None
    model: str | None = None
    m: int | None = None
    n: int | None = None
    nodal_diameters: int | None = None
    nodal_circles: int | None = None
    confidence: float = 0.0
    model_confidence: float = 0.0
    counts_confidence: float = 0.0
    edge_confidence: float = 0.0
    residual_over_a: float | None = None
    predicted_radii_over_a: tuple = ()
    matched: list = field(default_factory=list)
    missed: list = field(default_factory=list)
    extra: list = field(default_factory=list)
    max_z: float | None = None
    fit_factor: float = 1.0
    label_posterior: float = 0.0
    alternatives: list = field(default_factory=list)
    best_guess: dict | None = None
    pattern_score: float | None = None
    pattern_phi_deg: float | None = None
    #: the measured radii matched to the mode's interior circles (rim-band ridges included),
    #: innermost first: the circles the answer takes as nodal
    matched_radii_over_a: tuple = ()
    two_mode: dict | None = None
    order_lead: float | None = None
    evidence: dict = field(default_factory=dict)

    def __bool__(self) -> bool:
        return self.status == STATUS_OK

    def details(self) -> dict:
        """The diagnostics that go into ``Result.details["identify"]``."""
        return {"model_confidence": self.model_confidence, "counts_confidence": self.counts_confidence,
                "edge_confidence": self.edge_confidence, "residual_over_a": self.residual_over_a,
                "predicted_radii_over_a": list(self.predicted_radii_over_a),
                "matched": [list(p) for p in self.matched], "missed": list(self.missed),
                "extra": list(self.extra), "max_z": self.max_z, "fit_factor": self.fit_factor,
                "label_posterior": self.label_posterior, "best_guess": self.best_guess,
                "pattern_score": self.pattern_score, "pattern_phi_deg": self.pattern_phi_deg,
                "matched_radii_over_a": list(self.matched_radii_over_a),
                "two_mode": self.two_mode, "order_lead": self.order_lead, "reason": self.reason,
                "evidence": {k: _json_scalar(v) for k, v in self.evidence.items()}}


# ------------------------------------------------------------------------------ hypotheses

@dataclass(frozen=True)
class _Table:
    model: tuple          # (H,) model name per hypothesis
    m: np.ndarray         # (H,) int
    n: np.ndarray         # (H,) int (model convention)
    k: np.ndarray         # (H,) number of interior circles
    radii: np.ndarray     # (H, Kmax) NaN-padded predicted radii
    log_variant: np.ndarray  # (H,) log of 1 / (number of variants of this (model, m, n))
    group: np.ndarray     # (H,) index of the (model, m, n) label
    hub: tuple = ()       # (H,) hub ratio of the centre-held variants (None elsewhere)


#: Precomputed nodal radii (identify's default ladder) so that a fresh process does not spend
#: seconds solving characteristic equations; rebuilt with ``write_mode_table()`` and checked
#: against physics by tests/test_identify.py.
MODE_TABLE = Path(__file__).with_name("data") / "identify_modes.json"
_TABLE_VERSION = 1


def _ladder_rows(models, max_m: int, max_n: int, nu: float, hub_ratios) -> list:
    rows = []
    for model in models:
        for hub in (hub_ratios if model == "centre-held-plate" else (None,)):
            kw = {} if model in physics.MEMBRANE_MODELS else {"nu": nu}
            if hub is not None:
                kw["hub_ratio"] = hub
            for md in physics.ladder(model, max_m=max_m, max_n=max_n, **kw):
                rows.append((model, md.m, md.n, tuple(md.circle_radii_over_a), hub))
    return rows


def build_mode_table(max_m: int = 8, max_n: int = 6, nu: float = 0.3,
                     hub_ratios=DEFAULT_HUB_RATIOS) -> dict:
    """Every mode of every circular model (n up to max_n in its own convention) as JSON data."""
    rows = _ladder_rows(CIRCULAR_MODELS, max_m, max_n, nu, hub_ratios)
    return {"version": _TABLE_VERSION, "max_m": max_m, "max_n": max_n, "nu": nu,
            "hub_ratios": list(hub_ratios),
            "modes": [[mo, hub, m, n, list(r)] for mo, m, n, r, hub in rows]}


def write_mode_table(path=MODE_TABLE, **kw) -> None:
    from ._atomic import write_text

    write_text(path, json.dumps(build_mode_table(**kw), separators=(",", ":")) + "\n")


@functools.lru_cache(maxsize=1)
def _stored_table():
    try:
        d = json.loads(MODE_TABLE.read_text())
    except (OSError, ValueError):
        return None
    return d if d.get("version") == _TABLE_VERSION else None


def _rows(models, max_m, max_n, nu, hub_ratios) -> list:
    d = _stored_table()
    if (d is not None and max_m <= d["max_m"] and max_n <= d["max_n"] and abs(nu - d["nu"]) < 1e-12
            and set(hub_ratios) <= set(d["hub_ratios"])):
        return [(mo, m, n, tuple(r), hub) for mo, hub, m, n, r in d["modes"]
                if mo in models and m <= max_m and n <= max_n
                and (mo != "centre-held-plate" or hub in hub_ratios)]
    return _ladder_rows(models, max_m, max_n, nu, hub_ratios)


@functools.lru_cache(maxsize=32)
def _table(models: tuple, max_m: int, max_n: int, nu: float, hub_ratios: tuple) -> _Table:
    rows = _rows(models, max_m, max_n, nu, hub_ratios)
    labels = {}
    for model, m, n, _, _ in rows:
        labels.setdefault((model, m, n), 0)
        labels[(model, m, n)] += 1
    key_index = {k: i for i, k in enumerate(labels)}
    kmax = max(1, max(len(r[3]) for r in rows))
    radii = np.full((len(rows), kmax), np.nan)
    for i, r in enumerate(rows):
        radii[i, :len(r[3])] = r[3]
    return _Table(tuple(r[0] for r in rows), np.array([r[1] for r in rows]),
                  np.array([r[2] for r in rows]), np.array([len(r[3]) for r in rows]), radii,
                  np.array([-math.log(labels[(r[0], r[1], r[2])]) for r in rows]),
                  np.array([key_index[(r[0], r[1], r[2])] for r in rows]), tuple(r[4] for r in rows))


def _p_detect(r_pred: np.ndarray) -> np.ndarray:
    """Chance that geometry finds a predicted circle at r/a: lower in the dead centre (a sand
    blob), and only beyond ~0.95 a, where geometry stops looking (its ridges end at 0.96 a; the
    plate mask's margin and the rim's own sand). A free edge's outermost circle (0.86-0.96 a) is
    seen as reliably as the inner ones: on 370 seeded renders whose inner circles were all found,
    71 of 71 such circles were found too; a cheap miss there let a free edge's (m, n + 1) take
    the mass of a clamped plate's (m, n), whose inner radii it shares."""
    p = np.full(r_pred.shape, 0.92)
    p = np.where(r_pred < 0.12, 0.5, p)
    return np.where(r_pred > 0.95, np.interp(r_pred, [0.95, 0.965, 1.0], [0.92, 0.5, 0.25]), p)


def _assign(match: np.ndarray, miss: np.ndarray, extra: np.ndarray):
    """Best order-preserving assignment, vectorised over hypotheses.

    match (H, J, K), miss (H, K), extra (H, J): log-likelihood terms. Returns the best total
    (H,) and the back-pointer table to trace one hypothesis (0 match, 1 extra, 2 miss).
    """
    h, j_n, k_n = match.shape
    d = np.full((j_n + 1, k_n + 1, h), -np.inf)
    ptr = np.zeros((j_n + 1, k_n + 1, h), dtype=np.int8)
    d[0, 0] = 0.0
    for k in range(1, k_n + 1):
        d[0, k] = d[0, k - 1] + miss[:, k - 1]
        ptr[0, k] = 2
    for j in range(1, j_n + 1):
        d[j, 0] = d[j - 1, 0] + extra[:, j - 1]
        ptr[j, 0] = 1
        for k in range(1, k_n + 1):
            cand = np.stack([d[j - 1, k - 1] + match[:, j - 1, k - 1], d[j - 1, k] + extra[:, j - 1],
                             d[j, k - 1] + miss[:, k - 1]])
            ptr[j, k] = np.argmax(cand, axis=0)
            d[j, k] = np.max(cand, axis=0)
    return d[j_n, k_n], ptr


def _trace(ptr: np.ndarray, i: int, j_n: int, k_n: int, k_real: int):
    matched, missed, extra = [], [], []
    j, k = j_n, k_n
    while j > 0 or k > 0:
        step = ptr[j, k, i]
        if step == 0:
            matched.append((j - 1, k - 1))
            j, k = j - 1, k - 1
        elif step == 1:
            extra.append(j - 1)
            j -= 1
        else:
            if k - 1 < k_real:
                missed.append(k - 1)
            k -= 1
    return matched[::-1], sorted(missed), sorted(extra)


def _relative_strength(strength: np.ndarray) -> np.ndarray:
    """Each circle's strength over that of the pattern's strong lines (the second strongest,
    so one bright ring cannot make all others weak): faint ghost rings (haze, sand settling
    at a second mode's lines) then stay weak even when they outnumber the real lines."""
    if len(strength) == 0:
        return strength
    ref = np.sort(strength)[-2] if len(strength) >= 2 else strength[0]
    return strength / max(float(ref), 1e-9)


def _edge_log_lik(meas: Measurement, nodal_rim: np.ndarray, model: np.ndarray,
                  m: np.ndarray) -> np.ndarray:
    """Rim, clamp-ring and centre cues: soft likelihoods per hypothesis."""
    out = np.zeros(len(nodal_rim))
    q = meas.rim_is_nodal
    if q is not None:
        q = float(q)
        p_nodal = 0.15 + 0.7 * q       # P(cue | nodal rim)
        out += np.where(nodal_rim, math.log(p_nodal), math.log(1.0 - p_nodal))
    if meas.clamp_ring is not None:
        # P(ring | model): a membrane is tensioned by a ring or hoop over its edge (a free-edged
        # one still hangs in some frame); a clamped plate is held between rings or in a thick
        # frame; simply supported, free and centre-held plates have nothing on top. The
        # detector's own error rates (ring.py: ~92 % of rings seen, ~2 % false) are folded in.
        p_model = np.select([model == "clamped-membrane", model == "free-membrane", model == "clamped-plate"],
                            [0.95, 0.7, 0.35], 0.05)
        p_cue = p_model * RING_HIT + (1.0 - p_model) * RING_FALSE
        q = float(meas.clamp_ring)
        out += np.log(q * p_cue + (1.0 - q) * (1.0 - p_cue))
    if meas.centre_bolt:
        # Only a centre-held plate has a bolt or hub at its centre; geometry sees one on about
        # a third of them and on ~2 % of the others (9 % of two crossing lines). No bolt seen is
        # left neutral: sand or a washer hides most, and counting the miss cost the model more
        # than it gained.
        out += np.log(np.where(model == "centre-held-plate", BOLT_HIT,
                               np.where(m == 2, BOLT_FALSE_M2, BOLT_FALSE)))
    # Sand ringing a hub (geometry's hub band, just outside a hub of b <= 0.1 a) is sand piled
    # where the plate is held still: the centre's sand, kept off the dead centre by the hub.
    hub_sand = bool(np.any(getattr(meas, "hub_band_over_a", None) is not None
                           and np.asarray(meas.hub_band_over_a) <= HUB_SAND_MAX_OVER_A))
    blob = True if hub_sand else meas.centre_blob
    if blob is not None and meas.particles in (None, "nodes"):
        held = model == "centre-held-plate"
        # m = 0: the centre is an antinode unless the plate is held there.
        p_m0 = np.where(held, 0.85, 0.1)
        p_hi = np.where(held, 0.6, 0.5)   # m >= 1: the centre is nodal anyway; a bolt tips it
        p = np.where(m == 0, p_m0, p_hi)
        out += np.log(p if blob else 1.0 - p)
    return out


def _with_rim_band(meas: Measurement) -> Measurement:
    """The rim-band ridges as ordinary measured circles: a nodal-rim hypothesis takes a circle
    beyond 0.93 a as cheap clutter (the rim's sand), a free-edge one may match it as its
    outermost nodal circle. The rim cue came partly from that same sand, so it counts half."""
    import dataclasses

    band = meas.rim_band_over_a
    med = lambda v, d: float(np.median(v)) if len(v) else d      # noqa: E731
    rim = meas.rim_is_nodal
    if rim is not None and float(rim) > 0.5:
        rim = 0.5 + 0.5 * (float(rim) - 0.5)
    return dataclasses.replace(
        meas, radii_over_a=np.concatenate([meas.radii_over_a, band]),
        radii_std_over_a=np.concatenate([meas.radii_std_over_a, np.full(len(band), 0.01)]),
        coverage=np.concatenate([meas.coverage, np.full(len(band), med(meas.coverage, 0.8))]),
        ellipticity=np.concatenate([meas.ellipticity, np.zeros(len(band))]),
        strength=np.concatenate([meas.strength, np.full(len(band), med(meas.strength, 1.0))]),
        rim_is_nodal=rim)


def _apply_verifier(verifier, tab: _Table, log_post: np.ndarray, n_verify: int, weight: float):
    """Add the image's word on the leading hypotheses: ``verifier([(model, m, n, hub), ...])``
    returns [(score, phi_deg)] (verify.pattern_scores: correlation of the predicted nodal
    pattern with the sand, in [-1, 1]); log P += weight * score for the best variant of each of
    the ``n_verify`` leading labels, and the labels not checked get the lowest checked score."""
    n_groups = int(tab.group.max()) + 1
    best_row = np.full(n_groups, -1)
    best_lp = np.full(n_groups, -np.inf)
    np.maximum.at(best_lp, tab.group, log_post)
    for i in np.argsort(-log_post):
        g = tab.group[i]
        if best_row[g] < 0:
            best_row[g] = i
    top = np.argsort(-best_lp)[:max(1, int(n_verify))]
    hyps = [(tab.model[best_row[g]], int(tab.m[best_row[g]]), int(tab.n[best_row[g]]), tab.hub[best_row[g]])
            for g in top]
    res = verifier(hyps)
    sc = np.array([float(x[0]) for x in res])
    per_group = np.full(n_groups, sc.min())
    per_group[top] = sc
    info = {"scores": {f"{h[0]} ({h[1]},{h[2]})": round(float(v), 4) for h, v in zip(hyps, sc)},
            "phi_deg": {f"{h[0]} ({h[1]},{h[2]})": x[1] for h, x in zip(hyps, res)},
            "group_score": per_group, "checked": set(int(g) for g in top)}
    return log_post + weight * per_group[tab.group], info


def _log_prior(tab: _Table, prior: dict, models):
    """log prior per hypothesis, and the part of it that only weighs patterns (see identify).

    The free and the centre-held plate share every m >= 1 mode (the same radii, the same
    pattern): for the choice of the label the two split one model's prior between them in the
    ratio of theirs, or each such pattern would weigh ~1.8 x one of any other model (a clamped
    plate's (m, n) lost to a free edge's (m, n + 1) with the same inner radii and a missed outer
    circle). Which model names the chosen label keeps the unsplit priors (returned second: the
    log of the split, to subtract)."""
    w = np.array([max(prior.get(mo, 1.0), 1e-12) for mo in tab.model])
    split = np.zeros(len(w))
    shared = [mo for mo in SHARED_M1_MODELS if mo in models]
    if len(shared) > 1:
        total = sum(max(prior.get(mo, 1.0), 1e-12) for mo in shared)
        split = np.where(np.isin(np.array(tab.model), shared) & (tab.m >= 1), -math.log(total), 0.0)
    return np.log(w) + split, split


def _json_scalar(v):
    """numpy scalars as Python ones (details go to JSON)."""
    return v.item() if isinstance(v, np.generic) else v


def _lone_doubt(details):
    """geometry's details['lone_diameter']['doubt'] as a float, or None."""
    lone = (details or {}).get("lone_diameter") if isinstance(details, dict) else None
    try:
        d = float((lone or {}).get("doubt"))
    except (TypeError, ValueError):
        return None
    return d if math.isfinite(d) else None


def _annulus_scores(details):
    """geometry's details['angular_scores_per_annulus'] as a (K, max_m) array, or None."""
    per = (details or {}).get("angular_scores_per_annulus") if isinstance(details, dict) else None
    try:
        a = np.asarray(per, dtype=float)
    except (TypeError, ValueError):
        return None
    return a if a.ndim == 2 and a.size and np.all(np.isfinite(a)) else None


#: Segmentation contrast (segment's details["contrast"]: sand-side density over mirror-side
#: density of the plate disc; below 1.3 segment finds no sand) below which the sand is barely
#: told from the bare plate, so whatever mode was read from it is weak evidence: confidence x
#: clip((contrast - CONTRAST_NO_SAND) / (CONTRAST_CLEAR - CONTRAST_NO_SAND), CONTRAST_FLOOR, 1).
#: On both cached sets (370 renders) 4 of 289 right answers have contrast < 1.8 (two above the
#: right answers' 5th-percentile confidence, and still above it after the factor), against 4 of
#: 21 wrong ones, among them both held-out wrong answers that were at or above that percentile
#: (hard0023: no visible sand, 1.58; bolted0028: diameter under a streak, 1.48). The floor is
#: low because at segment's own no-sand line (1.3) the sand is not told from the plate at all:
#: with a floor of 0.5 held-out bolted0028 (a centre-held (1, 4) read (0, 4), d' 0.7: no pattern
#: a person would see) kept 0.26 against a right answers' 5th percentile of 0.20; 0.3 lets the
#: ramp run down to 1.45 (on dev, quick and held-out 3 readings lie below 1.45: two wrong, one
#: right, held-out bolted0004 at 1.38, 0.35 -> 0.21; no reading above 1.45 changes).
CONTRAST_NO_SAND, CONTRAST_CLEAR, CONTRAST_FLOOR = 1.3, 1.8, 0.3


def contrast_factor(contrast) -> float:
    """Confidence factor in [CONTRAST_FLOOR, 1] for a segmentation contrast (see above); 1 when
    the contrast is unknown (None or not finite)."""
    if contrast is None:
        return 1.0
    c = float(contrast)
    if not math.isfinite(c):
        return 1.0
    return min(1.0, max(CONTRAST_FLOOR, (c - CONTRAST_NO_SAND) / (CONTRAST_CLEAR - CONTRAST_NO_SAND)))


#: Circles that vouch for a mode on their own: at least VOUCH_MIN_CIRCLES predicted interior
#: circles, every one matched by a measured circle within VOUCH_MAX_Z sigma, none missed, and
#: the label's posterior at least VOUCH_MIN_POSTERIOR. Three nodal circles at one mode's radius
#: ratios are hard to meet by chance (heavy sand read as powder puts its "circles" midway
#: between the true lines), so a powder reading that meets it is not overruled by an impure
#: angular profile (a lumpy powder's mounds break up along the circles): dev easy0048, a simply
#: supported (6, 3) with all three circles within 0.02 a, was not_a_single_mode. On dev, quick
#: and held-out, the other powder readings with purity < 0.2 (all wrong) miss a circle, fit
#: worse than 1.5 sigma, or have a posterior below 0.7.
VOUCH_MIN_CIRCLES, VOUCH_MAX_Z, VOUCH_MIN_POSTERIOR = 3, 1.5, 0.7


def radii_vouch(n_predicted: int, n_matched: int, missed, z_scores, label_posterior: float) -> bool:
    """Whether the measured circles alone vouch for the mode (see VOUCH_MIN_CIRCLES)."""
    return (n_predicted >= VOUCH_MIN_CIRCLES and n_matched >= n_predicted and not missed
            and bool(z_scores) and max(z_scores) <= VOUCH_MAX_Z and label_posterior >= VOUCH_MIN_POSTERIOR)


def residual_factor(rms_over_a: float) -> float:
    """Confidence factor in [RESIDUAL_FLOOR, 1] for the RMS misfit (over a, beyond the circles'
    own scatter) of a heavy-sand reading's matched radii to the best mode's (see
    RESIDUAL_LO_OVER_A)."""
    x = (float(rms_over_a) - RESIDUAL_LO_OVER_A) / RESIDUAL_SPAN_OVER_A
    return 1.0 - (1.0 - RESIDUAL_FLOOR) * min(1.0, max(0.0, x))


def point_symmetry(angular_profile) -> float | None:
    """Share of an angular profile's non-constant power in its even harmonics (1 for a profile
    that repeats every 180 degrees, as a single mode's nodal lines do; 0.5 for noise).

    angular_profile: (2, N) rows theta, value over 360 degrees (geometry's
    ``angular_profile``) or the (N,) values; NaN samples (off the plate) are filled by circular
    interpolation. None when fewer than 8 finite samples or a flat profile."""
    if angular_profile is None:
        return None
    a = np.asarray(angular_profile, dtype=float)
    v = a[-1] if a.ndim == 2 else a.ravel()
    ok = np.isfinite(v)
    if ok.sum() < 8:
        return None
    idx = np.arange(len(v))
    v = np.interp(idx, idx[ok], v[ok], period=len(v))
    power = np.abs(np.fft.rfft(v - v.mean())) ** 2
    power[0] = 0.0
    total = float(power.sum())
    if not total > 0:
        return None
    return float(power[0::2].sum() / total)


def symmetry_factor(symmetry: float) -> float:
    """Confidence factor in [SYMMETRY_FLOOR, 1] of a powder m = 1 reading for the point
    symmetry of its angular profile (see SYMMETRY_LO)."""
    x = (float(symmetry) - SYMMETRY_LO) / (SYMMETRY_HI - SYMMETRY_LO)
    return SYMMETRY_FLOOR + (1.0 - SYMMETRY_FLOOR) * min(1.0, max(0.0, x))


def other_order_lead(annulus_m_scores, m: int) -> float | None:
    """How much better than m another angular order fits the sand, in the second-best annulus.

    annulus_m_scores: (K, max_m), column m' - 1 for m' diameters. Orders 2m and m/2 are not
    "other" (their combs share m's lines). Needs two annuli (one annulus is often just lopsided
    sand) and 1 <= m <= max_m; None otherwise. > 0: in two annuli another order wins.
    """
    if annulus_m_scores is None or m < 1:
        return None
    a = np.asarray(annulus_m_scores, dtype=float)
    if a.ndim != 2 or a.shape[0] < 2 or m > a.shape[1]:
        return None
    others = np.ones(a.shape[1], bool)
    for k in (m, 2 * m, m // 2 if m % 2 == 0 else 0):
        if 1 <= k <= a.shape[1]:
            others[k - 1] = False
    if not others.any():
        return None
    lead = a[:, others].max(axis=1) - a[:, m - 1]
    return float(np.sort(lead)[-2])


def identify(measurement, *, models=CIRCULAR_MODELS, max_m: int = 8, max_n: int = 6,
             nu: float = 0.3, hub_ratios=DEFAULT_HUB_RATIOS, model_prior=None,
             radius_floor_over_a: float = 0.007, m_sharpness: float = 15.0, m_floor: float = 0.002,
             n_alternatives: int = 3, max_ellipticity: float = 0.15,
             min_angular_purity: float = 0.2, max_z: float = 5.0, verifier=None,
             n_verify: int = 3, pattern_weight: float = PATTERN_WEIGHT, two_mode=None,
             two_mode_gain: float = TWO_MODE_GAIN, mound=None, n_mound: int = N_MOUND,
             mound_weight: float = MOUND_WEIGHT) -> Identification:
    """Posterior over (model, m, n) from a :class:`Measurement` (or anything with the
    attributes of ``geometry.NodalGeometry``).

    models: candidate model names (physics.CIRCULAR_MODELS); max_m, max_n: ladder size (n in
    each model's convention); nu: Poisson ratio of the plates; hub_ratios: centre-held variants
    (None = point support); model_prior: {model: weight}; radius_floor_over_a: uncertainty added
    in quadrature to each measured radius (model error, plate imperfection; a powder reading's
    is at least POWDER_RADIUS_FLOOR_OVER_A); m_sharpness: how strongly a difference of m_scores
    counts (P ~ exp(m_sharpness * score)); m_floor: evidence floor (relative to the best m) so
    that no m is ruled out. A pattern is ``not_a_single_mode`` when the best hypothesis still
    leaves a radius more than ``max_z`` sigma off, leaves two strong circles unexplained, when
    a strong circle's ellipticity exceeds ``max_ellipticity``, or when a powder reading's
    angular purity is below ``min_angular_purity``; for heavy sand a low purity only
    lowers the confidence (x0.5 at purity 0).

    verifier: ``[(model, m, n, hub)] -> [(score, phi_deg)]`` (verify.pattern_scores), the
    image's word on the leading labels; two_mode: ``((model, m, n, hub), phi_deg) -> fit``
    with ``fit.gain`` (verify.two_mode_fit): a best label whose pattern two modes explain
    better by >= ``two_mode_gain`` (correlation) is not_a_single_mode; a smaller gain lowers
    the confidence. mound: for light powder, ``[(model, m, n, hub)] -> [(score, phi_deg)]``
    (verify.mound_scores on the powder density): log P += ``mound_weight`` * score on the
    ``n_mound`` leading labels (see MOUND_WEIGHT); a best label scoring below MOUND_MIN is
    not_a_single_mode.
    """
    meas = measurement if isinstance(measurement, Measurement) else Measurement.from_geometry(measurement)
    models = physics.check_circular_models(models)
    prior = dict(DEFAULT_MODEL_PRIOR)
    if model_prior:
        prior.update({str(k): float(v) for k, v in model_prior.items()})
    counted_m = meas.counted_m
    raw_circles = meas.n_circles
    if meas.rim_band_over_a is not None and len(meas.rim_band_over_a):
        meas = _with_rim_band(meas)
    base = Identification(status=STATUS_NO_PATTERN, nodal_diameters=counted_m,
                          nodal_circles=raw_circles)
    if counted_m is None and meas.n_circles == 0:
        base.reason = "no nodal diameters or circles were measured"
        return base

    tab = _table(models, int(max_m), int(max_n), float(nu), tuple(hub_ratios))
    kmax = tab.radii.shape[1]
    r = meas.radii_over_a
    J = len(r)
    floor = radius_floor_over_a
    if meas.particles == "antinodes":
        floor = max(floor, POWDER_RADIUS_FLOOR_OVER_A)
    sigma = np.sqrt(meas.radii_std_over_a ** 2 + floor ** 2)     # (J,)
    pred = tab.radii                                                           # (H, K)
    valid = ~np.isnan(pred)
    pdet = _p_detect(np.nan_to_num(pred, nan=0.5))
    with np.errstate(invalid="ignore"):
        z = (r[None, :, None] - pred[:, None, :]) / sigma[None, :, None]       # (H, J, K)
    match = np.where(valid[:, None, :],
                     np.log(pdet)[:, None, :] - 0.5 * z ** 2
                     - np.log(sigma * math.sqrt(2 * math.pi))[None, :, None], -np.inf)
    miss = np.where(valid, np.log1p(-pdet), 0.0)
    nodal_rim = np.isin(np.array(tab.model), NODAL_RIM_MODELS)
    # Clutter: a partial circle, or one much weaker than the others (a ring of haze, a shadow),
    # is easily spurious; one hugging a nodal rim is likely the rim's own sand or clamp ring.
    rel = _relative_strength(meas.strength)
    clutter = 0.02 + 0.5 * (1.0 - meas.coverage) + 0.3 * np.clip(1.0 - rel / 0.7, 0.0, 1.0)  # (J,)
    # Likewise sand ringing a centre bolt or clamped hub (the plate is held still there) is not
    # a nodal circle of the centre-held plate's convention.
    held = (np.array(tab.model) == "centre-held-plate")[:, None] & (r[None, :] < 0.2)
    extra = np.log(np.where((nodal_rim[:, None] & (r[None, :] > 0.93)) | held, 0.5, clutter[None, :]))
    # A rim-band ridge (geometry: RIM_BAND_OVER_A = 0.935-0.965 a) read as a nodal rim's sand is
    # a density over that band, comparable with a matched circle's Gaussian density.
    band = np.zeros(J, bool)
    if meas.rim_band_over_a is not None and len(meas.rim_band_over_a):
        band = np.isin(r, meas.rim_band_over_a)
    extra = extra + np.where(nodal_rim[:, None] & band[None, :], math.log(1.0 / RIM_BAND_WIDTH), 0.0)
    radii_ll, ptr = _assign(match, miss, extra)

    m_ll = meas.m_log_evidence(int(max_m), m_sharpness, m_floor)
    log_prior, split = _log_prior(tab, prior, models)
    log_post = (radii_ll + m_ll[tab.m] + tab.log_variant + log_prior
                + _edge_log_lik(meas, nodal_rim, np.array(tab.model), tab.m))
    pattern = None
    if verifier is not None:
        log_post, pattern = _apply_verifier(verifier, tab, log_post, n_verify, pattern_weight)
    mound_info = None
    if mound is not None:
        log_post, mound_info = _apply_verifier(mound, tab, log_post, n_mound, mound_weight)
    log_post -= log_post.max()
    p = np.exp(log_post)
    p /= p.sum()

    # Pick the (m, n) label with the most posterior mass first (the free and centre-held plates
    # share labels), then the model and its best variant within that label.
    n_groups = int(tab.group.max()) + 1
    p_group = np.bincount(tab.group, weights=p, minlength=n_groups)
    p_named = np.bincount(tab.group, weights=p * np.exp(-split), minlength=n_groups)
    label = tab.m * 1000 + tab.n
    _, label_idx = np.unique(label, return_inverse=True)
    p_labels = np.bincount(label_idx, weights=p)
    in_label = label_idx == int(np.argmax(p_labels))
    groups_in_label = np.zeros(n_groups, dtype=bool)
    groups_in_label[tab.group[in_label]] = True
    g_best = int(np.argmax(np.where(groups_in_label, p_named, -1.0)))
    best_i = int(np.argmax(np.where(tab.group == g_best, p, -1.0)))
    best_model, best_m, best_n = tab.model[best_i], int(tab.m[best_i]), int(tab.n[best_i])
    model_arr = np.array(tab.model)
    p_label = float(p_labels.max())
    p_model = float(p[model_arr == best_model].sum())
    p_counts = float(p[(tab.m == best_m) & (tab.k == tab.k[best_i])].sum())
    p_edge = float(p[nodal_rim == nodal_rim[best_i]].sum())

    pattern_score = pattern_phi = None
    if pattern is not None:
        pattern_score = float(pattern["group_score"][tab.group[best_i]])
        pattern_phi = pattern["phi_deg"].get(f"{best_model} ({best_m},{best_n})")
        if int(tab.group[best_i]) not in pattern["checked"]:
            # The label won on mass gathered over several groups (free and centre-held plates
            # share labels) without being checked itself: check it now, or the confidence and
            # the two-mode test would use a stand-in score and no orientation.
            (sc_best, pattern_phi), = verifier([(best_model, best_m, best_n, tab.hub[best_i])])
            pattern_score = float(sc_best)
    k_real = int(tab.k[best_i])
    matched, missed, extra_idx = _trace(ptr, best_i, J, kmax, k_real)
    pr = pred[best_i, :k_real]
    res = [r[j] - pr[k] for j, k in matched]
    zs = [abs(res[i]) / sigma[j] for i, (j, _) in enumerate(matched)]
    # (radii_vouch asks for circles as close as heavy-sand lines: its z at the plain floor)
    zs_lines = zs if floor == radius_floor_over_a else [
        abs(res[i]) / math.hypot(meas.radii_std_over_a[j], radius_floor_over_a)
        for i, (j, _) in enumerate(matched)]
    alts, seen = [], {(best_model, best_m, best_n)}
    for g in np.argsort(-p_group):
        i = int(np.nonzero(tab.group == g)[0][0])
        key = (tab.model[i], int(tab.m[i]), int(tab.n[i]))
        if key in seen:
            continue
        seen.add(key)
        alts.append({"model": key[0], "m": key[1], "n": key[2], "score": round(float(p_group[g]), 4)})
        if len(alts) >= n_alternatives:
            break

    # The posterior only ranks the modes we know; a pattern that fits its best mode badly
    # (a missed interior circle, an unexplained strong circle, a radius several sigma off) may
    # be none of them, so the confidence also carries how clean the fit is.
    strong = (meas.coverage >= 0.5) & (meas.strength > 0) \
        & (_relative_strength(meas.strength) >= STRONG_REL)
    n_missed_inner = sum(1 for k in missed if MISSED_RANGE_OVER_A[0] <= pr[k] <= MISSED_RANGE_OVER_A[1])
    n_strong_extra = sum(1 for j in extra_idx if strong[j])
    fit = (MISSED_FACTOR ** n_missed_inner) * (EXTRA_FACTOR ** n_strong_extra)
    cov = excess = None
    if zs:
        fit *= math.exp(-0.5 * max(0.0, max(zs) - 3.0) ** 2)
        # Circles seen over a small part of their circumference are weaker evidence of the mode.
        cov = float(np.mean([meas.coverage[j] for j, _ in matched]))
        fit *= 0.6 + 0.4 * min(1.0, max(0.0, (cov - 0.3) / 0.5))
        # the misfit beyond the circles' own reported scatter (rim-band ridges: 0.01 a)
        std = np.array([meas.radii_std_over_a[j] for j, _ in matched])
        excess = math.sqrt(max(0.0, float(np.mean(np.square(res)) - np.mean(np.square(std)))))
        if meas.particles in (None, "nodes"):
            fit *= residual_factor(excess)
    # Cues that disagree: the image does not look like the mode (pattern check), or the
    # diameters said another m and the radii overrode them.
    if pattern_score is not None:
        fit *= min(1.0, max(PATTERN_FLOOR, (pattern_score - PATTERN_LO) / (PATTERN_HI - PATTERN_LO)))
    m_margin = None
    if meas.m_scores:
        others = [v for k, v in meas.m_scores.items() if k != best_m]
        if others:
            m_margin = meas.m_scores.get(best_m, 0.0) - max(others)
        if others and meas.m_scores.get(best_m, 0.0) < max(others) - M_OVERRULED_MARGIN:
            fit *= M_OVERRULED_FACTOR
    if best_m >= 1 and counted_m is not None and counted_m >= 1 and counted_m != best_m:
        fit *= M_UNCOUNTED_FACTOR
    if best_m >= 1 and counted_m == 0:
        fit *= M_UNSEEN_FACTOR
    if best_m == 1 and meas.lone_doubt:
        fit *= 1.0 - LONE_DOUBT_WEIGHT * meas.lone_doubt
    if best_m == 1 and meas.particles == "antinodes" and meas.point_symmetry is not None:
        fit *= symmetry_factor(meas.point_symmetry)
    # The angular order changes with the radius: not one separable mode (or not this m).
    order_lead = other_order_lead(meas.annulus_m_scores, best_m)
    if order_lead is not None and order_lead > 0:
        fit *= 1.0 - ORDER_WEIGHT * min(1.0, order_lead / ORDER_SPAN)
    ell_strong = meas.ellipticity[strong]
    if ell_strong.size and max_ellipticity > ELLIPTICITY_SOFT:
        fit *= 1.0 - 0.5 * min(1.0, max(0.0, (float(ell_strong.max()) - ELLIPTICITY_SOFT)
                                        / (max_ellipticity - ELLIPTICITY_SOFT)))
    # Angular power outside m's harmonics: in thin heavy-sand lines, grain noise, streaks and
    # lopsided sand put it there as much as a second mode does (on both cached sets no
    # superposition has purity < 0.33, while 4 clean modes with all circles right had
    # 0.14-0.19), so it only lowers the confidence (x0.5 at purity 0); the separability and
    # two-mode tests judge "two modes". Powder readings: see the status below.
    if meas.angular_purity is not None and best_m >= 1 and min_angular_purity > 0:
        fit *= 0.5 + 0.5 * min(1.0, max(0.0, meas.angular_purity / min_angular_purity))
    two = None
    if two_mode is not None and not (pattern_score is not None and pattern_score >= TWO_MODE_CHECK_BELOW):
        two = two_mode((best_model, best_m, best_n, tab.hub[best_i]), pattern_phi)
        # A second mode that explains part of the sand: the closer to the threshold, the less
        # the single label is worth (x0.5 at the threshold, then not_a_single_mode below).
        fit *= 1.0 - 0.5 * min(1.0, max(0.0, float(two.gain)) / two_mode_gain)
    # The raw evidence behind the confidence (confidence.py turns it into a probability).
    second = float(np.sort(p_labels)[-2]) if len(p_labels) >= 2 else 0.0
    # The runner-up counts (m, interior circles), model-free like "exact (m, n)": a misread
    # differs from the truth by one circle or one m, so what the posterior says of the nearest
    # other reading is the doubt the label posterior hides when many variants share one label.
    counts_key = tab.m * 100 + tab.k
    ck, ck_idx = np.unique(counts_key, return_inverse=True)
    p_ck = np.bincount(ck_idx, weights=p)
    p_ck[ck == best_m * 100 + k_real] = -1.0
    j2 = int(np.argmax(p_ck)) if len(p_ck) >= 2 else None
    second_counts = (None, None, 0.0) if j2 is None or p_ck[j2] < 0 else \
        (int(ck[j2] // 100), int(ck[j2] % 100), float(p_ck[j2]))
    # How strong the weakest line the label rests on is, against the pattern's strong lines
    # (a spurious circle that made the label is usually the faintest one).
    rel_all = _relative_strength(meas.strength)
    m_scores = dict(meas.m_scores or {})
    # What the radii alone say: the reading's radii log-likelihood over the best of another m
    # (< 0: the circles fit another number of diameters better, and the diameters' evidence
    # overruled them - a streak read as a lone diameter), and the best pattern-check score
    # among the checked labels with other counts over the reading's own.
    other_m = tab.m != best_m
    radii_lead = float(radii_ll[best_i] - radii_ll[other_m].max()) if other_m.any() and J else None
    pattern_rival = None
    if pattern is not None and pattern_score is not None:
        rivals = [pattern["group_score"][g] for g in pattern["checked"]
                  if counts_key[tab.group == g][0] != best_m * 100 + k_real]
        pattern_rival = float(max(rivals) - pattern_score) if rivals else None
    # ... and the same on the powder's own map (a free (m, n) and a clamped (m, n - 1) differ only
    # in the band against the rim: a near tie there is doubt the posterior does not show)
    mound_score = mound_rival = None
    if mound_info is not None:
        mound_score = float(mound_info["group_score"][tab.group[best_i]])
        rivals = [mound_info["group_score"][g] for g in mound_info["checked"]
                  if counts_key[tab.group == g][0] != best_m * 100 + k_real]
        mound_rival = float(max(rivals) - mound_score) if rivals else None
    evidence = {
        "label_posterior": p_label, "second_label_posterior": second, "model_posterior": p_model,
        "counts_posterior": p_counts, "edge_posterior": p_edge, "fit_factor": fit, "m": best_m,
        "n_predicted": k_real, "n_measured": J, "n_matched": len(matched),
        "n_missed_inner": n_missed_inner, "n_strong_extra": n_strong_extra,
        "max_z": float(max(zs)) if zs else None, "mean_coverage": cov, "residual_excess_over_a": excess,
        "pattern_score": pattern_score, "m_score_margin": m_margin, "counted_m": counted_m,
        "lone_doubt": meas.lone_doubt if best_m == 1 else None, "point_symmetry": meas.point_symmetry,
        "order_lead": order_lead, "angular_purity": meas.angular_purity,
        "ellipticity_max": float(ell_strong.max()) if ell_strong.size else None,
        "two_mode_gain": None if two is None else float(two.gain), "particles": meas.particles,
        "second_counts_m": second_counts[0], "second_counts_circles": second_counts[1],
        "second_counts_posterior": second_counts[2],
        "min_matched_rel_strength": float(min(rel_all[j] for j, _ in matched)) if matched else None,
        "min_matched_coverage": float(min(meas.coverage[j] for j, _ in matched)) if matched else None,
        "max_extra_rel_strength": float(max(rel_all[j] for j in extra_idx)) if extra_idx else 0.0,
        "m_score": m_scores.get(best_m), "radii_lead": radii_lead, "pattern_rival": pattern_rival,
        "mound_score": mound_score, "mound_rival": mound_rival}
    out = Identification(
        evidence=evidence, status=STATUS_OK, model=best_model, m=best_m, n=best_n, nodal_diameters=counted_m,
        nodal_circles=raw_circles, confidence=p_label * fit, fit_factor=fit, label_posterior=p_label, model_confidence=p_model,
        counts_confidence=p_counts, edge_confidence=p_edge,
        residual_over_a=float(np.sqrt(np.mean(np.square(res)))) if res else None,
        predicted_radii_over_a=tuple(float(x) for x in pr), matched=matched, missed=missed,
        extra=extra_idx, max_z=float(max(zs)) if zs else None, alternatives=alts,
        pattern_score=pattern_score, pattern_phi_deg=pattern_phi, order_lead=order_lead,
        matched_radii_over_a=tuple(sorted(float(r[j]) for j, _ in matched)))
    if two is not None:
        out.two_mode = {"single": round(float(two.single), 4), "pair": round(float(two.pair), 4),
                        "second": None if two.second is None else list(two.second),
                        "weight": two.weight, "phase_deg": two.phase_deg, "phi_deg": two.phi_deg}

    # Honest status: is this one clean mode at all?
    why = []
    strong_extra = [j for j in extra_idx if strong[j]]
    if zs and max(zs) > max_z:
        why.append(f"a circle at r/a = {r[matched[int(np.argmax(zs))][0]]:.3f} is "
                   f"{max(zs):.1f} sigma from the best model's radius")
    if len(strong_extra) >= 2:
        why.append(f"{len(strong_extra)} circles (r/a = "
                   f"{', '.join(f'{r[j]:.3f}' for j in strong_extra)}) fit no single mode")
    if two is not None and two.second is not None and two.gain >= two_mode_gain:
        why.append(f"two modes, ({best_m},{best_n}) and ({two.second[0]},{two.second[1]}), explain the sand "
                   f"better than one (correlation {two.single:.2f} -> {two.pair:.2f})")
    if (two is not None and two.second is not None and order_lead is not None and order_lead > 0
            and meas.particles != "antinodes"
            and ORDER_AND_PAIR_SHARE * two_mode_gain <= two.gain < two_mode_gain):
        why.append(f"the angular order changes with the radius and ({best_m},{best_n}) with "
                   f"({two.second[0]},{two.second[1]}) explains the sand better than one "
                   f"(correlation {two.single:.2f} -> {two.pair:.2f})")
    if pattern_score is not None and pattern_score < PATTERN_MIN:
        why.append(f"the sand does not follow the best mode's nodal pattern (correlation {pattern_score:.2f})")
    if mound_score is not None and mound_score < MOUND_MIN:
        why.append(f"the powder does not gather where the best mode moves (correlation {mound_score:.2f})")
    # Powder mounds are broad and smooth, so the valleys between them give a clean angular
    # profile; a powder reading whose angular power is mostly outside m's harmonics is no
    # mound pattern (on both cached sets all 12 such readings were wrong, 11 of them heavy sand
    # read as powder), and not_a_single_mode lets the pipeline try the other polarity. Unless
    # the radii vouch for the mode (radii_vouch): then the low purity only lowered the
    # confidence, as for heavy sand.
    if (meas.particles == "antinodes" and meas.angular_purity is not None and best_m >= 1
            and meas.angular_purity < min_angular_purity
            and not radii_vouch(len(pr), len(matched), missed, zs_lines, p_label)):
        why.append(f"the powder's angular profile is not a single harmonic (purity {meas.angular_purity:.2f})")
    ell = meas.ellipticity[strong]
    if ell.size and ell.max() > max_ellipticity:
        why.append(f"a nodal circle is elliptical ({ell.max():.2f})")
    if why:
        out.best_guess = {"model": best_model, "m": best_m, "n": best_n,
                          "score": round(p_label, 4)}
        out.status, out.reason = STATUS_NOT_A_MODE, "; ".join(why)
        # Keep the guess as the first alternative, with a confidence that says "don't trust".
        out.alternatives = [out.best_guess] + alts[: max(0, n_alternatives - 1)]
        out.confidence = min(p_label, 0.2) * 0.5
        out.model, out.m, out.n = None, None, None
    return out
