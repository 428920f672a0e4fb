"""`chladni synth`: render synthetic photos of sand on plates, with rig, camera and truth files."""
from __future__ import annotations

import argparse
import logging
import sys

from ..errors import InputError

NAME = "synth"
log = logging.getLogger("chladni_vision")

MODELS = ("clamped-membrane", "free-membrane", "clamped-plate", "simply-supported-plate", "free-plate",
          "centre-held-plate", "rectangular-membrane")

EPILOG = """examples:
  chladni synth --model clamped-membrane --m 2 --n 3 --seed 1 --out DIR
  chladni synth --model free-plate --m 4 --n 1 --tilt-deg 40 --format dng --out DIR
  chladni synth --model clamped-plate --m 3 --n 2 --vary --seed 7 --out DIR
  chladni synth --recipe synthetic/quick.toml --out DIR
  chladni synth --board board.json --views 12 --size 3000x2000 --out shots   # to try `chladni calibrate`

Each photo comes with STEM.rig.json, STEM.camera.json and STEM.truth.json (every scene
parameter, the mode, nodal counts and radii, diameter angles, the plate centre and radius in
pixels, tag corners). A recipe also writes index.csv. With --board: VIEW00.png ... of the
board tilted 10-50 degrees all over the frame, and true.camera.json, the camera they were
rendered through (compare it with what `chladni calibrate` finds). Same seed, same bytes.
"""


def _size(text: str):
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not WIDTHxHEIGHT, e.g. 4000x3000") from None
    if not (64 <= w <= 12000 and 64 <= h <= 12000):
        raise argparse.ArgumentTypeError(f"{text!r}: width and height must be 64..12000 px")
    return w, h


def register(sub, common):
    p = sub.add_parser(NAME, parents=[common], help="render synthetic photos with ground truth",
                       description="Render synthetic photos of sand on plates, with rig, camera and truth "
                                   "files; or views of a calibration board.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--recipe", metavar="TOML", help="render a dataset from a recipe (synthetic/*.toml)")
    p.add_argument("--limit", type=int, metavar="N", help="recipe: only the first N cases")
    p.add_argument("--workers", type=int, default=1, metavar="N", help="recipe: parallel renders (default 1)")
    b = p.add_argument_group("calibration views")
    b.add_argument("--board", metavar="BOARD", help="render views of this board file (see `chladni board`)")
    b.add_argument("--views", type=int, default=12, metavar="N", help="number of board views (default 12)")
    g = p.add_argument_group("one photo")
    g.add_argument("--model", choices=MODELS, default="clamped-membrane")
    g.add_argument("--m", type=int, default=2, help="nodal diameters (rectangular: p)")
    g.add_argument("--n", type=int, default=3, help="the model's n (rectangular: q)")
    g.add_argument("--phi-deg", type=float, default=0.0, help="antinodal direction of the mode (plate frame)")
    g.add_argument("--hub-ratio", type=float, default=None, help="centre-held plate: clamped hub b/a")
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--stem", default=None, help="output file stem (default: MODEL_mM_nN_sSEED)")
    g.add_argument("--format", choices=("jpg", "png", "tiff", "dng"), default="jpg")
    g.add_argument("--size", type=_size, default=(4000, 3000), metavar="WxH", help="image size (4000x3000)")
    g.add_argument("--tilt-deg", type=float, default=None)
    g.add_argument("--roll-deg", type=float, default=None)
    g.add_argument("--particles", choices=("nodes", "antinodes"), default=None)
    g.add_argument("--grains", type=int, default=None, metavar="N", help="number of sand grains")
    g.add_argument("--no-markers", action="store_true", help="no tags: the rim is the only reference")
    g.add_argument("--vary", action="store_true",
                   help="draw look, pose, sand and degradations at random from the seed")
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    if args.board:
        return _board_views(args)
    if args.recipe:
        from ..synthetic.dataset import render_dataset
        from . import check_output

        check_output(args.out, "--out", folder=True)

        n = [0]

        def progress(row):
            n[0] += 1
            log.info("%s: %s (%d,%d)", row["file"], row["model"], row["m"], row["n"])

        idx = render_dataset(args.recipe, args.out, limit=args.limit, workers=max(1, args.workers),
                             progress=progress)
        print(idx)
        log.info("%d photos in %s", n[0], Path(args.out))
        return 0
    from ..synthetic import render, scene as sc
    from ..synthetic import write

    try:
        import numpy as np

        if args.vary:
            ranges = {"models": (args.model,), "m": (args.m, args.m), "n": (args.n, args.n),
                      "image_size": args.size}
            if args.tilt_deg is not None:
                ranges["tilt_deg"] = args.tilt_deg
            if args.roll_deg is not None:
                ranges["roll_deg"] = args.roll_deg
            if args.no_markers:
                ranges["no_markers_p"] = 1.0
            if args.particles is not None:
                ranges["particles_antinodes_p"] = 1.0 if args.particles == "antinodes" else 0.0
            scene = sc.random_scene(np.random.default_rng(args.seed), **ranges)
            scene = scene.replace(phi_deg=args.phi_deg) if args.phi_deg else scene
            if args.grains is not None:
                scene = scene.replace(sand__n_grains=args.grains)
        else:
            pose = sc.Pose(tilt_deg=args.tilt_deg or 0.0, roll_deg=args.roll_deg or 0.0,
                           tilt_azimuth_deg=30.0 if args.tilt_deg else 0.0)
            sand = sc.Sand(particles=args.particles or "nodes",
                           n_grains=args.grains if args.grains is not None else
                           (100000 if args.particles == "antinodes" else 40000),
                           grain_mm=0.15 if args.particles == "antinodes" else 0.4)
            rig = None if args.no_markers else "default"
            scene = sc.Scene(model=args.model, m=args.m, n=args.n, phi_deg=args.phi_deg,
                             hub_ratio=args.hub_ratio, camera=sc.default_camera(args.size), pose=pose,
                             sand=sand, rig=rig)
        # Fail early (one line) on a mode the model does not have.
        if args.model != "rectangular-membrane":
            from .. import physics

            physics.get_mode(args.model, args.m, args.n, nu=scene.nu, hub_ratio=scene.hub_ratio)
        elif args.m < 1 or args.n < 1:
            raise ValueError("m, n: the rectangular membrane's p and q start at 1")
    except ValueError as exc:
        raise InputError(str(exc)) from None
    from . import check_output

    check_output(args.out, "--out", folder=True)
    stem = args.stem or f"{args.model}_m{args.m}_n{args.n}_s{args.seed}"
    r = render(scene, args.seed)
    paths = write(r, args.out, stem, args.format)
    for k in ("photo", "rig", "camera", "truth"):
        print(paths[k])
    log.info("rendered in %.2f s", r.timings_s["total"])
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run(argparse.Namespace()))


def _board_views(args) -> int:
    """Views of a ChArUco board through a known camera: a camera-free way to try `chladni calibrate`."""
    from pathlib import Path

    from . import check_output
    from ..formats import load_board, save_camera

    if not 3 <= args.views <= 100:
        raise InputError(f"--views must lie in 3..100, got {args.views}", field="--views")
    board = load_board(args.board)
    out = Path(args.out)
    check_output(out, "--out", folder=True)
    import cv2

    from .._atomic import atomic_path
    from ..synthetic import default_camera
    from ..synthetic.boards import render_board_views

    views = render_board_views(board, default_camera(args.size), n_views=args.views, seed=args.seed)
    out.mkdir(parents=True, exist_ok=True)
    for i, im in enumerate(views.images):
        path = out / f"view{i:02d}.png"
        with atomic_path(path) as tmp:
            if not cv2.imwrite(str(tmp), im):
                raise OSError(f"cannot write {path}")
        print(path)
    save_camera(views.camera, out / "true.camera.json")
    print(out / "true.camera.json")
    return 0
