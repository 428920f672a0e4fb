"""Frequency sweep: the fit, outliers, splits, model choice, frequency sources, `chladni sweep`."""
from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

import chladni_vision
from chladni_vision import physics as P
from chladni_vision import sweep as S
from chladni_vision.cli import main

A = 0.150      # m
C = 29.38      # m/s: duralumin membrane, T = 1200 N/m, sigma = 1.390 kg/m^2


def _f(model, m, n, value, radius=A, nu=0.3):
    md = P.get_mode(model, m, n, nu=nu)
    return md.eigenvalue * value / (2 * math.pi * radius ** (1 if md.is_membrane else 2))


def _duralumin_sweep(seed=0, noise=0.003, mislabel=True):
    """Two photos of each of the 10 lowest modes, frequencies perturbed by 0.3 %, and one (2,1)
    label on a photo taken at the (0,2) resonance."""
    rng = np.random.default_rng(seed)
    obs = []
    for md in P.ladder("clamped-membrane", max_m=4, max_n=3)[:10]:
        for k in range(2):
            f = _f("clamped-membrane", md.m, md.n, C) * (1 + noise * rng.standard_normal())
            obs.append(S.Observation(f"m{md.m}n{md.n}_{k}.jpg", f, md.m, md.n, "clamped-membrane",
                                     confidence=0.9, nodal_circles=md.nodal_circles,
                                     diameter_angles_deg=tuple(P.diameter_angles_deg(md.m, 5.0))))
    if mislabel:
        obs.append(S.Observation("mislabelled.jpg", _f("clamped-membrane", 0, 2, C), 2, 1,
                                 "clamped-membrane", confidence=0.8, nodal_circles=0))
    return obs


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_duralumin_fit(seed):
    obs = _duralumin_sweep(seed)
    fit = S.fit_sweep(obs, "clamped-membrane", A, areal_density_kg_per_m2=1.390)
    assert fit
    assert fit.parameter_name == "wave_speed_m_per_s"
    assert fit.value == pytest.approx(C, rel=0.005)
    # 20 photos with 0.3 % noise: the standard error is about 0.3 % / sqrt(20) of c
    assert 0.2 * 0.003 * C / math.sqrt(20) < fit.std < 3 * 0.003 * C / math.sqrt(20)
    assert abs(fit.value - C) < 4 * fit.std
    assert fit.outliers == ["mislabelled.jpg"]
    assert fit.derived["tension_n_per_m"]["value"] == pytest.approx(1200.0, rel=0.01)
    # the table: ten modes sorted by alpha, predicted from the fitted c, deviations at the noise level
    assert [(r["m"], r["n"]) for r in fit.modes] == [(md.m, md.n) for md in
                                                    P.ladder("clamped-membrane", max_m=4, max_n=3)[:10]]
    for r in fit.modes:
        assert r["predicted_hz"] == pytest.approx(r["alpha"] * fit.value / (2 * math.pi * A), rel=1e-12)
        assert r["measured_hz"] == pytest.approx(_f("clamped-membrane", r["m"], r["n"], C), rel=0.01)
        assert abs(r["deviation_percent"]) < 1.0
        assert len(r["photos"]) == 2
    row21 = next(r for r in fit.modes if (r["m"], r["n"]) == (2, 1))
    assert row21["outlier_photos"] == ["mislabelled.jpg"] and row21["count"] == 3
    assert fit.splits == []
    (bad,) = [p for p in fit.photos if p["file"] == "mislabelled.jpg"]
    assert bad["deviation_percent"] == pytest.approx(100 * (5.520078 / 5.135622 - 1), abs=1.0)


def test_no_false_outliers_on_clean_data():
    fit = S.fit_sweep(_duralumin_sweep(3, mislabel=False), "clamped-membrane", A)
    assert fit.outliers == [] and fit.value == pytest.approx(C, rel=0.005)


def test_plate_youngs_modulus():
    """A free steel disc: the fit recovers sqrt(D/(rho h)) and so E."""
    a, h, e, rho, nu = 0.12, 1.0e-3, 200e9, 7850.0, 0.3
    s = math.sqrt(e * h ** 3 / (12 * (1 - nu * nu)) / (rho * h))
    rng = np.random.default_rng(5)
    obs = [S.Observation(f"{md.label}.png", _f("free-plate", md.m, md.n, s, a) * (1 + 0.003 * rng.standard_normal()),
                         md.m, md.n, "free-plate") for md in P.ladder("free-plate", max_m=4, max_n=2)]
    fit = S.fit_sweep(obs, "free-plate", a, nu=nu, thickness_m=h, density_kg_per_m3=rho)
    assert fit.parameter_name == "plate_stiffness_m2_per_s"
    assert fit.value == pytest.approx(s, rel=0.005)
    assert fit.derived["youngs_modulus_pa"]["value"] == pytest.approx(e, rel=0.01)
    e_fit = fit.derived["youngs_modulus_pa"]
    assert e_fit["std"] == pytest.approx(2 * e_fit["value"] * fit.std / fit.value, rel=1e-9)
    assert fit.outliers == []


def test_mode_splitting():
    """(2,1) at two frequencies 2 % apart, patterns rotated by 45/2 deg: one split with both."""
    obs = [o for o in _duralumin_sweep(4, mislabel=False) if (o.m, o.n) != (2, 1)]
    f21 = _f("clamped-membrane", 2, 1, C)
    for k, (f, phi) in enumerate([(f21 * 0.99, 10.0), (f21 * 0.9905, 10.5), (f21 * 1.01, 32.5)]):
        obs.append(S.Observation(f"split{k}.jpg", f, 2, 1, "clamped-membrane",
                                 diameter_angles_deg=tuple(P.diameter_angles_deg(2, phi))))
    fit = S.fit_sweep(obs, "clamped-membrane", A)
    assert fit.outliers == []
    (sp,) = fit.splits
    assert (sp["m"], sp["n"]) == (2, 1)
    assert sp["frequencies_hz"] == pytest.approx([f21 * 0.99025, f21 * 1.01], rel=1e-9)
    assert sp["split_percent"] == pytest.approx(100 * (1.01 / 0.99025 - 1), abs=1e-6)
    assert sp["photos"] == [["split0.jpg", "split1.jpg"], ["split2.jpg"]]
    # orientation = first nodal diameter modulo 90 deg: 10.25 + 45 and 32.5 + 45
    assert sp["orientations_deg"] == pytest.approx([55.25, 77.5], abs=1e-6)
    assert sp["rotation_deg"] == pytest.approx(22.25, abs=1e-6)
    assert sp["expected_rotation_deg"] == 45.0
    assert next(r for r in fit.modes if (r["m"], r["n"]) == (2, 1))["split"]


@pytest.mark.parametrize("truth", ["clamped-membrane", "free-plate", "simply-supported-plate"])
def test_model_choice(truth):
    rng = np.random.default_rng(7)
    value = C if truth.endswith("membrane") else 1.5
    obs = [S.Observation(f"{md.label}.jpg", _f(truth, md.m, md.n, value) * (1 + 0.003 * rng.standard_normal()),
                         md.m, md.n, truth, nodal_circles=md.nodal_circles)
           for md in P.ladder(truth, max_m=3, max_n=2)]
    ranked = S.compare_models(obs, A)
    assert ranked[0].model == truth
    assert ranked[0].score_percent < 1.0 < ranked[1].score_percent


def test_fit_failure_is_falsy():
    fit = S.fit_sweep([S.Observation("x.jpg", 100.0, 1, 0, None)], "free-plate", A)  # no (1,0) mode
    assert not fit and "no photo" in fit.reason and fit.photos[0]["status"] == "no_such_mode"
    with pytest.raises(ValueError, match="^radius_m:"):
        S.fit_sweep([], "free-plate", -1.0)


# ---------------------------------------------------------------------------------- frequencies

@pytest.mark.parametrize("name,hz", [
    ("plate_172.3Hz.jpg", 172.3), ("172.3 Hz.png", 172.3), ("f=172.3.jpg", 172.3), ("run2_F = 99hz.TIF", 99.0),
    ("sweep_1.25kHz.jpg", 1250.0), ("freq=440.jpeg", 440.0), ("IMG_0042.jpg", None), ("photo_2.jpg", None),
    ("shift_20Hzsomething.jpg", None), ("a_100Hz_b_200Hz.jpg", 200.0),
])
def test_frequency_from_name(name, hz):
    assert S.frequency_from_name(name) == (pytest.approx(hz) if hz else None)


def test_frequency_sources(tmp_path):
    from PIL import Image

    img = Image.new("L", (8, 8), 128)
    exif = Image.Exif()
    exif[0x010E] = "drive 233.5 Hz"
    img.save(tmp_path / "desc.jpg", exif=exif)
    exif = Image.Exif()
    exif.get_ifd(0x8769)[0x9286] = b"ASCII\x00\x00\x00" + b"311.25"
    img.save(tmp_path / "comment.jpg", exif=exif)
    img.save(tmp_path / "plain.jpg")
    img.save(tmp_path / "named_50Hz.jpg")
    assert S.find_frequency(tmp_path / "desc.jpg") == (pytest.approx(233.5), "exif")
    assert S.find_frequency(tmp_path / "comment.jpg") == (pytest.approx(311.25), "exif")
    assert S.find_frequency(tmp_path / "plain.jpg") == (None, "none")
    assert S.find_frequency(tmp_path / "named_50Hz.jpg") == (50.0, "name")
    side = tmp_path / "frequencies.csv"
    side.write_text("file,frequency_hz\nnamed_50Hz.jpg,51.5\nplain.jpg,77\n")
    table = S.read_sidecar(side)
    assert S.find_frequency(tmp_path / "named_50Hz.jpg", table) == (51.5, "sidecar")  # the sidecar wins
    assert S.find_frequency(tmp_path / "plain.jpg", table) == (77.0, "sidecar")
    side.write_text("file,frequency_hz\nplain.jpg,-3\n")
    with pytest.raises(chladni_vision.errors.FormatError, match="frequency_hz"):
        S.read_sidecar(side)


# ---------------------------------------------------------------------------------- inputs

def _write_results_csv(path, obs):
    with open(path, "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["file", "status", "m", "n", "nodal_diameters", "nodal_circles", "model", "confidence", "error"])
        for o in obs:
            wr.writerow([f"{Path_stem(o.file)}_{o.frequency_hz:.4f}Hz.jpg", "ok", o.m, o.n, o.m,
                         o.nodal_circles, o.model, o.confidence, ""])
        wr.writerow(["broken_100Hz.jpg", "unreadable", "", "", "", "", "", "0", "truncated"])
        wr.writerow(["nofreq.jpg", "ok", 1, 1, 1, 0, "clamped-membrane", "0.9", ""])


def Path_stem(name):
    return name.rsplit(".", 1)[0]


def test_results_csv_and_jsonl(tmp_path):
    obs = _duralumin_sweep(0)
    _write_results_csv(tmp_path / "results.csv", obs)
    got, skipped = S.observations_from_results(tmp_path / "results.csv")
    assert len(got) == len(obs)
    assert {s["file"]: s["reason"] for s in skipped} == {"broken_100Hz.jpg": "status unreadable",
                                                          "nofreq.jpg": "no drive frequency"}
    fit = S.fit_sweep(got, "clamped-membrane", A)
    assert fit.value == pytest.approx(C, rel=0.005) and len(fit.outliers) == 1
    assert fit.outliers[0].startswith("mislabelled")
    # JSONL of Result dicts: the diameter angles come along
    with open(tmp_path / "results.jsonl", "w") as fh:
        for o in obs:
            fh.write(json.dumps({"file": o.file, "status": "ok", "m": o.m, "n": o.n, "model": o.model,
                                 "nodal_diameters": o.m, "nodal_circles": o.nodal_circles, "confidence": 0.9,
                                 "diameter_angles_deg": list(o.diameter_angles_deg),
                                 "frequency_hz": o.frequency_hz}) + "\n")
    got2, skipped2 = S.observations_from_results(tmp_path / "results.jsonl")
    assert skipped2 == [] and [o.diameter_angles_deg for o in got2] == [o.diameter_angles_deg for o in obs]


def test_other_model_reindexes_by_circle_count():
    """A photo labelled by the analysis as free-membrane (0,1) (one circle) is (0,2) of the clamped one."""
    o = S.Observation("x.jpg", 100.0, 0, 1, "free-membrane", nodal_circles=1)
    assert o.index_in("clamped-membrane") == 2 and o.index_in("free-plate") == 1
    assert o.index_in("free-membrane") == 1
    assert S.Observation("y.jpg", 1.0, 2, 3, "clamped-membrane").index_in("clamped-plate") == 2


def test_folder_with_fake_analyse(tmp_path, monkeypatch, capsys):
    from chladni_vision.result import Result

    truth = {}
    for md in P.ladder("clamped-membrane", max_m=3, max_n=2):
        name = f"m{md.m}n{md.n}_{_f('clamped-membrane', md.m, md.n, C):.3f}Hz.jpg"
        (tmp_path / name).write_bytes(b"not really a jpeg")
        truth[name] = md
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "unlabelled.png").write_bytes(b"x")
    (tmp_path / "notes.txt").write_text("not a photo")
    seen = []

    def fake_analyse(photo, rig=None, camera=None):
        seen.append(photo.name)
        md = truth[photo.name]
        return Result(file=str(photo), m=md.m, n=md.n, nodal_diameters=md.m, nodal_circles=md.nodal_circles,
                      model="clamped-membrane", confidence=0.95)

    monkeypatch.setattr(chladni_vision, "analyse", fake_analyse, raising=False)
    assert main(["sweep", str(tmp_path), "--model", "clamped-membrane", "--radius-mm", "150", "--json"]) == 0
    assert sorted(seen) == sorted(truth)  # the unlabelled photo is skipped before analysis
    d = json.loads(capsys.readouterr().out)
    assert d["parameter"]["value"] == pytest.approx(C, rel=1e-3) and d["outliers"] == []
    assert d["skipped"] == [{"file": "sub/unlabelled.png", "reason": "no drive frequency"}]
    obs, skipped = S.observations_from_folder(tmp_path, analyse=fake_analyse)
    assert skipped == [{"file": "sub/unlabelled.png", "reason": "no drive frequency"}]
    fit = S.fit_sweep(obs, "clamped-membrane", A)
    assert fit.value == pytest.approx(C, rel=1e-3) and fit.outliers == []


# ---------------------------------------------------------------------------------- CLI

def test_cli_json_and_outputs(tmp_path, capsys):
    _write_results_csv(tmp_path / "results.csv", _duralumin_sweep(1))
    out = tmp_path / "out"
    code = main(["sweep", str(tmp_path / "results.csv"), "--model", "clamped-membrane", "--radius-mm", "150",
                 "--areal-density-kg-per-m2", "1.39", "--json", "--out", str(out)])
    assert code == 0
    d = json.loads(capsys.readouterr().out)
    assert d["model"] == "clamped-membrane"
    assert d["parameter"]["name"] == "wave_speed_m_per_s"
    assert d["parameter"]["value"] == pytest.approx(C, rel=0.005) and d["parameter"]["std"] > 0
    assert len(d["outliers"]) == 1 and d["outliers"][0].startswith("mislabelled")
    assert d["best_model"] == "clamped-membrane"
    for row in d["modes"]:
        assert {"m", "n", "predicted_hz", "measured_hz", "deviation_percent", "photos"} <= set(row)
    assert json.loads((out / "sweep.json").read_text())["parameter"] == d["parameter"]
    with open(out / "sweep_table.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 10 and float(rows[0]["eigenvalue"]) == pytest.approx(2.404826, abs=1e-6)
    for png in ("sweep_spectrum.png", "sweep_deviations.png"):
        data = (out / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary files left


def test_cli_table_and_failures(tmp_path, capsys):
    _write_results_csv(tmp_path / "results.csv", _duralumin_sweep(2))
    assert main(["sweep", str(tmp_path / "results.csv"), "--model", "clamped-membrane", "--radius-mm", "150"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("clamped-membrane: wave speed c = 29.")
    assert "outlier: mislabelled" in text and "model comparison" in text
    # nothing usable: exit 3 with the JSON still printed
    empty = tmp_path / "empty.csv"
    empty.write_text("file,status,m,n,nodal_diameters,nodal_circles,model,confidence,error\n")
    assert main(["sweep", str(empty), "--model", "free-plate", "--radius-mm", "100", "--json"]) == 3
    assert json.loads(capsys.readouterr().out)["ok"] is False
    for argv in (["--model", "rectangular-membrane", "--radius-mm", "100"],
                 ["--model", "free-plate", "--radius-mm", "-1"],
                 ["--model", "free-plate", "--radius-mm", "100", "--poisson", "0.7"]):
        assert main(["sweep", str(tmp_path / "results.csv"), *argv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("chladni sweep: error:")
    assert main(["sweep", str(tmp_path / "missing.csv"), "--model", "free-plate", "--radius-mm", "100"]) == 2
