"""Speed and memory of chladni-vision against the floor any photo tool pays (issue 6).

    python benchmarks/speed.py                 # 6, 12 and 24 MP; writes benchmarks/results/speed.md + .json
    python benchmarks/speed.py --json          # the same numbers as one JSON object on stdout
    python benchmarks/speed.py --cache /tmp/speed-renders --repeats 7

Renders once (into --cache, or a temporary folder) a JPEG q90 photo of a rig with tags at each
size, a folder of photos for the batch, and 15 ChArUco views for calibration. Then, per size:

- per stage, in this process (the median of --repeats runs after one warm-up): decode
  (io.read_photo, grey), tag detection (rectify.detect_tags), homography
  (rectify.rectify_markers on those tags), top view (rectify.top_view), segmentation
  (segment.segment), fitting (geometry.measure), identification (identify.identify), and
  end to end (chladni_vision.analyse with rig and camera, and with neither: rim only). Each is
  also a ratio to cv2.imread(path, cv2.IMREAD_GRAYSCALE) of the same file timed in the same
  repeat: the floor any photo tool pays.
- whole process: `chladni analyse PHOTO --rig --camera --json` in a fresh process (the console
  script's main()), its wall time and peak resident memory (the process's own VmHWM); the same
  for a process that only imports OpenCV and decodes the photo (the floor).
- `chladni --help`, `chladni batch` with 1 and 2 workers and `chladni calibrate` on 15 views:
  the same. The batch folder holds --batch-photos photos (--batch-distinct renders, each linked
  several times under its own name, with its rig and camera files); its photos/s include the
  start-up of the process and of its pool, and "steady" is the rate of the second half alone,
  from a run on half the folder: N/2 / (T(N) - T(N/2)).

Targets (issue 4 / 6): 12 MP analyse <= 4 x imread-grey; 24 MP peak memory < 1 GB; 2-worker
batch >= 1.8 x 1 worker. The machine is recorded with the numbers.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402

SIZES = {6: (3000, 2000), 12: (4000, 3000), 24: (6000, 4000)}
TINY_SIZES = {0.3: (640, 480)}
STAGES = ("imread_grey", "decode", "tag_detection", "homography", "top_view", "segmentation", "fitting",
          "identification", "stages_sum", "analyse", "analyse_rim_only")
STAGE_LABELS = {"imread_grey": "cv2.imread grey (floor)", "decode": "decode (io.read_photo)",
                "tag_detection": "tag detection", "homography": "rectification: homography",
                "top_view": "rectification: top view warp", "segmentation": "segmentation",
                "fitting": "fitting (geometry)", "identification": "identification",
                "stages_sum": "sum of the stages", "analyse": "analyse() end to end",
                "analyse_rim_only": "analyse() rim only, no files"}
JPEG_Q = 90


# ------------------------------------------------------------------------------ rendering

def _scene(size, i: int = 0):
    from chladni_vision.synthetic.scene import Degradations, Pose, Scene, default_camera

    modes = [(3, 3), (2, 2), (0, 3), (4, 2), (1, 3), (5, 2)]
    m, n = modes[i % len(modes)]
    return Scene(model="clamped-membrane", m=m, n=n, phi_deg=17.0 + 23.0 * i,
                 camera=default_camera(tuple(size), dist=(-0.05, 0.02, 0.0, 0.0, 0.0)),
                 pose=Pose(tilt_deg=15.0 + 5.0 * (i % 3), tilt_azimuth_deg=30.0 * i, roll_deg=8.0),
                 degrade=Degradations(jpeg_quality=JPEG_Q, noise=2.0))


def _render_photo(job) -> str:
    from chladni_vision.synthetic import render, write

    folder, stem, size, i = job
    if not (Path(folder) / f"{stem}.jpg").exists():
        write(render(_scene(size, i), seed=100 + i), folder, stem, "jpg")
    return stem


def _render_views(job) -> list[str]:
    import cv2

    from chladni_vision.formats import Board
    from chladni_vision.synthetic.boards import default_camera, render_board_views

    folder, size, n, seed, first = job
    names = [f"view{first + k:02d}.jpg" for k in range(n)]
    if all((Path(folder) / nm).exists() for nm in names):
        return names
    views = render_board_views(Board(), default_camera(tuple(size)), n, seed)
    for nm, img in zip(names, views.images):
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 95])
        C.write_bytes(Path(folder) / nm, buf.tobytes())
    return names


def render_all(cache: Path, sizes: dict, n_batch: int, batch_size, n_views: int, calib_size, workers: int):
    """Every input, rendered in parallel; existing files in the cache are kept."""
    from chladni_vision.formats import Board, save_board

    photos, batch, calib = cache / "photos", cache / "batch", cache / "calib"
    for d in (photos, batch, calib):
        d.mkdir(parents=True, exist_ok=True)
    jobs_p = [(str(photos), f"speed_{_mp_label(mp)}mp", size, 0) for mp, size in sizes.items()]
    jobs_p += [(str(batch), f"batch{i:03d}", batch_size, i) for i in range(n_batch)]
    half = (n_views + 1) // 2
    jobs_v = [(str(calib), calib_size, half, 11, 0), (str(calib), calib_size, n_views - half, 12, half)]
    t0 = time.perf_counter()
    if workers > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        # Big photos first so the pool stays busy to the end.
        with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as ex:
            fut_v = [ex.submit(_render_views, j) for j in jobs_v if j[2] > 0]
            list(ex.map(_render_photo, jobs_p))
            views = [nm for f in fut_v for nm in f.result()]
    else:
        for j in jobs_p:
            _render_photo(j)
        views = [nm for j in jobs_v if j[2] > 0 for nm in _render_views(j)]
    save_board(Board(), calib / "board.json")
    C.eprint(f"inputs ready in {cache} ({time.perf_counter() - t0:.0f} s)")
    return photos, batch, calib, sorted(views)


def _mp_label(mp) -> str:
    return f"{mp:g}".replace(".", "p")


# ------------------------------------------------------------------------------ in-process stages

def _clock(fn, *a, **kw):
    t = time.perf_counter()
    out = fn(*a, **kw)
    return (time.perf_counter() - t) * 1e3, out


def time_stages(photo: Path, repeats: int) -> dict:
    """Median ms per stage and per end-to-end call, each run after an imread of the same file."""
    import cv2

    from chladni_vision.geometry import measure
    from chladni_vision.identify import Measurement, identify
    from chladni_vision.io import read_photo
    from chladni_vision.pipeline import TOP_RADIUS_PX, analyse, load_inputs
    from chladni_vision.rectify import detect_tags, rectify_markers, top_view
    from chladni_vision.segment import segment

    rig_p, cam_p = photo.with_suffix(".rig.json"), photo.with_suffix(".camera.json")
    _, rig, cam = load_inputs(str(photo), str(rig_p), str(cam_p))
    samples = {k: [] for k in STAGES}
    status = None
    for r in range(repeats + 1):  # run 0 warms up imports, caches and the page cache
        t = {}
        t["imread_grey"], img = _clock(cv2.imread, str(photo), cv2.IMREAD_GRAYSCALE)
        del img
        t["decode"], ph = _clock(read_photo, photo)
        grey = ph.grey()
        t["tag_detection"], det = _clock(detect_tags, grey, rig.markers.dictionary)
        t["homography"], rect = _clock(rectify_markers, grey, rig, cam, detections=det)
        t["top_view"], top = _clock(top_view, grey, rect, radius_px=TOP_RADIUS_PX)
        t["segmentation"], sand = _clock(segment, top.image, top.center_px, top.radius_px)
        t["fitting"], geom = _clock(measure, sand, top.center_px, top.radius_px)
        t0 = time.perf_counter()
        ident = identify(Measurement.from_geometry(geom))
        t["identification"] = (time.perf_counter() - t0) * 1e3
        t["stages_sum"] = sum(t[k] for k in STAGES[1:8])
        del ph, grey, top, sand
        t["analyse"], res = _clock(analyse, str(photo), rig=str(rig_p), camera=str(cam_p))
        t["analyse_rim_only"], res_rim = _clock(analyse, str(photo))
        status = {"stages": f"{'ok' if ident else ident.status} ({ident.m},{ident.n})",
                  "analyse": f"{res.status} ({res.m},{res.n})",
                  "rim_only": f"{res_rim.status} ({res_rim.m},{res_rim.n})"}
        if r > 0:
            for k, v in t.items():
                samples[k].append(v)
    med = {k: statistics.median(v) for k, v in samples.items()}
    floor = med["imread_grey"]
    # Ratio per repeat (same file, same run), then the median: robust to a busy neighbour.
    ratio = {k: statistics.median(a / b for a, b in zip(samples[k], samples["imread_grey"])) for k in STAGES}
    return {"median_ms": med, "ratio_to_imread": ratio, "samples_ms": samples, "imread_ms": floor,
            "answers": status}


# ------------------------------------------------------------------------------ whole processes

# A forked child's ru_maxrss starts from its parent's resident size at fork (Linux keeps the
# pre-exec high-water mark), so a child of this big process would report >= its size. The
# measured code therefore reads its own VmHWM (reset by exec) and writes it to a file.
_PEAK_CODE = """
import json, sys
out, argv = sys.argv[1], sys.argv[2:]
rc = 0
try:
    if argv[0] == "--imread":
        import cv2
        cv2.imread(argv[1], cv2.IMREAD_GRAYSCALE)
    else:
        from chladni_vision.cli import main
        rc = main(argv)
except SystemExit as exc:
    rc = exc.code if isinstance(exc.code, int) else 1
kb = [int(l.split()[1]) for l in open("/proc/self/status") if l.startswith("VmHWM:")]
with open(out, "w") as fh:
    json.dump({"exit": rc, "peak_kb": kb[0] if kb else None}, fh)
"""


def run_process(cmd) -> dict:
    """Wall time (s), CPU time (s, user + system; it misses grandchildren that the child did not
    reap itself, such as a batch's pool workers) and exit code of one child; stderr's last line."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        t = time.perf_counter()
        p = subprocess.Popen(cmd, stdout=out, stderr=err, stdin=subprocess.DEVNULL)
        _, status, ru = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t
        p.returncode = rc = os.waitstatus_to_exitcode(status)
        err.seek(0)
        tail = err.read().decode("utf-8", "replace").strip().splitlines()[-1:] or [""]
    return {"seconds": wall, "cpu_s": ru.ru_utime + ru.ru_stime, "exit": rc, "stderr": tail[0][:200]}


def run_chladni(args) -> dict:
    """``chladni ARGS`` (or ``--imread PATH``: a process that only decodes the photo to grey, the
    floor) in a fresh process, as the console script runs it: wall and CPU time, exit code and
    peak resident memory (MB, the process's own VmHWM)."""
    with tempfile.TemporaryDirectory() as d:
        rep = Path(d) / "peak.json"
        r = run_process([sys.executable, "-c", _PEAK_CODE, str(rep), *args])
        try:
            got = json.loads(rep.read_text())
        except (OSError, ValueError):  # the process died before it could say
            got = {}
    kb = got.get("peak_kb")
    r["peak_mb"] = None if kb is None else kb / 1024.0
    r["exit"] = got.get("exit", r["exit"])
    return r


def repeat_chladni(args, n: int) -> dict:
    runs = [run_chladni(args) for _ in range(max(1, n))]
    peaks = [r["peak_mb"] for r in runs if r["peak_mb"] is not None]
    bad = [r for r in runs if r["exit"] not in (0, 3)]  # one failure is reported, not averaged away
    last = bad[0] if bad else runs[-1]
    return {"seconds": statistics.median(r["seconds"] for r in runs),
            "cpu_s": statistics.median(r["cpu_s"] for r in runs), "peak_mb": max(peaks) if peaks else None,
            "exit": last["exit"], "runs": len(runs), "stderr": last["stderr"]}


def time_processes(photo: Path, repeats: int) -> dict:
    rig_p, cam_p = photo.with_suffix(".rig.json"), photo.with_suffix(".camera.json")
    ana = ["analyse", str(photo), "--rig", str(rig_p), "--camera", str(cam_p), "--json"]
    return {"imread_process": repeat_chladni(["--imread", str(photo)], repeats),
            "chladni_analyse": repeat_chladni(ana, repeats)}


def batch_folders(distinct: Path, tmp: Path, n: int) -> tuple[Path, Path]:
    """Folders of n and n // 2 photos: the distinct renders linked (or copied) round-robin,
    each copy with its own rig and camera files, so the batch does the same work per photo."""
    src = sorted(p for p in distinct.iterdir() if p.suffix == ".jpg")
    out = []
    for k, count in (("full", n), ("half", max(1, n // 2))):
        d = tmp / f"batch-{k}"
        d.mkdir(parents=True, exist_ok=True)
        for i in range(count):
            p = src[i % len(src)]
            for suffix in (".jpg", ".rig.json", ".camera.json"):
                a, b = p.with_suffix(suffix), d / f"photo{i:03d}{suffix}"
                try:
                    os.link(a, b)
                except OSError:
                    shutil.copyfile(a, b)
        out.append(d)
    return out[0], out[1]


def time_batch(folder: Path, workers: int, out_dir: Path) -> dict:
    out = out_dir / f"batch-w{workers}-{time.monotonic_ns()}.csv"  # fresh: nothing is resumed
    r = run_chladni(["batch", str(folder), "--out", str(out), "--workers", str(workers)])
    r["photos"] = sum(1 for p in folder.iterdir() if p.suffix == ".jpg")
    r["photos_per_s"] = r["photos"] / r["seconds"]
    return r


# ------------------------------------------------------------------------------ report

def _mb(v) -> str:
    return "-" if v is None else f"{v:.0f} MB"


def _ms(v):
    return f"{v:.0f}" if v >= 10 else f"{v:.1f}"


def report_md(res: dict) -> str:
    sizes = list(res["sizes"])
    load = f"load average {res['load_before'][0]:.1f} before, {res['load_after'][0]:.1f} after"
    lines = ["# Speed benchmark", "", f"Made by `{res['command']}` on {C.machine_line(res['machine'])}; {load} "
             f"(a busy machine slows every number, and most the 2-worker batch).", "",
             f"Per stage, in one process: median of {res['repeats']} runs (ms), and in brackets the median "
             "ratio to `cv2.imread(path, cv2.IMREAD_GRAYSCALE)` of the same file in the same run.", ""]
    head = ["stage"] + [f"{s} ({res['sizes'][s]['image_size'][0]} x {res['sizes'][s]['image_size'][1]})"
                        for s in sizes]
    body = []
    for k in STAGES:
        row = [STAGE_LABELS[k]]
        for s in sizes:
            st = res["sizes"][s]["stages"]
            row.append(f"{_ms(st['median_ms'][k])} ({st['ratio_to_imread'][k]:.2f} x)")
        body.append(row)
    lines += [C.md_table(head, body)]
    body = []
    for s in sizes:
        pr = res["sizes"][s].get("process")
        if not pr:
            continue
        a, f = pr["chladni_analyse"], pr["imread_process"]
        body.append([s, f"{a['seconds']:.2f}", _mb(a.get("peak_mb")), f"{f['seconds']:.2f}", _mb(f.get("peak_mb")),
                     a["exit"]])
    failed = [f"{s}: {res['sizes'][s]['process']['chladni_analyse']['stderr']}" for s in sizes
              if res["sizes"][s].get("process") and res["sizes"][s]["process"]["chladni_analyse"]["exit"] not in (0, 3)]
    if body:
        lines += ["Whole process, fresh each time (median wall time, peak resident memory of that process):", "",
                  C.md_table(["photo", "`chladni analyse` s", "peak", "imread-only process s", "peak",
                              "exit"], body)]
        lines += [f"**Failed**: {f}" for f in failed] + ([""] if failed else [])
    other = []
    if res.get("help"):
        other.append(["`chladni --help`", f"{res['help']['seconds']:.2f} s", _mb(res["help"].get("peak_mb")), ""])
    for key in ("batch_1", "batch_2"):
        b = res.get(key)
        if b:
            steady = b.get("steady_photos_per_s")
            other.append([f"`chladni batch --workers {key[-1]}` ({b['photos']} photos {res['batch_size'][0]} x "
                          f"{res['batch_size'][1]})", f"{b['seconds']:.1f} s", _mb(b.get("peak_mb")),
                          f"{b['photos_per_s']:.2f} photos/s"
                          + ("" if steady is None else f" (steady {steady:.2f} photos/s)")])
    cal = res.get("calibrate")
    if cal:
        other.append([f"`chladni calibrate` ({cal['views']} views {res['calib_size'][0]} x {res['calib_size'][1]})",
                      f"{cal['seconds']:.1f} s", _mb(cal.get("peak_mb")), f"exit {cal['exit']}"])
    if other:
        lines += ["Commands (whole process: median wall time; peak resident memory of the `chladni` process, "
                  "without a batch's workers):", "",
                  C.md_table(["command", "time", "peak", ""], other)]
    lines += ["Targets:", "", C.md_table(["target", "measured", "goal", "met"],
                                         [[t["target"], t["value"], t["goal"],
                                           "-" if t["pass"] is None else ("yes" if t["pass"] else "**no**")]
                                          for t in res["targets"]])]
    return "\n".join(lines)


def targets(res: dict) -> list[dict]:
    out = []
    s12 = res["sizes"].get("12 MP")
    v = s12["stages"]["ratio_to_imread"]["analyse"] if s12 else None
    out.append({"target": "12 MP analyse / imread grey", "value": "-" if v is None else f"{v:.2f} x",
                "goal": "<= 4 x", "pass": None if v is None else v <= 4.0, "raw": v})
    s24 = res["sizes"].get("24 MP")
    a24 = s24["process"]["chladni_analyse"] if s24 and s24.get("process") else None
    v = a24["peak_mb"] if a24 and a24["exit"] in (0, 3) else None  # a crashed run proves nothing
    shown = "-" if a24 is None else (f"{v:.0f} MB" if v is not None else f"failed (exit {a24['exit']})")
    out.append({"target": "24 MP `chladni analyse` peak memory", "value": shown,
                "goal": "< 1024 MB", "pass": None if v is None else v < 1024.0, "raw": v})
    b1, b2 = res.get("batch_1"), res.get("batch_2")
    v = b2["photos_per_s"] / b1["photos_per_s"] if b1 and b2 else None
    out.append({"target": "batch 2 workers / 1 worker", "value": "-" if v is None else f"{v:.2f} x",
                "goal": ">= 1.8 x", "pass": None if v is None else v >= 1.8, "raw": v})
    s1, s2 = (b1 or {}).get("steady_photos_per_s"), (b2 or {}).get("steady_photos_per_s")
    v = s2 / s1 if s1 and s2 else None
    out.append({"target": "batch 2 workers / 1 worker, steady (start-up excluded)",
                "value": "-" if v is None else f"{v:.2f} x", "goal": ">= 1.8 x",
                "pass": None if v is None else v >= 1.8, "raw": v})
    return out


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", choices=sorted(SIZES), default=sorted(SIZES), metavar="MP",
                    help="photo sizes in megapixels: 6 12 24 (default all)")
    ap.add_argument("--repeats", type=int, default=5, help="timed runs per stage (default 5, after a warm-up)")
    ap.add_argument("--process-repeats", type=int, default=3, help="fresh-process runs (default 3)")
    ap.add_argument("--batch-photos", type=int, default=48, help="photos in the batch folder (default 48)")
    ap.add_argument("--batch-distinct", type=int, default=8, help="distinct renders among them (default 8)")
    ap.add_argument("--batch-size", type=int, nargs=2, default=(3000, 2000), metavar=("W", "H"))
    ap.add_argument("--views", type=int, default=15, help="calibration views (default 15)")
    ap.add_argument("--calib-size", type=int, nargs=2, default=(3000, 2000), metavar=("W", "H"))
    ap.add_argument("--skip", nargs="+", default=(), choices=("stages", "process", "help", "batch", "calibrate"))
    ap.add_argument("--tiny", action="store_true", help="640 x 480 only, few runs: a smoke test of the benchmark")
    ap.add_argument("--cache", type=Path, help="keep the renders here and reuse them (default: a temp folder)")
    ap.add_argument("--out", type=Path, default=None,
                    help="write speed.md and speed.json here (default benchmarks/results; not with --tiny)")
    ap.add_argument("--json", action="store_true", help="print the results as one JSON object instead of tables")
    ap.add_argument("--workers", type=int, default=2, help="processes for rendering the inputs (default 2)")
    args = ap.parse_args(argv)
    if args.tiny:
        sizes = TINY_SIZES
        args.repeats, args.process_repeats = min(args.repeats, 2), 1
        args.batch_photos, args.batch_distinct, args.batch_size = min(args.batch_photos, 4), 2, (640, 480)
        args.views, args.calib_size = min(args.views, 8), (800, 600)
        args.workers = 1  # a pool's start-up would cost more than these renders
    else:
        sizes = {mp: SIZES[mp] for mp in args.sizes}
    out_dir = args.out if args.out is not None else (None if args.tiny else C.RESULTS)
    tmp = Path(tempfile.mkdtemp(prefix="chladni-speed-"))
    cache = args.cache or tmp / "renders"
    t_all = time.perf_counter()
    try:
        photos, batch, calib, views = render_all(cache, sizes, 0 if "batch" in args.skip else args.batch_distinct,
                                                 tuple(args.batch_size),
                                                 0 if "calibrate" in args.skip else args.views,
                                                 tuple(args.calib_size), args.workers)
        import cv2

        res = {"command": "python benchmarks/speed.py " + " ".join(argv), "machine": C.machine_info(),
               "repeats": args.repeats, "jpeg_quality": JPEG_Q, "sizes": {},
               "batch_size": list(args.batch_size), "calib_size": list(args.calib_size)}
        res["command"] = res["command"].strip()
        res["load_before"] = list(os.getloadavg())
        for mp, size in sizes.items():
            label = f"{mp:g} MP"
            photo = photos / f"speed_{_mp_label(mp)}mp.jpg"
            entry = {"image_size": list(size), "file_mb": photo.stat().st_size / 1e6}
            if "stages" not in args.skip:
                C.eprint(f"timing stages at {label} ...")
                entry["stages"] = time_stages(photo, args.repeats)
            if "process" not in args.skip:
                C.eprint(f"timing whole processes at {label} ...")
                entry["process"] = time_processes(photo, args.process_repeats)
            res["sizes"][label] = entry
        if "help" not in args.skip:
            res["help"] = repeat_chladni(["--help"], args.process_repeats)
        if "batch" not in args.skip:
            C.eprint("timing chladni batch ...")
            full, half = batch_folders(batch, tmp, args.batch_photos)
            for w in (1, 2):
                r = time_batch(full, w, tmp)
                r["steady_photos_per_s"] = None
                if not args.tiny:  # at a toy size the difference of two short runs is noise
                    rh = time_batch(half, w, tmp)
                    extra = r["photos"] - rh["photos"]
                    if extra > 0 and r["seconds"] > rh["seconds"]:
                        r["steady_photos_per_s"] = extra / (r["seconds"] - rh["seconds"])
                    r["half"] = rh
                res[f"batch_{w}"] = r
        if "calibrate" not in args.skip:
            C.eprint("timing chladni calibrate ...")
            cargs = ["calibrate", *[str(calib / v) for v in views], "--board", str(calib / "board.json"),
                     "--out", str(tmp / "camera.json")]
            cal = run_chladni(cargs)
            cal["views"] = len(views)
            res["calibrate"] = cal
        if "stages" in args.skip:
            for e in res["sizes"].values():
                e["stages"] = {"median_ms": {k: float("nan") for k in STAGES},
                               "ratio_to_imread": {k: float("nan") for k in STAGES}}
        res["load_after"] = list(os.getloadavg())
        res["targets"] = targets(res)
        res["elapsed_s"] = round(time.perf_counter() - t_all, 1)
        res["opencv_threads"] = cv2.getNumThreads()
        md = report_md(res)
        if out_dir is not None:
            C.write_text(Path(out_dir) / "speed.md", md + "\n")
            C.write_json(Path(out_dir) / "speed.json", res)
        if args.json:
            print(json.dumps(res, indent=1, default=C._json_default))
        else:
            print(md)
        C.eprint(f"done in {res['elapsed_s']:.0f} s" + (f"; wrote {out_dir}/speed.md, speed.json" if out_dir else ""))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
