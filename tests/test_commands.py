"""Outputs that cannot be written are refused before the work, in one line with exit 2."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest

from chladni_vision import cli
from chladni_vision.commands import analyse as analyse_cmd
from chladni_vision.commands import check_output
from chladni_vision.commands import modes as modes_cmd
from chladni_vision.errors import InputError

from test_cli import ok_result


@pytest.fixture
def a_file(tmp_path):
    f = tmp_path / "board.json"
    f.write_text("{}")
    return f


def test_check_output_accepts_missing_folders_and_refuses_a_path_under_a_file(tmp_path, a_file):
    check_output(tmp_path / "new" / "deeper" / "out.csv", "--out")  # the writers make the folders
    check_output(tmp_path / "new-folder", "--plots", folder=True)
    check_output(None, "--report")
    with pytest.raises(InputError, match="cannot make a folder under the file") as exc:
        check_output(a_file / "sub" / "out.csv", "--out")
    assert str(exc.value).startswith(str(a_file / "sub" / "out.csv"))
    with pytest.raises(InputError, match="--plots must be a folder"):
        check_output(a_file, "--plots", folder=True)
    with pytest.raises(InputError, match="--out is a folder"):
        check_output(tmp_path, "--out")


@pytest.mark.skipif(os.geteuid() == 0 if hasattr(os, "geteuid") else True, reason="root may write anywhere")
def test_check_output_refuses_a_read_only_folder(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        with pytest.raises(InputError, match="not writable"):
            check_output(ro / "out.csv", "--out")
    finally:
        ro.chmod(0o755)


def test_analyse_refuses_an_overlay_under_a_file_before_the_work(monkeypatch, tmp_path, a_file, capsys):
    import cv2

    photo = tmp_path / "p.png"
    cv2.imwrite(str(photo), np.zeros((16, 16), np.uint8))
    called = []
    monkeypatch.setattr(analyse_cmd, "_analyse", lambda p, rig=None, camera=None: called.append(p) or ok_result())
    # before: the analysis ran, then a warning "overlay not written (FileExistsError ...)" and exit 0
    assert cli.main(["analyse", str(photo), "--overlay", str(a_file / "o.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--overlay" in err and str(a_file) in err and not called


def test_batch_refuses_a_report_under_a_file_before_the_work(monkeypatch, tmp_path, a_file, capsys):
    import cv2

    from chladni_vision import batch

    from test_batch import fake_analyse

    monkeypatch.setattr(batch, "_default_analyse", fake_analyse)
    d = tmp_path / "photos"
    d.mkdir()
    cv2.imwrite(str(d / "p.png"), np.zeros((16, 16), np.uint8))
    out = tmp_path / "r.csv"
    # before: every photo was analysed, then exit 70 "internal error (FileExistsError ...)"
    code = cli.main(["batch", str(d), "--out", str(out), "--workers", "1", "--report", str(a_file / "r.html")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "--report" in err and err.count("\n") == 0 and not out.exists()


def test_board_and_calibrate_refuse_an_out_under_a_file(tmp_path, a_file, capsys):
    assert cli.main(["board", "--out", str(a_file / "b.pdf")]) == 2  # was exit 70
    assert "--out: cannot make a folder" in capsys.readouterr().err
    assert not (a_file.parent / "b.json").exists()
    shot = tmp_path / "shot.png"
    shot.write_bytes(b"")
    assert cli.main(["calibrate", str(shot), "--board", "calibration/board.json",
                     "--out", str(tmp_path / "c.json"), "--plots", str(a_file)]) == 2
    assert "--plots must be a folder" in capsys.readouterr().err


def test_a_file_system_error_is_exit_2_in_one_line_not_an_internal_error(monkeypatch, capsys):
    def full_disk(args):
        raise OSError(28, "No space left on device", "modes.csv")

    monkeypatch.setattr(modes_cmd, "run", full_disk)
    assert cli.main(["modes", "--model", "clamped-membrane"]) == 2  # was 70, "please report it"
    err = capsys.readouterr().err.strip()
    assert err == "chladni modes: error: modes.csv: No space left on device"


def test_synth_board_views_give_a_camera_free_calibration_session(tmp_path, capsys):
    import cv2

    from chladni_vision import formats
    from chladni_vision.calibration import detect_charuco

    out = tmp_path / "shots"
    assert cli.main(["synth", "--board", "calibration/board.json", "--views", "3", "--size", "800x600",
                     "--seed", "1", "--out", str(out)]) == 0
    printed = capsys.readouterr().out.split()
    views = sorted(out.glob("view*.png"))
    assert [str(v) for v in views] + [str(out / "true.camera.json")] == printed and len(views) == 3
    cam = formats.load_camera(out / "true.camera.json")
    assert cam.image_size == (800, 600)
    board = formats.load_board("calibration/board.json")
    for v in views:
        im = cv2.imread(str(v), cv2.IMREAD_GRAYSCALE)
        assert im.shape == (600, 800) and len(detect_charuco(im, board)) >= 8  # the board is seen in every view
    assert cli.main(["synth", "--board", "calibration/board.json", "--views", "1", "--out", str(out)]) == 2
    assert "--views" in capsys.readouterr().err


def test_sweep_of_a_folder_without_photos_is_exit_2_like_batch(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("172 Hz")
    # before: exit 3 "no fit" and six "no fit" lines, as if photos had been analysed
    assert cli.main(["sweep", str(tmp_path), "--model", "clamped-membrane", "--radius-mm", "150"]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and cap.err.strip() == f"chladni sweep: error: {tmp_path}: no photos found in this folder"


def test_analyse_says_when_the_rigs_markers_were_not_used(monkeypatch, tmp_path, capsys):
    import cv2

    photo = tmp_path / "p.png"
    cv2.imwrite(str(photo), np.zeros((16, 16), np.uint8))
    rig = tmp_path / "printed.rig.json"
    rig.write_text('{"plate": {"radius_mm": 150}, "markers": {"dictionary": "DICT_APRILTAG_36h11", '
                   '"size_mm": 30, "tags": {"0": [-177, -177], "1": [177, -177]}}}')
    why = "found tags [3, 11] but the rig needs at least 2 of [0, 1]"
    fell_back = ok_result(rectification={"method": "rim", "markers_used": 0, "residual_mm": 1.3},
                          details={"rectify": {"markers_failed": why}})
    monkeypatch.setattr(analyse_cmd, "_analyse", lambda p, rig=None, camera=None: fell_back)
    # before: a wrong rig file fell back to the rim in silence (exit 0, a doubtful answer)
    assert cli.main(["analyse", str(photo), "--rig", str(rig)]) == 0
    cap = capsys.readouterr()
    assert f"markers:         not used: {why}" in cap.out
    warning = cap.err.strip()
    assert warning.count("\n") == 0 and str(rig) in warning and why in warning and "right rig file" in warning
    used = ok_result(details={"rectify": {}})
    monkeypatch.setattr(analyse_cmd, "_analyse", lambda p, rig=None, camera=None: used)
    assert cli.main(["analyse", str(photo), "--rig", str(rig)]) == 0
    cap = capsys.readouterr()
    assert "markers:" not in cap.out and cap.err == ""


def test_analyse_uses_the_rig_and_camera_beside_the_photo_as_batch_does(monkeypatch, tmp_path, capsys):
    import cv2

    from test_formats import CAMERA, RIG
    import json

    photo = tmp_path / "clean.png"
    cv2.imwrite(str(photo), np.zeros((16, 16), np.uint8))
    (tmp_path / "clean.rig.json").write_text(json.dumps(RIG))
    (tmp_path / "camera.json").write_text(json.dumps(CAMERA))
    seen = []
    monkeypatch.setattr(analyse_cmd, "_analyse",
                        lambda p, rig=None, camera=None: seen.append((rig, camera)) or ok_result())
    # before: `chladni analyse samples/clean.jpg` ignored samples/clean.rig.json (rim only, a wrong mode)
    # while `chladni batch samples/` used it
    assert cli.main(["analyse", str(photo)]) == 0
    assert [tuple(map(str, s)) for s in seen] == [(str(tmp_path / "clean.rig.json"), str(tmp_path / "camera.json"))]
    out = capsys.readouterr().out
    assert f"files:           rig {tmp_path / 'clean.rig.json'}, camera {tmp_path / 'camera.json'}" in out
    seen.clear()
    given = tmp_path / "other.rig.json"
    given.write_text(json.dumps(RIG))
    assert cli.main(["analyse", str(photo), "--rig", str(given)]) == 0  # a given file wins
    assert str(seen[0][0]) == str(given) and "files:           camera" in capsys.readouterr().out
    (tmp_path / "clean.rig.json").write_text('{"plate": {"radius_mm": -1}}')  # a bad one found is named
    assert cli.main(["analyse", str(photo), "--overlay", str(tmp_path / "o.png")]) == 2
    assert "clean.rig.json: field 'plate.radius_mm'" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["--debug", "analyse", "PHOTO"], ["analyse", "PHOTO", "--debug"],
                                  ["-q", "--debug", "analyse", "PHOTO"]])
def test_common_options_work_before_and_after_the_command(argv, monkeypatch, tmp_path):
    from chladni_vision.errors import UnreadableError

    def unreadable(p, rig=None, camera=None):
        raise UnreadableError("cannot decode", p)

    monkeypatch.setattr(analyse_cmd, "_analyse", unreadable)
    photo = tmp_path / "p.png"
    photo.write_bytes(b"x")
    # before: `chladni --debug analyse ...` was "unrecognized arguments: --debug" (exit 2)
    with pytest.raises(UnreadableError):
        cli.main([str(photo) if a == "PHOTO" else a for a in argv])


def test_options_before_the_command_are_not_reset_by_the_command():
    args = cli.build_parser().parse_args(["-v", "-v", "-q", "batch", "x", "--out", "r.csv"])
    assert (args.verbose, args.quiet, args.debug) == (2, True, False)
    args = cli.build_parser().parse_args(["batch", "x", "--out", "r.csv"])
    assert (args.verbose, args.quiet, args.debug) == (0, False, False)


def test_analyse_says_when_the_camera_was_scaled_to_the_photo(monkeypatch, tmp_path, capsys):
    import json

    from test_formats import CAMERA

    photo = tmp_path / "p.png"
    photo.write_bytes(b"x")
    cam = tmp_path / "phone.camera.json"
    cam.write_text(json.dumps(CAMERA))  # 3000 x 2000
    for size, line in (([1500, 1000], f"camera:          {cam} is for 3000 x 2000 images, scaled to this "
                                      "photo's 1500 x 1000"), ([3000, 2000], None)):
        res = ok_result(details={"mapping": {"camera": {"image_size": size}}})
        monkeypatch.setattr(analyse_cmd, "_analyse", lambda p, rig=None, camera=None: res)
        assert cli.main(["analyse", str(photo), "--camera", str(cam)]) == 0
        out = capsys.readouterr().out
        assert (line in out) if line else ("camera:" not in out)


def test_batch_of_a_shell_glob_skips_the_rig_and_other_non_photo_files(monkeypatch, tmp_path, capsys):
    import cv2

    from chladni_vision import batch

    from test_batch import fake_analyse

    monkeypatch.setattr(batch, "_default_analyse", fake_analyse)
    d = tmp_path / "photos"
    d.mkdir()
    cv2.imwrite(str(d / "a.png"), np.zeros((16, 16), np.uint8))
    from test_formats import RIG

    (d / "a.rig.json").write_text(json.dumps(RIG))
    (d / "notes.txt").write_text("172 Hz")
    out = tmp_path / "r.csv"
    # `chladni batch photos/* ...`: before, a.rig.json and notes.txt were two "unreadable" rows, exit 1
    argv = ["batch", *sorted(map(str, d.iterdir())), "--out", str(out), "--workers", "1", "--json"]
    assert cli.main(argv) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["files"] == 1 and "skipped 2 file(s) that are not photos" in cap.err
    assert cli.main(["batch", str(d / "a.rig.json"), "--out", str(tmp_path / "s.csv")]) == 2
    assert "none of the files given is a photo" in capsys.readouterr().err
