"""Calibration quality on rendered ChArUco views with a known camera (issue 3 targets).

    python benchmarks/calibration_quality.py [--views 15] [--size 3000 2000] [--seeds 0 1 2]

Renders the views (chladni_vision.synthetic.boards: 4x supersampled, radial
distortion, blur, noise), calibrates with chladni_vision.calibration.calibrate
and prints, per seed: the chosen model, RMS, held-out RMS, the errors of fx,
fy (%) and cx, cy (px) against the truth, and the model discrepancy over the
area the views cover (p95 px, ray by ray; "aligned" after fitting the small
frame rotation that a principal-point error trades with, as mrcal does), and
the aligned p95 over the whole frame (p95all: where the covered area ends,
an over-fitted k3 extrapolates badly).
Also the same numbers for plain OpenCV (default 5-term model, no outlier
rejection). Targets: |dfx|, |dfy| < 0.2 %, |dcx|, |dcy| < 2 px, p95 < 0.3 px.
"""
from __future__ import annotations

import argparse
import time

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--views", type=int, default=15)
    ap.add_argument("--size", type=int, nargs=2, default=(3000, 2000), metavar=("W", "H"))
    ap.add_argument("--seeds", type=int, nargs="+", default=(0, 1, 2))
    ap.add_argument("--blur-px", type=float, default=1.0)
    ap.add_argument("--noise-dn", type=float, default=3.0)
    ap.add_argument("--k3", type=float, default=0.0, help="true k3 (default 0: a k1 k2 lens)")
    args = ap.parse_args(argv)

    from chladni_vision.calibration import calibrate
    from chladni_vision.calibration.camera import fit_camera
    from chladni_vision.calibration.quality import covered_pixels, discrepancy_summary
    from chladni_vision.formats import Board
    from chladni_vision.synthetic.boards import default_camera, render_board_views

    board = Board()  # 9 x 6, 30 / 22 mm, DICT_5X5_100
    truth = default_camera(tuple(args.size), dist=(-0.12, 0.05, 0.0, 0.0, args.k3))
    print(f"truth: {args.size[0]} x {args.size[1]}, fx = fy = {truth.fx:.1f}, cx = {truth.cx:.2f}, "
          f"cy = {truth.cy:.2f}, dist = {truth.dist.tolist()}; {args.views} views, blur {args.blur_px} px, "
          f"noise {args.noise_dn} DN")
    hdr = (f"{'seed':>4} {'method':<8} {'model':<9} {'rms':>6} {'cv_rms':>6} {'dfx%':>7} {'dfy%':>7} "
           f"{'dcx':>6} {'dcy':>6} {'p95':>6} {'p95al':>6} {'p95all':>6} {'cover%':>6} {'t_s':>5}")
    print(hdr)
    worst = {"dfx": 0.0, "dfy": 0.0, "dcx": 0.0, "dcy": 0.0, "p95al": 0.0}
    for seed in args.seeds:
        t0 = time.perf_counter()
        views = render_board_views(board, truth, args.views, seed, blur_px=args.blur_px, noise_dn=args.noise_dn)
        t_render = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = calibrate(views.images, board, seed=seed)
        t_cal = time.perf_counter() - t0
        if not res:
            print(f"{seed:>4} calibration failed: {res.reason}")
            continue
        dets = [d for d in res.detections if len(d) >= 8]
        pix = covered_pixels([d.image_points for d in dets], truth.image_size, step_px=8)
        cover = 100.0 * len(pix) * 64 / (truth.image_size[0] * truth.image_size[1])
        gx, gy = np.meshgrid(np.arange(0, args.size[0], 16.0), np.arange(0, args.size[1], 16.0))
        frame = np.column_stack([gx.ravel(), gy.ravel()])   # the whole frame: extrapolation shows here
        plain = fit_camera(dets, truth.image_size, "k1k2k3")
        rows = [("ours", res.model, res.rms_px, res.cv_rms_px, res.camera),
                ("opencv", "k1k2k3", plain.rms_px, float("nan"), plain.camera(truth.image_size))]
        for method, model, rms, cv, cam in rows:
            s = discrepancy_summary(truth, cam, pix)
            s_all = discrepancy_summary(truth, cam, frame)
            dfx, dfy = 100 * (cam.fx / truth.fx - 1), 100 * (cam.fy / truth.fy - 1)
            dcx, dcy = cam.cx - truth.cx, cam.cy - truth.cy
            print(f"{seed:>4} {method:<8} {model:<9} {rms:6.3f} {cv:6.3f} {dfx:7.3f} {dfy:7.3f} {dcx:6.2f} "
                  f"{dcy:6.2f} {s['p95_px']:6.3f} {s['aligned_p95_px']:6.3f} {s_all['aligned_p95_px']:6.3f} {cover:6.1f} "
                  f"{t_cal if method == 'ours' else 0:5.1f}")
            if method == "ours":
                for k, val in (("dfx", dfx), ("dfy", dfy), ("dcx", dcx), ("dcy", dcy),
                               ("p95al", s["aligned_p95_px"])):
                    worst[k] = max(worst[k], abs(val))
        print(f"     render {t_render:.1f} s; views used {res.views_used}/{len(res.views)}, corners used "
              f"{res.corners_used}, rejected {res.corners_rejected}; warnings: {res.warnings or 'none'}")
    ok = (worst["dfx"] < 0.2 and worst["dfy"] < 0.2 and worst["dcx"] < 2 and worst["dcy"] < 2
          and worst["p95al"] < 0.3)
    print(f"worst over seeds: |dfx| {worst['dfx']:.3f} %, |dfy| {worst['dfy']:.3f} %, |dcx| {worst['dcx']:.2f} px, "
          f"|dcy| {worst['dcy']:.2f} px, p95 (aligned) {worst['p95al']:.3f} px -> "
          f"{'targets met' if ok else 'TARGETS MISSED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
