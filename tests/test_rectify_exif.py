"""focal_px_from_exif: the focal length in px from a photo's EXIF (Pillow)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from chladni_vision.rectify import focal_px_from_exif

PIL = pytest.importorskip("PIL.Image")


def _jpeg(path, size, tags):
    im = PIL.fromarray(np.full((size[1], size[0]), 128, np.uint8))
    exif = PIL.Exif()
    sub = exif.get_ifd(0x8769)
    sub.update(tags)
    im.save(path, exif=exif)
    return path


def test_35mm_equivalent(tmp_path):
    p = _jpeg(tmp_path / "a.jpg", (400, 300), {0xA405: 26})
    f = focal_px_from_exif(p)
    assert f == pytest.approx(26 * 500 / math.hypot(36, 24), rel=1e-6)        # px
    # The decoded photo at half size (or rotated: same long side) scales with it.
    assert focal_px_from_exif(p, (200, 150)) == pytest.approx(0.5 * f, rel=1e-6)
    assert focal_px_from_exif(p, (150, 200)) == pytest.approx(0.5 * f, rel=1e-6)


def test_focal_length_and_focal_plane_resolution(tmp_path):
    # 4.2 mm lens, 250 px per mm on the sensor (FocalPlaneResolutionUnit 4 = mm).
    p = _jpeg(tmp_path / "b.jpg", (400, 300), {0x920A: 4.2, 0xA20E: 250.0, 0xA210: 4})
    assert focal_px_from_exif(p) == pytest.approx(1050.0, rel=1e-6)


def test_no_exif_or_not_an_image(tmp_path):
    p = _jpeg(tmp_path / "c.jpg", (64, 48), {})
    assert focal_px_from_exif(p) is None
    bad = tmp_path / "d.jpg"
    bad.write_bytes(b"not a photo")
    assert focal_px_from_exif(bad) is None
