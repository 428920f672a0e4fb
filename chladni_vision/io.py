"""Read photos: JPEG, PNG, TIFF (8/16 bit), BMP, WebP and camera RAW (through rawpy).

One decode per photo, in the cheapest form that serves: grey unless colour
is asked for (a 12 MP JPEG decodes to grey ~10x faster than to colour).
EXIF orientation is applied. The pixel count is read from the header
before decoding, so a decompression bomb is refused without allocating it.
"""
from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import ImageTooLargeError, ImageTooSmallError, InputError, UnreadableError

#: Largest image accepted, in pixels (documented in docs/formats.md). A
#: 100 MP medium-format photo passes; a file claiming more is refused.
MAX_PIXELS = 200_000_000

#: Smallest side accepted, in pixels (docs/formats.md): nothing smaller can show a plate.
MIN_SIDE_PX = 16

IMAGE_EXTENSIONS = frozenset({".jpg", ".jpeg", ".jpe", ".png", ".tif", ".tiff", ".bmp", ".webp"})
RAW_EXTENSIONS = frozenset({
    ".dng", ".cr2", ".cr3", ".crw", ".nef", ".nrw", ".arw", ".srf", ".sr2", ".raf", ".orf", ".rw2",
    ".pef", ".srw", ".kdc", ".dcr", ".raw", ".3fr", ".erf", ".mos", ".mrw", ".x3f", ".iiq", ".rwl",
})
PHOTO_EXTENSIONS = IMAGE_EXTENSIONS | RAW_EXTENSIONS


@dataclass
class Photo:
    """A decoded photo. ``image`` is grey (H, W) or BGR (H, W, 3), uint8 or uint16."""

    image: np.ndarray
    path: str | None = None
    bit_depth: int = 8
    is_raw: bool = False
    linear: bool = False  # True for RAW: values proportional to light

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        return int(self.image.shape[1]), int(self.image.shape[0])

    @property
    def is_color(self) -> bool:
        return self.image.ndim == 3

    def grey(self) -> np.ndarray:
        if self.image.ndim == 2:
            return self.image
        import cv2

        return cv2.cvtColor(self.image, cv2.COLOR_BGR2GRAY)


def is_photo_path(path) -> bool:
    return Path(path).suffix.lower() in PHOTO_EXTENSIONS


def read_photo(path, color: bool = False, max_pixels: int = MAX_PIXELS) -> Photo:
    """Decode ``path``; raise UnreadableError / ImageTooLargeError with a one-line reason."""
    path = Path(path)
    _check_file(path)
    if path.suffix.lower() in RAW_EXTENSIONS:
        return _read_raw(path, color, max_pixels)
    kind = _sniff(path)
    if kind == "jpeg":
        _check_jpeg_complete(path)
    elif kind in ("png", "bmp", "webp"):
        _check_complete(path, kind)
    w, h = _header_size(path)
    if w * h > max_pixels:
        raise ImageTooLargeError(
            f"image claims {w} x {h} = {w * h / 1e6:.0f} MP, above the limit of {max_pixels / 1e6:.0f} MP "
            "(a corrupt file or a decompression bomb)", path)
    if min(w, h) < MIN_SIDE_PX:
        raise ImageTooSmallError(f"image is {w} x {h} px, too small to show a plate "
                                 f"(at least {MIN_SIDE_PX} px a side)", path)
    import cv2

    flags = (cv2.IMREAD_COLOR if color else cv2.IMREAD_GRAYSCALE) | cv2.IMREAD_ANYDEPTH
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)  # the error below says it once
    try:
        with _c_stderr() as said:
            img = cv2.imread(str(path), flags)
    except cv2.error as exc:
        raise UnreadableError(f"cannot decode image ({exc.err.strip() if hasattr(exc, 'err') else exc})",
                              path) from None
    finally:
        cv2.utils.logging.setLogLevel(level)
    if img is None or img.size == 0:
        why = f": {said[0]}" if said and said[0] else ""
        raise UnreadableError(f"cannot decode image (corrupt, or a format OpenCV cannot read{why})", path)
    _echo(said)
    return Photo(_to_supported_depth(img, path), str(path), 16 if img.dtype == np.uint16 else 8)


def read_reduced_colour(path, factor: int) -> np.ndarray | None:
    """A colour decode reduced ``factor`` (2, 4 or 8) times, or None when the file gives none
    (RAW, or not decodable). JPEGs decode at that scale in the DCT, far cheaper than a full
    colour decode; for a cheap look at colour before paying for one."""
    import cv2

    flags = {2: cv2.IMREAD_REDUCED_COLOR_2, 4: cv2.IMREAD_REDUCED_COLOR_4,
             8: cv2.IMREAD_REDUCED_COLOR_8}.get(int(factor))
    if flags is None:
        raise ValueError(f"factor: expected 2, 4 or 8, got {factor!r}")
    path = Path(path)
    if path.suffix.lower() in RAW_EXTENSIONS:
        return None
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    try:
        with _c_stderr():
            img = cv2.imread(str(path), flags)
    except cv2.error:
        return None
    finally:
        cv2.utils.logging.setLogLevel(level)
    return None if img is None or img.ndim != 3 else img


def as_photo(photo, color: bool = False) -> Photo:
    """Accept a path, a Photo or a decoded array (grey or BGR, uint8/uint16/float in [0, 1])."""
    if isinstance(photo, Photo):
        return photo
    if isinstance(photo, (str, os.PathLike)):
        return read_photo(photo, color=color)
    if isinstance(photo, np.ndarray):
        a = photo
        if a.ndim == 3 and a.shape[2] == 4:
            a = a[:, :, :3]
        if a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] != 3) or a.size == 0:
            raise InputError(f"photo array must be (H, W) or (H, W, 3), got shape {a.shape}", field="photo")
        if a.dtype.kind == "f":
            if not np.all(np.isfinite(a)):
                raise InputError("photo array holds NaN or infinity", field="photo")
            a = np.clip(a * 255.0 + 0.5, 0, 255).astype(np.uint8)
        elif a.dtype not in (np.uint8, np.uint16):
            a = np.clip(a, 0, 65535).astype(np.uint16)
        return Photo(a, None, 16 if a.dtype == np.uint16 else 8)
    raise InputError(f"photo must be a path or a numpy array, not {type(photo).__name__}", field="photo")


# ----------------------------------------------------------------- internals


def _check_file(path: Path) -> None:
    try:
        st = path.stat()
    except FileNotFoundError:
        raise UnreadableError("file not found", path) from None
    except PermissionError:
        raise UnreadableError("permission denied", path) from None
    except OSError as exc:
        raise UnreadableError(f"cannot access file ({exc.strerror})", path) from None
    if path.is_dir():
        raise UnreadableError("is a directory, not a photo", path)
    if st.st_size == 0:
        raise UnreadableError("file is empty", path)
    if not os.access(path, os.R_OK):
        raise UnreadableError("permission denied", path)


def _sniff(path: Path) -> str | None:
    with open(path, "rb") as fh:
        head = fh.read(12)
    if head[:3] == b"\xff\xd8\xff":
        return "jpeg"
    if head[:8] == b"\x89PNG\r\n\x1a\n":
        return "png"
    if head[:2] == b"BM":
        return "bmp"
    if head[:4] == b"RIFF" and head[8:12] == b"WEBP":
        return "webp"
    if head[:4] in (b"II*\x00", b"MM\x00*"):
        return "tiff"
    return None


def _header_size(path: Path) -> tuple[int, int]:
    """(w, h) from the file header, without decoding the pixels."""
    from PIL import Image, UnidentifiedImageError

    try:
        with warnings.catch_warnings():
            # We enforce our own (documented) limit below; Pillow's warnings (bomb, corrupt
            # EXIF) would be noise on stderr: the decode below decides.
            warnings.simplefilter("ignore")
            saved, Image.MAX_IMAGE_PIXELS = Image.MAX_IMAGE_PIXELS, None
            try:
                with Image.open(path) as im:
                    return int(im.size[0]), int(im.size[1])
            finally:
                Image.MAX_IMAGE_PIXELS = saved
    except UnidentifiedImageError:
        raise UnreadableError("not an image file (unknown format)", path) from None
    except (OSError, SyntaxError, ValueError) as exc:
        raise UnreadableError(f"corrupt image header ({exc})", path) from None


def _check_jpeg_complete(path: Path) -> None:
    """A JPEG ends with the EOI marker FF D9 (possibly followed by padding or a trailer)."""
    size = path.stat().st_size
    with open(path, "rb") as fh:
        fh.seek(max(0, size - 65536))
        tail = fh.read()
    if b"\xff\xd9" not in tail:
        raise UnreadableError("truncated JPEG (no end-of-image marker)", path)


def _check_complete(path: Path, kind: str) -> None:
    """A PNG ends with its IEND chunk; a BMP or WebP is as long as its header says."""
    import struct

    size = path.stat().st_size
    with open(path, "rb") as fh:
        head = fh.read(12)
        fh.seek(max(0, size - 4096))
        tail = fh.read()
    if kind == "png":
        complete = b"IEND" in tail
    elif kind == "bmp":
        complete = len(head) >= 6 and size >= struct.unpack("<I", head[2:6])[0]
    else:  # webp: RIFF chunk size + the 8-byte RIFF header
        complete = len(head) >= 8 and size >= struct.unpack("<I", head[4:8])[0] + 8
    if not complete:
        raise UnreadableError(f"truncated {kind.upper() if kind != 'webp' else 'WebP'} file "
                              "(shorter than its header says, or no end marker)", path)


@contextlib.contextmanager
def _c_stderr():
    """Capture what C libraries (libpng, libtiff, LibRaw) write to fd 2 during a decode.

    Yields a list that holds the captured text (stripped, one line) afterwards. A decode
    that fails turns it into its one-line error; one that succeeds echoes it (``_echo``),
    so nothing is lost, but a bad file no longer prints several lines.
    """
    out: list[str] = []
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no real fd 2 (e.g. some embedded interpreters)
        yield out
        return
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield out
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            text = tmp.read(4096).decode("utf-8", "replace")
            out.append(" ".join(text.split()))


def _echo(said: list[str]) -> None:
    if said and said[0]:
        print(said[0], file=sys.stderr)


def _to_supported_depth(img: np.ndarray, path) -> np.ndarray:
    if img.dtype in (np.uint8, np.uint16):
        return img
    if img.dtype.kind == "f":  # 32-bit float TIFF: assume [0, 1]
        return np.clip(np.nan_to_num(img) * 65535.0 + 0.5, 0, 65535).astype(np.uint16)
    if img.dtype == np.int16 or img.dtype == np.int8:
        return np.clip(img, 0, None).astype(np.uint16)
    raise UnreadableError(f"unsupported pixel type {img.dtype}", path)


def _read_raw(path: Path, color: bool, max_pixels: int) -> Photo:
    import rawpy

    said: list[str] = []
    try:
        with _c_stderr() as said, rawpy.imread(str(path)) as raw:
            w, h = raw.sizes.width, raw.sizes.height
            if w * h > max_pixels:
                raise ImageTooLargeError(
                    f"RAW image is {w} x {h}, above the limit of {max_pixels / 1e6:.0f} MP", path)
            # Linear 16-bit: no gamma, no auto-brightening, no rescaling of the maximum
            # (rawpy's default adjust_maximum_thr=0.75 silently rescales the data).
            rgb = raw.postprocess(use_camera_wb=True, output_bps=16, no_auto_bright=True, gamma=(1, 1),
                                  adjust_maximum_thr=0.0, user_flip=None)
    except ImageTooLargeError:
        raise
    except (rawpy.LibRawError, OSError, ValueError) as exc:
        msg = exc.args[0].decode("utf-8", "replace") if exc.args and isinstance(exc.args[0], bytes) else str(exc)
        why = f"; LibRaw: {said[0]}" if said and said[0] else ""
        raise UnreadableError(f"cannot decode RAW file ({type(exc).__name__}: {msg}{why})", path) from None
    _echo(said)
    import cv2

    img = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR if color else cv2.COLOR_RGB2GRAY)
    return Photo(img, str(path), 16, is_raw=True, linear=True)
