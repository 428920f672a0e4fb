"""ChArUco corner detection: one grey image -> matched image and board points.

Uses OpenCV 5's CharucoDetector (markers, then chessboard corners refined to
sub-pixel) and CharucoBoard.matchImagePoints. Board points are in mm in
OpenCV's board frame (origin at the board's top-left outer corner, x right,
y down, z = 0); image points follow the pixel-centre convention.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..formats import Board, load_board

__all__ = ["Detection", "detect_charuco", "to_grey8"]


@dataclass
class Detection:
    """The ChArUco corners found in one view (falsy when none were found)."""

    name: str
    image_size: tuple[int, int]                  # (width, height) px
    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, int))           # (N,) corner ids
    image_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # (N, 2) px
    object_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (N, 3) mm
    n_markers: int = 0                           # ArUco markers decoded

    def __len__(self) -> int:
        return int(len(self.ids))

    def __bool__(self) -> bool:
        return len(self) > 0


def to_grey8(image: np.ndarray) -> np.ndarray:
    """Grey uint8 for the ArUco detector (which needs 8 bits): BGR -> grey, 16 bit -> 8 bit."""
    import cv2

    a = np.asarray(image)
    if a.ndim == 3:
        a = cv2.cvtColor(a, cv2.COLOR_BGRA2GRAY if a.shape[2] == 4 else cv2.COLOR_BGR2GRAY)
    if a.ndim != 2 or a.size == 0:
        raise InputError(f"image must be (H, W) or (H, W, 3), got shape {np.shape(image)}", field="image")
    if a.dtype == np.uint8:
        return a
    if a.dtype == np.uint16:
        # Stretch to the data's own range: linear RAW rarely fills 16 bits.
        hi = max(float(np.percentile(a[::4, ::4], 99.9)), 1.0)
        return np.clip(a.astype(np.float32) * (255.0 / hi), 0, 255).astype(np.uint8)
    if a.dtype.kind == "f":
        return np.clip(a * 255.0 + 0.5, 0, 255).astype(np.uint8)
    raise InputError(f"unsupported image dtype {a.dtype}", field="image")


def _detector(cv_board):
    import cv2

    cp = cv2.aruco.CharucoParameters()
    cp.tryRefineMarkers = True  # recover markers the first pass missed, from the board layout
    dp = cv2.aruco.DetectorParameters()
    return cv2.aruco.CharucoDetector(cv_board, cp, dp)


def detect_charuco(image, board, name: str = "", _cv=None) -> Detection:
    """Detect the ChArUco corners of ``board`` (Board, dict or board.json path) in one image.

    Returns a Detection with (N,) corner ids, (N, 2) image points (px) and
    (N, 3) board points (mm); an empty (falsy) Detection when the board is
    not seen. Never raises for an image without a board.
    """
    board = load_board(board)
    grey = to_grey8(image)
    cv_board, det = _cv if _cv is not None else (board.cv_board(), None)
    det = det if det is not None else _detector(cv_board)
    h, w = grey.shape
    cc, ci, mc, mi = det.detectBoard(grey)
    n_markers = 0 if mi is None else int(len(mi))
    if ci is None or len(ci) == 0:
        return Detection(name, (w, h), n_markers=n_markers)
    obj, img = cv_board.matchImagePoints(cc, ci)
    return Detection(name, (w, h), np.asarray(ci, dtype=int).ravel(),
                     np.asarray(img, dtype=np.float64).reshape(-1, 2),
                     np.asarray(obj, dtype=np.float64).reshape(-1, 3), n_markers)
