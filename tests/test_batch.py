"""chladni_vision.batch: discovery, rig/camera lookup, CSV/JSONL, resume after kill -9, workers, crashes.

The analysis is replaced by ``fake_analyse`` (module level, so worker processes can
unpickle it): it decodes the photo with the real reader (so bad files fail as they
would) and reads the "mode" m from the grey level the test wrote into the photo, so a
row can be checked against its own file.
"""
from __future__ import annotations

import csv
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from chladni_vision import batch as B
from chladni_vision.errors import EXIT_OK, EXIT_SOME_FAILED, FormatError, InputError
from chladni_vision.result import Result

TESTS = Path(__file__).resolve().parent
CONTRACT_COLUMNS = ["file", "status", "m", "n", "nodal_diameters", "nodal_circles", "model", "confidence", "error"]


def fake_analyse(path, rig=None, camera=None):
    from chladni_vision.formats import load_camera, load_rig
    from chladni_vision.io import read_photo

    rig_obj = load_rig(rig) if rig is not None else None
    if camera is not None:
        load_camera(camera)
    img = read_photo(path).image
    if "noplate" in Path(path).name:
        return Result.failure("no_plate", f"{path}: no plate rim and no rig markers found")
    m = int(round(float(img.mean()) / 40.0))
    return Result(status="ok", m=m, n=1, nodal_diameters=m, nodal_circles=0, model="clamped-membrane",
                  confidence=0.9, circle_radii_over_a=[],
                  details={"rig": rig, "radius_mm": rig_obj.plate.radius_mm if rig_obj else None})


def slow_analyse(path, rig=None, camera=None):
    if os.environ.get("CHLADNI_TEST_PIDS"):  # let the kill test find the workers
        Path(os.environ["CHLADNI_TEST_PIDS"], str(os.getpid())).touch()
    # Long enough that a loaded CI machine cannot finish the whole batch before the signal lands.
    time.sleep(float(os.environ.get("CHLADNI_TEST_SLOW_S", "0.15")))
    return fake_analyse(path, rig, camera)


def crashing_analyse(path, rig=None, camera=None):
    if "crash" in Path(path).name:
        os._exit(7)  # a worker dying as in a decoder segfault
    return fake_analyse(path, rig, camera)


def buggy_analyse(path, rig=None, camera=None):
    if "bug" in Path(path).name:
        raise ZeroDivisionError("float division by zero")
    return fake_analyse(path, rig, camera)


def write_photo(path: Path, m: int, size=(24, 32)) -> Path:
    import cv2

    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), np.full(size, 40 * m, np.uint8))
    return path


RIG = {"plate": {"shape": "circle", "radius_mm": 150.0}}


def write_rig(path: Path, radius_mm=150.0) -> Path:
    path.write_text(json.dumps({"plate": {"shape": "circle", "radius_mm": radius_mm}}))
    return path


@pytest.fixture
def folder(tmp_path):
    """Six photos in two folders, mixed-case extensions, plus things that must be ignored."""
    d = tmp_path / "photos"
    write_photo(d / "a.png", 1)
    write_photo(d / "B.PNG", 2)
    write_photo(d / "sub" / "c.jpg", 3)
    write_photo(d / "sub" / "deep" / "d.TIFF", 0)
    write_photo(d / "sub" / "noplate.png", 1)
    (d / "broken.jpg").write_bytes(b"this is a text file, not a JPEG\n")
    (d / "notes.txt").write_text("not a photo")
    write_photo(d / ".hidden.png", 1)  # e.g. a temp file of an interrupted write
    write_photo(d / ".cache" / "x.png", 1)
    write_photo(d / "a.png.overlay.png", 1)  # an overlay of an earlier run
    return d


EXPECTED = {"B.PNG": ("ok", 2), "a.png": ("ok", 1), "broken.jpg": ("unreadable", None),
            "sub/c.jpg": ("ok", 3), "sub/deep/d.TIFF": ("ok", 0), "sub/noplate.png": ("no_plate", None)}


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def check_rows(rows, expected=EXPECTED):
    assert [r["file"] for r in rows] == sorted(expected)
    for r in rows:
        status, m = expected[r["file"]]
        assert r["status"] == status, r
        if m is None:
            assert r["error"] and r["m"] in (None, "")
        else:
            assert int(r["m"]) == m


def test_find_photos_recursive_case_insensitive_skips_hidden_and_overlays(folder):
    got = [p.relative_to(folder).as_posix() for p in B.find_photos(folder)]
    assert got == sorted(EXPECTED)


def test_find_photos_excludes_overlay_folder(folder):
    write_photo(folder / "ov" / "a.png", 1)
    got = [p.relative_to(folder).as_posix() for p in B.find_photos(folder, exclude=[folder / "ov"])]
    assert got == sorted(EXPECTED)


def test_find_photos_missing_folder(tmp_path):
    with pytest.raises(InputError, match="not a folder"):
        B.find_photos(tmp_path / "nope")


def test_sidecar_rules(tmp_path):
    d = tmp_path / "d"
    a, b = write_photo(d / "a.jpg", 1), write_photo(d / "b.jpg", 1)
    assert B.sidecars_for(a) == (None, None)
    write_rig(d / "rig.json")
    (d / "camera.json").write_text("{}")
    write_rig(d / "a.rig.json")
    assert B.sidecars_for(a) == (d / "a.rig.json", d / "camera.json")
    assert B.sidecars_for(b) == (d / "rig.json", d / "camera.json")
    assert B.sidecars_for(a, rig="given.rig.json", camera="given.json") == (Path("given.rig.json"), Path("given.json"))
    # Only the photo's own folder counts.
    sub = write_photo(d / "sub" / "c.jpg", 1)
    assert B.sidecars_for(sub) == (None, None)


def test_batch_rows_csv_jsonl_and_exit_code(folder, tmp_path):
    out = tmp_path / "out" / "results.csv"
    s = B.run_batch(folder, out, workers=1, progress=False, analyse_fn=fake_analyse)
    assert s.total == 6 and s.ok == 4 and s.failed == 2 and s.exit_code == EXIT_SOME_FAILED
    assert s.counts_by_mode == {"clamped-membrane (0,1)": 1, "clamped-membrane (1,1)": 1,
                                "clamped-membrane (2,1)": 1, "clamped-membrane (3,1)": 1}
    assert s.failures_by_reason == {"no_plate": 1, "unreadable": 1}
    rows = read_csv(out)
    assert list(rows[0])[:len(CONTRACT_COLUMNS)] == CONTRACT_COLUMNS
    check_rows(rows)
    by = {r["file"]: r for r in rows}
    assert "broken.jpg" in by["broken.jpg"]["error"] and "not an image" in by["broken.jpg"]["error"]
    assert len(by["a.png"]["sha1"]) == 40 and int(by["a.png"]["size_bytes"]) == (folder / "a.png").stat().st_size
    jl = [json.loads(x) for x in out.with_suffix(".jsonl").read_text().splitlines()]
    check_rows(jl)
    assert all(r["batch"]["sha1"] == B.sha1_file(folder / r["file"]) for r in jl)
    assert not (out.parent / "results.csv.journal").exists()
    table = s.table()
    assert "clamped-membrane (3,1)" in table and "no_plate" in table and "6 files: 4 ok" in table


def test_batch_all_ok_exits_0(tmp_path):
    d = tmp_path / "p"
    for i in range(3):
        write_photo(d / f"{i}.png", i)
    s = B.run_batch(d, tmp_path / "r.csv", workers=1, progress=False, analyse_fn=fake_analyse)
    assert s.exit_code == EXIT_OK and s.ok == 3


def test_sidecar_rig_applies_and_bad_sidecar_is_a_row(tmp_path):
    d = tmp_path / "p"
    for name in ("a.png", "b.png"):
        write_photo(d / name, 1)
    write_photo(d / "s" / "c.png", 1)
    write_photo(d / "s" / "d.png", 1)
    write_rig(d / "rig.json", 100.0)
    write_rig(d / "a.rig.json", 50.0)
    (d / "s" / "rig.json").write_text('{"plate": {"shape": "circle", "radius_mm": NaN}}')
    s = B.run_batch(d, tmp_path / "r.csv", workers=1, progress=False, analyse_fn=fake_analyse)
    by = {r["file"]: r for r in s.rows}
    assert by["a.png"]["details"]["radius_mm"] == 50.0
    assert by["b.png"]["details"]["radius_mm"] == 100.0
    for f in ("s/c.png", "s/d.png"):
        assert by[f]["status"] == "invalid_file"
        assert "rig.json" in by[f]["error"] and "plate.radius_mm" in by[f]["error"]


def test_given_bad_rig_is_refused_up_front(folder, tmp_path):
    bad = tmp_path / "bad.rig.json"
    bad.write_text('{"plate": {"shape": "circle"}}')
    with pytest.raises(FormatError, match="plate.radius_mm"):
        B.run_batch(folder, tmp_path / "r.csv", rig=bad, workers=1, progress=False, analyse_fn=fake_analyse)
    assert not (tmp_path / "r.csv").exists()


def test_resume_analyses_only_what_changed(folder, tmp_path):
    out = tmp_path / "r.csv"
    s1 = B.run_batch(folder, out, workers=1, progress=False, analyse_fn=fake_analyse)
    assert (s1.analysed, s1.resumed) == (6, 0)
    s2 = B.run_batch(folder, out, workers=1, progress=False, analyse_fn=fake_analyse)
    assert (s2.analysed, s2.resumed) == (0, 6)
    assert s2.rows == s1.rows
    # New content under the same name, a new file, a removed file, a new rig beside one photo.
    write_photo(folder / "a.png", 3)
    write_photo(folder / "new.png", 2)
    (folder / "B.PNG").unlink()
    write_rig(folder / "sub" / "c.rig.json", 80.0)
    s3 = B.run_batch(folder, out, workers=1, progress=False, analyse_fn=fake_analyse)
    assert s3.analysed == 3 and s3.resumed == 3
    exp = {**EXPECTED, "a.png": ("ok", 3), "new.png": ("ok", 2)}
    del exp["B.PNG"]
    check_rows(read_csv(out), exp)
    assert {r["file"]: r for r in s3.rows}["sub/c.jpg"]["details"]["radius_mm"] == 80.0


def test_error_rows_are_retried(tmp_path):
    d = tmp_path / "p"
    write_photo(d / "bug.png", 1)
    write_photo(d / "ok.png", 2)
    s1 = B.run_batch(d, tmp_path / "r.csv", workers=1, progress=False, analyse_fn=buggy_analyse)
    row = {r["file"]: r for r in s1.rows}["bug.png"]
    assert row["status"] == "error" and "ZeroDivisionError" in row["error"] and "bug.png" in row["error"]
    s2 = B.run_batch(d, tmp_path / "r.csv", workers=1, progress=False, analyse_fn=fake_analyse)
    assert (s2.analysed, s2.resumed, s2.exit_code) == (1, 1, EXIT_OK)


def _journal_lines(path: Path) -> int:
    return path.read_bytes().count(b"\n") if path.exists() else 0


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.parametrize("workers", [1, 2])
def test_resume_after_kill_9_loses_nothing_and_never_half_writes(workers, tmp_path):
    d = tmp_path / "p"
    n = 14
    for i in range(n):
        write_photo(d / f"{i:02d}.png", i % 4)
    out = tmp_path / "r.csv"
    journal = tmp_path / "r.csv.journal"
    pids = tmp_path / "pids"
    pids.mkdir()
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import test_batch as t; "
            "from chladni_vision.batch import run_batch; "
            "run_batch(sys.argv[2], sys.argv[3], workers=int(sys.argv[4]), progress=False, analyse_fn=t.slow_analyse)")
    proc = subprocess.Popen([sys.executable, "-c", code, str(TESTS), str(d), str(out), str(workers)],
                            env={**os.environ, "CHLADNI_TEST_PIDS": str(pids)})
    try:
        deadline = time.monotonic() + 60
        while _journal_lines(journal) < 4 and time.monotonic() < deadline:
            time.sleep(0.02)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    # Worker processes notice their parent is gone and exit (no orphans left computing).
    workers_seen = [int(p.name) for p in pids.iterdir() if int(p.name) != proc.pid]
    assert (len(workers_seen) == 0) if workers == 1 else (1 <= len(workers_seen) <= 2)
    deadline = time.monotonic() + 10
    while any(_alive(p) for p in workers_seen) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(p) for p in workers_seen)
    done_before = _journal_lines(journal)
    assert 4 <= done_before < n
    # A kill in the middle of a write leaves at most a torn last line: simulate the worst case.
    with open(journal, "ab") as fh:
        fh.write(b'{"file": "13.png", "status": "ok", "m": 9')
    s = B.run_batch(d, out, workers=1, progress=False, analyse_fn=fake_analyse)
    assert s.resumed == done_before and s.analysed == n - done_before
    rows = read_csv(out)
    assert [r["file"] for r in rows] == [f"{i:02d}.png" for i in range(n)]
    assert all(int(r["m"]) == int(r["file"][:2]) % 4 for r in rows)
    assert len(out.with_suffix(".jsonl").read_text().splitlines()) == n
    assert not journal.exists()


def test_two_workers_give_the_same_rows(folder, tmp_path):
    s1 = B.run_batch(folder, tmp_path / "one.csv", workers=1, progress=False, analyse_fn=fake_analyse)
    s2 = B.run_batch(folder, tmp_path / "two.csv", workers=2, progress=False, analyse_fn=fake_analyse)
    strip = lambda rows: [{k: v for k, v in r.items() if k != "batch"} for r in rows]  # noqa: E731
    assert strip(s2.rows) == strip(s1.rows)
    check_rows(read_csv(tmp_path / "two.csv"))


def test_a_worker_crash_costs_only_its_photo(tmp_path):
    d = tmp_path / "p"
    for i in range(5):
        write_photo(d / f"ok{i}.png", i % 4)
    write_photo(d / "crash.png", 1)
    write_photo(d / "crash2.png", 1)
    s = B.run_batch(d, tmp_path / "r.csv", workers=2, progress=False, analyse_fn=crashing_analyse)
    by = {r["file"]: r for r in s.rows}
    for f in ("crash.png", "crash2.png"):
        assert by[f]["status"] == "crashed" and f in by[f]["error"]
    assert all(by[f"ok{i}.png"]["status"] == "ok" and by[f"ok{i}.png"]["m"] == i % 4 for i in range(5))
    assert s.exit_code == EXIT_SOME_FAILED


def test_outputs_never_overwrite_inputs(folder, tmp_path):
    before = {p: B.sha1_file(p) for p in folder.rglob("*") if p.is_file()}
    for kw in ({"out_csv": folder / "a.png"}, {"out_csv": tmp_path / "r.csv", "jsonl": folder / "sub" / "c.jpg"},
               {"out_csv": tmp_path / "r.csv", "report": folder / "B.PNG"}):
        out = kw.pop("out_csv")
        with pytest.raises(InputError, match="overwrite an input"):
            B.run_batch(folder, out, workers=1, progress=False, analyse_fn=fake_analyse, **kw)
    assert {p: B.sha1_file(p) for p in folder.rglob("*") if p.is_file()} == before


def test_list_of_files_and_no_photos(tmp_path):
    a = write_photo(tmp_path / "x" / "a.png", 1)
    b = write_photo(tmp_path / "y" / "b.png", 2)
    s = B.run_batch([a, b, tmp_path / "x" / "missing.png"], tmp_path / "r.csv", workers=1, progress=False,
                    analyse_fn=fake_analyse)
    assert [(r["file"], r["status"]) for r in s.rows] == [("x/a.png", "ok"), ("y/b.png", "ok"),
                                                          ("x/missing.png", "unreadable")]
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no photos found"):
        B.run_batch(tmp_path / "empty", tmp_path / "r2.csv", workers=1, progress=False, analyse_fn=fake_analyse)


def test_progress_plain_lines_and_tty_bar():
    plain = io.StringIO()
    p = B.Progress(20, stream=plain, tty=False)
    for i in range(1, 21):
        p(i, 20)
    lines = plain.getvalue().splitlines()
    assert 2 <= len(lines) <= 11 and lines[-1].startswith("chladni batch: 20/20 files")
    assert all("files/s" in x and "left" in x for x in lines)
    bar = io.StringIO()
    p = B.Progress(4, stream=bar, tty=True)
    for i in range(1, 5):
        p(i, 4)
    text = bar.getvalue()
    assert text.count("\r") == 4 and text.endswith("\n") and "[" + "#" * 30 + "] 4/4 files" in text


def test_journal_lock_refuses_a_second_writer(tmp_path):
    j = B._Journal(tmp_path / "r.csv.journal")
    try:
        with pytest.raises(InputError, match="another"):
            B._Journal(tmp_path / "r.csv.journal")
    finally:
        j.close()


def test_outputs_get_the_usual_file_mode(tmp_path):
    d = tmp_path / "p"
    write_photo(d / "a.png", 1)
    out = tmp_path / "r.csv"
    B.run_batch(d, out, workers=1, progress=False, analyse_fn=fake_analyse)
    mask = os.umask(0o022)
    os.umask(mask)
    for p in (out, out.with_suffix(".jsonl")):
        assert p.stat().st_mode & 0o777 == 0o666 & ~mask  # not mkstemp's owner-only 0600


def test_progress_rate_counts_only_photos_analysed_now():
    buf = io.StringIO()
    p = B.Progress(100, stream=buf, tty=True)
    p(90, 100, None)  # 90 rows kept from a previous run
    p.t0 -= 10.0      # ten seconds later...
    p(95, 100, {"file": "x"})
    assert "95/100 files, 0.50 files/s, 0:10 left" in buf.getvalue()


def test_output_that_is_a_folder_or_unwritable_is_refused(folder, tmp_path):
    with pytest.raises(InputError, match="is a folder"):
        B.run_batch(folder, tmp_path, workers=1, progress=False, analyse_fn=fake_analyse)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(InputError, match="cannot write the results here"):
        B.run_batch(folder, blocker / "r.csv", workers=1, progress=False, analyse_fn=fake_analyse)


def test_ctrl_c_stops_soon_keeps_rows_and_resumes(tmp_path):
    d = tmp_path / "p"
    n = 16
    for i in range(n):
        write_photo(d / f"{i:02d}.png", i % 4)
    out, journal = tmp_path / "r.csv", tmp_path / "r.csv.journal"
    code = ("import json, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
            "sys.path.insert(0, sys.argv[1]); import test_batch as t; from chladni_vision.batch import run_batch\n"
            "if __name__ == '__main__':\n"
            "    s = run_batch(sys.argv[2], sys.argv[3], workers=2, progress=False, analyse_fn=t.slow_analyse)\n"
            "    print(json.dumps(s.to_dict()))")
    env = {**os.environ, "CHLADNI_TEST_SLOW_S": "0.6"}  # 16 photos x 0.6 s / 2 workers ~ 5 s of work
    proc = subprocess.Popen([sys.executable, "-c", code, str(TESTS), str(d), str(out)], stdout=subprocess.PIPE,
                            text=True, env=env)
    deadline = time.monotonic() + 60
    while _journal_lines(journal) < 2 and time.monotonic() < deadline:
        time.sleep(0.02)
    t = time.monotonic()
    proc.send_signal(signal.SIGINT)
    stdout, _ = proc.communicate(timeout=30)
    assert time.monotonic() - t < 4.0  # the photos in flight finish, nothing new starts
    s = json.loads(stdout)
    assert s["interrupted"] and s["files"] == n and s["ok"] < n
    assert journal.exists() and len(read_csv(out)) == s["ok"] == _journal_lines(journal)
    s2 = B.run_batch(d, out, workers=1, progress=False, analyse_fn=fake_analyse)
    assert s2.resumed == s["ok"] and s2.analysed == n - s["ok"] and s2.exit_code == EXIT_OK


def test_a_folder_that_cannot_be_listed_is_a_row(folder, tmp_path, monkeypatch):
    real_scandir = os.scandir
    locked = folder / "sub" / "deep"

    def scandir(path="."):
        if os.path.realpath(path) == os.path.realpath(locked):
            raise PermissionError(13, "Permission denied", str(path))
        return real_scandir(path)

    monkeypatch.setattr(os, "scandir", scandir)  # root reads everything, so simulate chmod 000
    s = B.run_batch(folder, tmp_path / "r.csv", workers=1, progress=False, analyse_fn=fake_analyse)
    by = {r["file"]: r for r in s.rows}
    assert "sub/deep/d.TIFF" not in by
    row = by["sub/deep/"]
    assert row["status"] == "unreadable" and "cannot list this folder (Permission denied)" in row["error"]
    assert s.total == 6 and s.analysed == 5 and s.exit_code == EXIT_SOME_FAILED
    assert [r["file"] for r in read_csv(tmp_path / "r.csv")] == sorted(by)


def test_ctrl_c_inside_a_commit_is_held_until_the_row_is_complete():
    # The race behind a journal one row ahead of the CSV: Ctrl-C between the two writes.
    from chladni_vision.batch import _sigint_deferred

    before = signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal
    try:
        done = []
        with pytest.raises(KeyboardInterrupt):
            with _sigint_deferred():
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.05)
                done.append("second write")
        assert done == ["second write"]
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, before)


def test_summary_says_when_the_rigs_markers_were_not_used(tmp_path):
    from chladni_vision.batch import BatchSummary

    why = "found tags [3, 11] but the rig needs at least 2 of [0, 1]"
    rows = [{"file": "a.jpg", "status": "ok", "m": 2, "n": 3, "model": "clamped-membrane",
             "rectification": {"method": "markers"}, "details": {"rectify": {}}},
            {"file": "b.jpg", "status": "ok", "m": 0, "n": 2, "model": "free-membrane",
             "rectification": {"method": "rim"}, "details": {"rectify": {"markers_failed": why}}},
            {"file": "c.jpg", "status": "unreadable", "rectification": None}]
    s = BatchSummary(rows, tmp_path / "r.csv", tmp_path / "r.jsonl")
    assert f"1 of 3 photos: the rig's markers were not used, the rim was (e.g. b.jpg: {why})" in s.table()
    assert s.to_dict()["markers_not_used"] == 1
    rows[1]["details"] = {"rectify": {}}  # a rig with only a plate: the rim is the plan, nothing to say
    s = BatchSummary(rows, tmp_path / "r.csv", tmp_path / "r.jsonl")
    assert "markers were not used" not in s.table() and s.to_dict()["markers_not_used"] == 0


def model_analyse(path, rig=None, camera=None, models=None):
    """fake_analyse that answers in the first of the candidate models it is given."""
    res = fake_analyse(path, rig, camera)
    if res and models:
        res.model = models[0]
    return res


def test_batch_models_reach_every_photo_and_a_change_reanalyses(folder, tmp_path):
    out = tmp_path / "r.csv"
    s1 = B.run_batch(folder, out, workers=1, progress=False, analyse_fn=model_analyse,
                     models=["free-plate", "centre-held-plate"])
    ok = [r for r in s1.rows if r["status"] == "ok"]
    assert ok and all(r["model"] == "free-plate" for r in ok)
    assert all(r["batch"]["models"] == ["free-plate", "centre-held-plate"] for r in s1.rows if r.get("batch", {}).get("sha1"))
    s2 = B.run_batch(folder, out, workers=1, progress=False, analyse_fn=model_analyse,
                     models=["free-plate", "centre-held-plate"])
    assert s2.resumed == 6 and s2.analysed == 0
    # Other candidates: no row of the first run stands for them.
    s3 = B.run_batch(folder, out, workers=1, progress=False, analyse_fn=model_analyse)
    assert s3.analysed == 6 and s3.resumed == 0
    assert all(r["model"] == "clamped-membrane" for r in s3.rows if r["status"] == "ok")


def test_batch_unknown_model_names_the_parameter(folder, tmp_path):
    with pytest.raises(ValueError, match="models: unknown circular model 'plate'"):
        B.run_batch(folder, tmp_path / "r.csv", workers=1, progress=False, analyse_fn=model_analyse,
                    models=["plate"])
    assert not (tmp_path / "r.csv").exists()
