"""Rig, board and camera files: load, validate, save (docs/formats.md).

Every loader accepts a path or an already-parsed dict (or the dataclass
itself) and raises FormatError naming the file and the field on any fault:
a missing field, a wrong type, a NaN, a negative size. Savers write
atomically. OpenCV is imported only where a cv2 object is built.
"""
from __future__ import annotations

import difflib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import _atomic
from .errors import FormatError

# ----------------------------------------------------------------- helpers


def _read_json(source, what: str):
    """Return (dict, path-or-None) from a path or a dict."""
    if isinstance(source, dict):
        return source, None
    path = Path(source)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FormatError(f"{what} file not found", path) from None
    except IsADirectoryError:
        raise FormatError(f"{what} file is a directory", path) from None
    except PermissionError:
        raise FormatError(f"{what} file is not readable (permission denied)", path) from None
    except UnicodeDecodeError:
        raise FormatError(f"{what} file is not UTF-8 text", path) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FormatError(f"not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno})", path) from None
    if not isinstance(data, dict):
        raise FormatError(f"a {what} file must hold a JSON object, not {type(data).__name__}", path)
    return data, path


class _Checker:
    """Typed field access that raises FormatError naming the file and the dotted field."""

    def __init__(self, path):
        self.path = path

    def fail(self, name, fault):
        raise FormatError(fault, self.path, name)

    def get(self, d, key, name, *, required=True, default=None):
        if not isinstance(d, dict):
            self.fail(name.rsplit(".", 1)[0], "must be a JSON object")
        if key not in d:
            if required:
                self.fail(name, "missing")
            return default
        return d[key]

    def typos(self, d, known, prefix="", allowed=()):
        """Refuse a key that is a near-miss of a known field the object lacks ("marker", "radius_nm").

        Such a typo would otherwise be ignored silently (a rig whose "marker" block is
        dropped falls back to the rim and can give a wrong mode with exit 0). Other
        unknown keys stay allowed: files may carry more fields (formats.md).
        """
        if not isinstance(d, dict):
            return
        missing = [k for k in known if k not in d]
        for key in d:
            if key in known or key in allowed or not isinstance(key, str):
                continue
            near = difflib.get_close_matches(key, missing, n=1, cutoff=0.75)
            if near:
                self.fail(prefix + key, f"unknown field; did you mean '{near[0]}'?")

    def number(self, v, name, *, positive=False, nonneg=False, lo=None, hi=None):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(name, f"must be a number, not {type(v).__name__}")
        v = float(v)
        if not math.isfinite(v):
            self.fail(name, "must be finite (got NaN or infinity)")
        if positive and v <= 0:
            self.fail(name, f"must be positive (got {v:g})")
        if nonneg and v < 0:
            self.fail(name, f"must not be negative (got {v:g})")
        if lo is not None and v <= lo or hi is not None and v >= hi:
            self.fail(name, f"must lie in ({lo:g}, {hi:g}) (got {v:g})")
        return v

    def integer(self, v, name, *, minimum=None):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or float(v) != int(v):
            self.fail(name, f"must be an integer, not {v!r}")
        v = int(v)
        if minimum is not None and v < minimum:
            self.fail(name, f"must be at least {minimum} (got {v})")
        return v

    def point(self, v, name):
        if not isinstance(v, (list, tuple)) or len(v) != 2:
            self.fail(name, "must be a list [x, y]")
        return (self.number(v[0], f"{name}[0]"), self.number(v[1], f"{name}[1]"))

    def matrix(self, v, name, shape=None, lengths=None):
        try:
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            self.fail(name, "must be a list of numbers")
        if a.dtype == object:
            self.fail(name, "must be a list of numbers")
        if shape is not None and a.shape != shape:
            self.fail(name, f"must have shape {list(shape)} (got {list(a.shape)})")
        if lengths is not None and (a.ndim != 1 or a.size not in lengths):
            a = a.ravel() if a.ndim == 2 and 1 in a.shape else a
            if a.ndim != 1 or a.size not in lengths:
                self.fail(name, f"must be a flat list of {', '.join(map(str, lengths))} numbers")
        if not np.all(np.isfinite(a)):
            self.fail(name, "must be finite (got NaN or infinity)")
        return a

    def dictionary(self, v, name):
        if not isinstance(v, str):
            self.fail(name, "must be an OpenCV dictionary name such as 'DICT_APRILTAG_36h11'")
        known = aruco_dictionary_names()
        if v not in known:
            self.fail(name, f"unknown dictionary {v!r} (OpenCV names such as DICT_APRILTAG_36h11, DICT_5X5_100)")
        return v


_DICT_NAMES = (
    [f"DICT_{b}X{b}_{n}" for b in (4, 5, 6, 7) for n in (50, 100, 250, 1000)]
    + ["DICT_ARUCO_ORIGINAL", "DICT_ARUCO_MIP_36h12"]
    + ["DICT_APRILTAG_16h5", "DICT_APRILTAG_25h9", "DICT_APRILTAG_36h10", "DICT_APRILTAG_36h11"]
)


def aruco_dictionary_names() -> tuple[str, ...]:
    """OpenCV's predefined dictionary names (without importing cv2)."""
    return tuple(_DICT_NAMES)


def aruco_dictionary(name: str):
    """The cv2.aruco.Dictionary for an OpenCV dictionary name."""
    import cv2

    if name not in _DICT_NAMES or not hasattr(cv2.aruco, name):
        raise FormatError(f"unknown ArUco dictionary {name!r}", field="dictionary")
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))


# ------------------------------------------------------------------- board


@dataclass(frozen=True)
class Board:
    """A ChArUco board: same meaning as cv2.aruco.CharucoBoard((sx, sy), square, marker, dict)."""

    squares_x: int = 9
    squares_y: int = 6
    square_mm: float = 30.0
    marker_mm: float = 22.0
    dictionary: str = "DICT_5X5_100"
    legacy_pattern: bool = False

    def cv_board(self):
        """The cv2.aruco.CharucoBoard, lengths in mm."""
        import cv2

        board = cv2.aruco.CharucoBoard((self.squares_x, self.squares_y), float(self.square_mm),
                                       float(self.marker_mm), aruco_dictionary(self.dictionary))
        board.setLegacyPattern(bool(self.legacy_pattern))
        return board

    @property
    def n_corners(self) -> int:
        return (self.squares_x - 1) * (self.squares_y - 1)

    def to_dict(self) -> dict:
        return {"type": "charuco", "squares_x": self.squares_x, "squares_y": self.squares_y,
                "square_mm": self.square_mm, "marker_mm": self.marker_mm,
                "dictionary": self.dictionary, "legacy_pattern": self.legacy_pattern}


_BOARD_KEYS = ("type", "squares_x", "squares_y", "square_mm", "marker_mm", "dictionary", "legacy_pattern")


def _board_from_dict(d: dict, ck: _Checker, prefix: str = "") -> Board:
    ck.typos(d, _BOARD_KEYS + (("origin_mm",) if prefix else ()), prefix)
    typ = ck.get(d, "type", prefix + "type", required=False, default="charuco")
    if typ != "charuco":
        ck.fail(prefix + "type", f"only 'charuco' boards are supported (got {typ!r})")
    sx = ck.integer(ck.get(d, "squares_x", prefix + "squares_x"), prefix + "squares_x", minimum=2)
    sy = ck.integer(ck.get(d, "squares_y", prefix + "squares_y"), prefix + "squares_y", minimum=2)
    sq = ck.number(ck.get(d, "square_mm", prefix + "square_mm"), prefix + "square_mm", positive=True)
    mk = ck.number(ck.get(d, "marker_mm", prefix + "marker_mm"), prefix + "marker_mm", positive=True)
    if mk >= sq:
        ck.fail(prefix + "marker_mm", f"must be smaller than square_mm ({mk:g} >= {sq:g})")
    dic = ck.dictionary(ck.get(d, "dictionary", prefix + "dictionary"), prefix + "dictionary")
    legacy = ck.get(d, "legacy_pattern", prefix + "legacy_pattern", required=False, default=False)
    if not isinstance(legacy, bool):
        ck.fail(prefix + "legacy_pattern", "must be true or false")
    return Board(sx, sy, sq, mk, dic, legacy)


def load_board(source) -> Board:
    if isinstance(source, Board):
        return source
    d, path = _read_json(source, "board")
    return _board_from_dict(d, _Checker(path))


def save_board(board: Board, path) -> None:
    _atomic.write_text(path, json.dumps(board.to_dict(), indent=2) + "\n")


# --------------------------------------------------------------------- rig


@dataclass(frozen=True)
class Plate:
    """The plate in its own frame: a circle (radius_mm) or a rectangle (width_mm x height_mm)."""

    shape: str = "circle"
    radius_mm: float | None = 150.0
    center_mm: tuple[float, float] = (0.0, 0.0)
    width_mm: float | None = None
    height_mm: float | None = None

    def to_dict(self) -> dict:
        d = {"shape": self.shape, "center_mm": list(self.center_mm)}
        if self.shape == "circle":
            d["radius_mm"] = self.radius_mm
        else:
            d["width_mm"], d["height_mm"] = self.width_mm, self.height_mm
        return d

    @property
    def half_extent_mm(self) -> float:
        """Radius of a circle enclosing the plate."""
        if self.shape == "circle":
            return float(self.radius_mm)
        return 0.5 * math.hypot(self.width_mm, self.height_mm)


@dataclass(frozen=True)
class Markers:
    """Fiducial tags in the plate plane (centres in mm, plate frame; tags upright, top edge facing -y)."""

    dictionary: str = "DICT_APRILTAG_36h11"
    size_mm: float = 36.0
    height_mm: float = 0.0
    tags: dict = field(default_factory=dict)  # int id -> (x_mm, y_mm)

    def tag_corners_mm(self, tag_id: int) -> np.ndarray:
        """(4, 2) corners of one tag in OpenCV's order: TL, TR, BR, BL (plate frame, mm)."""
        x, y = self.tags[int(tag_id)]
        s = 0.5 * self.size_mm
        return np.array([[x - s, y - s], [x + s, y - s], [x + s, y + s], [x - s, y + s]], dtype=float)

    def to_dict(self) -> dict:
        return {"dictionary": self.dictionary, "size_mm": self.size_mm, "height_mm": self.height_mm,
                "tags": {str(k): list(v) for k, v in sorted(self.tags.items())}}


@dataclass(frozen=True)
class Rig:
    """A plate and the markers (tags and/or a ChArUco board) lying in its plane."""

    plate: Plate = field(default_factory=Plate)
    markers: Markers | None = None
    board: Board | None = None
    board_origin_mm: tuple[float, float] | None = None

    def to_dict(self) -> dict:
        d = {"plate": self.plate.to_dict()}
        if self.markers is not None:
            d["markers"] = self.markers.to_dict()
        if self.board is not None:
            d["board"] = {**self.board.to_dict(), "origin_mm": list(self.board_origin_mm or (0.0, 0.0))}
        return d


def load_rig(source) -> Rig:
    """Load and validate a rig file (path or dict)."""
    if isinstance(source, Rig):
        return source
    d, path = _read_json(source, "rig")
    ck = _Checker(path)
    ck.typos(d, ("plate", "markers", "board"))
    p = ck.get(d, "plate", "plate")
    ck.typos(p, ("shape", "radius_mm", "center_mm", "width_mm", "height_mm"), "plate.")
    shape = ck.get(p, "shape", "plate.shape", required=False, default="circle")
    center = ck.point(ck.get(p, "center_mm", "plate.center_mm", required=False, default=[0.0, 0.0]),
                      "plate.center_mm")
    if shape == "circle":
        plate = Plate("circle", ck.number(ck.get(p, "radius_mm", "plate.radius_mm"), "plate.radius_mm",
                                          positive=True), center)
    elif shape in ("rectangle", "square"):
        w = ck.number(ck.get(p, "width_mm", "plate.width_mm"), "plate.width_mm", positive=True)
        h = ck.number(ck.get(p, "height_mm", "plate.height_mm", required=shape == "rectangle", default=w),
                      "plate.height_mm", positive=True)
        plate = Plate(shape, None, center, w, h)
    else:
        ck.fail("plate.shape", f"must be 'circle', 'square' or 'rectangle' (got {shape!r})")
    markers = None
    if "markers" in d:
        mk = d["markers"]
        ck.typos(mk, ("dictionary", "size_mm", "height_mm", "tags"), "markers.")
        dic = ck.dictionary(ck.get(mk, "dictionary", "markers.dictionary"), "markers.dictionary")
        size = ck.number(ck.get(mk, "size_mm", "markers.size_mm"), "markers.size_mm", positive=True)
        height = ck.number(ck.get(mk, "height_mm", "markers.height_mm", required=False, default=0.0),
                           "markers.height_mm")
        tags_in = ck.get(mk, "tags", "markers.tags")
        if not isinstance(tags_in, dict) or not tags_in:
            ck.fail("markers.tags", "must be a non-empty object {id: [x_mm, y_mm]}")
        tags = {}
        for k, v in tags_in.items():
            try:
                tid = int(k)
            except ValueError:
                ck.fail(f"markers.tags.{k}", "tag ids must be integers")
            if tid < 0:
                ck.fail(f"markers.tags.{k}", "tag ids must not be negative")
            tags[tid] = ck.point(v, f"markers.tags.{k}")
        markers = Markers(dic, size, height, tags)
    board = origin = None
    if "board" in d:
        b = d["board"]
        board = _board_from_dict(b, ck, "board.")
        origin = ck.point(ck.get(b, "origin_mm", "board.origin_mm", required=False, default=[0.0, 0.0]),
                          "board.origin_mm")
    if markers is None and board is None and "markers" not in d:
        pass  # a rig with only a plate is valid: rectification falls back to the rim
    return Rig(plate, markers, board, origin)


def save_rig(rig: Rig, path) -> None:
    _atomic.write_text(path, json.dumps(rig.to_dict(), indent=2) + "\n")


# ------------------------------------------------------------------ camera


@dataclass(frozen=True, eq=False)
class Camera:
    """OpenCV pinhole + distortion model for images of ``image_size`` = (width, height) px."""

    image_size: tuple[int, int]
    K: np.ndarray
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))
    rms_px: float | None = None
    extra: dict = field(default_factory=dict)  # stds, per-view errors, board, date, tool version...

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    def scaled_to(self, image_size, path=None) -> "Camera":
        """This camera for an image of ``image_size`` (w, h): equal, or an exact scaling of it.

        Raises FormatError when the sizes are not related by one uniform scale
        (a crop or a different camera).
        """
        w, h = int(image_size[0]), int(image_size[1])
        W, H = self.image_size
        if (w, h) == (W, H):
            return self
        sx, sy = w / W, h / H
        if abs(sx - sy) > 1.5 / min(W, H) or abs(round(W * sx) - w) > 1:
            raise FormatError(f"camera is for {W} x {H} images but the photo is {w} x {h}, "
                              "which is not an exact scaling of it", path, "image_size")
        s = 0.5 * (sx + sy)
        K = self.K.copy()
        # Pixel-centre convention: (0,0) is the centre of the top-left pixel, so the
        # principal point scales about (-0.5, -0.5).
        K[0, 0] *= s
        K[1, 1] *= s
        K[0, 2] = (K[0, 2] + 0.5) * s - 0.5
        K[1, 2] = (K[1, 2] + 0.5) * s - 0.5
        extra = {**self.extra, "scaled_from": [W, H]}
        return Camera((w, h), K, self.dist.copy(), self.rms_px, extra)

    def to_dict(self) -> dict:
        from .result import _jsonable

        d = {"image_size": [int(self.image_size[0]), int(self.image_size[1])],
             "camera_matrix": self.K.tolist(), "dist_coeffs": self.dist.ravel().tolist(),
             "rms_px": self.rms_px}
        d.update(_jsonable(self.extra))
        return d


_CAMERA_KEYS = ("image_size", "camera_matrix", "dist_coeffs", "rms_px")
# Written by `chladni calibrate` (docs/calibration.md): known, so never taken for a typo.
_CAMERA_EXTRAS = ("model", "cv_rms_px", "cv_method", "model_selection_cv_rms_px", "std", "views_used",
                  "views_rejected", "corners_used", "corners_rejected", "opencv_plain_rms_px", "coverage",
                  "warnings", "per_view", "board", "date", "tool", "synthetic")


def _camera_from_dict(d: dict, path) -> Camera:
    ck = _Checker(path)
    ck.typos(d, _CAMERA_KEYS, allowed=_CAMERA_EXTRAS)
    size = ck.get(d, "image_size", "image_size")
    if not isinstance(size, (list, tuple)) or len(size) != 2:
        ck.fail("image_size", "must be [width, height]")
    size = (ck.integer(size[0], "image_size[0]", minimum=1), ck.integer(size[1], "image_size[1]", minimum=1))
    K = ck.matrix(ck.get(d, "camera_matrix", "camera_matrix"), "camera_matrix", shape=(3, 3))
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        ck.fail("camera_matrix", "focal lengths fx, fy must be positive")
    if abs(K[2, 2] - 1) > 1e-9 or np.any(K[2, :2] != 0) or K[1, 0] != 0:
        ck.fail("camera_matrix", "must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]]")
    dist = ck.matrix(ck.get(d, "dist_coeffs", "dist_coeffs", required=False, default=[0, 0, 0, 0, 0]),
                     "dist_coeffs", lengths=(4, 5, 8, 12, 14)).ravel()
    rms = d.get("rms_px")
    if rms is not None:
        rms = ck.number(rms, "rms_px", nonneg=True)
    extra = {k: v for k, v in d.items() if k not in _CAMERA_KEYS}
    return Camera(size, K, dist, rms, extra)


def load_camera(source) -> Camera:
    """Load a camera file: our JSON, or OpenCV FileStorage YAML/XML (camera_matrix, distortion_coefficients)."""
    if isinstance(source, Camera):
        return source
    if not isinstance(source, dict) and Path(source).suffix.lower() in (".yaml", ".yml", ".xml"):
        return _load_camera_opencv(Path(source))
    d, path = _read_json(source, "camera")
    return _camera_from_dict(d, path)


def save_camera(camera: Camera, path) -> None:
    _atomic.write_text(path, json.dumps(camera.to_dict(), indent=2) + "\n")


def save_camera_opencv_yaml(camera: Camera, path) -> None:
    """OpenCV FileStorage YAML in the layout of OpenCV's calibration sample (readable by other tools)."""
    import cv2

    with _atomic.atomic_path(path) as tmp:
        fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE)
        fs.write("image_width", int(camera.image_size[0]))
        fs.write("image_height", int(camera.image_size[1]))
        fs.write("camera_matrix", np.asarray(camera.K, dtype=np.float64))
        fs.write("distortion_coefficients", np.asarray(camera.dist, dtype=np.float64).reshape(1, -1))
        if camera.rms_px is not None:
            fs.write("avg_reprojection_error", float(camera.rms_px))
        fs.release()


def _load_camera_opencv(path: Path) -> Camera:
    import cv2

    if not path.is_file():
        raise FormatError("camera file not found", path)
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except cv2.error:
        raise FormatError("not a readable OpenCV FileStorage file", path) from None
    try:
        if not fs.isOpened():
            raise FormatError("not a readable OpenCV FileStorage file", path)
        K = fs.getNode("camera_matrix").mat()
        dist = fs.getNode("distortion_coefficients").mat()
        w, h = fs.getNode("image_width").real(), fs.getNode("image_height").real()
        rms_node = fs.getNode("avg_reprojection_error")
        rms = None if rms_node.empty() else rms_node.real()
    finally:
        fs.release()
    if K is None:
        raise FormatError("missing", path, "camera_matrix")
    d = {"image_size": [w, h], "camera_matrix": K.tolist(),
         "dist_coeffs": [] if dist is None else dist.ravel().tolist()}
    if not d["dist_coeffs"]:
        d["dist_coeffs"] = [0.0] * 5
    if rms is not None:
        d["rms_px"] = rms
    return _camera_from_dict(d, path)
