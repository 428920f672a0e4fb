"""Overlay pictures: what the analysis found, drawn on the rectified plate and on the photo.

Drawing only (diagnostics live in the Result). Colours (BGR): rim green, measured nodal
circles and diameters orange, the identified mode's theoretical circles thin magenta, the
centre a cross; the label names the mode, the model and the confidence (or the status).

    >>> from chladni_vision.pipeline import run_stages
    >>> from chladni_vision.overlay import draw_overlay, save_overlay
    >>> st = run_stages("photo.jpg", rig="rig.json")
    >>> save_overlay("photo.overlay.png", draw_overlay(st))
"""
from __future__ import annotations

import math

import numpy as np

RIM = (60, 200, 60)
MEASURED = (0, 140, 255)
THEORY = (255, 0, 200)
TEXT = (255, 255, 255)
_N_PTS = 360  # points per drawn circle (mapped through the homography and the lens)


def _to_bgr8(image: np.ndarray) -> np.ndarray:
    import cv2

    a = np.asarray(image)
    if a.dtype != np.uint8:
        f = a.astype(np.float32)
        hi = float(np.percentile(f[:: max(1, f.shape[0] // 256), :: max(1, f.shape[1] // 256)], 99.9))
        a = np.clip(f * (255.0 / max(hi, 1e-6)), 0, 255).astype(np.uint8)
    if a.ndim == 2:
        a = cv2.cvtColor(a, cv2.COLOR_GRAY2BGR)
    elif a.shape[2] == 4:
        a = cv2.cvtColor(a, cv2.COLOR_BGRA2BGR)
    return np.ascontiguousarray(a)


def _result_dict(result) -> dict:
    return result.to_dict() if hasattr(result, "to_dict") else dict(result)


def label_text(result) -> str:
    """One line: '(m,n) model  conf 0.93' when ok, else the status word."""
    r = _result_dict(result)
    if r.get("status") == "ok":
        return f"({r.get('m')},{r.get('n')}) {r.get('model')}  conf {float(r.get('confidence') or 0):.2f}"
    counts = ""
    if r.get("nodal_diameters") is not None:
        counts = f"  [{r.get('nodal_diameters')} diam, {r.get('nodal_circles')} circ]"
    return f"{r.get('status')}{counts}"


def _theory_radii(r: dict) -> list[float]:
    if r.get("status") != "ok" or r.get("model") is None:
        return []
    pred = ((r.get("details") or {}).get("identify") or {}).get("predicted_radii_over_a")
    if pred is not None:  # the variant that was matched (e.g. a centre-held plate's hub)
        return list(pred)
    try:
        from .physics import get_mode

        return list(get_mode(r["model"], int(r["m"]), int(r["n"])).circle_radii_over_a)
    except (ValueError, RuntimeError, KeyError, TypeError):
        return []


def _shapes(r: dict, center, radius: float):
    """Polylines in a plate-like frame: (rim, measured circles, theory circles, diameters)."""
    t = np.linspace(0.0, 2.0 * math.pi, _N_PTS, endpoint=True)
    ring = np.c_[np.cos(t), np.sin(t)]
    c = np.asarray(center, dtype=float)
    rim = [c + radius * ring]
    meas = [c + float(q) * radius * ring for q in (r.get("circle_radii_over_a") or [])]
    theory = [c + float(q) * radius * ring for q in _theory_radii(r)]
    diam = []
    for ang in r.get("diameter_angles_deg") or []:
        u = np.array([math.cos(math.radians(ang)), math.sin(math.radians(ang))])
        s = np.linspace(-1.0, 1.0, 64)[:, None]
        diam.append(c + radius * s * u)
    return rim, meas, theory, diam


def _draw(img: np.ndarray, polylines_by_style, label: str, scale: float, cross_at=None) -> np.ndarray:
    import cv2

    th = max(1, int(round(2 * scale)))
    for pts_list, colour, width in polylines_by_style:
        for pts in pts_list:
            p = np.round(pts * 16).astype(np.int32).reshape(-1, 1, 2)  # 4 fractional bits: sub-px
            cv2.polylines(img, [p], False, colour, max(1, int(round(width * th))), cv2.LINE_AA, shift=4)
    if cross_at is not None:
        x, y = (int(round(v)) for v in cross_at)
        s = int(12 * scale)
        cv2.line(img, (x - s, y), (x + s, y), RIM, th, cv2.LINE_AA)
        cv2.line(img, (x, y - s), (x, y + s), RIM, th, cv2.LINE_AA)
    fs = 0.9 * scale
    (w, h), base = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, fs, th)
    cv2.rectangle(img, (0, 0), (w + 16, h + base + 16), (0, 0, 0), -1)
    cv2.putText(img, label, (8, h + 8), cv2.FONT_HERSHEY_SIMPLEX, fs, TEXT, th, cv2.LINE_AA)
    return img


def draw_top(top_image: np.ndarray, center_px, radius_px: float, result) -> np.ndarray:
    """The rectified top view (BGR copy) with rim, circles, diameters and the mode label."""
    r = _result_dict(result)
    img = _to_bgr8(top_image).copy()
    rim, meas, theory, diam = _shapes(r, center_px, float(radius_px))
    scale = max(img.shape[:2]) / 1200.0
    return _draw(img, [(rim, RIM, 1.0), (theory, THEORY, 0.5), (meas, MEASURED, 1.0), (diam, MEASURED, 1.0)],
                 label_text(r), scale, cross_at=center_px)


def draw_photo(photo_image: np.ndarray, img_from_plate, plate_radius: float, result, *,
               center=(0.0, 0.0), max_side: int | None = 1600) -> np.ndarray:
    """The original photo (reduced to ``max_side`` px) with the same shapes drawn through
    ``img_from_plate`` (plate frame -> input photo px, lens distortion included)."""
    import cv2

    r = _result_dict(result)
    img = _to_bgr8(photo_image)
    s = 1.0
    if max_side and max(img.shape[:2]) > max_side:
        s = max_side / max(img.shape[:2])
        img = cv2.resize(img, (round(img.shape[1] * s), round(img.shape[0] * s)), interpolation=cv2.INTER_AREA)
    else:
        img = img.copy()
    to_small = lambda p: (np.asarray(p) + 0.5) * s - 0.5  # noqa: E731 (pixel-centre convention)
    shapes = _shapes(r, center, float(plate_radius))
    mapped = [[to_small(img_from_plate(p)) for p in group] for group in shapes]
    rim, meas, theory, diam = mapped
    c_img = to_small(img_from_plate(np.asarray(center, float)[None]))[0]
    scale = max(img.shape[:2]) / 1200.0
    return _draw(img, [(rim, RIM, 1.0), (theory, THEORY, 0.5), (meas, MEASURED, 1.0), (diam, MEASURED, 1.0)],
                 label_text(r), scale, cross_at=c_img)


def _mapping_from_details(r: dict):
    """(img_from_plate, radius, center) rebuilt from result.details['mapping'], or None."""
    mp = (r.get("details") or {}).get("mapping")
    if not mp or mp.get("H_plate_from_img") is None or mp.get("radius") is None:
        return None
    from .formats import Camera
    from .rectify import Rectification

    cam = None
    if mp.get("camera"):
        c = mp["camera"]
        cam = Camera(tuple(c["image_size"]), np.asarray(c["K"], float), np.asarray(c["dist"], float))
    rect = Rectification(ok=True, method="mapping", H_plate_from_img=np.asarray(mp["H_plate_from_img"], float),
                         camera=cam, units=mp.get("units", "mm"),
                         radius_mm=None if mp.get("units") == "radius" else float(mp["radius"]),
                         center_mm=tuple(mp.get("center_mm", (0.0, 0.0))))
    return rect


def draw_overlay(result_or_stages, photo=None, *, top_radius_px: int | None = None) -> np.ndarray:
    """One BGR picture: the photo with the findings drawn back onto it (left) beside the
    rectified top view with the same drawn (right).

    ``result_or_stages``: a pipeline.Stages (everything at hand), or a Result / its dict with
    ``photo`` a path or an array (the mapping is rebuilt from ``result.details['mapping']``).
    Without a mapping (no plate found) the photo alone is returned with the status label.
    """
    import cv2

    from .rectify import top_view

    st = result_or_stages if hasattr(result_or_stages, "timings_ms") else None
    if st is not None:
        r = _result_dict(st.result)
        photo_img = st.photo.image if st.photo is not None else None
        rect = st.rect if st.rect else None
        top = st.top
    else:
        r = _result_dict(result_or_stages)
        if photo is None:
            raise ValueError("photo: a path or an array is needed to draw a Result")
        from .io import as_photo

        photo_img = as_photo(photo, color=True).image
        rect = _mapping_from_details(r)
        top = None
    if photo_img is None:
        raise ValueError("photo: the stages hold no decoded photo")
    if rect is None:
        img = _to_bgr8(photo_img)
        s = min(1.0, 1600 / max(img.shape[:2]))
        img = cv2.resize(img, (round(img.shape[1] * s), round(img.shape[0] * s)), interpolation=cv2.INTER_AREA)
        return _draw(img, [], label_text(r), max(img.shape[:2]) / 1200.0)
    if top is None or (photo_img.ndim == 3 and top.image.ndim == 2):
        from .pipeline import TOP_RADIUS_PX

        top = top_view(photo_img, rect, radius_px=top_radius_px or TOP_RADIUS_PX)
    right = draw_top(top.image, top.center_px, top.radius_px, r)
    # Reduce the photo to the top view's height before drawing, so both halves share line widths.
    side = round(max(photo_img.shape[:2]) * right.shape[0] / photo_img.shape[0])
    left = draw_photo(photo_img, rect.img_from_plate, rect.radius, r, center=rect.center_mm, max_side=side)
    s = right.shape[0] / left.shape[0]
    left = cv2.resize(left, (max(1, round(left.shape[1] * s)), right.shape[0]), interpolation=cv2.INTER_AREA)
    return np.hstack([left, right])


def save_overlay(path, image: np.ndarray) -> None:
    """Write ``image`` as PNG (or any cv2 format by suffix) atomically."""
    import cv2

    from ._atomic import write_bytes

    suffix = "." + str(path).rsplit(".", 1)[-1] if "." in str(path) else ".png"
    ok, buf = cv2.imencode(suffix, image)
    if not ok:
        raise OSError(f"{path}: cannot encode the overlay as {suffix}")
    write_bytes(path, buf.tobytes())
