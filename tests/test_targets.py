"""Printable targets: exact physical size, parameters that round-trip, clear errors when they do not fit."""
from __future__ import annotations

import json
import re

import cv2
import numpy as np
import pytest

from chladni_vision.calibration.targets import (SHEETS_MM, board_layout, default_board, rig_layout,
                                                write_board_sheet, write_rig_sheet)
from chladni_vision.cli import main
from chladni_vision.errors import InputError
from chladni_vision.formats import Board, aruco_dictionary, load_board, load_rig


def _px_to_sheet_mm(px, dpi):
    # Pixel centres: pixel i covers [i, i+1) in units of 25.4/dpi mm.
    return (np.asarray(px, dtype=float) + 0.5) * 25.4 / dpi


@pytest.mark.parametrize("sheet", ["A4", "Letter"])
def test_default_board_fits_a4_and_letter(sheet):
    lay = board_layout(default_board(), SHEETS_MM[sheet])
    assert lay.sheet_mm == SHEETS_MM[sheet]          # portrait, no turn needed
    assert lay.target_origin_mm[0] >= 8.0 and lay.target_origin_mm[1] >= 8.0


@pytest.mark.parametrize("legacy", [False, True])
def test_board_png_has_exact_scale(tmp_path, legacy):
    """Detected corners of the printed board sit where board.json says, to 0.1 mm, at 150 dpi."""
    board = Board(5, 7, 24.0, 18.0, "DICT_5X5_100", legacy)
    out = tmp_path / "b.png"
    dpi = 150
    info = write_board_sheet(board, out, sheet="A4", dpi=dpi)
    assert load_board(tmp_path / "b.json") == board
    img = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE)
    assert img.shape == (round(297 / 25.4 * dpi), round(210 / 25.4 * dpi))  # whole pixels, scale exact
    det = cv2.aruco.CharucoDetector(board.cv_board())
    cc, ci, _, _ = det.detectBoard(img)
    assert ci is not None and len(ci) == board.n_corners
    obj, ipts = board.cv_board().matchImagePoints(cc, ci)
    got_mm = _px_to_sheet_mm(ipts.reshape(-1, 2), dpi) - np.array(info["board_origin_on_sheet_mm"])
    err = np.abs(got_mm - obj.reshape(-1, 3)[:, :2])
    assert err.max() < 0.1  # mm; one 150-dpi pixel is 0.17 mm


def test_board_pdf_page_size_and_files(tmp_path):
    out = tmp_path / "board.pdf"
    assert main(["board", "--out", str(out)]) == 0
    data = out.read_bytes()
    box = re.search(rb"/MediaBox\s*\[\s*0\s+0\s+([\d.]+)\s+([\d.]+)\s*\]", data)
    assert box, "no MediaBox"
    w_mm, h_mm = (float(v) / 72 * 25.4 for v in box.groups())
    assert abs(w_mm - 210.0) < 0.1 and abs(h_mm - 297.0) < 0.1
    assert load_board(tmp_path / "board.json") == default_board()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["board.json", "board.pdf"]  # no temp files left


def test_board_too_large_is_exit_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "big.pdf"
    rc = main(["board", "--out", str(out), "--squares", "12", "16", "--square-mm", "30"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "does not fit" in err and len(err.strip().splitlines()) == 1
    assert not any(tmp_path.iterdir())


def test_board_custom_sheet_turns_landscape(tmp_path):
    info = write_board_sheet(Board(10, 7, 24.0, 18.0), tmp_path / "l.png", sheet_mm=(210, 297), dpi=72)
    assert info["sheet_mm"] == [297.0, 210.0]


def test_board_too_few_dictionary_ids(tmp_path):
    rc = main(["board", "--out", str(tmp_path / "x.pdf"), "--squares", "12", "12", "--square-mm", "10",
               "--dictionary", "DICT_4X4_50"])
    assert rc == 2


@pytest.mark.parametrize("radius_mm,n_tags", [(150.0, 8), (60.0, 4), (40.0, 8)])
def test_rig_layout_geometry(radius_mm, n_tags):
    rig = load_rig(rig_layout(radius_mm, n_tags=n_tags).to_dict())   # valid per formats.load_rig
    m = rig.markers
    assert m.dictionary == "DICT_APRILTAG_36h11" and len(m.tags) == n_tags
    cell = m.size_mm / 8  # 36h11: 6 x 6 bits + 1 border cell per side
    for tid in m.tags:
        c = m.tag_corners_mm(tid)
        # Nearest point of the tag square to the plate centre stays a quiet zone outside the rim.
        nearest = np.hypot(np.clip(0, c[:, 0].min(), c[:, 0].max()), np.clip(0, c[:, 1].min(), c[:, 1].max()))
        assert nearest >= radius_mm + cell
    xy = np.array(list(m.tags.values()))
    d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    assert d.min() >= m.size_mm + 2 * cell   # neighbours keep a quiet zone between them
    # Corner tags sit on the square frame's corners, ids 0..3 clockwise from top-left.
    assert m.tags[0][0] < 0 and m.tags[0][1] < 0 and m.tags[2][0] > 0 and m.tags[2][1] > 0


def test_rig_png_tags_where_rig_json_says(tmp_path):
    dpi = 100
    out = tmp_path / "rig.png"
    assert main(["rig", "--radius-mm", "80", "--out", str(out), "--dpi", str(dpi)]) == 0
    rig = load_rig(tmp_path / "rig.json")
    img = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE)
    det = cv2.aruco.ArucoDetector(aruco_dictionary(rig.markers.dictionary), cv2.aruco.DetectorParameters())
    corners, ids, _ = det.detectMarkers(img)
    assert ids is not None and sorted(ids.ravel().tolist()) == sorted(rig.markers.tags)
    # The sheet position of the plate centre: from the detections themselves, then every corner must agree.
    got = {int(i): _px_to_sheet_mm(c.reshape(4, 2), dpi) for i, c in zip(ids.ravel(), corners)}
    offset = np.mean([got[i] - rig.markers.tag_corners_mm(i) for i in got], axis=(0, 1))
    err = max(np.abs(got[i] - offset - rig.markers.tag_corners_mm(i)).max() for i in got)
    assert err < 0.3  # mm; one 100-dpi pixel is 0.25 mm
    sheet = np.array([img.shape[1], img.shape[0]]) * 25.4 / dpi
    assert np.all(np.abs(offset - sheet / 2) < 40)   # the frame is roughly centred on the sheet


def test_rig_sheet_errors(tmp_path, capsys):
    assert main(["rig", "--radius-mm", "150", "--out", str(tmp_path / "r.pdf"), "--sheet", "A4"]) == 2
    assert "does not fit" in capsys.readouterr().err
    assert main(["rig", "--radius-mm", "-5", "--out", str(tmp_path / "r.pdf")]) == 2
    with pytest.raises(InputError, match="first id"):
        rig_layout(100, first_id=585)  # 36h11 has 587 ids
    assert not any(tmp_path.iterdir())


def test_rig_default_sheet_is_smallest_that_fits(tmp_path):
    info = write_rig_sheet(rig_layout(150.0), tmp_path / "r.pdf")
    assert info["sheet_mm"] == [420.0, 594.0]          # A2
    info = write_rig_sheet(rig_layout(50.0), tmp_path / "s.pdf")
    assert info["sheet_mm"] == [210.0, 297.0]          # A4
    d = json.loads((tmp_path / "s.json").read_text())
    assert d["plate"]["radius_mm"] == 50.0 and len(d["markers"]["tags"]) == 8
