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
    ss = 9  # odd: the supersampled kernels have a centre pixel (no half-sample shift)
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


def _psf_or_none(deg):
    """The PSF kernel of a Degradations, or None when it is (nearly) a delta."""
    if deg.defocus_px <= 0.05 and deg.motion_px <= 0.05 and deg.lens_blur_px <= 0.05:
        return None
    return psf_kernel(deg.defocus_px, deg.motion_px, deg.motion_angle_deg, deg.lens_blur_px)


def apply_psf(img: np.ndarray, deg) -> np.ndarray:
    """The lens PSF (defocus disc * motion line * lens Gaussian) on a full (h, w, c) image."""
    import cv2

    ker = _psf_or_none(deg)
    if ker is None:
        return img
    return cv2.filter2D(img, -1, ker, borderType=cv2.BORDER_REFLECT)


# RGGB sites (row, col phase) and the BGR channel sampled there.
BAYER_SITES = (((0, 0), 2), ((0, 1), 1), ((1, 0), 1), ((1, 1), 0))


def psf_mosaic(lin_bgr: np.ndarray, kernel) -> np.ndarray:
    """The PSF-blurred image sampled at the Bayer sites only: an (h, w) float32 mosaic.

    Exactly filter2D(lin_bgr, kernel) read at each site's channel, but computed per polyphase
    component (quarter-size images, kernels of half the width): a third of the work, since
    only one channel per pixel is ever needed. h and w must be even.
    """
    import cv2

    h, w, _ = lin_bgr.shape
    out = np.empty((h, w), np.float32)
    if kernel is None:
        for (sy, sx), ch in BAYER_SITES:
            out[sy::2, sx::2] = lin_bgr[sy::2, sx::2, ch]
        return out
    K = np.asarray(kernel, np.float32)
    c = K.shape[0] // 2
    phases = {}
    for (sy, sx), ch in BAYER_SITES:
        acc = None
        for ty in (0, 1):
            for tx in (0, 1):
                # Offsets u = 2p + ty - sy within [-c, c]; the sub-kernel rows are p_min..p_max.
                p0, p1 = -((c + ty - sy) // 2), (c - ty + sy) // 2
                q0, q1 = -((c + tx - sx) // 2), (c - tx + sx) // 2
                rows = 2 * np.arange(p0, p1 + 1) + ty - sy + c
                cols = 2 * np.arange(q0, q1 + 1) + tx - sx + c
                sub = K[np.ix_(rows, cols)]
                key = (ty, tx, ch)
                if key not in phases:
                    phases[key] = np.ascontiguousarray(lin_bgr[ty::2, tx::2, ch])
                f = cv2.filter2D(phases[key], -1, sub, anchor=(-q0, -p0), borderType=cv2.BORDER_REFLECT)
                acc = f if acc is None else cv2.add(acc, f)
        out[sy::2, sx::2] = acc
    return out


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


def sensor(lin_bgr: np.ndarray, deg, rng, light_bgr: np.ndarray, irradiance: np.ndarray | None = None,
           psf: bool = False):
    """Linear scene (h, w, 3) -> (raw uint16 RGGB mosaic, as-shot neutral (R, G, B) for the DNG).

    The scene radiance is lin_bgr * irradiance (h, w) (irradiance 1 when None); with psf=True
    lin_bgr is first blurred by the scene's PSF (psf_mosaic; the irradiance is smooth on its
    scale, so it multiplies after). Shot noise with a full well that shrinks with the gain
    ``deg.noise``, and read noise.
    """
    h, w, _ = lin_bgr.shape
    sens = SENSOR_RGB_SENS * light_bgr
    gain = deg.exposure / sens.max()
    ker = _psf_or_none(deg) if psf else None
    if ker is not None and ker.shape[0] > 11 and h % 2 == 0 and w % 2 == 0:
        # Wide kernels: filter2D would go through the DFT; per Bayer site is cheaper (exact).
        mosaic = psf_mosaic(lin_bgr, ker)
    else:
        import cv2

        src = lin_bgr if ker is None else cv2.filter2D(lin_bgr, -1, ker, borderType=cv2.BORDER_REFLECT)
        mosaic = np.empty((h, w), np.float32)
        for (dy, dx), ch in BAYER_SITES:
            mosaic[dy::2, dx::2] = src[dy::2, dx::2, ch]
    # RGGB: R at (0, 0), G at (0, 1) and (1, 0), B at (1, 1); BGR channel indices 2, 1, 0.
    # Gains per site, in DN above black (one pass with the irradiance, as a 2 x 2 pattern).
    dn = WHITE_LEVEL - BLACK_LEVEL
    site_gain = np.empty((2, 2), np.float32)
    for (dy, dx), ch in BAYER_SITES:
        site_gain[dy, dx] = sens[ch] * gain * dn
    if irradiance is not None and h % 2 == 0 and w % 2 == 0:
        g = irradiance.reshape(h // 2, 2, w // 2, 2) * site_gain[None, :, None, :]
        mosaic *= g.reshape(h, w)
        del g
    else:
        for (dy, dx), ch in BAYER_SITES:
            m = mosaic[dy::2, dx::2]
            if irradiance is not None:
                m *= irradiance[dy::2, dx::2]
            m *= site_gain[dy, dx]
    full_well = 12000.0 / max(deg.noise, 0.05)   # electrons at white
    read = 1.5e-4 * max(deg.noise, 0.05) ** 0.8 + 1e-4
    np.maximum(mosaic, 0, out=mosaic)
    # Shot + read noise, in DN: variance = signal * dn / full_well + (read * dn)^2.
    sd = mosaic * np.float32(dn / full_well)
    sd += np.float32((read * dn) ** 2)
    np.sqrt(sd, out=sd)
    sd *= rng.standard_normal((h, w), dtype=np.float32)
    mosaic += sd
    del sd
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

    bgr16 = cv2.cvtColor(raw, cv2.COLOR_BayerBG2BGR_EA)  # RGGB sensor, edge-aware
    wb = np.asarray(wb_bgr, dtype=np.float64)
    v = (np.arange(WHITE_LEVEL + 1, dtype=np.float64) - BLACK_LEVEL) / (WHITE_LEVEL - BLACK_LEVEL)
    out = np.empty(bgr16.shape, np.uint8)
    for c in range(3):
        lut = np.clip(np.rint(_tone(v * wb[c]) * 255.0), 0, 255).astype(np.uint8)
        out[..., c] = lut[bgr16[..., c]]
    if deg.sharpen > 0:
        blur = cv2.GaussianBlur(out, (0, 0), 1.2)
        out = cv2.addWeighted(out, 1.0 + deg.sharpen, blur, -deg.sharpen, 0.0)
    if deg.phone > 0:
        out = phone_look(out, deg.phone)
    return out


def phone_look(img: np.ndarray, strength: float) -> np.ndarray:
    """A hand-held phone's processing on a uint8 BGR image: chroma smoothing, luma noise
    reduction by coring (small local differences flattened: the waxy look that smears fine
    texture and faint sand), then strong sharpening that rings around edges and grains.
    """
    import cv2

    p = float(np.clip(strength, 0.0, 1.0))
    h, w = img.shape[:2]
    ycc = cv2.cvtColor(img, cv2.COLOR_BGR2YCrCb)
    Y, Cr, Cb = cv2.split(ycc)
    f = 4
    for c in (Cr, Cb):
        small = cv2.resize(c, (max(1, w // f), max(1, h // f)), interpolation=cv2.INTER_AREA)
        c[:] = cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)
    base = cv2.GaussianBlur(Y, (0, 0), 0.8 + 0.8 * p)
    diff = cv2.subtract(Y, base, dtype=cv2.CV_16S)
    thr = 2.0 + 6.0 * p
    d = np.arange(-255, 256, dtype=np.float32)
    cored = np.sign(d) * np.maximum(np.abs(d) - thr, 0.0) * (1.0 + thr / 64.0)
    lut = np.clip(np.rint(cored), -255, 255).astype(np.int16)
    Y2 = cv2.add(base, lut[diff + 255], dtype=cv2.CV_16S)
    # The unsharp mask's wide blur at half resolution (it only has to be smooth).
    half = cv2.resize(Y2.astype(np.float32), ((w + 1) // 2, (h + 1) // 2), interpolation=cv2.INTER_AREA)
    half = cv2.GaussianBlur(half, (0, 0), 0.5 * (1.4 + 1.2 * p))
    blur = cv2.resize(half, (half.shape[1] * 2, half.shape[0] * 2), interpolation=cv2.INTER_LINEAR)[:h, :w]
    amount = 0.8 + 1.2 * p
    Ys = cv2.addWeighted(Y2.astype(np.float32), 1.0 + amount, blur, -amount, 0.0)
    ycc = cv2.merge([np.clip(Ys, 0, 255).astype(np.uint8), Cr, Cb])
    return cv2.cvtColor(ycc, cv2.COLOR_YCrCb2BGR)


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
