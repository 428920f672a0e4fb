"""Issue 7 end to end: a rendered frequency sweep of the duralumin membrane through `chladni sweep`.

Eight clean photos of the clamped membrane's lowest modes (a = 0.150 m), each named with the
frequency the physics gives at c = 29.38 m/s (T = 1200 N/m, sigma = 1.390 kg/m^2) perturbed by a
seeded 0.3 % (Gaussian), plus one photo of the (3,1) pattern filed under the (1,2) resonance's
frequency (a mislabelled photo, +10 % off its mode). Every photo goes through the real pipeline
(chladni_vision.analyse, rig and camera from NAME.rig.json / NAME.camera.json beside it); the
test checks the fitted c, the table against the rendered truth, the flag and the output files.
"""
from __future__ import annotations

import contextlib
import csv
import io
import json
import re

import numpy as np
import pytest

from chladni_vision import physics as P
from chladni_vision.cli import main

A_M = 0.150       # membrane radius
C = 29.38         # m/s
SIGMA = 1.390     # kg/m^2, so T = sigma c^2 = 1200 N/m
NOISE = 0.003     # relative frequency perturbation (1 sigma)
SIZE = (900, 700)
MODES = [(0, 1), (1, 1), (2, 1), (0, 2), (3, 1), (1, 2), (4, 1), (2, 2)]
# the mislabelled photo: its pattern, and the mode whose frequency its name carries
MISLABEL_SHOWN, MISLABEL_NAMED = (3, 1), (1, 2)


def _f_hz(m, n, c=C):
    return P.frequency_hz(P.get_mode("clamped-membrane", m, n), radius_m=A_M, wave_speed_m_per_s=c)


@pytest.fixture(scope="module")
def sweep_folder(tmp_path_factory):
    """Render the sweep: {file name: (rendered m, n, frequency in its name)}, the mislabelled name."""
    from chladni_vision.synthetic import Degradations, Pose, Sand, Scene, default_camera, default_rig, render, write

    rng = np.random.default_rng(2026)
    cases = [(m, n, _f_hz(m, n) * (1 + NOISE * rng.standard_normal())) for m, n in MODES]
    cases.append((*MISLABEL_SHOWN, _f_hz(*MISLABEL_NAMED) * (1 + NOISE * rng.standard_normal())))
    folder = tmp_path_factory.mktemp("sweep") / "photos"
    shots = {}
    for i, (m, n, f) in enumerate(cases):
        # what a careful lab does: near-frontal camera, markers in view, dense sand, base ISO;
        # pattern orientation and pose vary from shot to shot
        sc = Scene(model="clamped-membrane", m=m, n=n, phi_deg=(17.0 + 37.0 * i) % 180.0,
                   rig=default_rig(1000 * A_M), camera=default_camera(SIZE),
                   pose=Pose(tilt_deg=3.0 + 1.5 * i, tilt_azimuth_deg=40.0 * i, roll_deg=i % 7 - 3.0),
                   sand=Sand(n_grains=40000, line_width_over_a=0.03), degrade=Degradations(noise=1.0))
        stem = f"shot_{i:02d}_{f:.2f}Hz"
        paths = write(render(sc, seed=i), folder, stem)
        assert paths["rig"].is_file() and paths["camera"].is_file()
        shots[paths["photo"].name] = (m, n, round(f, 2))
    return folder, shots, paths["photo"].name  # the last one is the mislabelled photo


@pytest.fixture(scope="module")
def sweep_json(sweep_folder, tmp_path_factory):
    """`chladni sweep FOLDER --json --out DIR` once: (stdout JSON, out dir, exit code)."""
    folder, _, _ = sweep_folder
    out = tmp_path_factory.mktemp("sweep_out")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):  # capsys is function-scoped; this fixture is not
        rc = main(["sweep", str(folder), "--model", "clamped-membrane", "--radius-mm", str(1000 * A_M),
                   "--areal-density-kg-per-m2", str(SIGMA), "--json", "--out", str(out)])
    return json.loads(buf.getvalue()), out, rc


@pytest.mark.slow
def test_fitted_wave_speed_and_flag(sweep_folder, sweep_json):
    _, _, bad = sweep_folder
    d, _, rc = sweep_json
    assert rc == 0
    assert d["skipped"] == []
    assert d["model"] == "clamped-membrane" and d["parameter"]["name"] == "wave_speed_m_per_s"
    c, std = d["parameter"]["value"], d["parameter"]["std"]
    assert abs(c - C) < 0.005 * C
    # 8 inliers at 0.3 % noise: the standard error is about 0.3 % / sqrt(8) ~ 0.03 m/s
    assert 0.0 < std < 0.005 * C
    assert abs(c - C) < 4 * std
    assert d["derived"]["tension_n_per_m"]["value"] == pytest.approx(1200.0, rel=0.01)
    # the mislabelled photo and no other
    assert d["outliers"] == [bad]
    (row,) = [p for p in d["photos"] if p["file"] == bad]
    assert row["status"] == "outlier" and (row["m"], row["n"]) == MISLABEL_SHOWN
    assert row["deviation_percent"] == pytest.approx(100 * (_f_hz(*MISLABEL_NAMED) / _f_hz(*MISLABEL_SHOWN) - 1),
                                                     abs=1.0)
    assert d["splits"] == []
    # the frequencies are a membrane's: the model comparison says so
    assert d["best_model"] == "clamped-membrane"


@pytest.mark.slow
def test_table_against_rendered_truth(sweep_folder, sweep_json):
    _, shots, bad = sweep_folder
    d, _, _ = sweep_json
    alphas = [P.get_mode("clamped-membrane", m, n).eigenvalue for m, n in MODES]
    assert [(r["m"], r["n"]) for r in d["modes"]] == [MODES[i] for i in np.argsort(alphas)]
    for r in d["modes"]:
        mn = (r["m"], r["n"])
        assert r["alpha"] == pytest.approx(P.get_mode("clamped-membrane", *mn).eigenvalue, abs=1e-9)
        assert r["predicted_hz"] == pytest.approx(_f_hz(*mn), rel=0.005)
        # grouped by what the photo shows (the rendered truth), the mislabelled one set aside
        good = sorted(f for f, s in shots.items() if s[:2] == mn and f != bad)
        assert sorted(r["photos"]) == good
        assert r["outlier_photos"] == ([bad] if mn == MISLABEL_SHOWN else [])
        assert r["measured_hz"] == pytest.approx(np.mean([shots[f][2] for f in good]), abs=0.005)
        # one photo per mode: its deviation is the 0.3 % perturbation (< 4 sigma) plus the fit's error
        assert abs(r["deviation_percent"]) < 4 * 100 * NOISE
        assert r["deviation_percent"] == pytest.approx(100 * (r["measured_hz"] / r["predicted_hz"] - 1), abs=1e-9)


@pytest.mark.slow
def test_output_files(sweep_json):
    d, out, _ = sweep_json
    assert json.loads((out / "sweep.json").read_text()) == d
    with open(out / "sweep_table.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [(int(r["m"]), int(r["n"])) for r in rows] == [(r["m"], r["n"]) for r in d["modes"]]
    for r, j in zip(rows, d["modes"]):
        assert float(r["eigenvalue"]) == pytest.approx(j["alpha"], abs=1e-6)
        assert float(r["predicted_hz"]) == pytest.approx(j["predicted_hz"], abs=1e-6)
        assert float(r["measured_hz"]) == pytest.approx(j["measured_hz"], abs=1e-6)
        assert int(r["photos"]) == len(j["photos"]) and int(r["outliers"]) == len(j["outlier_photos"])
    for name in ("sweep_spectrum.png", "sweep_deviations.png"):
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert sorted(p.name for p in out.iterdir()) == ["sweep.json", "sweep_deviations.png", "sweep_spectrum.png",
                                                     "sweep_table.csv"]  # and no temporary files left


@pytest.mark.slow
def test_human_table(sweep_folder, capsys):
    folder, shots, bad = sweep_folder
    assert main(["sweep", str(folder), "--model", "clamped-membrane", "--radius-mm", str(1000 * A_M),
                 "--compare", "clamped-membrane,simply-supported-plate,free-plate"]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    mt = re.match(r"clamped-membrane: wave speed c = ([\d.]+) \+- ([\d.]+) m/s\s+\((\d+) photos", lines[0])
    assert mt, lines[0]
    assert abs(float(mt.group(1)) - C) < 0.005 * C and int(mt.group(3)) == len(MODES)
    head = next(i for i, ln in enumerate(lines) if ln.lstrip().startswith("m  n"))
    assert "predicted Hz" in lines[head] and "measured Hz" in lines[head] and "dev %" in lines[head]
    assert set(lines[head + 1]) <= {"-", " "}
    body = lines[head + 2: head + 2 + len(MODES)]
    # aligned: every numeric column ends where its header does
    ends = [mm.end() for mm in re.finditer(r"\S+", lines[head + 1])]
    for ln in body:
        cells = ln.split()
        assert (int(cells[0]), int(cells[1])) in MODES
        for e in ends[:7]:
            assert ln[e - 1] != " " and (e == len(ln) or ln[e] == " "), (ln, e)
        assert float(cells[3]) == pytest.approx(_f_hz(int(cells[0]), int(cells[1])), rel=0.005)
        # "photos" counts the photos in the mean (one per mode here); the mislabelled one is a note
        assert cells[7] == "1"
        assert ln.endswith("+1 outlier") is ((int(cells[0]), int(cells[1])) == MISLABEL_SHOWN)
    outl = [ln for ln in lines if ln.startswith("outlier:")]
    assert len(outl) == 1 and bad in outl[0] and "(3,1)" in outl[0]
    comp = lines[lines.index("model comparison (clipped RMS deviation over every photo):") + 1:]
    assert comp[0].split()[0] == "clamped-membrane" and len(comp) == 3
