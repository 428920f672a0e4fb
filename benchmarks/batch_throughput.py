"""Batch throughput: `run_batch` with 1 worker against 2 (or --workers) on N renders.

    python benchmarks/batch_throughput.py            # 48 renders of 1600 x 1200
    python benchmarks/batch_throughput.py -n 40 --size 4000 3000 --workers 2

Renders a folder of photos once (chladni_vision.synthetic; kept in --cache to skip
rendering next time), then times whole batches, each into a fresh CSV so nothing is
resumed. Prints photos/s overall (start-up included) and steady (between the first and
the last result, without the one-off start-up) and the ratios; the target on 2 idle
cores is >= 1.8 x. Run it on an otherwise idle machine: it warns when the load average
says other processes shared the cores. The 1-worker run is the in-process default (OpenCV free to use
its own threads); ``--single-thread`` also times it with cv2.setNumThreads(1), the
per-process setting the worker pool uses.
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

MODES = [(0, 2), (1, 2), (2, 1), (2, 3), (3, 2), (1, 3), (4, 1), (0, 3)]


def render_folder(folder: Path, n: int, size) -> None:
    from chladni_vision.synthetic import Pose, Scene, default_camera, render, write

    folder.mkdir(parents=True, exist_ok=True)
    cam = default_camera(tuple(size))
    for i in range(n):
        stem = f"case{i:03d}"
        if (folder / f"{stem}.jpg").exists():
            continue
        m, nn = MODES[i % len(MODES)]
        sc = Scene(model="clamped-membrane", m=m, n=nn, phi_deg=17.0 * i, camera=cam,
                   pose=Pose(tilt_deg=5.0 + (i % 4) * 5.0))
        write(render(sc, seed=i), folder, stem)


def time_batch(folder: Path, workers: int, out_dir: Path):
    """(wall s, steady photos/s, summary): steady = rate between the first and the last result,
    i.e. without the one-off start-up (imports, fork server, caches) that does not grow with N."""
    from chladni_vision.batch import run_batch

    out = out_dir / f"w{workers}-{time.monotonic_ns()}.csv"
    stamps = []
    t = time.perf_counter()
    s = run_batch(folder, out, workers=workers,
                  progress=lambda done, total, row: row is not None and stamps.append(time.perf_counter()))
    wall = time.perf_counter() - t
    # Skip the first result of each worker (it carries that worker's warm-up).
    k = min(workers, len(stamps) - 2)
    steady = (len(stamps) - 1 - k) / (stamps[-1] - stamps[k]) if len(stamps) > k + 1 else float("nan")
    return wall, steady, s


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    # Enough photos that the one-off start-up (imports, the fork server, physics caches; ~1 s,
    # paid by both runs) does not hide the parallel part.
    ap.add_argument("-n", type=int, default=48, help="number of renders (default 48)")
    ap.add_argument("--size", type=int, nargs=2, default=(1600, 1200), metavar=("W", "H"))
    ap.add_argument("--workers", type=int, default=2, help="the parallel run's workers (default 2)")
    ap.add_argument("--cache", type=Path, default=None, help="folder for the renders (default: a temp folder)")
    ap.add_argument("--single-thread", action="store_true", help="also time 1 worker with one OpenCV thread")
    args = ap.parse_args(argv)

    tmp = Path(tempfile.mkdtemp(prefix="chladni-bench-"))
    folder = args.cache or tmp / "photos"
    try:
        t = time.perf_counter()
        render_folder(folder, args.n, args.size)
        print(f"{args.n} renders of {args.size[0]} x {args.size[1]} in {folder} "
              f"({time.perf_counter() - t:.1f} s to render)", file=sys.stderr)
        t1, r1, s1 = time_batch(folder, 1, tmp)
        tn, rn, sn = time_batch(folder, args.workers, tmp)
        print(f"cores: {os.cpu_count()}")
        print(f"1 worker : {t1:7.2f} s  {args.n / t1:6.2f} photos/s overall, {r1:6.2f} steady  ({s1.ok}/{s1.total} ok)")
        print(f"{args.workers} workers: {tn:7.2f} s  {args.n / tn:6.2f} photos/s overall, {rn:6.2f} steady  "
              f"({sn.ok}/{sn.total} ok)")
        print(f"speed-up {args.workers} vs 1 worker: {t1 / tn:.2f} x overall (start-up included), "
              f"{rn / r1:.2f} x steady")
        cpu1 = sum(r["batch"]["cpu_seconds"] for r in s1.rows) / args.n
        cpun = sum(r["batch"]["cpu_seconds"] for r in sn.rows) / args.n
        print(f"CPU per photo: {cpu1 * 1e3:.0f} ms (1 worker, OpenCV threads included), "
              f"{cpun * 1e3:.0f} ms ({args.workers} workers, one thread each)")
        try:
            load = os.getloadavg()[0]
            if load > (os.cpu_count() or 1) + 0.5:
                print(f"warning: load average {load:.1f} on {os.cpu_count()} cores: other processes share "
                      "the cores, the timings are not meaningful", file=sys.stderr)
        except OSError:
            pass
        if args.single_thread:
            import cv2

            threads = cv2.getNumThreads()
            cv2.setNumThreads(1)
            ts, rs, _ = time_batch(folder, 1, tmp)
            cv2.setNumThreads(threads)
            print(f"1 worker, 1 OpenCV thread: {ts:7.2f} s  {rs:6.2f} photos/s steady; "
                  f"speed-up {args.workers} workers vs this: {ts / tn:.2f} x overall, {rn / rs:.2f} x steady")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
