import struct
import zlib

import cv2
import numpy as np
import pytest

from chladni_vision import io
from chladni_vision.errors import ImageTooLargeError, InputError, UnreadableError


def _png_header_only(path, w, h):
    """A tiny PNG whose header claims w x h (a decompression bomb)."""
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 64))
                     + chunk(b"IEND", b""))


@pytest.fixture
def gradient():
    y, x = np.mgrid[0:120, 0:160]
    return ((x + y) % 256).astype(np.uint8)


def test_read_grey_and_colour(tmp_path, gradient):
    p = tmp_path / "a.png"
    cv2.imwrite(str(p), gradient)
    photo = io.read_photo(p)
    assert photo.size == (160, 120) and photo.image.dtype == np.uint8 and not photo.is_color
    np.testing.assert_array_equal(photo.image, gradient)
    assert io.read_photo(p, color=True).image.shape == (120, 160, 3)


def test_read_16bit_tiff(tmp_path, gradient):
    p = tmp_path / "a.tiff"
    img16 = gradient.astype(np.uint16) * 257
    cv2.imwrite(str(p), img16)
    photo = io.read_photo(p)
    assert photo.bit_depth == 16
    np.testing.assert_array_equal(photo.image, img16)


def test_exif_orientation_applied(tmp_path):
    from PIL import Image

    a = np.zeros((40, 80), np.uint8)
    a[:, :10] = 255  # bright band at the left
    p = tmp_path / "rot.jpg"
    exif = Image.Exif()
    exif[0x0112] = 6  # rotate 90 CW to display
    Image.fromarray(a).save(p, exif=exif, quality=95)
    img = io.read_photo(p).image
    assert img.shape == (80, 40)  # displayed upright: portrait
    assert img[:10].mean() > 200  # the band is now at the top


def test_real_raw(real_dir):
    photo = io.read_photo(real_dir / "raw" / "RAW_KODAK_DC50.KDC")
    assert photo.is_raw and photo.linear and photo.image.dtype == np.uint16
    assert photo.size == (768, 512)


@pytest.mark.parametrize("content, match", [
    (b"", "empty"),
    (b"hello, I am text", "not an image"),
])
def test_bad_files(tmp_path, content, match):
    p = tmp_path / "bad.jpg"
    p.write_bytes(content)
    with pytest.raises(UnreadableError, match=match) as exc:
        io.read_photo(p)
    assert str(p) in str(exc.value)


def test_truncated_jpeg(tmp_path, gradient):
    ok, buf = cv2.imencode(".jpg", gradient)
    p = tmp_path / "t.jpg"
    p.write_bytes(buf.tobytes()[: len(buf) // 2])
    with pytest.raises(UnreadableError, match="truncated"):
        io.read_photo(p)


def test_decompression_bomb_refused(tmp_path):
    p = tmp_path / "bomb.png"
    _png_header_only(p, 100_000, 100_000)
    assert p.stat().st_size < 1000
    with pytest.raises(ImageTooLargeError, match="limit"):
        io.read_photo(p)


def test_missing_and_directory(tmp_path):
    with pytest.raises(UnreadableError, match="not found"):
        io.read_photo(tmp_path / "nope.jpg")
    with pytest.raises(UnreadableError, match="directory"):
        io.read_photo(tmp_path)


def test_as_photo_arrays(gradient):
    assert io.as_photo(gradient).image is gradient
    f = io.as_photo(gradient.astype(np.float32) / 255.0)
    assert f.image.dtype == np.uint8 and abs(int(f.image[5, 7]) - int(gradient[5, 7])) <= 1
    with pytest.raises(InputError, match="shape"):
        io.as_photo(np.zeros((4, 4, 2)))
