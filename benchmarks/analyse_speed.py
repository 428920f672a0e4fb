"""Speed of analyse() on one large JPEG against cv2.imread(path, IMREAD_GRAYSCALE) of that file.

    /work/venv/bin/python benchmarks/analyse_speed.py [PHOTO.jpg --rig RIG --camera CAMERA]

Without a photo, a 4000 x 3000 (12 MP) render is made in a temporary folder. Both timings are
the best of ``--repeat`` runs in this process, after one warm-up analysis (the first call
imports OpenCV/SciPy and loads the mode table). The issue's budget: analyse <= 4 x imread.
Also prints the per-stage timings of the fastest run and the peak RSS.
"""
from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("photo", nargs="?")
    ap.add_argument("--rig")
    ap.add_argument("--camera")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--size", default="4000x3000")
    a = ap.parse_args(argv)
    import cv2

    from chladni_vision.pipeline import run_stages

    tmp = None
    photo, rig, camera = a.photo, a.rig, a.camera
    if photo is None:
        from chladni_vision.synthetic import Scene, default_camera, render, write

        w, h = (int(v) for v in a.size.split("x"))
        tmp = tempfile.TemporaryDirectory()
        rend = render(Scene(model="clamped-membrane", m=2, n=3, phi_deg=20.0, camera=default_camera((w, h))), seed=1)
        write(rend, tmp.name, "speed")
        photo = str(Path(tmp.name) / "speed.jpg")
        rig = str(Path(tmp.name) / "speed.rig.json")
        camera = str(Path(tmp.name) / "speed.camera.json")
    st = run_stages(photo, rig=rig, camera=camera)  # warm-up
    t_read, t_an, best = [], [], None
    for _ in range(a.repeat):
        t0 = time.perf_counter()
        cv2.imread(photo, cv2.IMREAD_GRAYSCALE)
        t_read.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        st = run_stages(photo, rig=rig, camera=camera)
        dt = time.perf_counter() - t0
        if not t_an or dt < min(t_an):
            best = st
        t_an.append(dt)
    r, an = min(t_read), min(t_an)
    print(f"photo {photo}: {best.photo.size[0]} x {best.photo.size[1]}, status {best.result.status}, "
          f"mode ({best.result.m},{best.result.n}) {best.result.model}")
    print(f"imread grey {r * 1e3:.1f} ms, analyse {an * 1e3:.1f} ms, ratio {an / r:.2f} (budget 4)")
    print("stages (ms):", best.timings_ms)
    print(f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
