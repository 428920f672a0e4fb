"""Light, optics and sensor: illumination, glare, blur, Bayer sensor noise, ISP, JPEG and DNG.

The scene is rendered in linear albedo x irradiance; the camera sees it through a lens PSF
(defocus disc, motion streak, lens softness), a Bayer RGGB sensor (shot and read noise, 14-bit
raw with a black level), then a small phone-like ISP (demosaic, white balance, tone curve,
sharpening) and JPEG. The raw mosaic is what a DNG holds.
"""
from __future__ import annotations

import math

import numpy as np

BLACK_LEVEL = 512
WHITE_LEVEL = 16383
SENSOR_RGB_SENS = np.array([0.62, 1.0, 0.48])  # B, G, R relative sensitivity of the raw channels


def psf_kernel(defocus_px: float, motion_px: float, motion_angle_deg: float, lens_blur_px: float):
    """Normalised PSF (odd square float32 kernel): disc * line * Gaussian."""
    import cv2

    rad = max(defocus_px, 0.0) + max(motion_px, 0.0) / 2 + 3 * max(lens_blur_px, 0.0) + 1
    k = int(math.ceil(rad))
    ss = 8
    n = (2 * k + 1) * ss
    c = (n - 1) / 2
    yy, xx = (np.mgrid[0:n, 0:n] - c) / ss
    ker = np.ones((n, n), np.float32)
    if defocus_px > 0.05:
        ker = np.clip(defocus_px + 0.5 / ss - np.hypot(xx, yy), 0, 1 / ss) * ss
        ker = ker.astype(np.float32)
    if motion_px > 0.05:
        t = math.radians(motion_angle_deg)
        along = xx * math.cos(t) + yy * math.sin(t)
        across = -xx * math.sin(t) + yy * math.cos(t)
        line = ((np.abs(along) <= motion_px / 2) & (np.abs(across) <= 0.5)).astype(np.float32)
        if defocus_px > 0.05:
            ker = cv2.filter2D(ker, -1, line / line.sum(), borderType=cv2.BORDER_CONSTANT)
        else:
            ker = line
    if defocus_px <= 0.05 and motion_px <= 0.05:
        ker = ((np.abs(xx) <= 0.5) & (np.abs(yy) <= 0.5)).astype(np.float32)
    small = cv2.resize(ker, (2 * k + 1, 2 * k + 1), interpolation=cv2.INTER_AREA)
    if lens_blur_px > 0.05:
        small = cv2.GaussianBlur(small, (0, 0), lens_blur_px, borderType=cv2.BORDER_CONSTANT)
    return (small / small.sum()).astype(np.float32)


def apply_psf(img: np.ndarray, deg) -> np.ndarray:
    import cv2

    if deg.defocus_px <= 0.05 and deg.motion_px <= 0.05:
        if deg.lens_blur_px <= 0.05:
            return img
        return cv2.GaussianBlur(img, (0, 0), deg.lens_blur_px, borderType=cv2.BORDER_REFLECT)
    ker = psf_kernel(deg.defocus_px, deg.motion_px, deg.motion_angle_deg, deg.lens_blur_px)
    return cv2.filter2D(img, -1, ker, borderType=cv2.BORDER_REFLECT)


def vignette(shape, strength: float, *, scale: float = 1.0, full_size=None) -> np.ndarray:
    """cos^4-like fall-off: 1 at the image centre, 1 - strength at the corners.

    ``shape`` (h, w) of the array; with scale s, array pixel (i, j) sits at image pixel
    (s j + (s - 1) / 2, s i + (s - 1) / 2) of an image of ``full_size`` (w, h).
    """
    h, w = shape
    W, H = full_size if full_size is not None else (w, h)
    cx, cy = (W - 1) / 2, (H - 1) / 2
    half_diag = 0.5 * math.hypot(W, H)
    xs = (np.arange(w, dtype=np.float32) * scale + (scale - 1) / 2 - cx) / half_diag
    ys = (np.arange(h, dtype=np.float32) * scale + (scale - 1) / 2 - cy) / half_diag
    rho2 = xs[None, :] ** 2 + ys[:, None] ** 2
    s = min(max(strength, 0.0), 0.95)
    k = 1 / math.sqrt(1 - s) - 1
    return (1.0 / (1.0 + k * rho2) ** 2).astype(np.float32)


def illuminant(rng) -> np.ndarray:
    """Light colour (B, G, R), G = 1: from warm tungsten to cool daylight/LED."""
    warm = rng.uniform(-1, 1)
    return np.array([1.0 - 0.25 * warm, 1.0, 1.0 + 0.25 * warm])


def sensor(lin_bgr: np.ndarray, deg, rng, light_bgr: np.ndarray):
    """Linear scene (h, w, 3) -> (raw uint16 RGGB mosaic, as-shot neutral (R, G, B) for the DNG).

    Shot noise with a full well that shrinks with the gain ``deg.noise``, read noise, PRNU.
    """
    h, w, _ = lin_bgr.shape
    sens = SENSOR_RGB_SENS * light_bgr
    gain = deg.exposure / sens.max()
    mosaic = np.empty((h, w), np.float32)
    # RGGB: R at (0, 0), G at (0, 1) and (1, 0), B at (1, 1); BGR channel indices 2, 1, 0.
    mosaic[0::2, 0::2] = lin_bgr[0::2, 0::2, 2] * (sens[2] * gain)
    mosaic[0::2, 1::2] = lin_bgr[0::2, 1::2, 1] * (sens[1] * gain)
    mosaic[1::2, 0::2] = lin_bgr[1::2, 0::2, 1] * (sens[1] * gain)
    mosaic[1::2, 1::2] = lin_bgr[1::2, 1::2, 0] * (sens[0] * gain)
    full_well = 12000.0 / max(deg.noise, 0.05)   # electrons at white
    read = 1.5e-4 * max(deg.noise, 0.05) ** 0.8 + 1e-4
    np.maximum(mosaic, 0, out=mosaic)
    sd = mosaic * np.float32(1.0 / full_well)
    sd += np.float32(read * read)
    np.sqrt(sd, out=sd)
    sd *= rng.standard_normal((h, w), dtype=np.float32)
    mosaic += sd
    del sd
    mosaic *= np.float32(WHITE_LEVEL - BLACK_LEVEL)
    mosaic += np.float32(BLACK_LEVEL + 0.5)  # + 0.5: truncation below rounds to nearest
    np.clip(mosaic, 0, WHITE_LEVEL, out=mosaic)
    raw = mosaic.astype(np.uint16)
    neutral = sens / sens[1]                     # camera response to the light, G = 1
    return raw, np.array([neutral[2], neutral[1], neutral[0]])


def _srgb_encode(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def isp(raw: np.ndarray, wb_bgr, deg) -> np.ndarray:
    """A phone-like pipeline: demosaic, white balance (with an error), tone curve, sharpening.

    Black level, white balance and the tone curve are one 16-bit lookup table per channel.
    Returns the uint8 BGR display image.
    """
    import cv2

    bgr16 = cv2.cvtColor(raw, cv2.COLOR_BayerBG2BGR)  # RGGB sensor
    wb = np.asarray(wb_bgr, dtype=np.float64)
    v = (np.arange(WHITE_LEVEL + 1, dtype=np.float64) - BLACK_LEVEL) / (WHITE_LEVEL - BLACK_LEVEL)
    out = np.empty(bgr16.shape, np.uint8)
    for c in range(3):
        lut = np.clip(np.rint(_tone(v * wb[c]) * 255.0), 0, 255).astype(np.uint8)
        out[..., c] = lut[bgr16[..., c]]
    if deg.sharpen > 0:
        blur = cv2.GaussianBlur(out, (0, 0), 1.2)
        out = cv2.addWeighted(out, 1.0 + deg.sharpen, blur, -deg.sharpen, 0.0)
    return out


def white_balance(neutral_rgb, deg, rng) -> np.ndarray:
    """Per-channel (B, G, R) gains the camera applies: the inverse of the light, with an error."""
    err = 1.0 + deg.white_balance_error * rng.uniform(-1, 1, 3)
    err[1] = 1.0
    return np.array([1 / neutral_rgb[2], 1.0, 1 / neutral_rgb[0]]) * err


def linear_image(raw: np.ndarray, wb_bgr) -> np.ndarray:
    """Demosaiced, black-subtracted, white-balanced linear BGR float32 (for 16-bit TIFF output)."""
    import cv2

    bgr = cv2.cvtColor(raw, cv2.COLOR_BayerBG2BGR).astype(np.float32)
    bgr -= BLACK_LEVEL
    bgr *= (np.asarray(wb_bgr, np.float32) / (WHITE_LEVEL - BLACK_LEVEL))[None, None, :]
    return bgr


def _tone(x):
    """Display encoding: sRGB with a gentle S-curve (phones lift shadows, roll off highlights)."""
    y = _srgb_encode(np.asarray(x) * 1.1)
    return y - 0.12 * y * (1 - y) * (2 * y - 1)


def encode_jpeg(img_bgr: np.ndarray, quality: int) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".jpg", img_bgr, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:  # pragma: no cover
        raise RuntimeError("JPEG encoding failed")
    return buf.tobytes()


def dng_bytes_to_path(raw: np.ndarray, neutral_rgb, path, *, model: str = "chladni-vision synthetic") -> None:
    """Write a 16-bit RGGB CFA DNG that rawpy/LibRaw reads back bit-exactly."""
    import tifffile

    def rational(vals, den=10000):
        out = []
        for v in vals:
            out += [int(round(v * den)), den]
        return out

    def srational(vals, den=10000):
        return rational(vals, den)

    # The renderer's camera RGB is linear sRGB (D65), so ColorMatrix1 (XYZ -> camera) is the
    # standard XYZ -> linear sRGB matrix.
    cm = [3.2404542, -1.5371385, -0.4985314, -0.9692660, 1.8760108, 0.0415560,
          0.0556434, -0.2040259, 1.0572252]
    extratags = [
        (50706, 1, 4, (1, 4, 0, 0), True),                  # DNGVersion
        (50707, 1, 4, (1, 1, 0, 0), True),                  # DNGBackwardVersion
        (50708, 2, 0, model, True),                         # UniqueCameraModel
        (33421, 3, 2, (2, 2), True),                        # CFARepeatPatternDim
        (33422, 1, 4, (0, 1, 1, 2), True),                  # CFAPattern RGGB
        (50710, 1, 3, (0, 1, 2), True),                     # CFAPlaneColor
        (50714, 3, 1, BLACK_LEVEL, True),                   # BlackLevel
        (50717, 3, 1, WHITE_LEVEL, True),                   # WhiteLevel
        (50721, 10, 9, srational(cm), True),                # ColorMatrix1
        (50728, 5, 3, rational(neutral_rgb), True),         # AsShotNeutral
        (50778, 3, 1, 21, True),                            # CalibrationIlluminant1 = D65
    ]
    tifffile.imwrite(path, raw, photometric=32803, compression=None, subfiletype=0,
                     extratags=extratags, metadata=None)
