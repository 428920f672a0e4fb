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

import pytest

REPO = Path(__file__).resolve().parents[1]
BENCH = REPO / "benchmarks"
PNG = b"\x89PNG\r\n\x1a\n"


def _load(name):
    sys.path.insert(0, str(BENCH))
    try:
        spec = importlib.util.spec_from_file_location(f"bench_{name}", BENCH / f"{name}.py")
        mod = importlib.util.module_from_spec(spec)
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
