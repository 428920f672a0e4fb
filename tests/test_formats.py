import json
import math

import numpy as np
import pytest

from chladni_vision import formats
from chladni_vision.errors import FormatError

RIG = {
    "plate": {"shape": "circle", "radius_mm": 150.0, "center_mm": [0.0, 0.0]},
    "markers": {"dictionary": "DICT_APRILTAG_36h11", "size_mm": 36.0, "height_mm": 0.0,
                "tags": {"3": [-195.0, -195.0], "11": [195.0, -195.0], "17": [195.0, 195.0], "29": [-195.0, 195.0]}},
}
CAMERA = {"image_size": [3000, 2000], "camera_matrix": [[2400, 0, 1499.5], [0, 2400, 999.5], [0, 0, 1]],
          "dist_coeffs": [-0.1, 0.02, 0, 0, 0], "rms_px": 0.21}
BOARD = {"type": "charuco", "squares_x": 9, "squares_y": 6, "square_mm": 30.0, "marker_mm": 22.0,
         "dictionary": "DICT_5X5_100", "legacy_pattern": False}


def test_rig_roundtrip(tmp_path):
    rig = formats.load_rig(RIG)
    assert rig.plate.radius_mm == 150.0
    assert set(rig.markers.tags) == {3, 11, 17, 29}
    # OpenCV corner order TL, TR, BR, BL; top edge faces -y.
    np.testing.assert_allclose(rig.markers.tag_corners_mm(3),
                               [[-213, -213], [-177, -213], [-177, -177], [-213, -177]])
    p = tmp_path / "a.rig.json"
    formats.save_rig(rig, p)
    assert formats.load_rig(p) == rig


def test_rig_with_board():
    d = json.loads(json.dumps(RIG))
    d["board"] = {**BOARD, "origin_mm": [-100.0, 160.0]}
    rig = formats.load_rig(d)
    assert rig.board.squares_x == 9 and rig.board_origin_mm == (-100.0, 160.0)
    assert formats.load_rig(rig.to_dict()) == rig


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d["plate"].pop("radius_mm"), "plate.radius_mm"),
    (lambda d: d["plate"].__setitem__("radius_mm", "big"), "plate.radius_mm"),
    (lambda d: d["plate"].__setitem__("radius_mm", math.nan), "plate.radius_mm"),
    (lambda d: d["plate"].__setitem__("radius_mm", -5), "plate.radius_mm"),
    (lambda d: d["markers"].__setitem__("dictionary", "DICT_NOPE"), "markers.dictionary"),
    (lambda d: d["markers"]["tags"].__setitem__("x", [0, 0]), "markers.tags.x"),
    (lambda d: d["markers"]["tags"].__setitem__("4", [0]), "markers.tags.4"),
    (lambda d: d["markers"].__setitem__("size_mm", None), "markers.size_mm"),
])
def test_rig_invalid_names_field(tmp_path, mutate, field):
    d = json.loads(json.dumps(RIG))
    mutate(d)
    p = tmp_path / "bad.rig.json"
    p.write_text(json.dumps(d))
    with pytest.raises(FormatError) as exc:
        formats.load_rig(p)
    msg = str(exc.value)
    assert str(p) in msg and field in msg and "\n" not in msg


def test_rig_not_json(tmp_path):
    p = tmp_path / "r.json"
    p.write_text("{plate: 1")
    with pytest.raises(FormatError, match="not valid JSON"):
        formats.load_rig(p)
    with pytest.raises(FormatError, match="not found"):
        formats.load_rig(tmp_path / "missing.json")


def test_board_roundtrip_and_cv(tmp_path):
    b = formats.load_board(BOARD)
    p = tmp_path / "board.json"
    formats.save_board(b, p)
    assert formats.load_board(p) == b
    cvb = b.cv_board()
    assert cvb.getChessboardSize() == (9, 6)
    assert len(cvb.getChessboardCorners()) == b.n_corners == 40
    with pytest.raises(FormatError, match="marker_mm"):
        formats.load_board({**BOARD, "marker_mm": 31.0})


def test_camera_roundtrip_json_and_yaml(tmp_path):
    cam = formats.load_camera(CAMERA)
    assert (cam.fx, cam.cy) == (2400.0, 999.5)
    p = tmp_path / "camera.json"
    formats.save_camera(cam, p)
    back = formats.load_camera(p)
    np.testing.assert_array_equal(back.K, cam.K)
    np.testing.assert_array_equal(back.dist, cam.dist)
    y = tmp_path / "camera.yaml"
    formats.save_camera_opencv_yaml(cam, y)
    back = formats.load_camera(y)
    np.testing.assert_allclose(back.K, cam.K)
    np.testing.assert_allclose(back.dist, cam.dist)
    assert back.image_size == (3000, 2000) and back.rms_px == pytest.approx(0.21)


def test_camera_scaling():
    cam = formats.load_camera(CAMERA)
    half = cam.scaled_to((1500, 1000))
    assert half.fx == pytest.approx(1200.0)
    # The image centre stays the image centre under the pixel-centre convention.
    assert half.cx == pytest.approx(749.5) and half.cy == pytest.approx(499.5)
    with pytest.raises(FormatError, match="not an exact scaling"):
        cam.scaled_to((3000, 1500))


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d.pop("camera_matrix"), "camera_matrix"),
    (lambda d: d.__setitem__("camera_matrix", [[1, 0], [0, 1]]), "camera_matrix"),
    (lambda d: d.__setitem__("dist_coeffs", [0.1, 0.2, 0.3]), "dist_coeffs"),
    (lambda d: d.__setitem__("dist_coeffs", [math.nan, 0, 0, 0, 0]), "dist_coeffs"),
    (lambda d: d.__setitem__("image_size", [3000]), "image_size"),
    (lambda d: d.__setitem__("image_size", "3000x2000"), "image_size"),
])
def test_camera_invalid(tmp_path, mutate, field):
    d = json.loads(json.dumps(CAMERA))
    mutate(d)
    p = tmp_path / "cam.json"
    p.write_text(json.dumps(d, allow_nan=True))
    with pytest.raises(FormatError) as exc:
        formats.load_camera(p)
    assert field in str(exc.value) and str(p) in str(exc.value)


def _renamed(d: dict, old: str, new: str) -> dict:
    return {new if k == old else k: v for k, v in d.items()}


@pytest.mark.parametrize("kind, mutate, field, hint", [
    # "marker" instead of "markers": silently a rim-only rig before (a wrong mode, exit 0).
    ("rig", lambda d: _renamed(d, "markers", "marker"), "'marker'", "'markers'"),
    ("rig", lambda d: {**d, "plate": _renamed(d["plate"], "radius_mm", "radius_nm")}, "plate.radius_nm", "'radius_mm'"),
    ("rig", lambda d: {**d, "markers": _renamed(d["markers"], "height_mm", "heigth_mm")}, "markers.heigth_mm",
     "'height_mm'"),
    ("rig", lambda d: {**d, "board": _renamed({**BOARD, "origin_mm": [0, 0]}, "origin_mm", "orgin_mm")},
     "board.orgin_mm", "'origin_mm'"),
    ("camera", lambda d: _renamed(d, "dist_coeffs", "dist_coeff"), "'dist_coeff'", "'dist_coeffs'"),
    ("board", lambda d: _renamed(d, "legacy_pattern", "legacy_patern"), "'legacy_patern'", "'legacy_pattern'"),
])
def test_misspelt_field_is_named_with_the_right_name(tmp_path, kind, mutate, field, hint):
    base, load = {"rig": (RIG, formats.load_rig), "camera": (CAMERA, formats.load_camera),
                  "board": (BOARD, formats.load_board)}[kind]
    p = tmp_path / f"typo.{kind}.json"
    p.write_text(json.dumps(mutate(json.loads(json.dumps(base)))))
    with pytest.raises(FormatError) as exc:
        load(p)
    msg = str(exc.value)
    assert msg.startswith(str(p)) and field in msg and hint in msg and "\n" not in msg


def test_extra_fields_are_still_allowed():
    # Files may carry more fields (formats.md): only near-misses of a missing known field are refused.
    rig = formats.load_rig({**RIG, "notes": "lab 2", "plate": {**RIG["plate"], "material": "steel"}})
    assert rig.plate.radius_mm == 150.0
    cam = formats.load_camera({**CAMERA, "cv_rms_px": 0.22, "opencv_plain_rms_px": 0.3, "std": {}, "lens": "35mm"})
    assert cam.extra["cv_rms_px"] == 0.22 and cam.extra["lens"] == "35mm"
    # calibrate's extras are never taken for typos, even without the field they resemble
    cam = formats.load_camera({k: v for k, v in CAMERA.items() if k != "rms_px"} | {"cv_rms_px": 0.2})
    assert cam.rms_px is None
