"""`chladni calibrate`: camera intrinsics from photos of a ChArUco board."""
from __future__ import annotations

import argparse
import logging
import sys

log = logging.getLogger("chladni_vision")

DESCRIPTION = """\
Calibrate a camera from 10-20 photos of a ChArUco board (see `chladni board`) taken at one
zoom and focus, the board tilted 20-50 degrees in different directions and placed all over the
frame, its corners reaching the image corners. Detects the corners (OpenCV CharucoDetector),
drops views with fewer than --min-corners, fits once and drops views and corners whose error is
far above the rest, chooses the distortion model (k1k2, k1k2k3 or rational) by leave-one-view-out
error, and writes the camera file (docs/formats.md) with RMS, per-view errors, the standard
deviation of every intrinsic and the cross-validation RMS. Prints the report on stdout and
warnings (poor coverage, too few views, held-out error far above the fit) on stderr too.
Exit 2 when too few usable views or corners are found."""

EPILOG = """\
examples:
  chladni calibrate shots/*.jpg --board calibration/board.json --out camera.json
  chladni calibrate shots/*.jpg --board board.json --out camera.json --plots calib-plots --opencv-yaml camera.yaml"""


def register(sub, common) -> None:
    p = sub.add_parser("calibrate", parents=[common], help="calibrate a camera from ChArUco board photos",
                       description=DESCRIPTION, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("images", nargs="+", metavar="IMAGE", help="photos of the board (JPEG, PNG, TIFF, RAW)")
    p.add_argument("--board", required=True, metavar="BOARD", help="board file (board.json)")
    p.add_argument("--out", required=True, metavar="CAMERA", help="camera file to write (camera.json)")
    p.add_argument("--opencv-yaml", metavar="FILE", help="also write OpenCV FileStorage YAML")
    p.add_argument("--plots", metavar="DIR", help="write diagnostic figures (coverage, residuals, per view) here")
    p.add_argument("--model", choices=("auto", "k1k2", "k1k2k3", "rational"), default="auto",
                   help="distortion model (default auto: chosen by held-out error)")
    p.add_argument("--min-corners", type=int, default=8, help="views with fewer corners are dropped (default 8)")
    p.add_argument("--no-reject", action="store_true", help="keep every corner (no outlier rejection)")
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from ..errors import InputError
    from ..formats import load_board, save_camera, save_camera_opencv_yaml
    from ..calibration.camera import MODELS, calibrate
    from ..calibration.report import format_report, write_plots

    board = load_board(args.board)
    out = Path(args.out)
    inputs = {Path(p).resolve() for p in args.images} | {Path(args.board).resolve()}
    for o in filter(None, (args.out, args.opencv_yaml)):
        if Path(o).resolve() in inputs:
            raise InputError("output would overwrite an input", o)
    from . import check_output

    check_output(args.out, "--out")
    check_output(args.opencv_yaml, "--opencv-yaml")
    check_output(args.plots, "--plots", folder=True)
    if args.min_corners < 4:
        raise InputError(f"--min-corners must be at least 4, got {args.min_corners}", field="--min-corners")

    def progress(i, det):
        log.info("%s: %d corners, %d markers", det.name, len(det), det.n_markers)

    models = MODELS if args.model == "auto" else (args.model,)
    res = calibrate(args.images, board, models=models, min_corners=args.min_corners,
                    reject_outliers=not args.no_reject, progress=progress)
    sys.stdout.write(format_report(res))
    if not res:
        raise InputError(res.reason)
    for w in res.warnings:
        log.warning("warning: %s", w)
    save_camera(res.camera, out)
    if args.opencv_yaml:
        save_camera_opencv_yaml(res.camera, args.opencv_yaml)
    if args.plots:
        for p in write_plots(res, args.plots):
            log.info("wrote %s", p)
    log.info("wrote %s", out)
    return 0
