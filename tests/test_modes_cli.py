"""`chladni modes`: the JSON contract of interfaces.md, the table, and one-line errors."""
from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from chladni_vision import physics as P
from chladni_vision.cli import main

DURALUMIN = ["--radius-mm", "150", "--tension-n-per-m", "1200", "--areal-density-kg-per-m2", "1.390"]


def _json(capsys, argv):
    assert main(argv) == 0
    out = capsys.readouterr().out
    return json.loads(out)  # nothing but the JSON list on stdout


def test_json_membrane_frequencies(capsys):
    rows = _json(capsys, ["modes", "--model", "clamped-membrane", *DURALUMIN, "--json"])
    assert len(rows) == 7 * 4
    first = rows[0]
    assert {k: first[k] for k in ("model", "m", "n", "ratio_to_fundamental", "circle_radii_over_a")} == {
        "model": "clamped-membrane", "m": 0, "n": 1, "ratio_to_fundamental": 1.0, "circle_radii_over_a": []}
    assert first["alpha"] == pytest.approx(2.404825557695773, abs=1e-12)
    expect = {(0, 1): 74.971, (1, 1): 119.455, (2, 1): 160.105, (0, 2): 172.091, (3, 1): 198.904,
              (1, 2): 218.714}
    assert [(r["m"], r["n"]) for r in rows[:6]] == list(expect)
    for r in rows[:6]:
        assert r["frequency_hz"] == pytest.approx(expect[(r["m"], r["n"])], abs=0.005)
    alphas = [r["alpha"] for r in rows]
    assert alphas == sorted(alphas)
    assert rows[3]["circle_radii_over_a"] == pytest.approx([0.435650639293], abs=1e-9)
    # the wave speed given directly gives the same frequencies
    rows_c = _json(capsys, ["modes", "--model", "clamped-membrane", "--radius-mm", "150",
                            "--wave-speed-m-per-s", str(math.sqrt(1200 / 1.39)), "--json"])
    assert [r["frequency_hz"] for r in rows_c] == pytest.approx([r["frequency_hz"] for r in rows], rel=1e-12)


def test_json_plate_without_parameters_has_no_frequency(capsys):
    rows = _json(capsys, ["modes", "--model", "free-plate", "--max-m", "3", "--max-n", "2", "--json",
                          "--poisson", "0.33"])
    assert all("frequency_hz" not in r and "alpha" not in r for r in rows)
    assert (rows[0]["m"], rows[0]["n"]) == (2, 0)
    assert rows[0]["lambda_sq"] == pytest.approx(5.2620369603, rel=1e-9)
    assert {(r["m"], r["n"]) for r in rows}.isdisjoint({(0, 0), (1, 0)})
    assert len(rows) == 4 * 3 - 2


def test_json_plate_frequency_matches_formula(capsys):
    rows = _json(capsys, ["modes", "--model", "clamped-plate", "--radius-mm", "100", "--thickness-mm", "2",
                          "--youngs-modulus-gpa", "70", "--density-kg-per-m3", "2700", "--json"])
    d = 70e9 * 0.002 ** 3 / (12 * (1 - 0.09))
    f00 = 10.2158262299 / (2 * math.pi * 0.1 ** 2) * math.sqrt(d / (2700 * 0.002))
    assert rows[0]["frequency_hz"] == pytest.approx(f00, rel=1e-9)
    assert rows[1]["frequency_hz"] / rows[0]["frequency_hz"] == pytest.approx(rows[1]["ratio_to_fundamental"])


def test_hub_ratio(capsys):
    rows = _json(capsys, ["modes", "--model", "centre-held-plate", "--hub-ratio", "0.02", "--json"])
    assert [(r["m"], r["n"]) for r in rows[:3]] == [(1, 0), (0, 0), (2, 0)]
    assert rows[0]["lambda_sq"] == pytest.approx(2.34701267, rel=1e-8)


def test_rectangular(capsys):
    rows = _json(capsys, ["modes", "--model", "rectangular-membrane", "--width-mm", "300", "--height-mm", "300",
                          "--wave-speed-m-per-s", "30", "--max-m", "3", "--max-n", "3", "--json"])
    assert len(rows) == 9 and (rows[0]["p"], rows[0]["q"]) == (1, 1)
    assert rows[0]["frequency_hz"] == pytest.approx(15.0 * math.sqrt(2) / 0.3, rel=1e-12)
    pair = [r for r in rows if {r["p"], r["q"]} == {1, 2}]
    assert len(pair) == 2 and pair[0]["frequency_hz"] == pytest.approx(pair[1]["frequency_hz"], rel=1e-15)
    assert pair[0]["degenerate_with"] == [[pair[1]["p"], pair[1]["q"]]]


def test_table_is_aligned(capsys):
    assert main(["modes", "--model", "clamped-membrane", *DURALUMIN, "--max-m", "2", "--max-n", "2"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("clamped-membrane")
    header, rule, *body = out[1:]
    assert header.split()[:4] == ["m", "n", "alpha", "f/f1"] and header.endswith("f (Hz)")
    assert len(body) == 6
    # numeric columns are right-aligned: every row ends at the same column as the header
    assert {len(line) for line in body} == {len(header)}
    assert body[0].split()[-1] == "74.971"
    assert "0.4357" in body[3]  # (0,2): its circle


@pytest.mark.parametrize("argv,word", [
    (["--model", "nope"], "--model"),
    (["--model", "clamped-membrane", "--radius-mm", "-150", "--wave-speed-m-per-s", "30"], "--radius-mm"),
    (["--model", "free-plate", "--poisson", "0.5"], "--poisson"),
    (["--model", "free-plate", "--poisson", "-1"], "--poisson"),
    (["--model", "clamped-plate", "--hub-ratio", "0.1"], "--hub-ratio"),
    (["--model", "clamped-membrane", "--radius-mm", "150", "--tension-n-per-m", "1200"],
     "--areal-density-kg-per-m2"),
    (["--model", "clamped-membrane", "--wave-speed-m-per-s", "30"], "--radius-mm"),
    (["--model", "free-plate", "--radius-mm", "100", "--thickness-mm", "1"], "--youngs-modulus-gpa"),
    (["--model", "free-plate", "--max-n", "-1"], "--max-n"),
])
def test_bad_parameters_one_line_exit_2(capsys, argv, word):
    assert main(["modes", *argv]) == 2
    cap = capsys.readouterr()
    assert cap.out == ""
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and word in lines[0] and lines[0].startswith("chladni modes: error:")


def test_subprocess_json():
    proc = subprocess.run([sys.executable, "-m", "chladni_vision", "modes", "--model", "free-membrane",
                           "--max-m", "1", "--max-n", "2", "--radius-mm", "150", "--wave-speed-m-per-s",
                           "29.38", "--json"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    rows = json.loads(proc.stdout)
    assert [(r["m"], r["n"]) for r in rows] == [(1, 1), (0, 1), (1, 2), (0, 2)]
    ref = P.get_mode("free-membrane", 1, 1)
    assert rows[0]["alpha"] == pytest.approx(1.8411837813, abs=1e-9) == ref.eigenvalue
    assert rows[0]["frequency_hz"] == pytest.approx(1.8411837813 * 29.38 / (2 * math.pi * 0.15), rel=1e-9)
