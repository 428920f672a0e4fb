"""`chladni batch FOLDER --out results.csv`: analyse every photo of a folder (parallel, resumable)."""
from __future__ import annotations

import argparse
import json
import os
import sys

from . import add_model_option, check_output
from ..errors import InputError

EPILOG = """\
examples:
  chladni batch photos/ --out results.csv
  chladni batch photos/ --out results.csv --workers 4 --overlays overlays/ --report report.html
  chladni batch a.jpg b.jpg --out ab.csv --rig my.rig.json

Photos are found recursively (JPEG, PNG, TIFF, WebP, BMP, RAW; any case). Without
--rig/--camera, NAME.rig.json / NAME.camera.json beside NAME.jpg apply, else
rig.json / camera.json in the photo's folder. Killed and run again with the
same --out, it keeps the rows already written and analyses only the rest.

exit codes: 0 every photo gave a mode; 1 some did not (their rows say why);
2 usage error or an invalid --rig/--camera; 130 interrupted (run it again)."""


def register(sub, common) -> None:
    p = sub.add_parser("batch", parents=[common], help="analyse a folder of photos into a CSV (and a report)",
                       description="Analyse every photo in a folder (recursively) over several processes, "
                                   "writing one CSV row and one JSONL object per photo.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("source", metavar="FOLDER", nargs="+", help="a folder of photos (or several photo files)")
    p.add_argument("--out", required=True, metavar="RESULTS.csv", help="the CSV to write")
    p.add_argument("--jsonl", metavar="PATH", help="the full results, one JSON object a line "
                                                   "(default: the CSV's name with .jsonl)")
    p.add_argument("--rig", metavar="RIG", help="rig file for every photo (overrides the ones beside photos)")
    p.add_argument("--camera", metavar="CAMERA", help="camera file for every photo")
    p.add_argument("--workers", type=_positive_int, metavar="N",
                   help=f"processes (default: the number of cores, {os.cpu_count()})")
    p.add_argument("--overlays", metavar="DIR", help="write <file>.overlay.png per photo into DIR")
    p.add_argument("--report", metavar="report.html", help="write a self-contained HTML report")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object on stdout")
    add_model_option(p)
    p.set_defaults(func=run)


def _positive_int(s: str) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, not {s!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1 (got {v})")
    return v


def run(args) -> int:
    from ..batch import run_batch
    from ..io import PHOTO_EXTENSIONS

    # A mistyped folder is a usage error (exit 2), not a batch of one unreadable "photo" (exit 1).
    missing = [s for s in args.source if not os.path.exists(s)]
    if len(missing) == len(args.source):
        raise InputError("no such folder or photo", missing[0])
    for s in missing:
        if os.path.splitext(s)[1].lower() not in PHOTO_EXTENSIONS:
            raise InputError("no such folder (nor a photo file)", s)
    if len(args.source) == 1 and os.path.isdir(args.source[0]):
        source = args.source[0]
    else:
        for s in args.source:
            if os.path.isdir(s):
                raise InputError("give one folder, or photo files only (not both)", s)
        # `chladni batch photos/* --out r.csv`: the shell also passes the rig, camera and other
        # files; like the folder search, take only photos by their extension, and say so.
        skipped = [s for s in args.source if os.path.isfile(s)
                   and os.path.splitext(s)[1].lower() not in PHOTO_EXTENSIONS]
        source = [s for s in args.source if s not in skipped]
        if not source:
            raise InputError("none of the files given is a photo (by its extension: .jpg, .png, .tif, .dng, ...)",
                             args.source[0])
        if skipped and not args.quiet:
            kinds = ", ".join(sorted({os.path.splitext(s)[1].lower() or "(none)" for s in skipped}))
            print(f"chladni batch: skipped {len(skipped)} file(s) that are not photos by their extension "
                  f"({kinds})", file=sys.stderr)
    for flag, path in (("--out", args.out), ("--jsonl", args.jsonl), ("--report", args.report)):
        check_output(path, flag)
    check_output(args.overlays, "--overlays", folder=True)
    summary = run_batch(source, args.out, rig=args.rig, camera=args.camera, jsonl=args.jsonl,
                        overlays=args.overlays, report=args.report, workers=args.workers,
                        progress=False if args.quiet else None, models=args.model)
    if args.json:
        print(json.dumps(summary.to_dict()))
    elif not args.quiet:
        print(summary.table())
        outs = [str(summary.out_csv), str(summary.out_jsonl)] + ([str(summary.report)] if summary.report else [])
        print("wrote " + ", ".join(outs))
    if summary.interrupted:
        print("chladni batch: interrupted; run the same command again to finish", file=sys.stderr)
        return 130
    return summary.exit_code
