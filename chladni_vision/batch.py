"""Analyse a folder of photos: parallel, resumable, one CSV row and one JSONL object per photo.

    >>> from chladni_vision.batch import run_batch
    >>> summary = run_batch("photos/", "results.csv", workers=2)
    >>> summary.exit_code, summary.counts_by_mode

State on disk. Each finished photo is appended to a journal (``RESULTS.csv.journal``)
as one complete JSON line, flushed and fsync'ed; the CSV and the JSONL are rebuilt
from the results atomically (temp file + rename) every ``REBUILD_SECONDS`` and at the
end, then the journal is removed. A run killed at any moment (even ``kill -9``) leaves
at most a torn last journal line, which is ignored: run again and only the missing
photos are analysed. A photo is "done" when its relative path, size and SHA-1, and the
SHA-1 of the rig and camera files that apply to it, match a stored row.

Rig and camera files (docs/formats.md): given ones apply to every photo; otherwise
``NAME.rig.json`` / ``NAME.camera.json`` beside photo ``NAME.ext``, else ``rig.json`` /
``camera.json`` in the photo's folder.

A bad photo never stops the batch: its row carries the status word and the reason.
Each worker process runs OpenCV single-threaded, so N workers scale over N cores.
"""
from __future__ import annotations

import contextlib
import csv
import hashlib
import io as _stdio
import json
import os
import sys
import time
from collections import Counter
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

from . import _atomic
from .errors import EXIT_OK, EXIT_SOME_FAILED, ChladniError, InputError
from .io import PHOTO_EXTENSIONS
from .result import STATUS_OK, STATUS_UNREADABLE, Result

#: The contract's columns first (docs/formats.md), then extras.
CSV_COLUMNS = ("file", "status", "m", "n", "nodal_diameters", "nodal_circles", "model", "confidence",
               "error", "circle_radii_over_a", "diameter_angles_deg", "particles", "rectification",
               "markers_used", "residual_mm", "plate_radius_px", "size_bytes", "sha1", "overlay", "seconds")

#: Rows with these statuses are analysed again on a re-run (transient faults, not the photo's).
RETRY_STATUSES = frozenset({"error", "crashed"})
STATUS_ERROR = "error"      # an unexpected exception inside the analysis (a bug: please report it)
STATUS_CRASHED = "crashed"  # the worker process died on this photo (e.g. a decoder segfault)

OVERLAY_SUFFIX = ".overlay.png"  # overlays are named <file>.overlay.png and never analysed as photos
REBUILD_SECONDS = 30.0      # rewrite the CSV/JSONL from the journal at most this often while running
_FORMAT_VERSION = 1


# ------------------------------------------------------------------ discovery


def find_photos(folder, exclude=(), errors: list | None = None) -> list[Path]:
    """Photos under ``folder`` (recursive, extension case-insensitive), sorted by relative path.

    Hidden files and folders (names starting with '.', e.g. temporary files of an
    interrupted write), overlays (``*.overlay.png``) and anything under a folder in
    ``exclude`` (the overlays folder) are skipped. A sub-folder that cannot be listed is
    appended to ``errors`` as ``(path, reason)`` (when given) instead of vanishing silently.
    """
    root = Path(folder)
    if not root.is_dir():
        raise InputError("not a folder", root)
    excluded = {os.path.realpath(p) for p in exclude} - {os.path.realpath(root)}
    found = []
    def onerror(exc: OSError):
        if errors is not None:
            errors.append((Path(exc.filename), exc.strerror or str(exc)))

    for dirpath, dirnames, filenames in os.walk(root, onerror=onerror, followlinks=False):
        if os.path.realpath(dirpath) in excluded:
            dirnames[:] = []
            continue
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        for name in filenames:
            if (not name.startswith(".") and not name.lower().endswith(OVERLAY_SUFFIX)
                    and os.path.splitext(name)[1].lower() in PHOTO_EXTENSIONS):
                found.append(Path(dirpath) / name)
    return sorted(found, key=lambda p: p.relative_to(root).as_posix())


def sidecars_for(photo, rig=None, camera=None) -> tuple[Path | None, Path | None]:
    """The rig and camera files that apply to ``photo`` (interfaces.md lookup rules).

    A file given here (from the command line) wins; else ``NAME.rig.json`` beside
    ``NAME.ext``; else ``rig.json`` in the photo's folder (the same for the camera).
    """
    photo = Path(photo)
    stem = photo.name.rsplit(".", 1)[0]

    def pick(given, kind):
        if given is not None:
            return Path(given)
        for cand in (photo.parent / f"{stem}.{kind}.json", photo.parent / f"{kind}.json"):
            if cand.is_file():
                return cand
        return None

    return pick(rig, "rig"), pick(camera, "camera")


def sha1_file(path) -> str:
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha1").hexdigest()


# --------------------------------------------------------------------- worker


@dataclass(frozen=True)
class _Task:
    path: str            # as the user gave it (messages name the file this way)
    rel: str             # posix path relative to the batch root: the row's "file"
    rig: str | None
    rig_sha1: str | None
    camera: str | None
    camera_sha1: str | None
    overlay: str | None  # where to write the overlay PNG, or None
    analyse_fn: object = None
    models: tuple | None = None   # the candidate models (None: every circular one)


#: The analysis used when none is given (None: chladni_vision.pipeline); a hook for tests.
_default_analyse = None


def analyse_photo(path, rig=None, camera=None, *, overlay=None, analyse_fn=None, models=None):
    """(Result, overlay_error or None) for one photo; writes ``overlay`` (a PNG path) when given.
    ``models``: the candidate models (physics.CIRCULAR_MODELS names; None: all of them).

    With the default analysis the overlay is drawn from the pipeline's own stages (no second
    decode). Raises ChladniError for unreadable or invalid inputs, like ``analyse()``; a
    failure to draw or write the overlay is returned, not raised (the measurement stands).
    """
    fn = analyse_fn or _default_analyse
    stages = None
    if fn is None:
        from .pipeline import run_stages

        stages = run_stages(path, rig, camera, models=models)
        res = stages.result
    else:
        res = fn(path, rig=rig, camera=camera) if models is None \
            else fn(path, rig=rig, camera=camera, models=models)
    overlay_error = None
    if overlay and _wants_overlay(res.status):
        try:
            from .overlay import draw_overlay, save_overlay

            save_overlay(overlay, draw_overlay(stages) if stages is not None else draw_overlay(res, path))
        except Exception as exc:  # noqa: BLE001 (any drawing fault must not lose the row)
            overlay_error = f"overlay not written ({type(exc).__name__}: {exc})"
    return res, overlay_error


def _init_worker(parent_pid: int | None = None) -> None:
    """Worker processes: one OpenCV thread each (the pool gives the parallelism); Ctrl-C goes to
    the parent; and a worker whose parent was killed (kill -9) exits instead of lingering."""
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if parent_pid is not None:
        threading.Thread(target=_exit_with_parent, args=(parent_pid,), daemon=True).start()
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    with contextlib.suppress(ImportError):
        import cv2

        cv2.setNumThreads(1)


def _exit_with_parent(parent_pid: int, every_s: float = 1.0) -> None:
    # A pool worker holds both ends of its task pipe, so it never sees its parent die.
    while True:
        time.sleep(every_s)
        try:
            os.kill(parent_pid, 0)
        except ProcessLookupError:
            os._exit(1)
        except PermissionError:  # exists (another user's process): keep going
            pass


def analyse_one(task: _Task) -> dict:
    """Analyse one photo into a row (the JSONL object). Never raises for a bad photo."""
    t0, cpu0 = time.perf_counter(), time.process_time()
    batch = {"v": _FORMAT_VERSION, "size_bytes": None, "sha1": None,
             "rig": task.rig, "rig_sha1": task.rig_sha1, "camera": task.camera, "camera_sha1": task.camera_sha1,
             "overlay": None, "models": _models_field(task.models)}
    try:
        batch["size_bytes"] = os.stat(task.path).st_size
        batch["sha1"] = sha1_file(task.path)
    except OSError as exc:
        res = Result.failure(STATUS_UNREADABLE, f"{task.path}: cannot read file ({exc.strerror or exc})")
    else:
        overlay_error = None
        try:
            res, overlay_error = analyse_photo(task.path, task.rig, task.camera, overlay=task.overlay,
                                               analyse_fn=task.analyse_fn, models=task.models)
        except ChladniError as exc:
            res = Result.failure(exc.status, str(exc) if exc.path else f"{task.path}: {exc}")
        except MemoryError:
            res = Result.failure(STATUS_ERROR, f"{task.path}: out of memory while analysing")
        except Exception as exc:  # a bug must not stop the batch; the row says what happened
            res = Result.failure(STATUS_ERROR, f"{task.path}: internal error ({type(exc).__name__}: {exc})")
        if overlay_error:
            batch["overlay_error"] = overlay_error
        elif task.overlay and _wants_overlay(res.status):
            batch["overlay"] = task.overlay
    res.file = task.rel
    batch["seconds"] = round(time.perf_counter() - t0, 4)
    batch["cpu_seconds"] = round(time.process_time() - cpu0, 4)  # all threads of this process
    row = {**res.to_dict(), "batch": batch}
    try:
        json.dumps(row, allow_nan=False)
    except (TypeError, ValueError):  # an odd object in the details must not stop the batch
        row = json.loads(json.dumps(row, default=repr).replace("NaN", "null").replace("Infinity", "null"))
    return row


def _wants_overlay(status: str) -> bool:
    """An overlay is drawn for every photo that was decoded (also without a mode: it shows what was found)."""
    return (status not in (STATUS_UNREADABLE, STATUS_ERROR, STATUS_CRASHED, "too_large", "too_small")
            and not status.startswith("invalid"))


# ------------------------------------------------------------------- outputs


def _cell(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return ";".join(_cell(x) for x in v)
    return str(v)


def csv_row(row: dict) -> dict:
    """The CSV cells of one JSONL row (lists joined with ';', empty for none)."""
    rect = row.get("rectification") or {}
    plate = row.get("plate") or {}
    b = row.get("batch") or {}
    flat = {**row, "rectification": rect.get("method"), "markers_used": rect.get("markers_used"),
            "residual_mm": rect.get("residual_mm"), "plate_radius_px": plate.get("radius_px"),
            "size_bytes": b.get("size_bytes"), "sha1": b.get("sha1"), "overlay": b.get("overlay"),
            "seconds": b.get("seconds")}
    return {c: _cell(flat.get(c)) for c in CSV_COLUMNS}


def write_csv(rows, path) -> None:
    buf = _stdio.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_COLUMNS, lineterminator="\n")
    w.writeheader()
    for row in rows:
        w.writerow(csv_row(row))
    _atomic.write_text(path, buf.getvalue())


def write_jsonl(rows, path) -> None:
    _atomic.write_text(path, "".join(json.dumps(r, allow_nan=False) + "\n" for r in rows))


def read_jsonl(path) -> list[dict]:
    """Rows of a JSONL file; unparsable lines (a torn last line after a kill) are skipped."""
    rows = []
    try:
        with open(path, "rb") as fh:
            for line in fh:
                try:
                    row = json.loads(line)
                except (ValueError, UnicodeDecodeError):
                    continue
                if isinstance(row, dict) and isinstance(row.get("file"), str) and isinstance(row.get("batch"), dict):
                    rows.append(row)
    except (FileNotFoundError, NotADirectoryError):
        pass
    return rows


class _Journal:
    """Append-only log of finished rows: one complete JSON line per photo, fsync'ed."""

    def __init__(self, path: Path):
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self.fh = open(path, "a+b")
        try:
            import fcntl

            fcntl.flock(self.fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except ImportError:  # pragma: no cover (Windows)
            pass
        except OSError:
            self.fh.close()
            raise InputError("another 'chladni batch' is writing these results (journal locked)", path) from None
        # A torn last line (killed mid-write) must not swallow the next row: end it first.
        self.fh.seek(0, os.SEEK_END)
        if self.fh.tell() > 0:
            self.fh.seek(-1, os.SEEK_END)
            if self.fh.read(1) != b"\n":
                self.fh.write(b"\n")
                self._sync()

    def _sync(self):
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def append(self, row: dict) -> None:
        self.fh.write((json.dumps(row, allow_nan=False) + "\n").encode("utf-8"))
        self._sync()

    def close(self, remove: bool = False) -> None:
        self.fh.close()
        if remove:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.path)


# ------------------------------------------------------------------- summary


def mode_label(row: dict) -> str:
    """'clamped-membrane (2,3)' for an identified row, '' otherwise."""
    if row.get("status") != STATUS_OK or row.get("m") is None:
        return ""
    return f"{row.get('model') or '?'} ({row['m']},{row['n']})"


def markers_not_used(row: dict) -> str | None:
    """Why a rig's markers were given but not used (the analysis fell back to the rim), or None.

    A wrong rig file (other tag ids) gives rim-only answers, often doubtful, without any
    error: the summaries say so.
    """
    if (row.get("rectification") or {}).get("method") == "markers":
        return None
    why = ((row.get("details") or {}).get("rectify") or {}).get("markers_failed")
    return str(why) if why else None


@dataclass
class BatchSummary:
    """Outcome of ``run_batch``: the rows (in file order) and counts."""

    rows: list[dict]
    out_csv: Path
    out_jsonl: Path
    analysed: int = 0
    resumed: int = 0
    seconds: float = 0.0
    report: Path | None = None
    interrupted: bool = False
    planned: int | None = None  # photos found (more than len(rows) after an interruption)
    counts_by_mode: dict = field(default_factory=dict)
    failures_by_reason: dict = field(default_factory=dict)

    def __post_init__(self):
        self.counts_by_mode = dict(Counter(mode_label(r) for r in self.rows if mode_label(r)).most_common())
        self.failures_by_reason = dict(Counter(r["status"] for r in self.rows
                                               if r["status"] != STATUS_OK).most_common())

    @property
    def total(self) -> int:
        return len(self.rows) if self.planned is None else max(self.planned, len(self.rows))

    @property
    def ok(self) -> int:
        return sum(r["status"] == STATUS_OK for r in self.rows)

    @property
    def failed(self) -> int:
        return self.total - self.ok

    @property
    def exit_code(self) -> int:
        return EXIT_OK if self.failed == 0 and not self.interrupted else EXIT_SOME_FAILED

    def to_dict(self) -> dict:
        return {"files": self.total, "ok": self.ok, "failed": self.failed, "analysed": self.analysed,
                "resumed": self.resumed, "seconds": round(self.seconds, 3), "csv": str(self.out_csv),
                "jsonl": str(self.out_jsonl), "report": None if self.report is None else str(self.report),
                "counts_by_mode": self.counts_by_mode, "failures_by_reason": self.failures_by_reason,
                "interrupted": self.interrupted, "markers_not_used": len(self._markers_not_used())}

    def _markers_not_used(self) -> list[dict]:
        return [r for r in self.rows if markers_not_used(r)]

    def table(self) -> str:
        """A plain-text summary: totals, counts per mode, failures by reason."""
        rate = f", {self.analysed / self.seconds:.2f} files/s" if self.analysed and self.seconds > 0 else ""
        lines = [f"{self.total} files: {self.ok} ok, {self.failed} without a result "
                 f"({self.analysed} analysed in {self.seconds:.1f} s{rate}, {self.resumed} kept from a previous run)"]
        width = max([len(k) for k in (*self.counts_by_mode, *self.failures_by_reason)] + [24])
        if self.counts_by_mode:
            lines += ["", f"{'mode':<{width}}  count"]
            lines += [f"{k:<{width}}  {v:>5}" for k, v in self.counts_by_mode.items()]
        if self.failures_by_reason:
            lines += ["", f"{'no result (status)':<{width}}  count"]
            lines += [f"{k:<{width}}  {v:>5}" for k, v in self.failures_by_reason.items()]
        unused = self._markers_not_used()
        if unused:
            lines += ["", f"{len(unused)} of {len(self.rows)} photos: the rig's markers were not used, the rim "
                          f"was (e.g. {unused[0]['file']}: {markers_not_used(unused[0])}): the right rig file?"]
        if self.interrupted:
            lines += ["", "interrupted: run the same command again to finish"]
        return "\n".join(lines)


# ------------------------------------------------------------------ progress


class Progress:
    """Progress on stderr: a one-line bar on a terminal, plain lines (every 10 % or 30 s) otherwise."""

    def __init__(self, total: int, stream=None, tty: bool | None = None):
        self.total, self.done, self.base, self.t0 = total, 0, 0, time.monotonic()
        self.stream = stream if stream is not None else sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self._last_line, self._last_step = self.t0, -1

    def _text(self) -> str:
        dt = time.monotonic() - self.t0
        rate = (self.done - self.base) / dt if dt > 0 else 0.0  # photos analysed now, not resumed ones
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        eta_s = f"{int(eta // 60)}:{int(eta % 60):02d}" if eta == eta else "?"
        return f"{self.done}/{self.total} files, {rate:.2f} files/s, {eta_s} left"

    def __call__(self, done: int, total: int, row: dict | None = None) -> None:
        """``row`` None marks the start (``done`` = rows kept from a previous run)."""
        now = time.monotonic()
        if row is None:
            self.base, self.t0 = done, now
        self.done, self.total = done, total
        if self.tty:
            frac = done / total if total else 1.0
            bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
            self.stream.write(f"\r[{bar}] {self._text()}   ")
            if done >= total:
                self.stream.write("\n")
        else:
            step = int(10 * done / total) if total else 10
            if step > self._last_step or now - self._last_line >= 30.0 or done >= total:
                self.stream.write(f"chladni batch: {self._text()}\n")
                self._last_step, self._last_line = step, now
        self.stream.flush()


# ---------------------------------------------------------------------- run


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


#: Imported once in the fork server, so each worker starts warm (~0.6 s of imports saved per worker).
#: A missing name is skipped, so the list may run ahead of or behind the pipeline's modules.
_PRELOAD = ["numpy", "cv2", "scipy.signal", "scipy.optimize", "scipy.special", "scipy.ndimage", "skimage.measure",
            "skimage.filters", "chladni_vision.pipeline", "chladni_vision.rectify", "chladni_vision.rectify.tags",
            "chladni_vision.rectify.rim", "chladni_vision.rectify.topview", "chladni_vision.segment",
            "chladni_vision.geometry", "chladni_vision.identify", "chladni_vision.physics", "chladni_vision.overlay"]


def _mp_context(preload: bool = True):
    import multiprocessing as mp

    # Not fork: forking a process that already runs OpenCV's thread pool can deadlock. The fork
    # server imports the heavy modules (no threads started yet) and forks workers from that.
    if "forkserver" in mp.get_all_start_methods():
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(_PRELOAD if preload else [])  # no effect once the server runs
        return ctx
    return mp.get_context("spawn")


def run_batch(source, out_csv, *, rig=None, camera=None, jsonl=None, overlays=None, report=None,
              workers: int | None = None, progress=None, analyse_fn=None, models=None) -> BatchSummary:
    """Analyse every photo of ``source`` (a folder, searched recursively, or a list of photo paths).

    out_csv: the CSV to write (atomically); jsonl: the JSONL of full results (default
    ``out_csv`` with suffix .jsonl); overlays: folder for one ``<file>.overlay.png`` per photo;
    report: an HTML report to write at the end; rig/camera: files applied to every photo
    (validated first: a bad one raises FormatError); workers: processes (default the
    number of cores; 1 runs in this process); progress: None (auto: a bar on a terminal,
    lines otherwise), False (silent) or a callable ``(done, total, row)``, first called with
    row None and done = the rows kept from a previous run; analyse_fn: the analysis (default
    ``chladni_vision.analyse``; a module-level function for workers > 1); models: the
    candidate models for every photo (physics.CIRCULAR_MODELS names; None: all of them; rows
    of a previous run with other models are analysed again).

    Worker processes are started with forkserver (spawn where there is none): in a script,
    call run_batch under ``if __name__ == "__main__":``, as for any multiprocessing code.

    Raises InputError for a missing folder, no photos, or an output that is an input.
    A bad photo is a row with its status, never an exception.
    """
    if models is not None:
        from .physics import check_circular_models

        models = check_circular_models(models)
    t0 = time.monotonic()
    unlisted: list[tuple[Path, str]] = []  # sub-folders that could not be listed: a row each
    out_csv = Path(out_csv)
    out_jsonl = Path(jsonl) if jsonl is not None else out_csv.with_suffix(".jsonl")
    journal_path = out_csv.with_name(out_csv.name + ".journal")
    overlays = None if overlays is None else Path(overlays)
    report = None if report is None else Path(report)

    if isinstance(source, (str, os.PathLike)):
        root = Path(source)
        photos = find_photos(root, exclude=[overlays] if overlays is not None else (), errors=unlisted)
    else:
        photos = list(dict.fromkeys(Path(p) for p in source))  # each photo once, in the order given
        root = Path(os.path.commonpath([os.path.abspath(p.parent) for p in photos])) if photos else Path(".")
    if not photos and not unlisted:
        raise InputError(f"no photos found (extensions: {', '.join(sorted(PHOTO_EXTENSIONS))})",
                         source if isinstance(source, (str, os.PathLike)) else None)

    # Given rig/camera files: validate once, up front (a bad one is a usage error, not N bad rows).
    from .formats import load_camera, load_rig

    if rig is not None:
        load_rig(rig)
    if camera is not None:
        load_camera(camera)

    def rel_of(p: Path) -> str:
        return Path(os.path.relpath(os.path.abspath(p), os.path.abspath(root))).as_posix()

    plan = []  # (photo, rel, rig, camera)
    for p in photos:
        r, c = sidecars_for(p, rig, camera)
        plan.append((p, rel_of(p), r, c))

    inputs = [p for p, _, _, _ in plan] + sorted({x for _, _, r, c in plan for x in (r, c) if x is not None})
    outputs = [("--out", out_csv), ("--jsonl", out_jsonl), ("--report", report), ("journal", journal_path)]
    outs = [(n, o) for n, o in outputs if o is not None]
    for name, o in outs:
        if o.exists() and any(_same_file(o, i) for i in inputs):
            raise InputError(f"{name} would overwrite an input file; choose another path", o)
    for name, o in outs:
        if o.is_dir():
            raise InputError(f"{name} is a folder; give a file name", o)
    for i, (n1, a) in enumerate(outs):
        for n2, b in outs[i + 1:]:
            if os.path.abspath(a) == os.path.abspath(b):
                raise InputError(f"{n1} and {n2} are the same file", a)

    sha_cache: dict[str, str | None] = {}

    def sha_of(p) -> str | None:
        if p is None:
            return None
        k = str(p)
        if k not in sha_cache:
            try:
                sha_cache[k] = sha1_file(p)
            except OSError:
                sha_cache[k] = None
        return sha_cache[k]

    # Previous results: the last complete JSONL, then the journal of an interrupted run.
    previous: dict[str, dict] = {}
    for row in read_jsonl(out_jsonl) + read_jsonl(journal_path):
        previous[row["file"]] = row

    try:
        journal = _Journal(journal_path)
    except OSError as exc:
        raise InputError(f"cannot write the results here ({exc.strerror or exc})", journal_path) from None
    rows: dict[str, dict] = {}
    tasks: list[_Task] = []
    try:
        for p, rel, r, c in plan:
            overlay = None if overlays is None else str(overlays / (rel + OVERLAY_SUFFIX))
            prev = previous.get(rel)
            if prev is not None and _still_valid(prev, p, r, c, overlay, sha_of, models):
                rows[rel] = prev
                continue
            tasks.append(_Task(str(p), rel, None if r is None else str(r), sha_of(r),
                               None if c is None else str(c), sha_of(c), overlay, analyse_fn, models))
        resumed = len(rows)
        order = [rel for _, rel, _, _ in plan]
        for folder, why in unlisted:
            rel = rel_of(folder) + "/"
            res = Result.failure(STATUS_UNREADABLE, f"{folder}: cannot list this folder ({why}); its photos were "
                                 "not analysed", file=rel)
            rows[rel] = {**res.to_dict(), "batch": {"v": _FORMAT_VERSION, "size_bytes": None, "sha1": None}}
            order.append(rel)
        if unlisted:
            order.sort()
        total = len(order)

        if progress is None or progress is True:
            progress = Progress(total)
        notify = progress if callable(progress) else (lambda *a: None)

        last_rebuild = [time.monotonic()]

        def rebuild():
            done = [rows[k] for k in order if k in rows]
            try:
                write_jsonl(done, out_jsonl)
                write_csv(done, out_csv)
            except OSError as exc:  # the journal keeps every row: nothing is lost
                raise InputError(f"cannot write ({exc.strerror or exc}); the finished rows are kept in "
                                 f"{journal_path}: run again to finish", exc.filename or out_csv) from None
            last_rebuild[0] = time.monotonic()

        def commit(row: dict) -> None:
            # Ctrl-C between the journal line and the in-memory row would leave the journal
            # one row ahead of the CSV: the pair is written as one step.
            with _sigint_deferred():
                journal.append(row)
                rows[row["file"]] = row
            notify(len(rows), total, row)
            if time.monotonic() - last_rebuild[0] > REBUILD_SECONDS:
                rebuild()

        interrupted = False
        notify(len(rows), total, None)
        try:
            n_workers = max(1, int(workers or default_workers()))
            n_workers = min(n_workers, max(1, len(tasks)))
            if n_workers == 1:
                for t in tasks:
                    commit(analyse_one(t))
            else:
                _run_pool(tasks, n_workers, commit)
        except KeyboardInterrupt:
            interrupted = True
        rebuild()
        journal.close(remove=not interrupted)
    except BaseException:
        journal.close()
        raise

    done_rows = [rows[k] for k in order if k in rows]
    summary = BatchSummary(done_rows, out_csv, out_jsonl, analysed=len(rows) - resumed - len(unlisted),
                           resumed=resumed, seconds=time.monotonic() - t0, interrupted=interrupted, planned=total)
    if interrupted:
        summary.failures_by_reason["not_analysed (interrupted)"] = total - len(done_rows)
    if report is not None and not interrupted:
        from .report import write_report

        write_report(done_rows, report, title=f"chladni batch: {root}")
        summary.report = report
    return summary


def _models_field(models) -> list | None:
    """The candidate models as a row's batch block records them (JSON: a list, or null)."""
    return None if models is None else list(models)


def _still_valid(prev: dict, photo: Path, rig, camera, overlay, sha_of, models=None) -> bool:
    b = prev.get("batch") or {}
    if prev.get("status") in RETRY_STATUSES or b.get("sha1") is None:
        return False
    if b.get("models") != _models_field(models):
        return False
    try:
        if os.stat(photo).st_size != b.get("size_bytes"):
            return False
    except OSError:
        return False
    if (b.get("rig_sha1"), b.get("camera_sha1")) != (sha_of(rig), sha_of(camera)):
        return False
    if overlay is not None and _wants_overlay(prev.get("status", "")) and not os.path.isfile(overlay):
        return False
    return sha_of(photo) == b["sha1"]


@contextlib.contextmanager
def _sigint_deferred():
    """Hold a Ctrl-C (KeyboardInterrupt) until the block has finished, then raise it."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        yield  # Ctrl-C is ignored or handled by the caller: nothing to hold
        return
    caught = []
    signal.signal(signal.SIGINT, lambda *a: caught.append(a))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if caught:
        raise KeyboardInterrupt


def _run_pool(tasks: list[_Task], n_workers: int, commit) -> None:
    """Run tasks over processes, a bounded number in flight; a worker death costs only its photo."""
    pending = list(reversed(tasks))
    while pending:
        broken = []
        ctx = _mp_context(preload=tasks[0].analyse_fn is None)
        with ProcessPoolExecutor(n_workers, mp_context=ctx, initializer=_init_worker,
                                 initargs=(os.getpid(),)) as ex:
            inflight = {}
            try:
                while pending or inflight:
                    while pending and len(inflight) < 2 * n_workers:
                        t = pending.pop()
                        inflight[ex.submit(analyse_one, t)] = t
                    done, _ = wait(inflight, return_when=FIRST_COMPLETED)
                    for fut in done:
                        t = inflight.pop(fut)
                        try:
                            row = fut.result()
                        except BrokenProcessPool:
                            broken.append(t)
                            continue
                        except Exception as exc:  # e.g. a result that cannot be sent back
                            row = _failure_row(t, STATUS_ERROR, f"internal error ({type(exc).__name__}: {exc})")
                        commit(row)
                    if broken:
                        broken += list(inflight.values())
                        inflight.clear()
                        break
            except BaseException:
                for fut in inflight:
                    fut.cancel()
                ex.shutdown(wait=True, cancel_futures=True)
                raise
        # Which photo killed the worker is unknown: run the suspects one at a time in one fresh
        # worker, so the next death names its photo exactly.
        _run_one_by_one(broken, commit)


def _run_one_by_one(tasks: list[_Task], commit) -> None:
    todo = list(reversed(tasks))
    while todo:
        with ProcessPoolExecutor(1, mp_context=_mp_context(preload=todo[-1].analyse_fn is None),
                                 initializer=_init_worker, initargs=(os.getpid(),)) as ex:
            while todo:
                t = todo.pop()
                try:
                    row = ex.submit(analyse_one, t).result()
                except BrokenProcessPool:
                    commit(_failure_row(t, STATUS_CRASHED, "the analysis process died on this file"))
                    break  # this pool is dead: the rest go to a fresh one
                except Exception as exc:
                    row = _failure_row(t, STATUS_ERROR, f"internal error ({type(exc).__name__}: {exc})")
                commit(row)


def _failure_row(t: _Task, status: str, fault: str) -> dict:
    res = Result.failure(status, f"{t.path}: {fault}", file=t.rel)
    return {**res.to_dict(), "batch": {"v": _FORMAT_VERSION, "size_bytes": None, "sha1": None, "rig": t.rig,
                                       "rig_sha1": t.rig_sha1, "camera": t.camera,
                                       "camera_sha1": t.camera_sha1, "overlay": None, "seconds": None,
                                       "models": _models_field(t.models)}}
