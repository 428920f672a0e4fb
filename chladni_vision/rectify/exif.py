"""Focal length in px from a photo's EXIF (Pillow), for rectify_rim(focal_px=...) without a camera file.

A phone's EXIF gives FocalLengthIn35mmFilm (the focal length of a 36 x 24 mm frame with the
same field of view across the diagonal) or FocalLength with FocalPlaneXResolution (sensor px
per unit). Either gives f in px of the image as stored; it is scaled to ``image_size`` (the
decoded, possibly rotated or resized photo). Crops (digital zoom) and DNG crops are not
handled: the result is an estimate (rectify_rim allows +-5 % for it).
"""
from __future__ import annotations

import math

_EXIF_IFD = 0x8769
_FOCAL_LENGTH, _FOCAL_35MM = 0x920A, 0xA405
_FP_XRES, _FP_UNIT = 0xA20E, 0xA210
_PIX_X, _PIX_Y = 0xA002, 0xA003
_UNIT_MM = {2: 25.4, 3: 10.0, 4: 1.0, 5: 0.001}      # ResolutionUnit: inch, cm, mm, um


def focal_px_from_exif(path, image_size=None) -> float | None:
    """f in px of a photo of ``image_size`` (w, h; default: the file's own size), or None when
    its EXIF has no usable focal length (or the file is not readable by Pillow)."""
    try:
        from PIL import Image

        with Image.open(path) as im:
            w0, h0 = im.size
            exif = im.getexif()
            sub = exif.get_ifd(_EXIF_IFD)
    except Exception:   # not an image Pillow reads (RAW), or no EXIF: no estimate, not an error
        return None
    w0 = float(sub.get(_PIX_X) or w0)
    h0 = float(sub.get(_PIX_Y) or h0)
    w, h = (w0, h0) if image_size is None else (float(image_size[0]), float(image_size[1]))
    scale = max(w, h) / max(w0, h0)          # rotation keeps the long side
    f35 = sub.get(_FOCAL_35MM)
    if f35:
        return float(f35) * math.hypot(w0, h0) / math.hypot(36.0, 24.0) * scale
    f_mm, xres, unit = sub.get(_FOCAL_LENGTH), sub.get(_FP_XRES), sub.get(_FP_UNIT, 2)
    if f_mm and xres and int(unit) in _UNIT_MM and float(xres) > 0:
        px_per_mm = float(xres) / _UNIT_MM[int(unit)]
        return float(f_mm) * px_per_mm * scale
    return None
