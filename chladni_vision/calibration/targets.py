"""Printable targets at exact physical size: a ChArUco calibration board and an AprilTag rig frame.

Sheets are drawn with matplotlib in millimetres (a figure of the sheet's
size, one full-figure axes with a y-down mm frame), so a PDF prints at 1:1
when printed at 100 % (no "fit to page"). Each sheet carries its parameters
as text and a 100 mm ruler to check the print. PNG output is the same
drawing rasterised at a chosen dpi (with the dpi stored in the file).

The rig frame follows docs/formats.md: tag centres in the plate frame (mm,
origin at the plate centre, x right, y down), tags upright (top edge towards
-y), ``size_mm`` the side of the black square that
cv2.aruco.generateImageMarker draws; the white paper around each tag is its
quiet zone.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import _atomic
from ..errors import InputError
from ..formats import Board, Markers, Plate, Rig, aruco_dictionary

__all__ = ["SHEETS_MM", "default_board", "sheet_size_mm", "board_layout", "write_board_sheet", "rig_layout",
           "rig_sheet_size_mm", "write_rig_sheet", "ruler_mm"]

#: Portrait sheet sizes (width, height) in mm.
SHEETS_MM = {"A4": (210.0, 297.0), "Letter": (215.9, 279.4), "A3": (297.0, 420.0), "Legal": (215.9, 355.6),
             "Tabloid": (279.4, 431.8), "A2": (420.0, 594.0), "A1": (594.0, 841.0), "A0": (841.0, 1189.0)}
MARGIN_MM = 8.0      # printers cannot print the outer ~5 mm
FOOTER_MM = 22.0     # text and the 100 mm ruler below the target
RULER_MM = 100.0


def default_board() -> Board:
    """7 x 10 squares of 24 mm, 18 mm DICT_5X5_100 markers: 54 corners, fits A4 and Letter with the ruler.

    Markers of 18 mm (7 cells of 2.6 mm) still decode when the board fills a
    quarter of the frame, and 54 corners over a 168 x 240 mm board constrain
    the distortion well.
    """
    return Board(7, 10, 24.0, 18.0, "DICT_5X5_100", False)


def sheet_size_mm(sheet: str | None = "A4", sheet_mm=None) -> tuple[float, float]:
    """(width, height) mm of a named sheet (case-insensitive) or of ``sheet_mm``."""
    if sheet_mm is not None:
        w, h = (float(v) for v in sheet_mm)
        if not (w > 0 and h > 0 and math.isfinite(w) and math.isfinite(h)):
            raise InputError(f"sheet size must be two positive numbers in mm, got {sheet_mm}", field="--sheet-mm")
        return w, h
    names = {k.lower(): k for k in SHEETS_MM}
    key = str(sheet).lower()
    if key not in names:
        raise InputError(f"unknown sheet {sheet!r} (one of {', '.join(SHEETS_MM)}, or --sheet-mm W H)",
                         field="--sheet")
    return SHEETS_MM[names[key]]


@dataclass(frozen=True)
class Layout:
    """Where a target sits on its sheet (mm, sheet frame: origin top-left, y down)."""

    sheet_mm: tuple[float, float]
    target_origin_mm: tuple[float, float]    # top-left of the target's extent
    target_size_mm: tuple[float, float]
    footer_top_mm: float


def _fit_on_sheet(target_w, target_h, sheet_mm, what: str) -> Layout:
    """Centre the target above a footer; turn the sheet to landscape if only that fits."""
    need_w, need_h = target_w + 2 * MARGIN_MM, target_h + 2 * MARGIN_MM + FOOTER_MM
    sw, sh = sheet_mm
    for w, h in ((sw, sh), (sh, sw)):
        if need_w <= w + 1e-9 and need_h <= h + 1e-9:
            x0 = (w - target_w) / 2
            y0 = max(MARGIN_MM, (h - FOOTER_MM - target_h) / 2)
            return Layout((w, h), (x0, y0), (target_w, target_h), y0 + target_h + 4.0)
    raise InputError(f"the {what} ({target_w:g} x {target_h:g} mm) does not fit on a {sw:g} x {sh:g} mm sheet "
                     f"with {MARGIN_MM:g} mm margins and the {FOOTER_MM:g} mm footer (needs {need_w:g} x "
                     f"{need_h:g} mm): choose a larger --sheet or --sheet-mm, or a smaller target", field="--sheet")


def board_layout(board: Board, sheet_mm) -> Layout:
    return _fit_on_sheet(board.squares_x * board.square_mm, board.squares_y * board.square_mm, sheet_mm,
                         f"{board.squares_x} x {board.squares_y} board of {board.square_mm:g} mm squares")


def _board_image(board: Board, px_per_mm: float = 12.0) -> np.ndarray:
    """Board image with a whole number of pixels per square (corners exactly on pixel edges)."""
    pps = max(20, int(round(board.square_mm * px_per_mm)))
    return board.cv_board().generateImage((board.squares_x * pps, board.squares_y * pps), marginSize=0,
                                          borderBits=1)


def ruler_mm(ax, x0: float, y0: float, length_mm: float = RULER_MM) -> None:
    """A ruler with 1 mm ticks (long every 10 mm) and its label, top-left at (x0, y0) mm."""
    from matplotlib.collections import LineCollection

    ticks = []
    for i in range(int(round(length_mm)) + 1):
        L = 5.0 if i % 10 == 0 else (3.5 if i % 5 == 0 else 2.0)
        ticks.append([(x0 + i, y0), (x0 + i, y0 + L)])
    ticks.append([(x0, y0), (x0 + length_mm, y0)])
    ax.add_collection(LineCollection(ticks, colors="black", linewidths=0.4))
    for i in range(0, int(length_mm) + 1, 10):
        ax.text(x0 + i, y0 + 6.0, f"{i}", ha="center", va="top", fontsize=5)
    ax.text(x0 + length_mm + 3, y0 + 2.5, f"{length_mm:g} mm: measure it to check the print scale",
            ha="left", va="center", fontsize=6)


def _new_sheet(sheet_mm, raster_dpi: int | None = None):
    """Figure and full-figure axes in sheet mm (y down).

    For a raster, the sheet is rounded to whole pixels first (matplotlib
    truncates the canvas), so that mm -> px is exactly dpi / 25.4 from the
    top-left pixel edge.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    w, h = sheet_mm
    if raster_dpi:
        w, h = (round(v / 25.4 * raster_dpi) * 25.4 / raster_dpi for v in (w, h))
    fig = Figure(figsize=(w / 25.4, h / 25.4))
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)          # y down, mm
    ax.set_axis_off()
    return fig, ax


def _footer(ax, x_mm: float, y_mm: float, caption: str, note: str) -> None:
    """The sheet's footer: what the target is, how to print it, and the 100 mm check ruler."""
    ax.text(x_mm, y_mm, caption, fontsize=6.5, va="top")
    ax.text(x_mm, y_mm + 4, note, fontsize=6, va="top")
    ruler_mm(ax, x_mm, y_mm + 9.5)


def _save(fig, out: Path, dpi: int | None) -> None:
    suffix = out.suffix.lower()
    if suffix not in (".pdf", ".png", ".svg"):
        raise InputError("output must end in .pdf, .png or .svg", out, "--out")
    with _atomic.atomic_path(out) as tmp:
        if suffix == ".png":
            fig.savefig(tmp, dpi=int(dpi or 300), facecolor="white")
        else:
            fig.savefig(tmp, format=suffix[1:], facecolor="white",
                        metadata={"Creator": "chladni-vision"} if suffix == ".pdf" else None)


def write_board_sheet(board: Board, out, sheet: str = "A4", sheet_mm=None, dpi: int | None = None,
                      json_path=None) -> dict:
    """Draw ``board`` at exact size on a sheet into ``out`` (.pdf/.svg vector page, .png at ``dpi``).

    Writes the board file (``json_path``, default ``out`` with suffix .json)
    beside it, atomically. Returns a dict with the layout and the paths.
    Raises InputError when the board does not fit the sheet.
    """
    from ..formats import save_board

    out = Path(out)
    lay = board_layout(board, sheet_size_mm(sheet, sheet_mm))
    fig, ax = _new_sheet(lay.sheet_mm, dpi if out.suffix.lower() == ".png" else None)
    x0, y0 = lay.target_origin_mm
    bw, bh = lay.target_size_mm
    img = _board_image(board, px_per_mm=max(12.0, (dpi or 0) / 25.4))
    ax.imshow(img, cmap="gray", vmin=0, vmax=255, extent=(x0, x0 + bw, y0 + bh, y0),
              interpolation="none" if out.suffix.lower() != ".png" else "nearest", resample=False)
    json_path = Path(json_path) if json_path else out.with_suffix(".json")
    _footer(ax, x0, lay.footer_top_mm,
            f"ChArUco board: {board.squares_x} x {board.squares_y} squares of {board.square_mm:g} mm, "
            f"markers {board.marker_mm:g} mm, {board.dictionary}, legacy pattern "
            f"{'yes' if board.legacy_pattern else 'no'}",
            f"Print at 100 % (no 'fit to page'); glue flat on a rigid board. Board file: {json_path.name}")
    _save(fig, out, dpi)
    save_board(board, json_path)
    return {"out": str(out), "board_file": str(json_path), "sheet_mm": list(lay.sheet_mm),
            "board_origin_on_sheet_mm": list(lay.target_origin_mm)}


# ----------------------------------------------------------------- rig frame


def rig_layout(radius_mm: float, *, n_tags: int = 8, tag_mm: float | None = None, gap_mm: float | None = None,
               dictionary: str = "DICT_APRILTAG_36h11", first_id: int = 0, height_mm: float = 0.0) -> Rig:
    """A square frame of tags around a circular plate of ``radius_mm``.

    ``n_tags`` 4 (corners) or 8 (corners and edge midpoints). ``tag_mm``
    (black square side) defaults to 20 % of the radius (at least 15 mm);
    ``gap_mm`` between the rim and the tags' inner edges defaults to 8 % of
    the radius (at least 10 mm), which also leaves the tags a white quiet
    zone. For a 150 mm radius: 30 mm tags centred 177 mm from the centre,
    printed on A2. Ids: corners TL, TR, BR, BL = first_id + 0..3, then the midpoints
    top, right, bottom, left = first_id + 4..7.
    """
    if not (radius_mm > 0 and math.isfinite(radius_mm)):
        raise InputError(f"radius must be a positive number of mm, got {radius_mm}", field="--radius-mm")
    if n_tags not in (4, 8):
        raise InputError(f"--tags must be 4 or 8, got {n_tags}", field="--tags")
    s = float(tag_mm) if tag_mm is not None else max(15.0, float(round(0.20 * radius_mm)))
    g = float(gap_mm) if gap_mm is not None else max(10.0, float(round(0.08 * radius_mm)))
    if s <= 0 or g < s / 8:
        raise InputError(f"tag size must be positive and the gap at least one tag cell ({s / 8:g} mm)",
                         field="--gap-mm")
    d = aruco_dictionary(dictionary)
    n_ids = int(d.bytesList.shape[0])
    if first_id < 0 or first_id + n_tags > n_ids:
        raise InputError(f"{dictionary} has ids 0..{n_ids - 1}; first id {first_id} + {n_tags} tags does not fit",
                         field="--first-id")
    c = float(radius_mm) + g + s / 2
    pos = [(-c, -c), (c, -c), (c, c), (-c, c), (0.0, -c), (c, 0.0), (0.0, c), (-c, 0.0)][:n_tags]
    tags = {first_id + i: p for i, p in enumerate(pos)}
    return Rig(Plate("circle", float(radius_mm), (0.0, 0.0)), Markers(dictionary, s, float(height_mm), tags))


def _rig_extent_mm(rig: Rig) -> tuple[float, float, float, float]:
    """(xmin, ymin, xmax, ymax) of tags (with a one-cell quiet zone) and plate, plate frame mm."""
    m = rig.markers
    q = m.size_mm / 8
    xy = np.array(list(m.tags.values()), dtype=float)
    half = m.size_mm / 2 + q
    r = rig.plate.half_extent_mm
    cx, cy = rig.plate.center_mm
    return (min(xy[:, 0].min() - half, cx - r), min(xy[:, 1].min() - half, cy - r),
            max(xy[:, 0].max() + half, cx + r), max(xy[:, 1].max() + half + 4.0, cy + r))


def rig_sheet_size_mm(rig: Rig, sheet: str | None = None, sheet_mm=None) -> tuple[float, float]:
    """The given sheet, or (``sheet`` None) the smallest A-series sheet that fits the frame."""
    if sheet is not None or sheet_mm is not None:
        return sheet_size_mm(sheet, sheet_mm)
    x0, y0, x1, y1 = _rig_extent_mm(rig)
    for name in ("A4", "A3", "A2", "A1", "A0"):
        try:
            _fit_on_sheet(x1 - x0, y1 - y0, SHEETS_MM[name], "rig")
            return SHEETS_MM[name]
        except InputError:
            continue
    return (x1 - x0 + 2 * MARGIN_MM, y1 - y0 + 2 * MARGIN_MM + FOOTER_MM)


def write_rig_sheet(rig: Rig, out, sheet: str | None = None, sheet_mm=None, dpi: int | None = None,
                    json_path=None) -> dict:
    """Draw the rig's tags at exact size (plate rim and centre as thin guides) into ``out``.

    Writes the rig file (``json_path``, default ``out`` with suffix .json).
    Returns a dict with the sheet size, where the plate centre sits on the
    sheet, and the paths. Raises InputError when the frame does not fit.
    """
    import cv2
    from matplotlib.patches import Circle

    from ..formats import save_rig

    if rig.markers is None or not rig.markers.tags:
        raise InputError("the rig has no tags to print", field="markers")
    out = Path(out)
    x0, y0, x1, y1 = _rig_extent_mm(rig)
    lay = _fit_on_sheet(x1 - x0, y1 - y0, rig_sheet_size_mm(rig, sheet, sheet_mm), "rig frame")
    fig, ax = _new_sheet(lay.sheet_mm, dpi if out.suffix.lower() == ".png" else None)
    ox, oy = lay.target_origin_mm[0] - x0, lay.target_origin_mm[1] - y0   # sheet mm of the plate origin
    m = rig.markers
    d = aruco_dictionary(m.dictionary)
    cells = int(d.markerSize) + 2
    px = cells * max(8, int(math.ceil(m.size_mm * max(8.0, (dpi or 0) / 25.4) / cells)))
    for tid, (tx, ty) in sorted(m.tags.items()):
        img = cv2.aruco.generateImageMarker(d, int(tid), px, borderBits=1)
        a, b = ox + tx - m.size_mm / 2, oy + ty - m.size_mm / 2
        ax.imshow(img, cmap="gray", vmin=0, vmax=255, extent=(a, a + m.size_mm, b + m.size_mm, b),
                  interpolation="none" if out.suffix.lower() != ".png" else "nearest", resample=False)
        ax.text(ox + tx, b + m.size_mm + m.size_mm / 8 + 0.5, f"id {tid}", ha="center", va="top", fontsize=6,
                color="0.35")
    pc = rig.plate.center_mm
    if rig.plate.shape == "circle":
        ax.add_patch(Circle((ox + pc[0], oy + pc[1]), rig.plate.radius_mm, fill=False, lw=0.3, ec="0.6",
                            ls=(0, (4, 3))))
    ax.plot([ox + pc[0] - 5, ox + pc[0] + 5], [oy + pc[1]] * 2, color="0.6", lw=0.3)
    ax.plot([ox + pc[0]] * 2, [oy + pc[1] - 5, oy + pc[1] + 5], color="0.6", lw=0.3)
    json_path = Path(json_path) if json_path else out.with_suffix(".json")
    _footer(ax, lay.target_origin_mm[0], lay.footer_top_mm,
            f"Rig frame: {len(m.tags)} tags {m.dictionary}, {m.size_mm:g} mm (black square), around a "
            f"plate of radius {rig.plate.half_extent_mm:g} mm (dashed); tag centres at "
            f"{max(abs(v) for p in m.tags.values() for v in p):g} mm from the centre",
            f"Print at 100 %; the tags must lie flat in the plate plane (or set height_mm). "
            f"Rig file: {json_path.name}")
    _save(fig, out, dpi)
    save_rig(rig, json_path)
    return {"out": str(out), "rig_file": str(json_path), "sheet_mm": list(lay.sheet_mm),
            "plate_centre_on_sheet_mm": [ox + pc[0], oy + pc[1]]}
