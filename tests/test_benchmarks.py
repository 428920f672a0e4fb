"""Smoke tests of benchmarks/accuracy.py and benchmarks/speed.py at their --tiny size, plus
the scoring helpers that the accuracy numbers rest on.

Both benchmarks run as users run them (one command each, in a fresh process); they are started
together so the pair takes about as long as the slower one.
"""
from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
BENCH = REPO / "benchmarks"
PNG = b"\x89PNG\r\n\x1a\n"


def _load(name):
    sys.path.insert(0, str(BENCH))
    try:
        spec = importlib.util.spec_from_file_location(f"bench_{name}", BENCH / f"{name}.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod  # dataclasses look their module up there
        spec.loader.exec_module(mod)
        return mod
    finally:
        sys.path.remove(str(BENCH))


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    """Start both tiny benchmarks at once; yield their output folders and finished processes."""
    root = tmp_path_factory.mktemp("bench")
    acc_out, speed_out = root / "acc", root / "speed"
    procs = {
        "accuracy": subprocess.Popen([sys.executable, str(BENCH / "accuracy.py"), "--tiny", "--out", str(acc_out),
                                      "--worst", "2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=root),
        "speed": subprocess.Popen([sys.executable, str(BENCH / "speed.py"), "--tiny", "--json", "--out",
                                   str(speed_out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=root),
    }
    done = {}
    for k, p in procs.items():
        out, err = p.communicate(timeout=240)
        done[k] = (p.returncode, out.decode(), err.decode())
    return {"acc": acc_out, "speed": speed_out, "done": done}


def test_accuracy_tiny_outputs_parse_and_agree(tiny_runs):
    rc, out, err = tiny_runs["done"]["accuracy"]
    assert rc == 0, err[-2000:]
    d = tiny_runs["acc"]
    assert "## Issue-4 targets" in out
    md = (d / "accuracy.md").read_text()
    assert "| issue-4 target |" in md and "## Condition groups" in md
    summary = json.loads((d / "summary.json").read_text())
    cases = [json.loads(line) for line in (d / "cases.jsonl").read_text().splitlines()]
    assert summary["photos"] == len(cases) == 4
    assert summary["machine"]["cores"] >= 1 and summary["machine"]["opencv"]
    # The table's rates are the cases' counts: recompute two of them independently.
    g = summary["groups"]["all single modes"]
    single = [c for c in cases if c["single_mode"]]
    assert g["n"] == len(single)
    assert g["exact"] == pytest.approx(sum(c["exact"] for c in single) / len(single), abs=1e-12)
    assert g["answered"] == pytest.approx(sum(c["status"] == "ok" for c in single) / len(single), abs=1e-12)
    from chladni_vision.physics import counts_from_index

    for c in cases:
        assert c["label"] == (c["status"] == "ok" and (c["got_model"], c["got_m"], c["got_n"])
                              == (c["model"], c["m"], c["n"]))
        assert c["exact"] == (c["status"] == "ok" and c["got_m"] == c["m"]
                              and counts_from_index(c["got_model"], c["got_m"], c["got_n"]) == c["true_circles"])
        assert c["label"] <= c["exact"]
        assert all(0.0 <= e < 0.5 for e in c["radius_err_over_a"])
        assert all(0.0 <= e <= 90.0 for e in c["angle_err_deg"])
        assert c["seconds"] > 0
    assert len(summary["targets"]) == 8
    for t in summary["targets"]:
        assert t["value"] is None or (math.isfinite(t["value"]) and t["pass"] in (True, False))
    for name in ("accuracy_vs_conditions.png", "confusion.png"):
        data = (d / name).read_bytes()
        assert data[:8] == PNG and len(data) < 150_000
    assert 1 <= len(list((d / "worst").glob("*.jpg"))) <= 2
    # Visibility: one per case (None only with no single template), the legible rows from the cases.
    assert "## By visibility" in md and "exact % legible" in md
    assert all("visibility" in c for c in cases)
    assert any(c["visibility"] is not None and c["visibility"] > 0 for c in cases)
    thr = summary["visibility_legible_threshold"]
    leg = [c for c in single if c["visibility"] is not None and c["visibility"] >= thr]
    assert summary["legible_groups"]["all single modes"]["n"] == len(leg)


def test_speed_tiny_json_parses_and_ratios_are_consistent(tiny_runs):
    rc, out, err = tiny_runs["done"]["speed"]
    assert rc == 0, err[-2000:]
    res = json.loads(out)
    assert res == json.loads((tiny_runs["speed"] / "speed.json").read_text())
    assert "| stage |" in (tiny_runs["speed"] / "speed.md").read_text()
    (label, entry), = res["sizes"].items()
    st = entry["stages"]
    assert entry["image_size"] == [640, 480]
    for k, v in st["median_ms"].items():
        assert math.isfinite(v) and v > 0, k
    assert st["ratio_to_imread"]["imread_grey"] == pytest.approx(1.0)
    # Each ratio is a median of per-run ratios, so it agrees with its samples.
    for k in ("decode", "analyse"):
        per_run = sorted(a / b for a, b in zip(st["samples_ms"][k], st["samples_ms"]["imread_grey"]))
        assert per_run[0] - 1e-9 <= st["ratio_to_imread"][k] <= per_run[-1] + 1e-9
    assert st["median_ms"]["analyse"] > st["median_ms"]["imread_grey"]
    pr = entry["process"]
    assert pr["chladni_analyse"]["exit"] in (0, 3)
    assert pr["chladni_analyse"]["peak_mb"] > pr["imread_process"]["peak_mb"] > 5
    assert res["help"]["exit"] == 0 and 0 < res["help"]["seconds"] < pr["chladni_analyse"]["seconds"]
    assert res["batch_1"]["photos"] == res["batch_2"]["photos"] == 4
    assert res["batch_1"]["exit"] == res["batch_2"]["exit"] == 0
    assert res["calibrate"]["exit"] == 0 and res["calibrate"]["views"] == 8
    assert [t["target"] for t in res["targets"]][2] == "batch 2 workers / 1 worker"
    assert res["targets"][3]["raw"] is None  # no steady rate at the tiny size
    assert res["targets"][2]["raw"] == pytest.approx(res["batch_2"]["photos_per_s"] / res["batch_1"]["photos_per_s"])


@pytest.mark.parametrize("measured, truth, expect", [
    ([0.5], [179.5], [1.0]),                       # across the 0 / 180 wrap
    ([10.0, 100.0], [99.0, 11.0], [1.0, 1.0]),     # order does not matter
    ([30.4, 90.4, 150.4], [30.0, 90.0, 150.0], [0.4, 0.4, 0.4]),
    ([1.0, 61.0, 121.0], [179.0, 59.0, 119.0], [2.0, 2.0, 2.0]),  # m = 3, wrapped
])
def test_angle_errors_modulo_the_m_fold_symmetry(measured, truth, expect):
    acc = _load("accuracy")
    assert acc.angle_errors_deg(measured, truth) == pytest.approx(expect, abs=1e-9)


def test_wilson_interval_and_percentiles():
    common = _load("_common")
    lo, hi = common.wilson_interval(49, 50)
    assert 0.89 < lo < 0.90 and hi == pytest.approx(0.9965, abs=1e-3)
    assert common.wilson_interval(0, 10)[0] == 0.0
    assert common.percentile([], 50) is None and common.percentile([None, 2.0, 4.0], 50) == 3.0


# ------------------------------------------------------------------------------ visibility

A_MM, CX = 100.0, 227.5  # plate radius; centre px: top-view cells land on whole photo pixels


def _truth(model="clamped-membrane", m=2, n=2, phi=20.0, particles="nodes", width=0.04):
    s = 128 / A_MM  # px per mm: the top view (256 px over 2 a) samples the photo 1:1
    return {"single_mode": True, "model": model, "m": m, "n": n, "px_per_mm_at_center": s,
            "plate": {"shape": "circle", "radius_mm": A_MM},
            "H_img_from_plate": [[s, 0.0, CX], [0.0, s, CX], [0.0, 0.0, 1.0]],
            "scene": {"phi_deg": phi, "nu": 0.3, "hub_ratio": None, "look": {}, "camera": {"image_size": [456, 456]},
                      "sand": {"particles": particles, "line_width_over_a": width}}}


def _photo(tmp_path, sand_bgr, plate_bgr=(100, 100, 100), noise=4.0, phi=20.0, width=0.04, seed=1):
    """A clamped membrane's (2, 2) drawn by hand: diameters at phi + 45 and phi + 135 deg, the
    interior circle at j_21 / j_22 = 0.6101 a; Gaussian noise per channel, saved as PNG."""
    import cv2
    import numpy as np

    rng = np.random.default_rng(seed)
    img = np.zeros((456, 456, 3), np.float64) + plate_bgr
    mask = np.zeros((456, 456), np.uint8)
    a_px, t = 128.0, max(1, round(width * 128))
    c = (round(CX * 16), round(CX * 16))  # cv2 shift=4: sub-pixel centre
    cv2.circle(mask, c, round(0.6101 * a_px * 16), 1, t, cv2.LINE_8, 4)
    for ang in (phi + 45, phi + 135):
        d = np.array([math.cos(math.radians(ang)), math.sin(math.radians(ang))]) * a_px * 16
        cv2.line(mask, tuple(np.round(np.array(c) - d).astype(int)), tuple(np.round(np.array(c) + d).astype(int)),
                 1, t, cv2.LINE_8, 4)
    img[mask > 0] = sand_bgr
    img += rng.normal(0.0, noise, img.shape)
    path = tmp_path / f"p{seed}.png"
    cv2.imwrite(str(path), np.clip(np.round(img), 0, 255).astype(np.uint8))
    return str(path)


def test_visibility_is_the_contrast_over_the_noise_in_grey(tmp_path):
    acc = _load("accuracy")
    # +30 levels on each channel over independent noise of 4: grey's noise is 4 |(0.299, 0.587,
    # 0.114)| = 2.67, the best colour axis (1, 1, 1) / sqrt(3) sees 30 sqrt(3) / 4.
    grey_sd = 4 * math.hypot(0.299, 0.587, 0.114)
    bright = acc.visibility(_photo(tmp_path, (130, 130, 130)), _truth())
    assert bright and bright.d_prime_grey == pytest.approx(30 / grey_sd, abs=0.8)
    assert bright.d_prime == pytest.approx(30 * math.sqrt(3) / 4, abs=1.0)
    dark = acc.visibility(_photo(tmp_path, (70, 70, 70), seed=2), _truth())
    assert dark.d_prime_grey == pytest.approx(-30 / grey_sd, abs=0.8)
    assert dark.d_prime == pytest.approx(30 * math.sqrt(3) / 4, abs=1.0)
    blank = acc.visibility(_photo(tmp_path, (100, 100, 100), seed=3), _truth())
    assert abs(blank.d_prime) < 0.5 and abs(blank.d_prime_grey) < 0.5
    # The same photo against another mode's template (lines elsewhere) reads far lower.
    wrong = acc.visibility(_photo(tmp_path, (130, 130, 130)), _truth(m=3, n=1))
    assert wrong.d_prime < 0.4 * bright.d_prime


def test_visibility_finds_iso_luminant_colour_sand(tmp_path):
    acc = _load("accuracy")
    # Blue-ish sand of the plate's grey level: grey sees nothing, the best colour axis does.
    v = acc.visibility(_photo(tmp_path, (140, 100, 100 - 40 * 0.114 / 0.299)), _truth())
    assert abs(v.d_prime_grey) < 1.0
    assert v.d_prime == pytest.approx(math.hypot(40, 40 * 0.114 / 0.299) / 4, abs=1.0)


def test_visibility_masks_follow_the_physics():
    import numpy as np

    acc = _load("accuracy")
    c = (np.arange(256) + 0.5) / 256 * 2 - 1
    X, Y = np.meshgrid(c, c)
    # Powder on a clamped membrane's (1, 1): the lobe at phi = 30 deg peaks at r = j'_11 / j_11 = 1.8412 / 3.8317 a.
    on, off = acc.truth_masks(_truth(m=1, n=1, phi=30.0, particles="antinodes"))
    lobe = on & (X * math.cos(math.radians(30)) + Y * math.sin(math.radians(30)) > 0)
    assert np.hypot(X[lobe], Y[lobe]).mean() == pytest.approx(1.8412 / 3.8317, abs=0.03)
    assert math.degrees(math.atan2(Y[lobe].mean(), X[lobe].mean())) == pytest.approx(30.0, abs=1.0)
    assert not (on & off).any()
    # Heavy sand: on within 0.4 line widths of the (2, 2) lines, never near the antinode at phi.
    on, off = acc.truth_masks(_truth(phi=20.0, width=0.04))
    r = np.hypot(X, Y)
    circle = np.abs(r - 0.6101) < 0.004
    assert on[circle & (r > 0.1)].mean() > 0.9
    antinode = (np.abs(r - 0.3) < 0.01) & (np.abs(np.degrees(np.arctan2(Y, X)) - 20.0) < 3)
    assert off[antinode].all()
    assert acc.truth_masks({**_truth(), "single_mode": False}) is None


def test_plate_to_image_through_the_lens_matches_the_homography_without_distortion():
    import cv2
    import numpy as np

    acc = _load("accuracy")
    K = np.array([[1400.0, 0, 960], [0, 1400.0, 640], [0, 0, 1]])
    rvec, t = np.array([0.3, -0.2, 0.5]), np.array([10.0, -5.0, 600.0])
    Rm = cv2.Rodrigues(rvec)[0]
    H = K @ np.column_stack([Rm[:, 0], Rm[:, 1], t])
    pts = np.array([[0.0, 0.0], [100.0, -50.0], [-120.0, 80.0]])
    pose = {"rvec": rvec.tolist(), "t_cam_from_plate_mm": t.tolist()}
    cam = {"camera_matrix": K.tolist(), "dist_coeffs": [0.0] * 5, "image_size": [1920, 1280]}
    lens = acc._plate_to_image({"camera_pose": pose, "scene": {"camera": cam}}, pts)
    homog = acc._plate_to_image({"H_img_from_plate": (H / H[2, 2]).tolist(), "scene": {}}, pts)
    assert np.abs(lens - homog).max() < 1e-6
    barrel = acc._plate_to_image({"camera_pose": pose, "scene": {"camera": {**cam, "dist_coeffs": [-0.2, 0, 0, 0, 0]}}},
                                 pts)
    assert np.abs(barrel - homog).max() > 1.0  # the lens path does apply the distortion


def test_visibility_discounts_large_scale_light_and_flat_plates(tmp_path):
    import cv2
    import numpy as np

    acc = _load("accuracy")
    plain = acc.visibility(_photo(tmp_path, (130, 130, 130)), _truth())
    # A light gradient of 60 levels across the plate (vignetting, a lamp to one side) is not noise.
    p = _photo(tmp_path, (130, 130, 130))
    img = cv2.imread(p).astype(np.float64) + np.linspace(-30, 30, 456)[None, :, None]
    cv2.imwrite(p, np.clip(np.round(img), 0, 255).astype(np.uint8))
    lit = acc.visibility(p, _truth())
    assert lit.d_prime_grey == pytest.approx(plain.d_prime_grey, rel=0.15)
    # A noiseless plate: the 8-bit quantisation (1 / sqrt(12) of a level) is the noise floor.
    flat = acc.visibility(_photo(tmp_path, (130, 130, 130), noise=0.0, seed=5), _truth())
    assert flat.d_prime_grey == pytest.approx(30 * math.sqrt(12), rel=0.1)


# ------------------------------------------------------------------------------ the second renderer

def _membrane_radii(model, m, k):
    from scipy import special
    if model == "clamped-membrane":
        z = special.jn_zeros(m, k + 1)
        return z[:-1] / z[-1]
    n = k if m == 0 else k + 1
    top = special.jnp_zeros(m, n)[-1]
    z = special.jn_zeros(m, k + 1)
    return z[z < top][:k] / top


def test_alt_render_shapes_have_the_reference_nodal_circles(reference_dir):
    """benchmarks/alt_render.py builds its shapes from the reference tables' lambda and C: their
    sign changes must fall on the tables' nodal radii (membranes: on alpha_mp / alpha_mn)."""
    alt = _load("alt_render")
    files = {"clamped-plate": "plate_clamped.csv", "simply-supported-plate": "plate_simply_supported_nu0.3.csv",
             "free-plate": "plate_free_nu0.3.csv",
             "centre-held-plate": "plate_centre_point_supported_free_edge_nu0.3.csv"}
    table = {}
    for model, name in files.items():
        for r in alt._plate_rows(name, reference_dir):
            table[model, int(r["m_nodal_diameters"]), int(r["n_nodal_circles"])] = [
                float(r[f"r{i}_over_a"]) for i in range(1, 5) if r[f"r{i}_over_a"]]
    modes = alt.mode_table(reference_dir)
    assert {mod for mod, *_ in modes} == set(alt.MODELS)
    for model, m, k, kind, params in modes:
        want = table[model, m, k] if model in files else _membrane_radii(model, m, k)
        got = alt.interior_zeros(kind, params, m)
        assert len(got) == k, (model, m, k)
        np.testing.assert_allclose(got, want, atol=2e-4, err_msg=f"{model} ({m}, {k})")


@pytest.mark.parametrize("powder", [False, True])
def test_alt_render_grains_go_to_nodes_or_antinodes(powder):
    """Heavy grains hop in proportion to |w| and come to rest on the nodal lines; powder climbs
    to the antinodes. Shape: J_2(alpha_22 r) cos 2 theta (two diameters, one circle at 0.61 a)."""
    from scipy import special
    alt = _load("alt_render")
    g = 401
    ax = np.linspace(-1, 1, g)
    x, y = np.meshgrid(ax, ax)
    r, th = np.hypot(x, y), np.arctan2(y, x)
    alpha = special.jn_zeros(2, 2)
    w = special.jv(2, alpha[1] * np.minimum(r, 1)) * np.cos(2 * th)
    w_max = np.abs(w[r <= 1]).max()
    w /= w_max
    rng = np.random.default_rng(3)
    steps, hop = (60, 0.004) if powder else (150, 0.05)
    p = alt.settle_grains(w, 4000, steps, hop, 0.002, powder, free_edge=False, rng=rng)
    pr, pt = np.hypot(p[:, 0], p[:, 1]), np.arctan2(p[:, 1], p[:, 0])
    amp = np.abs(special.jv(2, alpha[1] * np.minimum(pr, 1)) * np.cos(2 * pt)) / w_max
    if powder:
        # Grains spread evenly would have a median |w| of 0.27; the antinodes are at 1.
        assert np.median(amp) > 0.45
    else:
        # Distance to the nearest nodal line (the circle at alpha_21/alpha_22, the two diameters, the rim).
        d_circle = np.abs(pr - alpha[0] / alpha[1])
        d_diam = pr * np.minimum(np.abs(np.sin(pt - np.pi / 4)), np.abs(np.sin(pt - 3 * np.pi / 4)))
        d_rim = 1 - pr
        near = np.minimum(np.minimum(d_circle, d_diam), d_rim) < 0.05
        assert near.mean() > 0.7  # grains spread evenly: 0.32
