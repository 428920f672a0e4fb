"""identify: (m, n) and the model from synthetic Measurements made from physics plus noise."""
from __future__ import annotations

import zlib

import cv2
import numpy as np
import pytest

from chladni_vision import physics
from chladni_vision.identify import (SYMMETRY_FLOOR, FREE_EDGE_MODELS, NODAL_RIM_MODELS, Identification, Measurement,
                                     contrast_factor, identify, other_order_lead, point_symmetry,
                                     radii_vouch, residual_factor, symmetry_factor)

SIGMA = 0.004  # radius noise put in, in plate radii (about what a 1200 px top view gives)


def _measure(model, m, n, rng, *, sigma=SIGMA, hub_ratio=None, drop=(), ring=True, m_weight=0.9,
             rim=True, blob=True):
    """A Measurement as a good geometry stage would report the mode, with radius noise."""
    kw = {"hub_ratio": hub_ratio} if hub_ratio is not None else {}
    mode = physics.get_mode(model, m, n, **kw)
    r = np.array(mode.circle_radii_over_a)
    r = np.delete(r, list(drop)) + rng.normal(0.0, sigma, len(r) - len(drop))
    # Comb correlations as geometry reports them: the true m highest, its neighbours and its
    # double (a comb of 2m fits every other line) well below.
    scores = {k: 0.15 for k in range(13)}
    scores.update({m + 1: m_weight - 0.25, 2 * m: m_weight - 0.3})
    if m > 0:
        scores[m - 1] = m_weight - 0.2
    scores[0] = 0.0 if m > 0 else 0.6
    scores[m] = m_weight
    return mode, Measurement(
        m_scores=scores, radii_over_a=r, radii_std_over_a=np.full(len(r), sigma),
        coverage=np.full(len(r), 0.95),
        rim_is_nodal=(model in NODAL_RIM_MODELS) if rim else None,
        centre_blob=(model == "centre-held-plate" and m == 0) or m >= 3 if blob else None,
        # A ring round every membrane, none on simply supported / free / bolted plates; a
        # clamped plate may sit in a ring or in a frame: unknown.
        clamp_ring=(None if model == "clamped-plate" else model.endswith("membrane")) if ring else None)


CASES = [(model, m, n) for model, modes in {
    "clamped-membrane": [(0, 2), (1, 2), (2, 3), (4, 2), (6, 4)],
    "free-membrane": [(0, 1), (2, 2), (3, 3), (5, 2)],
    "clamped-plate": [(0, 1), (1, 2), (3, 1), (5, 3)],
    "simply-supported-plate": [(0, 1), (2, 2), (4, 1), (6, 3)],
    "free-plate": [(0, 1), (2, 1), (3, 3), (6, 2)],
    "centre-held-plate": [(0, 1), (1, 1), (4, 2), (6, 4)],
}.items() for m, n in modes]


@pytest.mark.parametrize("model,m,n", CASES)
def test_right_mode_with_high_confidence(model, m, n):
    rng = np.random.default_rng(zlib.crc32(f"{model}{m}{n}".encode()))
    # Radius noise as measured on renders (heavy sand: median error 0.001 a, RMS misfit of right
    # answers <= 0.004 a in 90 %): at SIGMA a 3-sigma draw is 0.012 a off, which is a misfit
    # (test_a_misread_plate_scale_that_another_mode_absorbs_is_not_confident).
    mode, meas = _measure(model, m, n, rng, sigma=SIGMA / 2)
    idf = identify(meas)
    assert idf, idf.reason
    assert (idf.m, idf.n) == (m, n)
    assert idf.nodal_circles == mode.nodal_circles and idf.nodal_diameters == m
    if model in ("free-plate", "centre-held-plate") and m >= 1:  # identical for m >= 1
        assert idf.model in ("free-plate", "centre-held-plate")
    else:
        assert idf.model == model
    # Every cue present: the clamped membrane / simply supported pair is split by the clamp ring
    # only (~8 : 1), the others by their radii.
    # The clamped plate has no ring cue here (unknown), so its nodal rim is shared with two
    # other models and only the radii speak.
    floor = {"clamped-membrane": 0.65, "simply-supported-plate": 0.65, "clamped-plate": 0.75}.get(model, 0.85)
    assert idf.confidence >= floor
    assert idf.residual_over_a is not None and idf.residual_over_a < 4 * SIGMA
    assert idf.max_z < 4.5


@pytest.mark.parametrize("m,k", [(0, 1), (2, 2), (3, 1), (5, 3)])
def test_membrane_vs_simply_supported_is_said_to_be_ambiguous(m, k):
    """Without the clamp-ring cue the two models' radii agree to < 0.006 a: the counts are
    sure, the model and hence the label (n = k + 1 or k) are not."""
    rng = np.random.default_rng(7 + m)
    _, meas = _measure("clamped-membrane", m, k + 1, rng, ring=False)
    idf = identify(meas)
    assert idf and idf.m == m
    assert idf.model in ("clamped-membrane", "simply-supported-plate")
    assert idf.n == (k + 1 if idf.model == "clamped-membrane" else k)
    assert idf.counts_confidence > 0.9
    assert 0.3 < idf.model_confidence < 0.75
    assert idf.confidence < 0.75
    assert {a["model"] for a in idf.alternatives[:1]} <= {"clamped-membrane", "simply-supported-plate"}


@pytest.mark.parametrize("seed", range(4))
def test_noise_sweep_exact_on_every_model(seed):
    """Radius noise at the test level on random modes of every model: exact labels."""
    rng = np.random.default_rng(100 + seed)
    wrong = []
    for model in physics.CIRCULAR_MODELS:
        for mode in rng.choice(physics.ladder(model, max_m=6, max_n=4), 6, replace=False):
            if mode.nodal_circles == 0:  # without circles only the cues speak (tested below)
                continue
            _, meas = _measure(model, mode.m, mode.n, rng, hub_ratio=mode.hub_ratio)
            idf = identify(meas)
            if (idf.m, idf.n) != (mode.m, mode.n):
                wrong.append((model, mode.label, idf.model, idf.m, idf.n, round(idf.confidence, 2)))
    assert not wrong


def test_missed_circle_lowers_confidence_or_is_flagged():
    rng = np.random.default_rng(3)
    _, full = _measure("clamped-plate", 2, 3, rng, sigma=0.002)
    _, missing = _measure("clamped-plate", 2, 3, np.random.default_rng(3), sigma=0.002, drop=(1,))
    a, b = identify(full), identify(missing)
    assert (a.m, a.n) == (2, 3) and a.confidence > 0.9
    assert b.confidence < a.confidence - 0.1
    if (b.m, b.n) == (2, 3):
        assert b.missed == [1]
    else:
        assert b.confidence < 0.5


def test_ambiguous_diameters_give_low_confidence():
    meas = Measurement(m_scores={2: 0.5, 3: 0.5}, radii_over_a=[], rim_is_nodal=True)
    idf = identify(meas)
    assert idf.confidence < 0.5
    assert idf.m in (2, 3)


def test_radii_overrule_a_wrong_count_of_diameters():
    """m_scores lean to 3 but the radii are those of (2, 3) of the clamped plate."""
    rng = np.random.default_rng(5)
    mode, meas = _measure("clamped-plate", 2, 3, rng, sigma=0.002)
    meas.m_scores = {2: 0.4, 3: 0.6}
    idf = identify(meas)
    assert (idf.m, idf.n, idf.model) == (2, 3, "clamped-plate")


def test_superposition_radii_are_not_a_single_mode():
    meas = Measurement(m_scores={2: 1.0}, radii_over_a=[0.2, 0.31, 0.52, 0.58, 0.9],
                       radii_std_over_a=[0.003] * 5, rim_is_nodal=True)
    idf = identify(meas)
    assert not idf
    assert idf.status == "not_a_single_mode" and "fit no single mode" in idf.reason
    assert idf.m is None and idf.confidence < 0.15
    assert idf.alternatives and idf.best_guess is not None
    assert idf.nodal_circles == 5 and idf.nodal_diameters == 2


def test_elliptical_circle_is_not_a_single_mode():
    mode = physics.get_mode("free-plate", 2, 1)
    meas = Measurement(m_scores={2: 1.0}, radii_over_a=mode.circle_radii_over_a, ellipticity=[0.3])
    assert identify(meas).status == "not_a_single_mode"


def test_impure_angles_lower_the_confidence_but_keep_the_mode():
    """Grain noise and streaks spread the angular power over all harmonics: a clean mode in
    sparse sand has purity < 0.2 as often as a superposition does not; the label stays."""
    mode = physics.get_mode("free-plate", 2, 1)
    pure = identify(Measurement(m_scores={2: 1.0}, radii_over_a=mode.circle_radii_over_a, angular_purity=0.5))
    noisy = identify(Measurement(m_scores={2: 1.0}, radii_over_a=mode.circle_radii_over_a, angular_purity=0.1))
    assert pure and noisy and (noisy.m, noisy.n) == (pure.m, pure.n) == (2, 1)
    assert noisy.confidence == pytest.approx(0.75 * pure.confidence, abs=1e-6)


def test_a_powder_reading_with_impure_angles_is_not_a_single_mode():
    """Powder mounds are broad and smooth: the valleys between them have a clean angular
    profile, so an impure one is no mound pattern (heavy sand read as powder) and the pipeline
    should get the chance to read the other polarity."""
    mode = physics.get_mode("free-plate", 2, 1)
    kw = dict(m_scores={2: 1.0}, radii_over_a=mode.circle_radii_over_a, particles="antinodes")
    assert identify(Measurement(**kw, angular_purity=0.5))
    idf = identify(Measurement(**kw, angular_purity=0.1))
    assert idf.status == "not_a_single_mode" and "harmonic" in idf.reason


def test_three_circles_at_a_modes_radii_vouch_for_a_powder_reading_with_impure_angles():
    """dev easy0048: lumpy powder on a simply supported (6, 3), its three nodal circles found
    within 0.02 a of the mode's, but the mounds broken up along the circles (purity 0.14): the
    circles alone name the mode, so the impure profile lowers the confidence (as for heavy
    sand) instead of withholding the answer. One circle fewer, or one far off, and they do not."""
    radii = np.array(physics.get_mode("simply-supported-plate", 6, 3).circle_radii_over_a)
    scores = {k: 0.2 for k in range(13)}
    scores.update({6: 0.35, 3: 0.21, 12: 0.06})

    def powder(r, purity):
        return identify(Measurement(m_scores=scores, radii_over_a=r, radii_std_over_a=np.full(len(r), 0.006),
                                    coverage=np.full(len(r), 0.65), rim_is_nodal=0.9, clamp_ring=0.04,
                                    particles="antinodes", angular_purity=purity))

    near = radii + np.array([-0.004, 0.001, -0.004])
    clean, lumpy = powder(near, 0.5), powder(near, 0.14)
    assert (clean.status, clean.m, clean.n) == ("ok", 6, 3)
    assert (lumpy.status, lumpy.model, lumpy.m, lumpy.n) == ("ok", "simply-supported-plate", 6, 3)
    assert lumpy.confidence == pytest.approx((0.5 + 0.5 * 0.14 / 0.2) * clean.confidence, abs=1e-6)
    for r in (near[1:], near + np.array([0.0, 0.0, 0.02])):
        idf = powder(r, 0.14)
        assert idf.status == "not_a_single_mode" and "harmonic" in idf.reason


@pytest.mark.parametrize("k,matched,missed,zs,post,ok", [(3, 3, [], [0.5, 1.0, 1.4], 0.8, True),
                                                          (2, 2, [], [0.5, 1.0], 0.8, False),
                                                          (3, 2, [2], [0.5, 1.0], 0.8, False),
                                                          (3, 3, [], [0.5, 1.6, 0.2], 0.8, False),
                                                          (4, 4, [], [0.1, 0.1, 0.1, 0.1], 0.6, False)])
def test_radii_vouch_needs_three_circles_all_close_and_a_sure_label(k, matched, missed, zs, post, ok):
    assert radii_vouch(k, matched, missed, zs, post) is ok


def test_sand_ringing_a_hub_counts_as_sand_at_the_held_centre():
    """A centre-held (0, 1) with a 0.1 a hub: the sand piles on the hub's edge (geometry's hub
    band at ~0.116 a), not in the dead centre, so geometry sees no centre blob; the hub band
    tells the held centre (an m = 0 free-edge or nodal-rim mode has an antinode there)."""
    r = physics.get_mode("centre-held-plate", 0, 1, hub_ratio=0.1).circle_radii_over_a
    kw = dict(m_scores={0: 0.3, 1: 0.2, 2: 0.2}, radii_over_a=r, rim_is_nodal=False, centre_blob=False)
    bare = identify(Measurement(**kw))
    hub = identify(Measurement(**kw, hub_band_over_a=[0.116]))
    far = identify(Measurement(**kw, hub_band_over_a=[0.18]))     # no hub reaches that far
    assert (hub.model, hub.m, hub.n) == ("centre-held-plate", 0, 1)
    assert hub.label_posterior > bare.label_posterior + 0.2
    assert hub.model_confidence > bare.model_confidence + 0.1
    assert far.label_posterior == pytest.approx(bare.label_posterior, abs=1e-9)
    with pytest.raises(ValueError, match="hub_band_over_a"):
        Measurement(radii_over_a=r, hub_band_over_a=[-0.1])


@pytest.mark.parametrize("m", [0, 2, 5])
def test_rim_only_pattern_is_ambiguous_between_nodal_rim_models(m):
    """m diameters and a nodal rim, no interior circle: clamped membrane (m, 1), clamped or
    simply supported plate (m, 0) all fit; the answer must not be confident."""
    meas = Measurement(m_scores={m: 1.0}, radii_over_a=[], rim_is_nodal=True)
    idf = identify(meas)
    assert idf and idf.m == m and idf.model in NODAL_RIM_MODELS
    # m = 0 is "no diameter seen", weaker evidence than lines seen (identify.M0_MAX_GAIN)
    assert idf.counts_confidence > (0.3 if m == 0 else 0.85) and idf.edge_confidence > 0.8
    assert idf.model_confidence < 0.6 and idf.confidence < 0.7


def test_no_pattern():
    idf = identify(Measurement())
    assert not idf and idf.status == "no_pattern" and idf.confidence == 0.0


@pytest.mark.parametrize("m,n", [(3, 1), (5, 2), (6, 1), (0, 2)])
def test_centre_held_free_edge_named_as_free_edge(m, n):
    """Bolted disc: no nodal rim, sand in the dead centre, hub b/a = 0.05."""
    rng = np.random.default_rng(m * 10 + n)
    mode, meas = _measure("centre-held-plate", m, n, rng, hub_ratio=0.05, ring=False)
    meas.centre_blob = True
    idf = identify(meas)
    assert idf.model in FREE_EDGE_MODELS
    assert idf.model in ("free-plate", "centre-held-plate")
    assert (idf.m, idf.n) == (m, n)
    assert idf.edge_confidence > 0.9


def test_calibrated_confidence_on_a_noisy_population():
    """Wrong answers (missed circles, spurious circles) sit below the confidence of 95 % of the
    right ones for most of them; where the radii overrule the counted diameters (misleading m
    evidence) the label is still found, with a doubtful confidence (on renders such overrules
    were mostly wrong: identify.M_UNCOUNTED_FACTOR)."""
    rng = np.random.default_rng(11)
    conf, right, misled = [], [], []
    for _ in range(300):
        model = physics.CIRCULAR_MODELS[rng.integers(6)]
        # Patterns with circles (without any, the label rests on the cues alone: tested below).
        mode = [md for md in physics.ladder(model, max_m=6, max_n=4) if md.nodal_circles][rng.integers(16)]
        drop = [int(rng.integers(mode.nodal_circles))] if mode.nodal_circles > 1 and rng.random() < 0.15 else []
        _, meas = _measure(model, mode.m, mode.n, rng, drop=drop, m_weight=float(rng.uniform(0.6, 0.95)))
        misled.append(rng.random() < 0.1)
        if misled[-1]:
            # misleading angular evidence: m + 1 scores above the true m
            meas = Measurement(m_scores={**meas.m_scores, mode.m + 1: meas.m_scores[mode.m] + 0.05},
                               radii_over_a=meas.radii_over_a,
                               radii_std_over_a=meas.radii_std_over_a, rim_is_nodal=meas.rim_is_nodal,
                               clamp_ring=meas.clamp_ring)
        idf = identify(meas)
        conf.append(idf.confidence)
        right.append((idf.m, idf.n) == (mode.m, mode.n))
    conf, right, misled = np.array(conf), np.array(right), np.array(misled)
    assert right.mean() > 0.95
    clean = ~misled
    t = np.percentile(conf[right & clean], 5)
    wrong = conf[~right]
    assert wrong.size >= 3 and np.mean(wrong >= t) <= 0.35
    assert np.median(wrong) < np.median(conf[right & clean]) - 0.3
    # Overruled by the radii: mostly still right, never as sure as an agreeing pattern.
    assert right[misled].mean() > 0.8
    assert np.median(conf[misled]) < np.median(conf[clean & right]) - 0.3


def _duck_geometry(radii, m, m_scores, *, rim_is_nodal, centre_blob, details=None):
    """Anything with geometry.NodalGeometry's attributes (no geometry import): plain objects."""
    from types import SimpleNamespace as NS

    circles = [NS(radius_over_a=r, radius_std_over_a=0.002, coverage=0.9, ellipticity=0.01, strength=1.0)
               for r in radii]
    g = NS(circles=circles, m=m, m_scores=m_scores, rim_is_nodal=rim_is_nodal, centre_blob=centre_blob,
           particles="nodes")
    if details is not None:
        g.details = details
    return g


def test_from_geometry_duck_typing():
    geom = _duck_geometry([0.8224], 2, {2: 0.95, 4: 0.05}, rim_is_nodal=False, centre_blob=True)
    meas = Measurement.from_geometry(geom)
    assert meas.n_circles == 1 and meas.counted_m == 2
    idf = identify(geom)
    assert (idf.m, idf.n) == (2, 1) and idf.model in ("free-plate", "centre-held-plate")


@pytest.mark.parametrize("kw,name", [({"radii_over_a": [0.5, -0.1]}, "radii_over_a"),
                                     ({"radii_over_a": [0.5], "coverage": [1, 1]}, "coverage"),
                                     ({"m_scores": {2: -1}}, "m_scores"),
                                     ({"m": 1.5}, "m")])
def test_malformed_measurement_names_the_parameter(kw, name):
    with pytest.raises(ValueError, match=name):
        Measurement(**kw)


def test_unknown_model_names_the_parameter():
    with pytest.raises(ValueError, match="models"):
        identify(Measurement(m_scores={1: 1}), models=("square",))


def test_identification_is_falsy_unless_ok():
    assert not Identification(status="no_pattern")
    assert Identification(status="ok")


def test_stored_mode_table_matches_physics():
    """The shipped radii table (chladni_vision/data) is what physics computes."""
    from chladni_vision.identify import MODE_TABLE, _stored_table

    d = _stored_table()
    assert d is not None, f"{MODE_TABLE} missing or of another version: run write_mode_table()"
    rng = np.random.default_rng(0)
    rows = [d["modes"][i] for i in rng.choice(len(d["modes"]), 60, replace=False)]
    for model, hub, m, n, radii in rows:
        kw = {"hub_ratio": hub} if hub is not None else {}
        mode = physics.get_mode(model, m, n, nu=d["nu"], **kw)
        np.testing.assert_allclose(radii, mode.circle_radii_over_a, atol=1e-9, err_msg=f"{model} ({m},{n})")
    counts = {}
    for model, hub, *_ in d["modes"]:
        counts[(model, hub)] = counts.get((model, hub), 0) + 1
    for model in physics.CIRCULAR_MODELS:
        hub = None
        expected = len(physics.ladder(model, max_m=d["max_m"], max_n=d["max_n"]))
        assert counts[(model, hub)] == expected, model


@pytest.mark.parametrize("ring,model", [(True, "clamped-membrane"), (False, "simply-supported-plate")])
def test_clamp_ring_splits_the_membrane_plate_twins(ring, model):
    """The same radii (clamped membrane (2, 3) ~ simply supported plate (2, 2)): a ring round the
    rim names the membrane, none the plate."""
    rng = np.random.default_rng(21)
    _, meas = _measure("clamped-membrane", 2, 3, rng, ring=False)
    meas.clamp_ring = 0.95 if ring else 0.05
    idf = identify(meas)
    assert idf.model == model and idf.m == 2 and idf.n == (3 if ring else 2)
    assert idf.model_confidence > 0.8


def test_pattern_check_lowers_confidence_and_flags_no_match():
    """A verifier that says the sand does not look like the mode lowers the confidence; one
    that finds no match at all makes it not_a_single_mode."""
    rng = np.random.default_rng(4)
    _, meas = _measure("free-plate", 3, 2, rng)
    good = identify(meas, verifier=lambda hyps: [(0.7, 10.0)] * len(hyps))
    fair = identify(meas, verifier=lambda hyps: [(0.5, 10.0)] * len(hyps))
    poor = identify(meas, verifier=lambda hyps: [(0.25, 10.0)] * len(hyps))
    bad = identify(meas, verifier=lambda hyps: [(0.12, 10.0)] * len(hyps))
    none = identify(meas, verifier=lambda hyps: [(0.0, None)] * len(hyps))
    assert good and good.pattern_score == pytest.approx(0.7) and good.confidence > 0.85
    # on renders, answers whose pattern scores >= 0.45 were right 9 times in 10, below 0.2 once
    assert fair.confidence == pytest.approx(good.confidence)
    assert poor and poor.confidence < 0.5 * good.confidence
    assert bad and bad.confidence < 0.15 * good.confidence
    assert not none and none.status == "not_a_single_mode" and "nodal pattern" in none.reason


def test_two_modes_explaining_the_sand_better_is_not_a_single_mode():
    """identify(two_mode=...): the check's gain in correlation decides (verify.two_mode_fit);
    below the threshold it only lowers the confidence, at it the pattern is two modes."""
    from chladni_vision.identify import TWO_MODE_GAIN
    from chladni_vision.verify import TwoModeFit

    rng = np.random.default_rng(5)
    _, meas = _measure("clamped-plate", 2, 2, rng)
    seen = []

    def two(gain):
        def check(hyp, phi_deg):
            seen.append(hyp)
            return TwoModeFit(0.6, 0.6 + gain, None if gain == 0 else (3, 2), 0.3, 0.0, 40.0)
        return check

    clean = identify(meas, two_mode=two(0.0))
    some = identify(meas, two_mode=two(0.5 * TWO_MODE_GAIN))
    pair = identify(meas, two_mode=two(TWO_MODE_GAIN + 0.01))
    assert seen[0][:3] == ("clamped-plate", 2, 2)        # the best label is what gets checked
    assert clean and clean.confidence > 0.85 and clean.details()["two_mode"]["pair"] == pytest.approx(0.6)
    assert some and some.confidence == pytest.approx(0.75 * clean.confidence, rel=1e-6)
    assert not pair and pair.status == "not_a_single_mode" and "two modes" in pair.reason
    assert pair.m is None and pair.confidence <= 0.1 and pair.alternatives[0]["m"] == 2


@pytest.mark.parametrize("score,asked", [(0.79, True), (0.81, False)])
def test_two_mode_check_only_below_a_clear_single_mode(score, asked):
    """A pattern one mode explains at >= TWO_MODE_CHECK_BELOW is not checked for a second one."""
    from chladni_vision.identify import TWO_MODE_CHECK_BELOW
    from chladni_vision.verify import TwoModeFit

    assert 0.79 < TWO_MODE_CHECK_BELOW < 0.81
    _, meas = _measure("clamped-plate", 2, 2, np.random.default_rng(5))
    seen = []

    def check(hyp, phi_deg):
        seen.append(hyp)
        return TwoModeFit(score, score, None, 0.3, 0.0, 40.0)

    res = identify(meas, verifier=lambda hyps: [(score, 10.0) for _ in hyps], two_mode=check)
    assert res and bool(seen) == asked
    assert (res.details()["two_mode"] is not None) == asked


@pytest.mark.parametrize("model,m,n", [("free-plate", 6, 3), ("centre-held-plate", 5, 4), ("clamped-plate", 3, 2)])
def test_rim_band_is_read_both_ways(model, m, n):
    """Geometry may take a ridge beyond ~0.935 a for the rim's sand band (and call the rim
    nodal): on a free edge that is its outermost nodal circle, on a clamped plate rim sand.
    The free edge's (m, n) and the clamped plate's (m, n - 1) share their inner radii, so both
    readings stay in play and the confidence says so."""
    rng = np.random.default_rng(zlib.crc32(f"band{model}{m}{n}".encode()))
    mode, meas = _measure(model, m, n, rng)
    r = np.asarray(meas.radii_over_a)
    band = r[r > 0.935]
    kept = r <= 0.935
    if model == "clamped-plate":   # sand against its rim: a ridge at ~0.95 a, all circles kept
        band, kept = np.array([0.95]), np.ones(len(r), bool)
    assert len(band) == 1
    meas2 = Measurement(m_scores=meas.m_scores, radii_over_a=r[kept], radii_std_over_a=meas.radii_std_over_a[kept],
                        coverage=meas.coverage[kept], rim_is_nodal=True, centre_blob=meas.centre_blob,
                        clamp_ring=meas.clamp_ring, rim_band_over_a=band)
    idf = identify(meas2)
    assert idf and idf.nodal_circles == int(kept.sum())       # the raw count: what geometry reported
    labels = [(idf.m, idf.n, idf.confidence)] + [(a["m"], a["n"], a["score"]) for a in idf.alternatives]
    truth = [x for x in labels if x[:2] == (m, n)]
    assert truth and truth[0][2] >= 0.2, labels                # the true reading is kept
    if (idf.m, idf.n) != (m, n):
        assert idf.confidence < 0.75, labels                   # ... and a wrong one is not sure
    # Without the band the free edge's outer circle is simply missing: its reading loses.
    plain = identify(Measurement(m_scores=meas.m_scores, radii_over_a=r[kept], rim_is_nodal=True,
                                 radii_std_over_a=meas.radii_std_over_a[kept], clamp_ring=meas.clamp_ring))
    if model != "clamped-plate":
        assert (plain.m, plain.n) != (m, n)


@pytest.mark.parametrize("m,n", [(2, 1), (4, 2), (5, 3)])
def test_centre_bolt_names_the_centre_held_plate(m, n):
    """Free and centre-held plates share labels; a bolt seen at the centre tips the model,
    none seen leaves it as it was (most bolts hide under sand)."""
    rng = np.random.default_rng(m * 7 + n)
    _, meas = _measure("centre-held-plate", m, n, rng, hub_ratio=0.05, ring=False)
    without = identify(meas)
    meas.centre_bolt = True
    bolt = identify(meas)
    assert (bolt.m, bolt.n) == (m, n)
    assert bolt.model == "centre-held-plate"
    assert bolt.model_confidence > without.model_confidence + 0.2
    meas.centre_bolt = False
    assert identify(meas).model_confidence == pytest.approx(without.model_confidence, abs=1e-9)


def test_a_bolt_seen_where_two_lines_cross_weighs_less():
    """fresh2 easy0006: a clamped membrane's (2, 1), two thick lines crossing at right angles,
    whose round crossing passed for a bolt (9 % of m = 2 patterns of other models, 1-2 % of
    other m), named a centre-held (2, 0) at 0.96. The same cues with m = 4 still name it."""
    def share(m):
        scores = {k: 0.0 for k in range(13)}
        scores[m] = 1.0
        idf = identify(Measurement(m_scores=scores, radii_over_a=[], rim_is_nodal=0.73, clamp_ring=0.59,
                                   centre_blob=True, centre_bolt=True))
        return idf.model_confidence if idf.model == "centre-held-plate" else 0.0

    assert share(4) > 0.5
    assert share(2) < 0.3


@pytest.mark.parametrize("model,m,n", [("simply-supported-plate", 1, 2), ("centre-held-plate", 5, 2),
                                       ("clamped-membrane", 3, 3)])
def test_faint_ghost_rings_do_not_hide_the_mode(model, m, n):
    """Several rings at a fifth of the real lines' strength (haze, sand on a second mode's
    lines): the mode is still named, not taken for a superposition; as strong as the real
    lines, the same rings make it not_a_single_mode or another mode."""
    rng = np.random.default_rng(m * 11 + n)
    mode, meas = _measure(model, m, n, rng, hub_ratio=0.05 if model == "centre-held-plate" else None)
    true_r = np.array(mode.circle_radii_over_a)
    ghosts = np.array([g for g in (0.15, 0.3, 0.47, 0.62, 0.8)
                       if np.min(np.abs(true_r - g)) > 0.05])[:3]
    order = np.argsort(np.concatenate([meas.radii_over_a, ghosts]))
    k = len(meas.radii_over_a)

    def with_ghosts(strength):
        s = np.concatenate([np.ones(k), np.full(len(ghosts), strength)])
        return Measurement(m_scores=meas.m_scores,
                           radii_over_a=np.concatenate([meas.radii_over_a, ghosts])[order],
                           radii_std_over_a=np.full(k + len(ghosts), SIGMA)[order],
                           coverage=np.full(k + len(ghosts), 0.95), strength=s[order],
                           rim_is_nodal=meas.rim_is_nodal, centre_blob=meas.centre_blob,
                           clamp_ring=meas.clamp_ring)

    faint = identify(with_ghosts(0.2))
    assert faint.status == "ok" and (faint.m, faint.n) == (m, n)
    strong = identify(with_ghosts(1.0))
    assert strong.status == "not_a_single_mode" or (strong.m, strong.n) != (m, n)


def test_doubted_lone_diameter_and_unseen_diameters_lower_the_confidence_not_the_label():
    rng = np.random.default_rng(7)
    _, meas = _measure("clamped-membrane", 1, 2, rng)
    plain = identify(meas)
    assert plain and (plain.m, plain.n) == (1, 2)
    # geometry doubts its lone diameter (details['lone_diameter']['doubt'])
    meas.lone_doubt = 0.9
    doubted = identify(meas)
    assert (doubted.m, doubted.n) == (1, 2)
    assert doubted.confidence < 0.5 * plain.confidence
    # from_geometry reads it from details
    geom = _duck_geometry([0.5], 1, {1: 0.8, 0: 0.1, 2: 0.3}, rim_is_nodal=True, centre_blob=False,
                          details={"lone_diameter": {"doubt": 0.6, "rival_m": 0}})
    assert Measurement.from_geometry(geom).lone_doubt == pytest.approx(0.6)
    # geometry traced no diameter (m = 0) but the answer has one: much less confident (on
    # renders such answers were mostly wrong)
    _, meas = _measure("clamped-membrane", 1, 2, np.random.default_rng(7))
    meas.m = 0
    unseen = identify(meas)
    assert unseen and (unseen.m, unseen.n) == (1, 2)
    assert unseen.confidence < 0.4 * plain.confidence


@pytest.mark.parametrize("m,n", [(4, 4), (2, 3), (1, 3)])
def test_a_missed_outer_circle_of_a_free_edge_counts_against_it(m, n):
    """A clamped plate's (m, n) shares its inner radii with a free edge's (m, n + 1), whose
    outermost circle lies at 0.92-0.95 a: geometry finds such circles as reliably as the inner
    ones, so not seeing it is evidence for the clamped plate (a weak nodal-rim cue only)."""
    r = np.array(physics.get_mode("clamped-plate", m, n).circle_radii_over_a)
    meas = Measurement(m_scores={m: 0.8, m + 1: 0.5, 0: 0.0}, radii_over_a=r + 0.002,
                       radii_std_over_a=np.full(len(r), 0.004), rim_is_nodal=0.6, centre_blob=True)
    idf = identify(meas)
    assert (idf.model, idf.m, idf.n) == ("clamped-plate", m, n)
    assert idf.confidence > 0.8
    free = sum(a["score"] for a in idf.alternatives if a["model"] in FREE_EDGE_MODELS and a["n"] == n + 1)
    assert free < 0.2


@pytest.mark.parametrize("n", [2, 3, 4])
def test_a_pattern_shared_by_two_models_weighs_as_one(n):
    """A centre-held plate's (0, n) and the (1, n) that it shares with the free plate have nearly
    equal radii: with radii that favour neither and diameters that lean to none (m = 0), the
    answer is (0, n); counting the shared (1, n) once per model that has it (x 1.8) made it (1, n)."""
    r = (np.array(physics.get_mode("centre-held-plate", 0, n).circle_radii_over_a)
         + np.array(physics.get_mode("centre-held-plate", 1, n).circle_radii_over_a)) / 2
    meas = Measurement(m_scores={0: 0.27, 1: 0.24, 2: 0.2, 3: 0.18}, radii_over_a=r,
                       radii_std_over_a=np.full(len(r), 0.005), rim_is_nodal=0.4, centre_blob=True)
    idf = identify(meas)
    assert (idf.model, idf.m, idf.n) == ("centre-held-plate", 0, n)
    assert 0.4 < idf.confidence < 0.8          # the diameters lean to m = 0 only slightly
    # the shared (1, n) is still named by the same models, in their prior's ratio
    alt = {(a["model"], a["m"], a["n"]) for a in idf.alternatives}
    assert ("free-plate", 1, n) in alt


def _annuli(m, per_annulus_m, *, own=0.7, rival=0.2):
    """(K, 12) comb correlations: each annulus's order (None: the reported m's) scores ``own``,
    every other order ``rival``, the reported m ``own`` where it is the annulus's order."""
    a = np.full((len(per_annulus_m), 12), rival)
    for k, mk in enumerate(per_annulus_m):
        a[k, (m if mk is None else mk) - 1] = own
    return a


def test_angular_order_changing_with_radius_lowers_the_confidence_not_the_label():
    rng = np.random.default_rng(11)
    _, meas = _measure("clamped-membrane", 4, 3, rng)
    meas.annulus_m_scores = _annuli(4, [None, None, None, None])
    clean = identify(meas)
    assert clean and (clean.m, clean.n) == (4, 3)
    assert clean.order_lead == pytest.approx(-0.5, abs=1e-9)
    # a second mode of order 5 dominates the two outer annuli (a neighbour superposition)
    meas.annulus_m_scores = _annuli(4, [None, None, 5, 5])
    mixed = identify(meas)
    assert (mixed.m, mixed.n) == (4, 3)
    assert mixed.order_lead == pytest.approx(0.5, abs=1e-9)
    assert mixed.confidence == pytest.approx(0.5 * clean.confidence, abs=1e-6)
    # one lopsided annulus is not enough, nor are 2m and m/2 (their combs share m's lines)
    for per in ([None, None, None, 5], [8, 8, None, None], [2, 2, None, None]):
        meas.annulus_m_scores = _annuli(4, per)
        assert identify(meas).confidence == pytest.approx(clean.confidence, abs=1e-6), per
    # m = 0 and a single annulus: not measured
    assert other_order_lead(_annuli(4, [None, 5]), 0) is None
    assert other_order_lead(_annuli(4, [5]), 4) is None


def test_annulus_scores_come_from_geometry_details():
    geom = _duck_geometry([], 3, {3: 0.8, 0: 0.1}, rim_is_nodal=True, centre_blob=False,
                          details={"angular_scores_per_annulus": _annuli(3, [None, 2, 2]).tolist()})
    meas = Measurement.from_geometry(geom)
    assert meas.annulus_m_scores.shape == (3, 12)
    assert other_order_lead(meas.annulus_m_scores, 3) == pytest.approx(0.5, abs=1e-9)
    with pytest.raises(ValueError, match="annulus_m_scores"):
        Measurement(m_scores={1: 1}, annulus_m_scores=[[0.1, np.nan]])


def test_confidence_falls_with_circle_ellipticity_before_the_cut():
    rng = np.random.default_rng(5)
    _, meas = _measure("clamped-plate", 3, 3, rng)
    conf = {}
    for ell in (0.0, 0.03, 0.10, 0.149):
        meas.ellipticity = np.zeros(meas.n_circles)
        meas.ellipticity[-1] = ell                 # the outer circle is the elliptical one
        idf = identify(meas)
        assert idf and (idf.m, idf.n) == (3, 3), ell
        conf[ell] = idf.confidence
    assert conf[0.03] == pytest.approx(conf[0.0], abs=1e-9)          # measurement scatter
    assert conf[0.10] == pytest.approx(0.75 * conf[0.0], abs=1e-6)   # half way to the cut
    assert conf[0.149] == pytest.approx(0.505 * conf[0.0], abs=1e-6)
    meas.ellipticity[-1] = 0.16
    assert identify(meas).status == "not_a_single_mode"


def test_order_change_and_a_better_pair_together_are_not_a_single_mode():
    """Either sign of a second mode alone lowers the confidence; both together flag it."""
    from chladni_vision.identify import TWO_MODE_GAIN
    from chladni_vision.verify import TwoModeFit

    def two(gain):
        return lambda hyp, phi_deg: TwoModeFit(0.6, 0.6 + gain, (5, 2), 0.3, 90.0, 40.0)

    rng = np.random.default_rng(3)
    _, meas = _measure("clamped-plate", 4, 2, rng)
    meas.annulus_m_scores = _annuli(4, [None, None, None, None])
    pair_only = identify(meas, two_mode=two(0.6 * TWO_MODE_GAIN))
    assert pair_only and (pair_only.m, pair_only.n) == (4, 2)
    meas.annulus_m_scores = _annuli(4, [None, None, 5, 5])   # order 5 outside
    both = identify(meas, two_mode=two(0.6 * TWO_MODE_GAIN))
    assert not both and both.status == "not_a_single_mode" and "angular order" in both.reason
    assert both.alternatives[0]["m"] == 4 and both.confidence <= 0.1
    weak = identify(meas, two_mode=two(0.4 * TWO_MODE_GAIN))
    assert weak and (weak.m, weak.n) == (4, 2)
    # Powder: its lines are midlines of wide mounds and its annulus orders come from the same
    # mound valleys, so only the two-mode gain itself flags it (dev easy0041: gain 0.058).
    meas.particles = "antinodes"
    powder = identify(meas, two_mode=two(0.83 * TWO_MODE_GAIN))
    assert powder and (powder.m, powder.n) == (4, 2)
    meas.annulus_m_scores = _annuli(4, [None, None, None, None])
    clean = identify(meas, two_mode=two(0.0))
    assert powder.confidence == pytest.approx(clean.confidence * (1 - 0.5 * 0.83) * 0.5, rel=1e-6)
    assert not identify(meas, two_mode=two(TWO_MODE_GAIN + 0.01))


@pytest.mark.parametrize("contrast,factor", [(None, 1.0), (float("nan"), 1.0), (1.0, 0.3), (1.3, 0.3),
                                             (1.4, 0.3), (1.476, 0.352), (1.5, 0.4), (1.65, 0.7),
                                             (1.8, 1.0), (12.0, 1.0)])
def test_contrast_factor_follows_how_clearly_the_sand_stands_off_the_plate(contrast, factor):
    assert contrast_factor(contrast) == pytest.approx(factor, abs=1e-9)


def test_pipeline_confidence_records_the_segmentation_contrast(monkeypatch):
    """The kept reading's segmentation contrast is part of the confidence's evidence (with the
    old contrast factor kept in legacy_confidence for comparison); the reported confidence is
    the confidence model's output on that evidence."""
    from chladni_vision import confidence as C
    from chladni_vision import identify as idmod
    from chladni_vision.pipeline import run_stages
    from chladni_vision.synthetic import Degradations, Pose, Sand, Scene, default_camera, default_rig, render

    size = (800, 600)
    sc = Scene(model="clamped-membrane", m=2, n=2, phi_deg=17.0, rig=default_rig(150.0),
               camera=default_camera(size, dist=(0.0, 0.0, 0.0, 0.0, 0.0)),
               pose=Pose(tilt_deg=5.0, tilt_azimuth_deg=30.0, roll_deg=8.0),
               sand=Sand(n_grains=20000, line_width_over_a=0.03), degrade=Degradations(noise=1.0))
    photo = cv2.imdecode(np.frombuffer(render(sc, seed=0).jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)
    st = run_stages(photo, sc.rig)
    c = float(st.sand.details["contrast"])
    ev = st.result.details["confidence"]["evidence"]
    assert st.result.status == "ok" and c > idmod.CONTRAST_CLEAR
    assert ev["contrast"] == pytest.approx(c, abs=1e-9)
    assert ev["legacy_confidence"] == pytest.approx(st.identification.confidence, abs=1e-9)
    assert st.result.confidence == pytest.approx(C.predict(ev), abs=1e-4)
    # the same photo, judged as if its sand stood only just off the plate: the old factor's
    # floor shows in legacy_confidence, the same answer
    monkeypatch.setattr(idmod, "CONTRAST_NO_SAND", c - 0.01)
    monkeypatch.setattr(idmod, "CONTRAST_CLEAR", c + 10.0)
    weak = run_stages(photo, sc.rig).result
    assert (weak.status, weak.m, weak.n) == ("ok", st.result.m, st.result.n)
    assert weak.details["confidence"]["evidence"]["legacy_confidence"] == pytest.approx(
        idmod.CONTRAST_FLOOR * st.identification.confidence, abs=1e-9)


@pytest.mark.parametrize("rms,factor", [(0.0, 1.0), (0.004, 1.0), (0.008, 0.65), (0.012, 0.3), (0.05, 0.3)])
def test_residual_factor_falls_with_the_radii_misfit(rms, factor):
    assert residual_factor(rms) == pytest.approx(factor, abs=1e-9)


def test_a_misread_plate_scale_that_another_mode_absorbs_is_not_confident():
    """dev rim0008: a rim-only rectification took something 10 % outside the rim for it, so a
    clamped membrane's (6, 3) circles come out 0.907 x their radii and the true rim's sand as a
    rim-band ridge at 0.94 a. The free membrane's (6, 4) has the same inner radius ratios and
    an outer circle at 0.912 a: every radius fits within 3 sigma, but 0.016 a RMS off, far
    beyond heavy sand's ~0.001 a. The label stays (the posterior ranks it first), the
    confidence says it fits badly; a powder reading (imprecise midlines) keeps it unpenalised."""
    scores = {k: 0.1 for k in range(13)}
    scores.update({0: 0.0, 3: 0.55, 6: 0.8, 12: 0.42})

    def meas(radii, *, band=(0.940,), rim=0.86, particles="nodes"):
        return Measurement(m_scores=scores, radii_over_a=radii, radii_std_over_a=np.full(len(radii), 0.0035),
                           rim_is_nodal=rim, rim_band_over_a=list(band), clamp_ring=0.19, centre_blob=False,
                           particles=particles)

    misread = 0.907 * np.array(physics.get_mode("clamped-membrane", 6, 3).circle_radii_over_a)
    idf = identify(meas(misread))
    assert (idf.status, idf.model, idf.m, idf.n) == ("ok", "free-membrane", 6, 4)
    assert idf.residual_over_a == pytest.approx(0.0163, abs=0.001)
    assert idf.label_posterior > 0.95 and idf.confidence < 0.35
    powder = identify(meas(misread, particles="antinodes"))
    # (powder's posterior is broader, its radii being imprecise: no misfit factor on top)
    assert (powder.model, powder.m, powder.n) == ("free-membrane", 6, 4)
    assert powder.evidence["fit_factor"] == 1.0 and powder.confidence > 0.6
    # the same mode measured where it is: full confidence
    ok = identify(meas(np.array(physics.get_mode("free-membrane", 6, 4).circle_radii_over_a), band=(), rim=0.1))
    assert (ok.model, ok.m, ok.n) == ("free-membrane", 6, 4) and ok.residual_over_a < 0.001
    assert ok.confidence > 0.9


def test_point_symmetry_is_the_even_harmonics_share_of_the_angular_profile():
    th = np.arange(720) * (2 * np.pi / 720)
    # a diameter (two lines 180 degrees apart) repeats every 180 degrees: all power even
    diameter = np.exp(-0.5 * (np.angle(np.exp(1j * th)) / 0.05) ** 2) \
        + np.exp(-0.5 * (np.angle(np.exp(1j * (th - np.pi))) / 0.05) ** 2)
    assert point_symmetry(np.vstack([np.rad2deg(th), diameter])) == pytest.approx(1.0, abs=1e-9)
    # sand heaped on one side only: the lopsided part is odd
    lopsided = np.clip(np.cos(th), 0.0, None)
    # (a half-wave rectified cosine: variance 1/4 - 1/pi^2, of which its odd part cos / 2 holds 1/8)
    even = 1 / 8 - 1 / np.pi ** 2
    assert point_symmetry(lopsided) == pytest.approx(even / (even + 1 / 8), abs=0.005)
    assert point_symmetry(np.cos(th)) == pytest.approx(0.0, abs=1e-9)
    # samples off the plate (NaN) are filled; a flat or empty profile says nothing
    holed = diameter.copy()
    holed[100:110] = np.nan
    assert point_symmetry(holed) == pytest.approx(1.0, abs=0.01)
    assert point_symmetry(np.ones(360)) is None and point_symmetry(None) is None
    assert point_symmetry(np.full(360, np.nan)) is None


def test_a_lopsided_powder_m1_reading_is_not_confident_and_others_are_not_touched():
    """Quick bolted0002: powder rings of a centre-held (0, 4) with glare across them gave a
    2-tooth comb (0.42) and (1, 4) at 0.99, with an angular profile whose odd power (0.58)
    exceeded its even power: no diameter is point-symmetric like that."""
    rng = np.random.default_rng(11)
    _, meas = _measure("centre-held-plate", 1, 3, rng, m_weight=0.45)
    meas.particles = "antinodes"
    meas.point_symmetry = 0.9
    clean = identify(meas)
    assert clean and (clean.m, clean.n) == (1, 3)
    meas.point_symmetry = 0.42
    lopsided = identify(meas)
    assert (lopsided.m, lopsided.n) == (1, 3)
    assert lopsided.confidence == pytest.approx(SYMMETRY_FLOOR * clean.confidence, rel=1e-6)
    assert symmetry_factor(0.575) == pytest.approx(0.575, abs=1e-9)
    assert symmetry_factor(0.7) == 1.0
    # heavy sand's diameter is sand seen along a line: a glare-lopsided profile leaves it alone
    meas.particles = "nodes"
    heavy = identify(meas)
    meas.point_symmetry = 0.9
    assert heavy.confidence == pytest.approx(identify(meas).confidence, rel=1e-9)
    # m = 2 lives in the even harmonics too but is not judged by them here
    _, meas2 = _measure("centre-held-plate", 2, 2, rng)
    meas2.point_symmetry = None
    plain2 = identify(meas2)
    meas2.point_symmetry = 0.3
    assert identify(meas2).confidence == pytest.approx(plain2.confidence, rel=1e-9)
    # from_geometry measures it on geometry's angular profile
    th = np.arange(0.0, 360.0, 0.5)
    geom = _duck_geometry([0.5], 1, {1: 0.8, 0: 0.1, 2: 0.3}, rim_is_nodal=False, centre_blob=False)
    geom.angular_profile = np.vstack([th, np.cos(np.deg2rad(th)) + 2.0])
    assert Measurement.from_geometry(geom).point_symmetry == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(ValueError, match="point_symmetry"):
        Measurement(m_scores={1: 1}, point_symmetry=1.5)


def test_powder_radii_are_trusted_less_than_heavy_sand_lines():
    """fresh2 easy0024: a centre-held (0, 3) in powder, its inner bare band 0.021 a inside the
    node (0.363 a), which a free plate's (1, 3) (0.351 a) fitted better at heavy sand's radius
    floor, against angular evidence for m = 0. Powder locates a node to ~0.02 a."""
    from chladni_vision.identify import POWDER_RADIUS_FLOOR_OVER_A

    scores = {0: 0.27, 1: 0.20, 2: 0.16, 3: 0.10, 4: 0.03, 5: 0.07, 6: 0.05}
    radii = [0.342, 0.658, 0.901]          # truth: 0.363, 0.649, 0.908
    kw = dict(m_scores=scores, radii_over_a=radii, radii_std_over_a=[0.004] * 3,
              coverage=[0.95] * 3, centre_blob=False)
    powder = identify(Measurement(particles="antinodes", **kw))
    assert powder and (powder.model, powder.m, powder.n) == ("centre-held-plate", 0, 3)
    # the same radii as heavy-sand lines are taken at their word
    heavy = identify(Measurement(particles="nodes", **kw))
    assert (heavy.m, heavy.n) == (1, 3)
    assert 0.015 <= POWDER_RADIUS_FLOOR_OVER_A <= 0.025


def test_evidence_says_when_the_radii_fit_another_m_than_the_diameters_chose():
    """A centre-held (0, 2) whose radii are exact but whose sand also shows one straight line
    (a specular streak read as a diameter): the diameters make it an m = 1 reading, and the
    evidence records that the radii fit m = 0 better (radii_lead < 0) and that the runner-up
    counts differ in m; the same radii with no line leave the radii on the reading's side."""
    mode = physics.get_mode("centre-held-plate", 0, 2)
    r = np.array(mode.circle_radii_over_a)
    kw = dict(radii_over_a=r, radii_std_over_a=np.full(len(r), 0.002), coverage=np.full(len(r), 1.0),
              rim_is_nodal=False, centre_blob=True, clamp_ring=False)
    streak = identify(Measurement(m_scores={0: 0.0, 1: 0.77, 2: 0.54, 3: 0.43}, **kw))
    assert streak and streak.m == 1
    ev = streak.evidence
    assert ev["radii_lead"] < -1.0
    assert ev["second_counts_m"] == 0 and ev["second_counts_circles"] == 2
    assert 0.0 <= ev["second_counts_posterior"] < ev["counts_posterior"]
    assert ev["min_matched_rel_strength"] == pytest.approx(1.0, abs=1e-9)
    assert ev["max_extra_rel_strength"] == 0.0
    assert ev["m_score"] == pytest.approx(0.77, abs=1e-9)
    clean = identify(Measurement(m_scores={0: 0.6, 1: 0.3, 2: 0.2}, **kw))
    assert clean and (clean.m, clean.n) == (0, 2)
    assert clean.evidence["radii_lead"] >= 0.0


def test_evidence_names_the_weakest_counted_circle_and_the_strongest_left_out():
    """The weakest matched circle's strength relative to the pattern's strong lines, and an
    unexplained circle's, are recorded (a spurious circle that made the label is the faintest)."""
    mode = physics.get_mode("clamped-membrane", 2, 3)
    r = np.r_[mode.circle_radii_over_a, 0.25]
    order = np.argsort(r)
    strength = np.r_[np.ones(len(mode.circle_radii_over_a)), 0.3][order]
    meas = Measurement(m_scores={2: 0.9, 1: 0.5, 3: 0.5, 4: 0.6}, radii_over_a=r[order],
                       radii_std_over_a=np.full(len(r), 0.002), coverage=np.full(len(r), 0.95),
                       strength=strength, rim_is_nodal=True, clamp_ring=True)
    idf = identify(meas)
    assert idf and (idf.m, idf.n) == (2, 3)
    ev = idf.evidence
    assert ev["min_matched_rel_strength"] == pytest.approx(1.0, abs=1e-6)
    assert ev["max_extra_rel_strength"] == pytest.approx(0.3, abs=1e-6)
    assert ev["min_matched_coverage"] == pytest.approx(0.95, abs=1e-9)


def test_matched_radii_are_the_circles_the_mode_takes_as_nodal():
    """Sand ringing a hub at 0.12 a is no nodal circle of the centre-held (4, 1): identify names
    the measured circle it matched, which details["identify"] reports beside the raw counts."""
    mode = physics.get_mode("centre-held-plate", 4, 1, hub_ratio=0.1)
    scores = {k: 0.1 for k in range(13)}
    scores[4] = 0.9
    radii = [0.12, mode.circle_radii_over_a[0] + 0.002]
    idf = identify(Measurement(m_scores=scores, radii_over_a=radii, radii_std_over_a=[0.004, 0.004],
                               coverage=[0.9, 0.95], centre_bolt=True, rim_is_nodal=0.1))
    assert (idf.model, idf.m, idf.n) == ("centre-held-plate", 4, 1)
    assert idf.nodal_circles == 2
    assert idf.matched_radii_over_a == pytest.approx((radii[1],), abs=1e-9)
    assert idf.details()["matched_radii_over_a"] == list(idf.matched_radii_over_a)
