"""The `chladni` command line: start-up cost, help, `analyse` output and exit codes, `batch` end to end.

The analysis is substituted (``_analyse`` in the command, ``analyse_fn`` for batch) so these
tests pin the command's own behaviour; tests/test_bad_input.py runs the real pipeline.
"""
from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import pytest
from scipy.special import jn_zeros

from chladni_vision import cli
from chladni_vision.commands import analyse as analyse_cmd
from chladni_vision.errors import InputError, UnreadableError
from chladni_vision.result import Result

HEAVY = ("cv2", "scipy", "skimage", "matplotlib", "rawpy")


def ok_result(**kw):
    d = dict(status="ok", m=2, n=3, nodal_diameters=2, nodal_circles=2, diameter_angles_deg=[12.1, 102.0],
             circle_radii_over_a=[0.4431, 0.7251], model="clamped-membrane", confidence=0.98,
             alternatives=[{"model": "free-plate", "m": 2, "n": 2, "score": 0.4}],
             plate={"shape": "circle", "center_px": [1503.2, 970.8], "radius_px": 611.0, "radius_mm": 150.0},
             rectification={"method": "markers", "markers_used": 4, "residual_mm": 0.12}, particles="nodes")
    d.update(kw)
    return Result(**d)


@pytest.fixture
def photo(tmp_path):
    import cv2

    p = tmp_path / "case000.png"
    cv2.imwrite(str(p), np.zeros((8, 8), np.uint8))
    return p


def use(monkeypatch, fn):
    monkeypatch.setattr(analyse_cmd, "_analyse", fn)


def test_help_is_fast_and_imports_nothing_heavy():
    code = ("import sys, time; t = time.perf_counter(); from chladni_vision import cli; cli.build_parser(); "
            "dt = time.perf_counter() - t; "
            f"print(dt, [m for m in {HEAVY!r} if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split(" ", 1)
    assert eval(out[1]) == []
    assert float(out[0]) < 0.5
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "chladni_vision", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "analyse" in r.stdout and "batch" in r.stdout
    assert time.perf_counter() - t < 1.5  # interpreter start included; the parser itself is < 0.5 s above


@pytest.mark.parametrize("command", ["analyse", "batch"])
def test_command_help_has_an_example(command, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main([command, "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "example" in out and f"chladni {command} " in out and "exit codes" in out


def test_version(capsys):
    with pytest.raises(SystemExit):
        cli.main(["--version"])
    assert capsys.readouterr().out.startswith("chladni-vision ")


def test_analyse_json_is_exactly_one_object(monkeypatch, photo, capsys):
    use(monkeypatch, lambda p, rig=None, camera=None: ok_result())
    assert cli.main(["analyse", str(photo), "--json"]) == 0
    cap = capsys.readouterr()
    obj = json.loads(cap.out)  # one object and nothing else, or this raises
    assert obj["file"] == "case000.png" and obj["status"] == "ok" and (obj["m"], obj["n"]) == (2, 3)
    assert obj["plate"]["center_px"] == [1503.2, 970.8] and cap.err == ""
    assert "error" not in obj


def test_analyse_human_summary_shows_theory_radii(monkeypatch, photo, capsys):
    use(monkeypatch, lambda p, rig=None, camera=None: ok_result())
    assert cli.main(["analyse", str(photo)]) == 0
    out = capsys.readouterr().out
    z = jn_zeros(2, 3)
    assert "mode (2,3)" in out and "clamped-membrane" in out and "confidence 0.98" in out
    assert "0.4431 0.7251" in out
    assert f"{z[0] / z[2]:.4f} {z[1] / z[2]:.4f}" in out  # the theory's ladder, independently
    assert "markers (4 tags, residual 0.12 mm)" in out and "12.1, 102.0 deg" in out


def test_analyse_no_mode_exits_3_with_json(monkeypatch, photo, capsys):
    use(monkeypatch, lambda p, rig=None, camera=None: Result.failure("no_pattern", "no sand pattern on the plate"))
    assert cli.main(["analyse", str(photo), "--json"]) == 3
    obj = json.loads(capsys.readouterr().out)
    assert obj["status"] == "no_pattern" and obj["error"] == "no sand pattern on the plate" and obj["m"] is None
    assert cli.main(["analyse", str(photo)]) == 3
    assert "no mode identified (no_pattern)" in capsys.readouterr().out


def _raise_unreadable(p, rig=None, camera=None):
    raise UnreadableError("truncated JPEG (no end-of-image marker)", p)


def test_analyse_unreadable_exits_2_one_line_no_traceback(monkeypatch, photo, capsys):
    use(monkeypatch, _raise_unreadable)
    assert cli.main(["analyse", str(photo)]) == 2
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and str(photo) in lines[0] and "truncated JPEG" in lines[0]
    assert "Traceback" not in cap.err and cap.out == ""
    assert cli.main(["analyse", str(photo), "--json"]) == 2
    cap = capsys.readouterr()
    assert json.loads(cap.out)["status"] == "unreadable" and len(cap.err.strip().splitlines()) == 1


def test_debug_shows_the_traceback(monkeypatch, photo):
    use(monkeypatch, _raise_unreadable)
    with pytest.raises(UnreadableError):
        cli.main(["analyse", str(photo), "--debug"])


def test_analyse_refuses_overlay_onto_its_input(monkeypatch, photo, capsys):
    use(monkeypatch, lambda p, rig=None, camera=None: ok_result())
    before = photo.read_bytes()
    assert cli.main(["analyse", str(photo), "--overlay", str(photo)]) == 2
    assert "overwrite an input" in capsys.readouterr().err and photo.read_bytes() == before


def test_analyse_validates_given_rig_before_the_photo(monkeypatch, photo, tmp_path, capsys):
    called = []
    use(monkeypatch, lambda p, rig=None, camera=None: called.append(p) or ok_result())
    rig = tmp_path / "bad.rig.json"
    rig.write_text('{"plate": {"shape": "circle", "radius_mm": "150"}}')
    assert cli.main(["analyse", str(photo), "--rig", str(rig)]) == 2
    err = capsys.readouterr().err
    assert "bad.rig.json" in err and "plate.radius_mm" in err and "must be a number" in err and not called


def test_usage_error_exits_2(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["batch", "somewhere"])  # --out missing
    assert e.value.code == 2 and "--out" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        cli.main(["batch", "x", "--out", "r.csv", "--workers", "0"])
    assert e.value.code == 2


def test_batch_command_end_to_end(monkeypatch, tmp_path, capsys):
    import cv2

    from chladni_vision import batch

    from test_batch import fake_analyse

    monkeypatch.setattr(batch, "_default_analyse", fake_analyse)
    d = tmp_path / "photos"
    d.mkdir()
    for i in range(3):
        cv2.imwrite(str(d / f"p{i}.png"), np.full((16, 16), 40 * i, np.uint8))
    (d / "empty.jpg").write_bytes(b"")
    out = tmp_path / "r.csv"
    code = cli.main(["batch", str(d), "--out", str(out), "--workers", "1", "--json"])
    cap = capsys.readouterr()
    s = json.loads(cap.out)
    assert code == 1 and s["files"] == 4 and s["ok"] == 3 and s["failures_by_reason"] == {"unreadable": 1}
    assert "4/4 files" in cap.err  # plain progress lines (stderr is not a terminal here)
    assert out.exists() and out.with_suffix(".jsonl").exists()
    code = cli.main(["batch", str(d), "--out", str(out), "--workers", "1"])
    cap = capsys.readouterr()
    assert code == 1 and "0 analysed" in cap.out and "3 kept" not in cap.out and "4 kept" in cap.out
    assert cli.main(["batch", str(d), str(d / "p0.png"), "--out", str(out)]) == 2
    assert "one folder, or photo files only" in capsys.readouterr().err


def test_input_error_names_the_file():
    e = InputError("is a directory, not a photo", "/x/y.jpg")
    assert str(e) == "/x/y.jpg: is a directory, not a photo"


def test_batch_of_a_mistyped_folder_exits_2_naming_it(tmp_path, capsys):
    # Before, "photos-typo/" became a batch of one unreadable photo: exit 1 and a CSV written.
    out = tmp_path / "r.csv"
    assert cli.main(["batch", str(tmp_path / "photos-typo"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "photos-typo" in err and "no such folder" in err
    assert not out.exists() and not out.with_suffix(".jsonl").exists()
    # ... also beside real photos, when the missing name cannot be a photo
    import cv2

    p = tmp_path / "a.png"
    cv2.imwrite(str(p), np.zeros((16, 16), np.uint8))
    assert cli.main(["batch", str(p), str(tmp_path / "more"), "--out", str(out)]) == 2
    assert "more: no such folder" in capsys.readouterr().err and not out.exists()


def test_analyse_refuses_an_overlay_it_cannot_encode_before_the_work(monkeypatch, photo, tmp_path, capsys):
    called = []
    use(monkeypatch, lambda p, rig=None, camera=None: called.append(p) or ok_result())
    out = tmp_path / "o.pngx"
    assert cli.main(["analyse", str(photo), "--overlay", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "o.pngx" in err and "--overlay must end in" in err and err.count("\n") == 0
    assert not called and not out.exists()


def test_analyse_model_option_restricts_the_answer(capsys):
    """A clamped membrane's (2,3) and a simply supported plate's (2,2) share their radii within
    1 %: told the rig is a plate, the answer is the plate's mode (same counts)."""
    from pathlib import Path

    sample = Path(__file__).resolve().parents[1] / "samples" / "clean.jpg"
    rig = sample.with_name("clean.rig.json")
    assert cli.main(["analyse", str(sample), "--rig", str(rig), "--json"]) == 0
    free = json.loads(capsys.readouterr().out)
    assert cli.main(["analyse", str(sample), "--rig", str(rig), "--json",
                     "--model", "simply-supported-plate", "--model", "clamped-plate"]) == 0
    told = json.loads(capsys.readouterr().out)
    assert free["model"] == "clamped-membrane" and (free["m"], free["n"]) == (2, 3)
    assert told["model"] == "simply-supported-plate" and (told["m"], told["n"]) == (2, 2)
    assert (told["nodal_diameters"], told["nodal_circles"]) == (free["nodal_diameters"], free["nodal_circles"])


def test_analyse_unknown_model_is_a_usage_error(photo, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["analyse", str(photo), "--model", "plate"])
    assert e.value.code == 2
    assert "--model" in capsys.readouterr().err


def test_the_clis_model_names_are_physics_models():
    """commands.modes keeps its own copy of the model names (``chladni --help`` must not import
    numpy); --model offers the circular ones."""
    import argparse

    from chladni_vision import physics
    from chladni_vision.commands import add_model_option
    from chladni_vision.commands.modes import MODEL_NAMES

    assert MODEL_NAMES == physics.MODELS
    p = argparse.ArgumentParser()
    add_model_option(p)
    (action,) = [a for a in p._actions if a.dest == "model"]
    assert tuple(action.choices) == physics.CIRCULAR_MODELS
