"""``analyse()``: photo -> rectification -> top view -> sand mask -> nodal geometry -> mode.

Each stage is a pure function in its own module (rectify, segment, geometry, identify); this
module only composes them and turns every outcome into a :class:`~chladni_vision.result.Result`.
``run_stages()`` returns every intermediate (for notebooks, overlays and benchmarks);
``analyse()`` returns only the Result.

    >>> from chladni_vision.pipeline import run_stages
    >>> st = run_stages("photo.jpg", rig="rig.json")
    >>> st.top.image, st.sand.mask, st.geometry.circles, st.identification.alternatives

Exceptions: only ChladniError subclasses, for unreadable photos and invalid rig / camera
files (and a camera whose image size is not an exact scaling of the photo's). A photo that is
read but shows no plate, no pattern or no clean mode is a Result with a non-ok status.
"""
from __future__ import annotations

import functools
import os
import time
from dataclasses import dataclass, field, replace

import numpy as np

from . import result as R
from .result import Result

#: Rim radius in the top view, px. An 801 px top view resolves r/a to ~1.3e-3 per pixel, far
#: below the circles' widths, and keeps the warp and the polar analysis cheap.
TOP_RADIUS_PX = 400


@dataclass
class Stages:
    """Every intermediate of one analysis; stages that did not run are None."""

    photo: object = None            # io.Photo (grey unless colour was needed)
    rig: object = None              # formats.Rig or None
    camera: object = None           # formats.Camera scaled to the photo, or None
    rect: object = None             # rectify.Rectification
    ring: object = None             # ring.RingEvidence (clamp ring round the rim)
    top: object = None              # rectify.TopView
    sand: object = None             # segment.SandMask
    geometry: object = None         # geometry.NodalGeometry
    pattern: object = None          # verify.PolarEvidence (the pattern check's polar evidence)
    measurement: object = None      # identify.Measurement
    identification: object = None   # identify.Identification
    result: Result | None = None
    timings_ms: dict = field(default_factory=dict)


def load_inputs(photo, rig=None, camera=None, *, color: bool = False):
    """(Photo, Rig | None, Camera | None): decode the photo once, validate the files, and scale
    the camera to the photo (FormatError naming the camera file when it is no exact scaling)."""
    from .formats import load_camera, load_rig
    from .io import as_photo

    rig_obj = None if rig is None else load_rig(rig)
    cam_obj = None if camera is None else load_camera(camera)
    ph = as_photo(photo, color=color)
    if cam_obj is not None:
        cam_path = camera if isinstance(camera, (str, os.PathLike)) else None
        cam_obj = cam_obj.scaled_to(ph.size, path=cam_path)
    return ph, rig_obj, cam_obj


def _rect_status(rect, rig, grey=None) -> tuple:
    """(status, error sentence) of a failed rectification.

    ``Rectification.status`` when the rectify package sets one. Otherwise: markers that were
    not found -> no_markers; a rim search that found nothing circular -> not_circular when the
    photo shows a straight-edged outline (two long straight edges meeting at an angle: a square
    or rectangular plate, :func:`straight_edges`), else no_plate (nothing plate-like at all).
    With a rig that declares a circular plate, a rim not found is no_plate.
    """
    st = getattr(rect, "status", None)
    reason = rect.reason or "the plate was not found"
    if st:
        return st, reason
    circular_rig = rig is not None and rig.plate.shape == "circle"
    if rig is not None and (rig.markers is not None or rig.board is not None) and rect.method != "rim":
        return R.STATUS_NO_MARKERS, reason
    if "not circular" in reason.lower() and not circular_rig and grey is not None:
        segs = straight_edges(grey)
        if _has_corner(segs):
            return R.STATUS_NOT_CIRCULAR, (f"not circular: the photo shows a straight-edged outline "
                                           f"({len(segs)} long straight edges) and no circular rim")
        why = reason.split(":", 1)[1].strip() if reason.lower().startswith("not circular:") else reason
        # (the real square-plate photos: cropped to the plate, no edge is left to find)
        return R.STATUS_NO_PLATE, (f"no plate found: {why}; no straight-edged outline either (a photo "
                                   f"cropped to the plate shows no edge: leave a margin round the "
                                   f"plate, or give a rig with markers)")
    return R.STATUS_NO_PLATE, reason


def straight_edges(grey, *, max_side: int = 512, min_length: float = 0.25):
    """Long straight edges in a photo, (N, 4) segments x0 y0 x1 y1 in photo px: Canny and
    probabilistic Hough on a copy reduced to ``max_side`` px, segments >= ``min_length`` of its
    short side. The outline of a square or rectangular plate; noise, sand and a bare table give
    none (~10-30 ms)."""
    import cv2
    import numpy as np

    from .rectify import as_grey8

    g = as_grey8(grey, "grey")
    h, w = g.shape
    s = max(1.0, max(h, w) / float(max_side))
    small = cv2.resize(g, (max(8, round(w / s)), max(8, round(h / s))), interpolation=cv2.INTER_AREA) \
        if s > 1 else g
    small = cv2.GaussianBlur(cv2.medianBlur(small, 5), (0, 0), 1.5)
    short = min(small.shape)
    lines = cv2.HoughLinesP(cv2.Canny(small, 20, 60), 1, np.pi / 360, threshold=max(8, int(0.15 * short)),
                            minLineLength=min_length * short, maxLineGap=0.02 * short)
    return np.zeros((0, 4)) if lines is None else lines.reshape(-1, 4).astype(float) * s


def _has_corner(segs, min_angle_deg: float = 30.0) -> bool:
    """Two long edges at >= min_angle_deg to each other: the sides of a polygon (one straight
    edge alone is a table's or a sheet's edge)."""
    import numpy as np

    if len(segs) < 2:
        return False
    ang = np.degrees(np.arctan2(segs[:, 3] - segs[:, 1], segs[:, 2] - segs[:, 0])) % 180.0
    d = np.abs(ang[:, None] - ang[None, :])
    return bool(np.any(np.minimum(d, 180.0 - d) >= min_angle_deg))


def _file_name(photo) -> str | None:
    if isinstance(photo, (str, os.PathLike)):
        return os.path.basename(os.fspath(photo))
    return getattr(photo, "path", None) and os.path.basename(photo.path)


def _plate_block(rect, rig) -> dict:
    radius_mm = rect.radius_mm
    if radius_mm is None and rig is not None and rig.plate.shape == "circle":
        radius_mm = rig.plate.radius_mm
    c = rect.plate_center_px
    return {"shape": "circle",
            "center_px": None if c is None else [round(float(c[0]), 2), round(float(c[1]), 2)],
            "radius_px": None if rect.plate_radius_px is None else round(float(rect.plate_radius_px), 2),
            "radius_mm": None if radius_mm is None else float(radius_mm)}


def _mapping_details(rect) -> dict:
    """What overlay.draw_overlay needs to draw on the photo without re-running the stages."""
    cam = rect.camera
    return {"H_plate_from_img": rect.H_plate_from_img.tolist(), "units": rect.units,
            "radius": rect.radius, "center_mm": list(rect.center_mm),
            "camera": None if cam is None else {"image_size": list(cam.image_size), "K": cam.K.tolist(),
                                                "dist": list(map(float, cam.dist))}}


#: Grey contrast (sand side over mirror side, segment's details["contrast"]) below which a
#: photo's colour is looked at: iso-luminant coloured sand measures 1.3-3 in grey.
COLOUR_CHECK_CONTRAST = 3.0

#: A colour segmentation replaces the grey one when its contrast is this many times grey's
#: (quick set: colour wins that helped came at 2.2-13x, those that hurt at 1.09-1.15x, and
#: two that hurt at 2-23x from JPEG chroma blocks that no ratio tells apart).
COLOUR_WIN_RATIO = 1.25
#: A grey reading with no clean mode or a confidence below this looks at colour afterwards
#: (when it was not looked at already): grey contrast can be high for reasons other than sand
#: (a specular streak, plate texture) while the coloured sand itself is faint in grey.
COLOUR_RETRY_BELOW = 0.3


def _colour_gain(photo, top) -> float | None:
    """segment.colour_gain on a reduced colour copy of the photo (a path: a reduced decode; an
    array: resized), over the plate disc to 0.85 a; None when no colour copy can be had."""
    import cv2
    import numpy as np

    from .io import read_reduced_colour
    from .segment import colour_gain

    t = np.linspace(0.0, 2.0 * np.pi, 64, endpoint=False)
    c, r = np.asarray(top.center_px, float), 0.85 * float(top.radius_px)
    pts = np.c_[c[0] + r * np.cos(t), c[1] + r * np.sin(t), np.ones_like(t)]
    q = pts @ np.linalg.inv(top.H_top_from_img).T
    q = q[:, :2] / q[:, 2:]
    rad_img = float(np.sqrt(abs(cv2.contourArea(q.astype(np.float32))) / np.pi))
    k = 8 if rad_img >= 400 else 4 if rad_img >= 200 else 2   # >= 50 px plate radius reduced
    if isinstance(photo, np.ndarray):
        img = photo if photo.ndim == 3 else None
        if img is not None:
            img = cv2.resize(img, (max(1, img.shape[1] // k), max(1, img.shape[0] // k)),
                             interpolation=cv2.INTER_AREA)
    else:
        img = read_reduced_colour(photo, k)
    if img is None:
        return None
    mask = np.zeros(img.shape[:2], np.uint8)
    cv2.fillPoly(mask, [np.round((q + 0.5) / k - 0.5).astype(np.int32)], 1)
    g = colour_gain(img, mask > 0, 0.03 * rad_img / k)
    return None if not np.isfinite(g) else g


def run_stages(photo, rig=None, camera=None, *, models=None, top_radius_px: float = TOP_RADIUS_PX,
               identify_kw: dict | None = None, polarity_check: str = "auto") -> Stages:
    """Run every stage; never raises for a photo that was read (see the module docstring).

    photo: path, io.Photo or array (grey or BGR); rig, camera: paths, dicts or loaded objects;
    models: candidate model names (default physics.CIRCULAR_MODELS); top_radius_px: rim radius
    of the top view; identify_kw: more keyword arguments for identify.identify;
    polarity_check: "auto" reads the sand both ways (heavy sand on the nodes, powder on the
    antinodes) only when segmentation's polarity is unsure (:func:`polarity_unsure`) and keeps
    the reading whose mode explains the pattern better; "always" / "never" for diagnostics.
    """
    if polarity_check not in ("auto", "always", "never"):
        raise ValueError(f"polarity_check: expected auto, always or never, got {polarity_check!r}")
    t_all = time.perf_counter()
    st = Stages()
    tm = st.timings_ms

    def lap(name, t0):
        tm[name] = round((time.perf_counter() - t0) * 1e3, 2)

    t0 = time.perf_counter()
    st.photo, st.rig, st.camera = load_inputs(photo, rig, camera)
    lap("read", t0)
    res = Result(file=_file_name(photo))
    st.result = res

    def finish(status=None, error=None):
        if status is not None:
            res.status, res.error = status, error
        tm["total"] = round((time.perf_counter() - t_all) * 1e3, 2)
        res.details["timings_ms"] = dict(tm)
        return st

    if st.rig is not None and st.rig.plate.shape != "circle" and st.rig.markers is None \
            and st.rig.board is None:
        return finish(R.STATUS_NOT_CIRCULAR,
                      f"the rig's plate is a {st.rig.plate.shape}; only circular plates are analysed")

    from .rectify import rectify, top_view

    grey = st.photo.grey()
    t0 = time.perf_counter()
    focal_px = None
    if st.camera is None and isinstance(photo, (str, os.PathLike)):
        # No camera file: the photo's own EXIF focal length (when it has one) constrains the
        # rim's pose better than rectify's default guess.
        focal_px = _exif_focal_px(photo, grey.shape[1::-1])
        if focal_px is not None:
            res.details["focal_px_exif"] = round(float(focal_px), 1)
    # Colour is decoded only when a stage needs it (the rim search after grey failed, coloured
    # sand), and then once for both.
    colour_photo = functools.lru_cache(maxsize=1)(lambda: _colour_photo(photo, st.photo))
    st.rect = _rectify(rectify, grey, st.rig, st.camera, focal_px,
                       colour=lambda: _bgr_or_none(colour_photo()))
    lap("rectify", t0)
    rect = st.rect
    res.rectification = rect.summary()
    if not rect:
        status, why = _rect_status(rect, st.rig, grey)
        return finish(status, _sentence(why))
    res.plate = _plate_block(rect, st.rig)
    res.details["mapping"] = _mapping_details(rect)
    if rect.details:
        res.details["rectify"] = {k: v for k, v in rect.details.items() if _small(v)}
    if st.rig is not None and st.rig.plate.shape != "circle":
        res.plate["shape"] = st.rig.plate.shape
        return finish(R.STATUS_NOT_CIRCULAR,
                      f"the rig's plate is a {st.rig.plate.shape}; only circular plates are analysed")

    t0 = time.perf_counter()
    st.ring = ring_cue(grey, rect)
    lap("ring", t0)
    res.details["ring"] = {"present": st.ring.present, "probability": _round(st.ring.probability, 3),
                           "score": _round(st.ring.score, 3), "outer_over_a": _round(st.ring.outer_over_a, 4)}

    t0 = time.perf_counter()
    st.top = top_view(grey, rect, radius_px=top_radius_px)
    lap("top_view", t0)

    from .segment import segment

    t0 = time.perf_counter()
    seg_image = st.top.image      # the image segmented (the colour top view, when colour won)
    st.sand = segment(seg_image, st.top.center_px, st.top.radius_px)
    # Coloured sand of about the plate's brightness: grey shows no sand, or only weak contrast
    # (texture and noise pass the threshold). Only then look at colour: a small reduced decode
    # first (or the colour already in memory) says whether colour holds more contrast than grey,
    # and only then the full colour decode and a second segmentation.
    has_path = isinstance(photo, (str, os.PathLike))
    can_colour = has_path or st.photo.is_color

    colour_segmented = False

    def colour_sand(force=False):
        """The gain test on a reduced colour copy (recorded in ``tm``) and, when it passes (or
        ``force``), the colour top view segmented: (sand, top view image), or (None, None). Keep
        the colour sand only when :func:`colour_wins`."""
        nonlocal colour_segmented
        from .segment import COLOUR_GAIN_MIN

        gain = _colour_gain(photo if has_path else st.photo.image, st.top)
        tm["colour_gain"] = None if gain is None else round(gain, 3)
        if not (force or (gain is not None and gain >= COLOUR_GAIN_MIN)):
            return None, None
        top_c = top_view(colour_photo().image, rect, radius_px=top_radius_px).image
        colour_segmented = True
        return segment(top_c, st.top.center_px, st.top.radius_px), top_c

    def colour_wins(sand_c):
        """Whether colour sets the sand off better than grey: segment's own contrast (sand side
        over its mirror side), whatever the colours are called. Colour must win clearly: its
        axis was picked on this photo as the most one-sided of all, grey's was not."""
        c_grey = float(st.sand.details.get("contrast", 0.0)) if st.sand else 0.0
        c_col = float(sand_c.details.get("contrast", 0.0))
        tm["grey_contrast"], tm["colour_contrast"] = round(c_grey, 3), round(c_col, 3)
        return bool(sand_c) and c_col > COLOUR_WIN_RATIO * c_grey

    no_sand = not st.sand and getattr(st.sand, "wants_color", False)
    weak = bool(st.sand) and st.sand.details.get("contrast", float("inf")) < COLOUR_CHECK_CONTRAST
    if (no_sand or weak) and can_colour:
        sand_c, top_c = colour_sand(force=no_sand)
        if sand_c is not None and (colour_wins(sand_c) or not st.sand):
            st.sand, seg_image = sand_c, top_c
            tm["colour"] = True
    retried = False
    if not st.sand and isinstance((st.sand.details or {}).get("sand_brighter"), bool):
        # No contrast on the side segmentation took for the sand: the other side may hold it.
        # Powder over most of the plate with its nodal lines bare shows no excess over a
        # background that is itself powder, and the bare lines are then the contrast; or the
        # brightness call was wrong. Read the other brightness, as the sand.
        other = segment(seg_image, st.top.center_px, st.top.radius_px,
                        sand_brighter=not st.sand.details["sand_brighter"])
        if other:
            first_reason = st.sand.reason
            st.sand, retried = other, True
    lap("segment", t0)
    res.particles = getattr(st.sand, "particles", None)
    res.details["segment"] = {"coverage": _round(getattr(st.sand, "coverage", None), 4)}
    if not st.sand:
        return finish(getattr(st.sand, "status", None) or R.STATUS_NO_PATTERN,
                      getattr(st.sand, "reason", None) or "no sand pattern was found on the plate")

    def read_both_ways(sand, image, timed=True):
        """The segmentation's reading, and the other polarity's when that is unsure: (kept
        reading, whether the other won, details["polarity"] or None). ``timed``: record the
        geometry / identify / polarity_check timings (the colour retry has its own)."""
        t0 = time.perf_counter()
        first = _read(sand, st.top, st.ring, models, identify_kw)
        if timed:
            lap("geometry", t0)       # geometry + identify of the segmentation's own reading
            tm["identify"] = first.identify_ms
            tm["geometry"] = round(tm["geometry"] - first.identify_ms, 2)
        if not (polarity_check == "always" or (polarity_check == "auto" and polarity_unsure(sand, first))):
            return first, False, None
        t0 = time.perf_counter()
        rings = sand_ring_duty(sand, st.top) if sand.particles == "nodes" else None
        if polarity_check == "auto" and _narrow_rings(rings):
            if timed:
                lap("polarity_check", t0)
            return first, False, {"segment": sand.particles, "kept": sand.particles,
                                  "ring_duty": _round(rings[0], 4), "readings": [first.summary()]}
        other = _read(_other_sand(sand, image, st.top), st.top, st.ring, models, identify_kw)
        if timed:
            lap("polarity_check", t0)
        keep = first if _narrow_rings(rings) else better_reading(first, other)
        return keep, keep is other, {"segment": sand.particles, "kept": keep.sand.particles,
                                     "readings": [r.summary() for r in (first, other)]}

    reading, switched, pol = read_both_ways(st.sand, seg_image)
    # Coloured sand that grey showed with good contrast (a highlight or texture, not the sand,
    # made it) but whose reading gave no mode, or only a doubtful one: colour is looked at now,
    # after the fact, so only photos that failed in grey pay for it. Colour must win as above,
    # and then give a clean mode that explains its own evidence better than grey's reading did.
    # The gain test is skipped here: it reads one-sided fine-scale deviations, which broad
    # powder mounds and sand on a plate's texture need not show (fresh hard0014, blue sand on
    # black steel: gain 1.01 with the pattern five times as visible in colour; read right at
    # 0.999 once colour is looked at).
    if not colour_segmented and can_colour \
            and (not _clean(reading) or reading.identification.confidence < COLOUR_RETRY_BELOW):
        t0 = time.perf_counter()
        sand_c, top_c = colour_sand(force=True)
        if sand_c:
            r_c, sw_c, pol_c = read_both_ways(sand_c, top_c, timed=False)
            if colour_wins(sand_c) and _clean(r_c) \
                    and (not _clean(reading) or r_c.pattern_score > reading.pattern_score):
                reading, switched, pol, seg_image = r_c, sw_c, pol_c, top_c
                tm["colour"] = True     # (after the fact: "colour_retry" holds its cost)
        lap("colour_retry", t0)
    if pol is not None:
        res.details["polarity"] = pol
    if reading.rim is not None:
        res.details["powder_rim"] = reading.rim
    st.sand, st.geometry, st.pattern = reading.sand, reading.geometry, reading.pattern
    st.measurement, st.identification = reading.measurement, reading.identification
    res.particles = st.sand.particles
    geom = st.geometry
    if retried:
        res.details["segment"]["brightness_retry"] = True
        # The other side must show nodal lines of its own: a blank plate's shading or rim
        # shadow passes segmentation too, and with no line the answer would be a fundamental
        # read from the rim alone.
        if not (geom and (getattr(geom, "circles", None) or getattr(geom, "diameters", None))):
            res.details["segment"]["brightness_retry"] = "no lines"
            return finish(R.STATUS_NO_PATTERN, first_reason or "no sand pattern was found on the plate")
    _concentric_rim(st, res)      # rim-only: the plate centre from the nodal circles
    _fill_geometry(res, geom)
    if not geom:
        return finish(getattr(geom, "status", None) or R.STATUS_NO_PATTERN,
                      getattr(geom, "reason", None) or "no nodal lines were found in the sand")
    ident = st.identification
    res.details["identify"] = ident.details()
    res.m, res.n, res.model = ident.m, ident.n, ident.model
    # The former product of hand-set factors (x0.5 after a polarity switch, the contrast factor)
    # is kept as evidence only, for comparison: the fitted model found no gain in either.
    from . import confidence as C
    from .identify import contrast_factor

    legacy = float(ident.confidence) * (POLARITY_SWITCH_CONFIDENCE if switched else 1.0) \
        * contrast_factor(st.sand.details.get("contrast"))
    ev = C.evidence(ident, contrast=st.sand.details.get("contrast"), switched=switched, polarity=pol,
                    colour=bool(tm.get("colour")), rect_method=st.rect.method, legacy=legacy,
                    rect_details=st.rect.details)
    # The reported confidence is the fitted model's P(right | evidence) (confidence.py); a
    # reading that is no clean mode keeps identify's "don't trust" guess confidence (<= 0.1).
    p_right = C.predict(ev)
    if retried:     # a second guess at the brightness: as sure as such guesses were measured
        p_right = min(p_right, BRIGHTNESS_RETRY_CONFIDENCE)
    res.confidence = round(p_right if ident else min(float(ident.confidence), p_right), 4)
    res.details["confidence"] = {"p_right": round(p_right, 4), "features": C.features(ev, C.load_model()["features"]),
                                 "evidence": ev}
    res.alternatives = ident.alternatives
    if ident.nodal_diameters is not None:
        res.nodal_diameters = ident.nodal_diameters
    if not ident:
        return finish(ident.status, _sentence(ident.reason) or "no single mode fits the pattern")
    return finish()


# ----------------------------------------------------- rim-only centre from concentric circles

def _concentric_rim(st: Stages, res: Result) -> None:
    """Rim-only rectifications: the nodal circles are concentric with the rim. Without a camera
    file the rim's pose assumed a focal length, which biases the plate centre (~1.3 mm at 30
    deg): the circles' ridges (read in the first top view, mapped back to the photo) and the
    rim's conic fix the vanishing line and the centre with no camera. With a camera file each
    circle's own pose puts the centre where the circles' is, wherever sand heaped on the rim or
    a shadow pulled the rim's edge (rectify.concentric). When they agree with the rim, the
    rectification, plate and mapping blocks are replaced; geometry stays as measured in the
    first top view (the centre moves by ~1 % of the radius at most).
    ``details["concentric"]`` says what was used or why not."""
    rect, geom = st.rect, st.geometry
    if not geom or rect.method != "rim" or not getattr(geom, "circles", None):
        return
    t0 = time.perf_counter()
    from .geometry import nodal_evidence
    from .rectify.concentric import nodal_circle_points, rectify_concentric

    width = (getattr(geom, "details", {}) or {}).get("line_width_over_a", 0.03)
    pts = nodal_circle_points(nodal_evidence(st.sand), st.top, geom.circles,
                              diameters_deg=[d.angle_deg for d in geom.diameters], width_over_a=width)
    fit = rectify_concentric(rect, pts, image_size=st.photo.size)
    res.details["concentric"] = {"used": bool(fit), "reason": fit.reason,
                                 **{k: v for k, v in fit.details.items() if _small(v) or isinstance(v, dict)}}
    if fit:
        st.rect = fit.rect
        res.rectification = fit.rect.summary()
        res.plate = _plate_block(fit.rect, st.rig)
        res.details["mapping"] = _mapping_details(fit.rect)
        res.details["rectify"] = {k: v for k, v in fit.rect.details.items() if _small(v)}
    st.timings_ms["concentric"] = round((time.perf_counter() - t0) * 1e3, 2)


def analyse(photo, rig=None, camera=None, **kw) -> Result:
    """Analyse one photo: ``chladni_vision.analyse(path_or_array, rig=None, camera=None)``.

    Returns a Result (``to_dict()`` is the ``chladni analyse --json`` object, docs/formats.md);
    raises ChladniError only for unreadable or invalid inputs. Keyword arguments go to
    :func:`run_stages`.
    """
    return run_stages(photo, rig, camera, **kw).result


# ------------------------------------------------------------------------------ polarity

_OTHER = {"nodes": "antinodes", "antinodes": "nodes"}


@dataclass
class Reading:
    """Geometry and identification of one polarity reading of the sand (identification and
    pattern None when geometry found no nodal lines)."""

    sand: object
    geometry: object
    pattern: object = None
    measurement: object = None
    identification: object = None
    identify_ms: float = 0.0
    #: powder only: the mound-field scores of the free-edge and nodal-rim readings and which
    #: was kept (None when the rim band changed nothing)
    rim: dict | None = None

    @property
    def pattern_score(self) -> float:
        """The pattern check's correlation of the best mode's nodal lines with this reading's
        nodal evidence; -inf when no mode was identified."""
        ident = self.identification
        ps = None if ident is None else ident.pattern_score
        return float("-inf") if ps is None else float(ps)

    @property
    def mound_score(self) -> float | None:
        """A powder reading's verify.mound_scores of its best mode (None for heavy sand or no
        mode)."""
        ident = self.identification
        return None if ident is None else (ident.evidence or {}).get("mound_score")

    def summary(self) -> dict:
        """particles, status, (m, n) (the best guess when not a clean mode), pattern score, label
        posterior and (powder) mound score: what details["polarity"] reports of each reading."""
        ident = self.identification
        out = {"particles": self.sand.particles, "status": getattr(self.geometry, "status", None) or "no_pattern",
               "m": None, "n": None, "pattern_score": None, "label_posterior": None, "mound_score": None}
        if ident is not None:
            g = ident.best_guess or {}
            out.update(status=ident.status, m=ident.m if ident else g.get("m"), n=ident.n if ident else g.get("n"),
                       pattern_score=_round(ident.pattern_score, 4),
                       label_posterior=_round(ident.label_posterior, 4), mound_score=_round(self.mound_score, 4))
        return out


def _read(sand, top, ring, models, identify_kw) -> Reading:
    """geometry.measure, then (when it found nodal lines) the pattern check's polar evidence
    and identify.identify, on one reading of the sand. Powder on the antinodes is read twice
    when the rim band changes its evidence: with the rim as a free edge's antinode (powder
    against it is a mound) and as a node (:func:`_powder_rim_reading`)."""
    first = _read_once(sand, top, ring, models, identify_kw)
    if sand.particles != "antinodes" or (sand.details or {}).get("rim_antinode") is not None:
        return first
    return _powder_rim_reading(first, top, ring, models, identify_kw)


#: The nodal-rim reading of powder replaces the free-edge one when its mode's mound field
#: (geometry.mound_field_score) beats the other's by more than this: a tie is no evidence
#: (0.414 against 0.417 dropped a free plate's true outer circle in an independent render;
#: dev and dev2 lose nothing, dev easy0026 is right with it).
RIM_NODE_MARGIN = 0.01


def _reading_label(reading):
    """(model, m, n, phi_deg) of a reading's mode (its best guess when no clean mode), or None."""
    ident = reading.identification
    if ident is None:
        return None
    if ident:
        return ident.model, ident.m, ident.n, ident.pattern_phi_deg
    g = ident.best_guess or {}
    if g.get("model") is None:
        return None
    return g["model"], g["m"], g["n"], ident.pattern_phi_deg


def _powder_rim_reading(first: Reading, top, ring, models, identify_kw) -> Reading:
    """Powder: is the rim an antinode (a free edge, powder against it) or a node (clamped or
    supported, bare)? The rim band rarely says (a free edge's rim powder is mostly beyond the rim
    margin, a clamped plate's edge, bevel or shadow looks alike there), and the two readings put
    the outer nodal circle differently (free: midway to the rim; node: none, the band open to the
    rim). Both are read, and the one whose mode explains the powder itself better is kept: the
    rank correlation of the density with the mode's |w| (geometry.mound_field_score), one map for
    both readings (each reading's pattern score is on its own evidence, which favours the reading
    that drew its own lines). Returns ``first`` when the rim band changed nothing."""
    from .geometry import mound_field_score, nodal_evidence

    sand = first.sand
    node_sand = replace(sand, details={**(sand.details or {}), "rim_antinode": False})
    e_free = nodal_evidence(sand)           # read-only; the cache's next entry does not touch it
    if np.array_equal(nodal_evidence(node_sand), e_free):
        return first
    second = _read_once(node_sand, top, ring, models, identify_kw)

    def score(reading):
        lab = _reading_label(reading)
        return -1.0 if lab is None else mound_field_score(sand.density, sand.plate_mask, top.center_px,
                                                          top.radius_px, *lab)

    s_free, s_node = score(first), score(second)
    keep = second if s_node > s_free + RIM_NODE_MARGIN else first
    keep.rim = {"free_edge": round(s_free, 4), "nodal_rim": round(s_node, 4),
                "kept": "nodal_rim" if keep is second else "free_edge"}
    return keep


def _read_once(sand, top, ring, models, identify_kw) -> Reading:
    """geometry.measure, then (when it found nodal lines) the pattern check's polar evidence
    and identify.identify, on one reading of the sand."""
    from .bolt import centre_disc
    from .geometry import measure, nodal_evidence
    from .identify import Measurement, identify
    from .physics import CIRCULAR_MODELS
    from .verify import mound_scores, pattern_scores, polar_evidence, two_mode_fit

    geom = measure(sand, top.center_px, top.radius_px)
    out = Reading(sand, geom)
    if not geom:
        return out
    t0 = time.perf_counter()
    width = (getattr(geom, "details", {}) or {}).get("line_width_over_a", 0.03)
    out.pattern = polar_evidence(nodal_evidence(sand), sand.plate_mask, top.center_px, top.radius_px, width)
    out.measurement = Measurement.from_geometry(geom)
    if ring is not None and ring.probability is not None:
        out.measurement.clamp_ring = ring.probability
    if not out.measurement.centre_bolt and getattr(top, "image", None) is not None:
        # A bolt head in the grey image (bolt.py), on either side of the plate's level: one on the
        # sand's side that geometry's own test missed passes the disc's sharp round edge and
        # uniform inside, which a sand heap does not have. Measured on the seven benchmark sets
        # (both sides against the sandless side only): bolts seen on centre-held plates 42 -> 53 %,
        # on other plates' m = 2 modes 8.7 -> 10.4 %, on the rest 1.4 -> 2.4 % (identify's
        # BOLT_HIT / BOLT_FALSE kept at 0.35 / 0.02); exact +2 (a heavy (0, 2), a powder (6, 2)
        # that was confident wrong), no answer lost, free-edge naming +1 on dev2 and on fresh.
        disc = centre_disc(top.image, top.center_px, top.radius_px, None)
        if disc:
            out.measurement.centre_bolt = True
            geom.details["centre_disc_over_a"] = disc.radius_over_a
    # Powder: every label is also judged on the powder's own map (identify.MOUND_WEIGHT).
    mound = None
    if sand.particles == "antinodes":
        mound = functools.partial(mound_scores, polar_evidence(sand.density, sand.plate_mask, top.center_px,
                                                               top.radius_px))
    out.identification = identify(out.measurement, models=models or CIRCULAR_MODELS,
                                  verifier=functools.partial(pattern_scores, out.pattern),
                                  two_mode=functools.partial(two_mode_fit, out.pattern), mound=mound,
                                  **(identify_kw or {}))
    out.identify_ms = round((time.perf_counter() - t0) * 1e3, 2)
    return out


def _other_sand(sand, image, top):
    """The sand read with the other polarity: segmentation again with the polarity forced (powder
    gets its own background, the plate's envelope, so its wide mounds come out whole; heavy sand
    the local one), or only the label swapped when that finds no sand."""
    from .segment import segment

    other = segment(image, top.center_px, top.radius_px, particles=_OTHER[sand.particles])
    return other if other else replace(sand, particles=_OTHER[sand.particles])


#: Confidence ceiling of an answer read after the brightness retry (the sand taken as the other
#: side of the plate's level when the first side showed no contrast): measured 3 right of 7
#: answered on dev2, held-out and the independent renderer (a heavy sand whose brightness was
#: misjudged, powder covering a plate with its nodal lines bare), too few to fit a probability.
BRIGHTNESS_RETRY_CONFIDENCE = 0.5
#: Nodal lines thinner than this (segment's details["width_over_a"], twice the median half
#: width of the sand) are lines, never powder mounds (which fill much of the gap between two
#: nodal lines: >= 0.04 a on every powder render measured): no second reading for them.
THIN_LINES_OVER_A = 0.035
#: Pattern score (verify.pattern_scores' correlation) that the other reading's clean mode must
#: reach to replace the first one.
POLARITY_TRUST = 0.2
#: A heavy-sand reading of wide lines is taken as it is only from this pattern score on: below
#: it the powder reading is tried too (powder read as heavy sand finds a mode in its mounds that
#: scores 0.2-0.35 on the benchmark renders, one whose mode is right scores more).
POLARITY_CHECK_BELOW = 0.35
#: How much higher the other reading's pattern score must be to replace a reading that did give
#: a clean mode: a powder reading replaces heavy sand's by a little (the powder evidence scores a
#: heavy-sand photo below its sand reading, 0.07-0.6 lower on every benchmark render), heavy sand
#: replaces powder's only by much (a powder pattern read as heavy sand also finds some mode in
#: its mounds, e.g. 0.55-0.64 on two held-out renders).
POLARITY_SWITCH_MARGIN = 0.3
POLARITY_SWITCH_MARGIN_TO_POWDER = 0.05
#: Factor on the confidence of a mode found in the other reading: P(label | reading) times a
#: polarity that was in doubt (two competing readings, no calibrated prior between them).
POLARITY_SWITCH_CONFIDENCE = 0.5


def _clean(reading) -> bool:
    return reading.identification is not None and bool(reading.identification)


def polarity_unsure(sand, reading) -> bool:
    """Whether to read the sand with the other polarity too. Always for powder: segmentation's
    "antinodes" is the doubtful call (powder is right 41-45 % of the time, and the distance
    evidence between mounds also finds a mode in the bare plate between heavy-sand lines). For
    heavy sand only when its lines are as wide as powder mounds (>= THIN_LINES_OVER_A) and its
    reading explains the pattern poorly (no clean mode, or a pattern score below
    POLARITY_CHECK_BELOW). Photos of thin lines or a clear mode pay nothing."""
    if sand.particles == "antinodes":
        return True
    if _clean(reading) and reading.pattern_score >= POLARITY_CHECK_BELOW:
        return False
    return float(sand.details.get("width_over_a", 1.0)) >= THIN_LINES_OVER_A


def sand_ring_duty(sand, top) -> tuple[float, int]:
    """segment's ring test on a heavy-sand reading: (width over spacing of the radial profile's
    rings, number of rings); NaN with fewer than two rings."""
    from .segment import _ring_duty

    return _ring_duty(sand.density, sand.plate_mask, top.center_px, float(top.radius_px))


def _narrow_rings(rings) -> bool:
    """Heavy sand beyond doubt: >= 2 rings narrower than NARROW_RING_DUTY of their spacing (a
    powder mound fills a large part of the gap between two nodal circles). The powder reading of
    such sand finds a mode in the bare plate between the rings (dev rim0011: clamped membrane
    (1, 4) read as (0, 4))."""
    return rings is not None and rings[1] >= 2 and rings[0] < NARROW_RING_DUTY


#: Ring duty (width over spacing, segment._ring_duty) below which heavy sand is beyond doubt and
#: no powder reading is made. Stricter than segment's own polarity rule (RING_DUTY_NODES = 0.23):
#: the project's powder renders measure >= 0.25, but the independent renderer's powder mound
#: rings 0.21-0.22, where heavy-sand rings reach too (0.07-0.22), so in that band both readings
#: are made and compared, the powder one judged on its own map (identify.MOUND_MIN). Measured
#: (0.23 -> 0.18): the seven project sets unchanged (also at 0.12), the independent renderer's
#: nodal counts +2 (two (0, 3) powder photos), one of its powder (5, 3) now a (5, 4).
NARROW_RING_DUTY = 0.18


def better_reading(first: Reading, second: Reading) -> Reading:
    """The segmentation's reading (``first``) unless ``second`` gives a clean mode whose pattern
    score reaches POLARITY_TRUST and beats first's: by anything when first gave no clean mode;
    when it did, by POLARITY_SWITCH_MARGIN_TO_POWDER for a powder ``second``, by
    POLARITY_SWITCH_MARGIN for a heavy-sand one. A powder pattern's valleys follow its mode's
    nodal lines and its mounds do not, and vice versa for heavy sand."""
    if not _clean(second) or second.pattern_score < POLARITY_TRUST:
        return first
    margin = 0.0
    if _clean(first):
        margin = POLARITY_SWITCH_MARGIN_TO_POWDER if second.sand.particles == "antinodes" \
            else POLARITY_SWITCH_MARGIN
    return second if second.pattern_score > first.pattern_score + margin else first


# ------------------------------------------------------------------------------ helpers

def _exif_focal_px(path, size):
    try:
        from .rectify import focal_px_from_exif
    except ImportError:
        return None
    f = focal_px_from_exif(path, size)
    return f if f is not None and f > 0 else None


def _rectify(rectify, grey, rig, camera, focal_px, colour=None):
    if focal_px is None:
        return rectify(grey, rig=rig, camera=camera, colour=colour)
    return rectify(grey, rig=rig, camera=camera, focal_px=focal_px, colour=colour)


def _colour_photo(photo, ph):
    """The photo in colour: ``ph`` itself when it is colour, else a colour decode of the photo
    file (still grey for a grey file); None for a grey array."""
    if ph.is_color:
        return ph
    if isinstance(photo, (str, os.PathLike)):
        from .io import read_photo

        return read_photo(photo, color=True)
    return None


def _bgr_or_none(colour):
    """The BGR image of a colour Photo, None otherwise (what the rim's colour search takes)."""
    return colour.image if colour is not None and colour.is_color else None


def ring_cue(grey, rect):
    """ring.RingEvidence for the plate of ``rect``: the cheap polar check of the photo round the
    rim; a rim-only rectification whose rim is a clamp ring's inner edge (rectify.rim reports
    ``ring_outer_px``) counts as a ring seen."""
    from .ring import RingEvidence, clamp_ring_evidence

    ev = clamp_ring_evidence(grey, rect)
    d = rect.details or {}
    if rect.method == "rim" and d.get("ring_outer_px") is not None:
        p = max(ev.probability or 0.0, 0.9)
        ev = RingEvidence(True, probability=p, score=ev.score, outer_over_a=ev.outer_over_a,
                          details={**ev.details, "rim_detector": True})
    return ev


def _fill_geometry(res: Result, geom) -> None:
    circles = list(getattr(geom, "circles", []) or [])
    diameters = list(getattr(geom, "diameters", []) or [])
    if getattr(geom, "m", None) is not None:
        res.nodal_diameters = int(geom.m)
    res.nodal_circles = len(circles)
    res.circle_radii_over_a = sorted(round(float(c.radius_over_a), 5) for c in circles)
    res.diameter_angles_deg = sorted(round(float(d.angle_deg) % 180.0, 3) for d in diameters)
    res.details["geometry"] = {
        "phi_deg": _round(getattr(geom, "phi_deg", None), 3),
        "m_scores": {int(k): _round(v, 4) for k, v in (getattr(geom, "m_scores", {}) or {}).items()},
        "rim_is_nodal": getattr(geom, "rim_is_nodal", None),
        "centre_blob": getattr(geom, "centre_blob", None),
        # a bolt or hub: geometry's (in the sand density) or bolt.centre_disc's (grey image)
        "centre_bolt_over_a": _round(getattr(geom, "centre_bolt_radius_over_a", None)
                                     or (getattr(geom, "details", None) or {}).get("centre_disc_over_a"), 4),
        "angular_purity": _round(getattr(geom, "angular_purity", None), 4),
        "circles": [{k: _round(getattr(c, k, None), 5) for k in
                     ("radius_over_a", "radius_std_over_a", "ellipticity", "center_offset_over_a",
                      "coverage", "strength")} for c in sorted(circles, key=lambda c: c.radius_over_a)],
        "diameters": [{k: _round(getattr(d, k, None), 4) for k in ("angle_deg", "strength", "coverage")}
                      for d in diameters],
    }
    if not geom and getattr(geom, "reason", None):
        res.details["geometry"]["reason"] = geom.reason


def _round(v, nd):
    try:
        return None if v is None else round(float(v), nd)
    except (TypeError, ValueError):
        return v


def _small(v) -> bool:
    """Keep JSON-friendly scalars and short lists in details (no arrays of pixels)."""
    if isinstance(v, (str, int, float, bool)) or v is None:
        return True
    if isinstance(v, (list, tuple)):
        return len(v) <= 16 and all(isinstance(x, (str, int, float, bool)) or x is None for x in v)
    return False


def _sentence(reason: str | None) -> str | None:
    if not reason:
        return None
    reason = reason[0].upper() + reason[1:]
    return reason if reason.endswith(".") else reason + "."
