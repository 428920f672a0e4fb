"""`chladni board`: a printable ChArUco calibration board at exact size, with its board.json."""
from __future__ import annotations

import argparse
import logging

log = logging.getLogger("chladni_vision")

DESCRIPTION = """\
Draw a ChArUco calibration board at exact physical size on a sheet (A4 by default) as a vector
PDF (or SVG), or as a PNG at --dpi, with the board parameters and a 100 mm ruler printed under it
to check the print scale. The board file (board.json, docs/formats.md) is written beside the
output (same name, .json) unless --board-json says where. Print at 100 % (no 'fit to page') and
glue the sheet flat on a rigid board. The default board (7 x 10 squares of 25 mm, 18 mm
DICT_5X5_100 markers, 54 corners) fits A4 and Letter."""

EPILOG = """\
examples:
  chladni board --out board.pdf
  chladni board --out board.png --dpi 300 --sheet Letter
  chladni board --out big.pdf --sheet A3 --squares 9 12 --square-mm 30 --marker-mm 22
  chladni board --out legacy.pdf --legacy     # the pre-OpenCV-4.6 layout of many bought boards"""


def register(sub, common) -> None:
    p = sub.add_parser("board", parents=[common], help="print a ChArUco calibration board (PDF/PNG + board.json)",
                       description=DESCRIPTION, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, metavar="FILE", help="output .pdf, .svg or .png")
    p.add_argument("--board-json", metavar="FILE", help="board file to write (default: beside --out, .json)")
    p.add_argument("--sheet", default="A4", metavar="NAME",
                   help="A4 (default), Letter, A3, Legal, Tabloid, A2, A1, A0; turned to landscape if needed")
    p.add_argument("--sheet-mm", type=float, nargs=2, metavar=("W", "H"), help="custom sheet size in mm")
    p.add_argument("--dpi", type=int, default=300, help="PNG resolution (default 300)")
    p.add_argument("--squares", type=int, nargs=2, metavar=("X", "Y"), help="squares across and down (default 7 10)")
    p.add_argument("--square-mm", type=float, help="square side in mm (default 24)")
    p.add_argument("--marker-mm", type=float, help="marker side in mm (default 18)")
    p.add_argument("--dictionary", help="ArUco dictionary (default DICT_5X5_100)")
    p.add_argument("--legacy", action="store_true", help="legacy ChArUco layout (boards made before OpenCV 4.6)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..errors import InputError
    from ..formats import load_board
    from ..calibration.targets import default_board, write_board_sheet

    b = default_board().to_dict()
    if args.squares:
        b["squares_x"], b["squares_y"] = args.squares
    if args.square_mm is not None:
        b["square_mm"] = args.square_mm
        if args.marker_mm is None:
            b["marker_mm"] = round(0.72 * args.square_mm, 2)
    if args.marker_mm is not None:
        b["marker_mm"] = args.marker_mm
    if args.dictionary:
        b["dictionary"] = args.dictionary
    b["legacy_pattern"] = bool(args.legacy)
    try:
        board = load_board(b)
    except InputError as exc:  # name the option, not a file
        raise InputError(f"invalid board: {exc.fault}", field=exc.field) from None
    from . import check_output

    check_output(args.out, "--out")
    check_output(args.board_json, "--board-json")
    n_markers = (board.squares_x * board.squares_y) // 2
    from ..formats import aruco_dictionary

    n_ids = int(aruco_dictionary(board.dictionary).bytesList.shape[0])
    if n_markers > n_ids:
        raise InputError(f"the board needs {n_markers} markers but {board.dictionary} has only {n_ids}",
                         field="--dictionary")
    if args.dpi < 72 or args.dpi > 2400:
        raise InputError(f"--dpi must lie in 72..2400, got {args.dpi}", field="--dpi")
    info = write_board_sheet(board, args.out, sheet=args.sheet, sheet_mm=args.sheet_mm, dpi=args.dpi,
                             json_path=args.board_json)
    log.info("board on a %g x %g mm sheet, board file %s", *info["sheet_mm"], info["board_file"])
    print(f"wrote {info['out']} ({info['sheet_mm'][0]:g} x {info['sheet_mm'][1]:g} mm sheet) and {info['board_file']}")
    return 0
