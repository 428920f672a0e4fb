"""`chladni rig`: a printable frame of AprilTags around a plate, with its rig.json."""
from __future__ import annotations

import argparse
import logging

log = logging.getLogger("chladni_vision")

DESCRIPTION = """\
Draw a square frame of fiducial tags (AprilTag 36h11 by default) around a circular plate of the
given radius, at exact size: 8 tags (the 4 corners and 4 edge midpoints) or 4 (corners), outside
the rim with a white quiet zone, the rim and the centre drawn as thin guides. Writes the PDF (or
SVG, or PNG at --dpi) and the rig file (rig.json, docs/formats.md; tag centres in the plate frame,
mm, origin at the plate centre, x right, y down) beside it. The sheet is the smallest of A4..A0
that fits unless --sheet / --sheet-mm is given. Print at 100 % and keep the tags flat in the
plane of the plate (or measure their height above it and pass --height-mm)."""

EPILOG = """\
examples:
  chladni rig --radius-mm 150 --out rig.pdf
  chladni rig --radius-mm 60 --tags 4 --out small-rig.pdf --sheet A4
  chladni rig --radius-mm 150 --tag-mm 40 --height-mm 3 --out rig.png --dpi 200"""


def register(sub, common) -> None:
    p = sub.add_parser("rig", parents=[common], help="print an AprilTag frame around a plate (PDF/PNG + rig.json)",
                       description=DESCRIPTION, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--radius-mm", type=float, required=True, help="plate radius in mm")
    p.add_argument("--out", required=True, metavar="FILE", help="output .pdf, .svg or .png")
    p.add_argument("--rig-json", metavar="FILE", help="rig file to write (default: beside --out, .json)")
    p.add_argument("--tags", type=int, default=8, choices=(4, 8), help="number of tags (default 8)")
    p.add_argument("--tag-mm", type=float, help="tag side (black square) in mm (default 20 %% of the radius, >= 15)")
    p.add_argument("--gap-mm", type=float, help="rim to tag gap in mm (default 8 %% of the radius, >= 10)")
    p.add_argument("--dictionary", default="DICT_APRILTAG_36h11", help="tag dictionary (default DICT_APRILTAG_36h11)")
    p.add_argument("--first-id", type=int, default=0, help="id of the first tag (default 0)")
    p.add_argument("--height-mm", type=float, default=0.0,
                   help="height of the tag plane above the plate surface (default 0)")
    p.add_argument("--sheet", default=None, metavar="NAME", help="A4, Letter, A3, A2, A1, A0... (default: smallest that fits)")
    p.add_argument("--sheet-mm", type=float, nargs=2, metavar=("W", "H"), help="custom sheet size in mm")
    p.add_argument("--dpi", type=int, default=300, help="PNG resolution (default 300)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..errors import InputError
    from ..formats import aruco_dictionary_names
    from ..calibration.targets import rig_layout, write_rig_sheet

    if args.dictionary not in aruco_dictionary_names():
        raise InputError(f"unknown dictionary {args.dictionary!r} (OpenCV names such as DICT_APRILTAG_36h11)",
                         field="--dictionary")
    if args.dpi < 72 or args.dpi > 2400:
        raise InputError(f"--dpi must lie in 72..2400, got {args.dpi}", field="--dpi")
    from . import check_output

    check_output(args.out, "--out")
    check_output(args.rig_json, "--rig-json")
    rig = rig_layout(args.radius_mm, n_tags=args.tags, tag_mm=args.tag_mm, gap_mm=args.gap_mm,
                     dictionary=args.dictionary, first_id=args.first_id, height_mm=args.height_mm)
    info = write_rig_sheet(rig, args.out, sheet=args.sheet, sheet_mm=args.sheet_mm, dpi=args.dpi,
                           json_path=args.rig_json)
    print(f"wrote {info['out']} ({info['sheet_mm'][0]:g} x {info['sheet_mm'][1]:g} mm sheet) and {info['rig_file']}")
    return 0
