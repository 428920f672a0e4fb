"""Camera calibration from ChArUco views, robust and with an honest report.

Stages (each callable alone):
  detect_charuco(grey, board)            one view -> Detection (calibration.detect)
  fit_camera(detections, size, model)    OpenCV's calibrateCameraExtended for one distortion model
  cross_validate(detections, size, model) held-out reprojection error, views left out in turn
  calibrate(images, board)               all of it -> CalibrationResult

The robust recipe: drop views with too few (or collinear) corners; fit once
with OpenCV's default 5-term model; drop views whose median corner error, and
then corners whose error, is far above the rest (median + 5 robust sigmas, via
the MAD); choose the
distortion model among k1k2 / k1k2k3 / rational by held-out error, taking the
simplest model within ``parsimony`` of the best (plain OpenCV always fits k3,
which trades off against k2 and extrapolates badly outside the covered area);
refit the chosen model and report.
"""
from __future__ import annotations

import datetime as _dt
import logging
import os
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..formats import Board, Camera, load_board
from .detect import Detection, _detector, detect_charuco

log = logging.getLogger("chladni_vision.calibration")

__all__ = ["MODELS", "CalibrationResult", "ViewReport", "ModelFit", "fit_camera", "cross_validate",
           "calibrate", "INTRINSIC_NAMES"]

#: Distortion models, simplest first. Tangential terms p1, p2 are free in all.
MODELS = ("k1k2", "k1k2k3", "rational")
#: Order of cv2.calibrateCameraExtended's stdDeviationsIntrinsics.
INTRINSIC_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6",
                   "s1", "s2", "s3", "s4", "tau_x", "tau_y")
_N_FREE = {"k1k2": 8, "k1k2k3": 9, "rational": 12}   # intrinsics each model fits

MIN_VIEWS = 3          # OpenCV's planar initialisation needs views of several poses
ADVISED_VIEWS = 10     # below this the report warns
ROBUST_K = 5.0         # outlier threshold: median + ROBUST_K * 1.4826 * MAD


def _flags(model: str) -> int:
    import cv2

    if model == "k1":  # first stage of a staged fit only
        return cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST
    if model == "k1k2":
        return cv2.CALIB_FIX_K3
    if model == "k1k2k3":
        return 0
    if model == "rational":
        return cv2.CALIB_RATIONAL_MODEL
    raise ValueError(f"unknown distortion model {model!r} (one of {', '.join(MODELS)})")


def _criteria():
    import cv2

    return (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)


def _cv_points(dets):
    obj = [np.ascontiguousarray(d.object_points, dtype=np.float32).reshape(-1, 1, 3) for d in dets]
    img = [np.ascontiguousarray(d.image_points, dtype=np.float32).reshape(-1, 1, 2) for d in dets]
    return obj, img


def _residuals(det: Detection, rvec, tvec, K, dist) -> np.ndarray:
    """(N, 2) reprojection residuals (projected - detected), px."""
    import cv2

    proj, _ = cv2.projectPoints(det.object_points, rvec, tvec, K, dist)
    return proj.reshape(-1, 2) - det.image_points


def _rms(res) -> float:
    res = np.asarray(res).reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum(res * res, axis=1)))) if len(res) else float("nan")


@dataclass
class ModelFit:
    """One distortion model fitted to a set of views."""

    model: str
    K: np.ndarray
    dist: np.ndarray
    rvecs: list
    tvecs: list
    rms_px: float
    std: dict                      # intrinsic name -> standard deviation (free parameters only)
    per_view_rms_px: np.ndarray
    residuals: list                # per view (N, 2) px

    def camera(self, image_size, **extra) -> Camera:
        return Camera(tuple(int(v) for v in image_size), self.K.copy(), self.dist.ravel().copy(),
                      self.rms_px, extra)


def fit_camera(detections, image_size, model: str = "k1k2", guess: ModelFit | None = None,
               extended: bool = True) -> ModelFit:
    """Fit one distortion model (``MODELS``) to the views with cv2.calibrateCameraExtended.

    ``guess`` starts from an earlier fit's intrinsics. Without one the fit is
    staged (k1 alone, then k1 k2, then the model): OpenCV's distortion-free
    initialisation followed by all terms at once can land in a false minimum
    with a wide-angle lens (seen: RMS 7 px instead of 0.1 px).
    Raises InputError for fewer than 2 views.
    """
    import cv2

    dets = list(detections)
    if len(dets) < 2:
        raise InputError(f"need at least 2 views to fit a camera, got {len(dets)}", field="detections")
    if guess is None and model != "k1":
        guess = fit_camera(dets, image_size, "k1", extended=False)
        if model != "k1k2":
            guess = fit_camera(dets, image_size, "k1k2", guess=guess, extended=False)
    flags = _flags(model)
    n_dist = 8 if model == "rational" else 5
    if guess is not None:
        K0 = guess.K.copy()
        d0 = np.zeros(n_dist)
        d0[:min(n_dist, guess.dist.size)] = guess.dist.ravel()[:n_dist]
        if model in ("k1", "k1k2"):
            d0[4] = 0.0
        if model == "k1":
            d0[1:] = 0.0
        flags |= cv2.CALIB_USE_INTRINSIC_GUESS
    else:
        K0, d0 = np.eye(3), np.zeros(n_dist)
    obj, img = _cv_points(dets)
    size = (int(image_size[0]), int(image_size[1]))
    if extended:
        rms, K, dist, rvecs, tvecs, std_i, _std_e, per_view = cv2.calibrateCameraExtended(
            obj, img, size, K0, d0, flags=flags, criteria=_criteria())
    else:
        rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(obj, img, size, K0, d0, flags=flags,
                                                         criteria=_criteria())
        std_i, per_view = None, None
    dist = np.asarray(dist, dtype=float).ravel()[:n_dist]
    residuals = [_residuals(d, r, t, K, dist) for d, r, t in zip(dets, rvecs, tvecs)]
    pv = (np.asarray(per_view, dtype=float).ravel() if per_view is not None
          else np.array([_rms(r) for r in residuals]))
    std = {}
    if std_i is not None:
        std_i = np.asarray(std_i, dtype=float).ravel()
        fixed = {"k3"} if model == "k1k2" else {"k2", "p1", "p2", "k3"} if model == "k1" else set()
        n_free_dist = 8 if model == "rational" else 5
        for name, s in zip(INTRINSIC_NAMES[:4 + n_free_dist], std_i):
            if name not in fixed:
                std[name] = float(s)
    return ModelFit(model, np.asarray(K, dtype=float), dist, [np.asarray(r).ravel() for r in rvecs],
                    [np.asarray(t).ravel() for t in tvecs], float(rms), std, pv, residuals)


def cross_validate(detections, image_size, model: str, full: ModelFit | None = None,
                   max_folds: int = 20, seed: int = 0):
    """Held-out reprojection error of a model: each fold of views is left out in turn.

    The intrinsics are fitted on the other views, the held-out view's pose is
    refitted (solvePnP, intrinsics fixed) and its residual kept: what is left
    is the error the intrinsics make on a view they did not see. With up to
    ``max_folds`` views this is leave-one-view-out. Returns (pooled RMS px,
    per-view held-out RMS px array).
    """
    import cv2

    dets = list(detections)
    n = len(dets)
    full = full if full is not None else fit_camera(dets, image_size, model, extended=False)
    n_folds = min(n, max_folds)
    fold = np.empty(n, int)
    fold[np.random.default_rng(seed).permutation(n)] = np.arange(n) % n_folds
    per_view = np.full(n, np.nan)
    sq_sum, count = 0.0, 0
    for f in range(n_folds):
        held = np.flatnonzero(fold == f)
        train = [dets[i] for i in np.flatnonzero(fold != f)]
        if len(train) < 2:
            continue
        fit = fit_camera(train, image_size, model, guess=full, extended=False)
        for i in held:
            d = dets[i]
            ok, rvec, tvec = cv2.solvePnP(d.object_points, d.image_points, fit.K, fit.dist,
                                          full.rvecs[i].copy(), full.tvecs[i].copy(), useExtrinsicGuess=True,
                                          flags=cv2.SOLVEPNP_ITERATIVE)
            res = _residuals(d, rvec, tvec, fit.K, fit.dist)
            per_view[i] = _rms(res)
            sq_sum += float(np.sum(res * res))
            count += len(res)
    return (float(np.sqrt(sq_sum / count)) if count else float("nan")), per_view


@dataclass
class ViewReport:
    """What happened to one input view."""

    name: str
    corners_detected: int
    corners_used: int = 0
    used: bool = False
    reason: str = ""               # why the view (or some corners) were dropped
    rms_px: float | None = None    # final fit, used corners
    cv_rms_px: float | None = None  # held out, chosen model

    def to_dict(self) -> dict:
        return {"file": self.name, "corners_detected": self.corners_detected, "corners_used": self.corners_used,
                "used": self.used, "reason": self.reason, "rms_px": self.rms_px, "cv_rms_px": self.cv_rms_px}


@dataclass
class CalibrationResult:
    """The outcome of ``calibrate``: falsy with a ``reason`` when no camera could be fitted."""

    ok: bool
    reason: str = ""
    camera: Camera | None = None
    board: Board | None = None
    image_size: tuple[int, int] | None = None
    model: str | None = None
    rms_px: float | None = None
    cv_rms_px: float | None = None
    model_scores: dict = field(default_factory=dict)     # model -> held-out RMS px
    std: dict = field(default_factory=dict)              # intrinsic -> standard deviation
    views: list = field(default_factory=list)            # ViewReport per input, input order
    corners_used: int = 0
    corners_rejected: int = 0
    opencv_plain_rms_px: float | None = None             # cv2 default model, all usable corners
    coverage: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    detections: list = field(default_factory=list)       # Detection per input, input order
    fit: ModelFit | None = None                          # final fit (used views only)
    used_index: list = field(default_factory=list)       # input indices of the used views
    used_masks: list = field(default_factory=list)       # per used view: bool mask of kept corners

    def __bool__(self) -> bool:
        return bool(self.ok)

    @property
    def views_used(self) -> int:
        return sum(v.used for v in self.views)

    @property
    def views_rejected(self) -> int:
        return len(self.views) - self.views_used

    def report_dict(self) -> dict:
        """The report fields written into camera.json."""
        from .. import __version__

        return {
            "model": self.model,
            "cv_rms_px": self.cv_rms_px,
            "cv_method": "leave-one-view-out" if self.views_used <= 20 else "20-fold over views",
            "model_selection_cv_rms_px": self.model_scores,
            "std": self.std,
            "views_used": self.views_used,
            "views_rejected": self.views_rejected,
            "corners_used": self.corners_used,
            "corners_rejected": self.corners_rejected,
            "opencv_plain_rms_px": self.opencv_plain_rms_px,
            "coverage": self.coverage,
            "warnings": list(self.warnings),
            "per_view": [v.to_dict() for v in self.views],
            "board": None if self.board is None else self.board.to_dict(),
            "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "tool": f"chladni-vision {__version__}",
        }


def _robust_threshold(values, floor_ratio: float, floor_px: float) -> float:
    """median + ROBUST_K robust sigmas (1.4826 MAD), at least floor_ratio x median and floor_px.

    The absolute floor keeps sub-0.3 px errors (good corners near the frame's
    edge, say) from being called outliers on very clean data.
    """
    v = np.asarray(values, dtype=float)
    med = float(np.median(v))
    mad = float(np.median(np.abs(v - med)))
    return max(med + ROBUST_K * 1.4826 * mad, floor_ratio * med, floor_px)


def _spans_plane(det: Detection, board: Board) -> bool:
    """True when the corners are not all on one board row or column (a planar fit needs 2-D spread)."""
    nx = board.squares_x - 1
    rows, cols = det.ids // nx, det.ids % nx
    return len(np.unique(rows)) >= 2 and len(np.unique(cols)) >= 2


def coverage_stats(points_px: np.ndarray, image_size, corner_frac: float = 1 / 6, grid=(12, 8)) -> dict:
    """How well corners cover the frame: fraction of grid cells hit, and which image corners are empty.

    A corner zone is the box of ``corner_frac`` of the width and height at
    each image corner.
    """
    w, h = image_size
    p = np.asarray(points_px, dtype=float).reshape(-1, 2)
    gx = np.clip((p[:, 0] / w * grid[0]).astype(int), 0, grid[0] - 1)
    gy = np.clip((p[:, 1] / h * grid[1]).astype(int), 0, grid[1] - 1)
    cells = np.zeros((grid[1], grid[0]), bool)
    cells[gy, gx] = True
    zx, zy = corner_frac * w, corner_frac * h
    zones = {"top-left": (p[:, 0] < zx) & (p[:, 1] < zy),
             "top-right": (p[:, 0] > w - 1 - zx) & (p[:, 1] < zy),
             "bottom-right": (p[:, 0] > w - 1 - zx) & (p[:, 1] > h - 1 - zy),
             "bottom-left": (p[:, 0] < zx) & (p[:, 1] > h - 1 - zy)}
    return {"grid_cells_covered": float(cells.mean()), "grid": list(grid),
            "corner_zone_frac": corner_frac,
            "empty_corner_zones": [k for k, m in zones.items() if not m.any()]}


def _as_detection(item, board: Board, cvb, index: int) -> Detection:
    from ..io import as_photo

    if isinstance(item, Detection):
        return item
    if isinstance(item, (str, os.PathLike)):
        name = str(item)
        grey = as_photo(item).grey()
    else:
        name = f"image {index}"
        grey = as_photo(item).grey()
    return detect_charuco(grey, board, name=name, _cv=cvb)


def calibrate(images, board, *, models=MODELS, min_corners: int = 8, reject_outliers: bool = True,
              parsimony: float = 0.02, max_folds: int = 20, seed: int = 0,
              progress=None) -> CalibrationResult:
    """Calibrate a camera from views of a ChArUco board.

    ``images``: paths, grey/BGR arrays, or Detection objects (mixable), all of
    one size. ``board``: Board, dict or board.json path. ``models``: the
    distortion models to choose from (``MODELS``). ``parsimony``: a simpler
    model wins when its held-out RMS is within this fraction of the best.
    Returns a CalibrationResult (falsy with a ``reason`` when there are too few
    usable views or corners). Raises InputError for unreadable images or
    views of different sizes.
    """
    import cv2

    board = load_board(board)
    models = tuple(models)
    for m in models:
        _flags(m)
    cvb = (board.cv_board(), None)
    cvb = (cvb[0], _detector(cvb[0]))
    items = list(images)
    if not items:
        raise InputError("no images given", field="images")
    dets: list[Detection] = []
    size = None
    for i, item in enumerate(items):
        d = _as_detection(item, board, cvb, i)
        if size is None:
            size, first = d.image_size, d.name
        elif d.image_size != size:
            raise InputError(f"image is {d.image_size[0]} x {d.image_size[1]} but {first} is "
                             f"{size[0]} x {size[1]}: calibrate views of one camera at one size", d.name)
        dets.append(d)
        if progress:
            progress(i, d)
    views = [ViewReport(d.name, len(d)) for d in dets]
    res = CalibrationResult(False, board=board, image_size=size, views=views, detections=dets)

    # 1. Views with too few or degenerate corners.
    usable = []
    for i, d in enumerate(dets):
        if len(d) == 0:
            views[i].reason = ("no board found" if d.n_markers == 0
                               else f"{d.n_markers} markers but no chessboard corners")
        elif len(d) < min_corners:
            views[i].reason = f"only {len(d)} corners (need {min_corners})"
        elif not _spans_plane(d, board):
            views[i].reason = "corners on a single board row or column"
        else:
            usable.append(i)
    if len(usable) < MIN_VIEWS:
        res.reason = (f"too few usable views: {len(usable)} of {len(dets)} show at least {min_corners} "
                      f"corners of the board (need {MIN_VIEWS}, advised {ADVISED_VIEWS}-20)")
        hint = _legacy_hint(dets, board, items)
        if hint:
            res.reason += "; " + hint
        return res

    # 2. One fit with OpenCV's default model: the plain baseline and the outlier screen.
    base = fit_camera([dets[i] for i in usable], size, "k1k2k3", extended=False)
    res.opencv_plain_rms_px = base.rms_px
    keep_views = list(usable)
    masks = {i: np.ones(len(dets[i]), bool) for i in usable}
    if reject_outliers and len(usable) > MIN_VIEWS:
        # Views first, by their median corner error: a view that is bad throughout (motion blur,
        # a bent board, another camera setting) scores high; a few bad corners do not make it so.
        errs = {i: _robust_view_errors(dets[i], base.K, base.dist, base.rvecs[k], base.tvecs[k])
                for k, i in enumerate(usable)}
        score = np.array([np.median(errs[i]) for i in usable])
        thr_v = _robust_threshold(score, floor_ratio=2.0, floor_px=0.15)
        bad = [i for i, e in zip(usable, score) if e > thr_v]
        if len(usable) - len(bad) >= MIN_VIEWS:
            for i in bad:
                views[i].reason = (f"median corner error {np.median(errs[i]):.2f} px far above the others "
                                   f"(threshold {thr_v:.2f} px)")
            keep_views = [i for i in usable if i not in bad]
        # Corners are judged against a refit without the bad views and the gross corner outliers,
        # whose pull on the intrinsics would otherwise push their good neighbours over the line.
        thr0 = _robust_threshold(np.concatenate([errs[i] for i in keep_views]), floor_ratio=3.0, floor_px=0.3)
        prov = [(_subset(dets[i], errs[i] <= thr0) if (errs[i] <= thr0).sum() >= 6 else dets[i])
                for i in keep_views]
        refit = fit_camera(prov, size, "k1k2k3", guess=base, extended=False)
        for k, i in enumerate(keep_views):
            errs[i] = _robust_view_errors(dets[i], refit.K, refit.dist, refit.rvecs[k], refit.tvecs[k])
        thr_c = _robust_threshold(np.concatenate([errs[i] for i in keep_views]), floor_ratio=3.0, floor_px=0.3)
        for i in keep_views:
            m = errs[i] <= thr_c
            if m.sum() >= min_corners and _spans_plane(_subset(dets[i], m), board):
                masks[i] = m
                if (~m).any():
                    views[i].reason = f"{int((~m).sum())} corners above {thr_c:.2f} px dropped"
    used = [_subset(dets[i], masks[i]) for i in keep_views]

    # 3. Choose the distortion model by held-out error.
    fits, scores, per_view_cv = {}, {}, {}
    for m in models:
        if _N_FREE[m] > 8 and sum(len(d) for d in used) < 4 * _N_FREE[m] + 6 * len(used):
            continue  # not enough corners to constrain the extra terms
        try:
            # Each model starts from the previous (simpler) one: a warm start in the same basin.
            prev = next((fits[p] for p in reversed(MODELS[:MODELS.index(m)]) if p in fits), None)
            fits[m] = fit_camera(used, size, m, guess=prev)
            if len(used) >= 4:
                scores[m], per_view_cv[m] = cross_validate(used, size, m, fits[m], max_folds, seed)
            else:
                scores[m], per_view_cv[m] = fits[m].rms_px, np.full(len(used), np.nan)
        except cv2.error as exc:  # a model that does not converge is not a candidate
            log.info("model %s failed: %s", m, str(exc).strip().splitlines()[-1])
    if not fits:
        res.reason = "the camera fit did not converge for any distortion model"
        return res
    finite = {m: s for m, s in scores.items() if np.isfinite(s)}
    best = min(finite.values()) if finite else None
    chosen = next(m for m in models if m in fits and (best is None or scores[m] <= best * (1 + parsimony)))
    fit = fits[chosen]

    # 4. Report.
    res.ok, res.model, res.fit = True, chosen, fit
    res.rms_px, res.cv_rms_px = fit.rms_px, scores[chosen] if np.isfinite(scores[chosen]) else None
    res.model_scores = {m: float(s) for m, s in scores.items()}
    res.std = fit.std
    res.used_index, res.used_masks = keep_views, [masks[i] for i in keep_views]
    for j, i in enumerate(keep_views):
        views[i].used = True
        views[i].corners_used = int(masks[i].sum())
        views[i].rms_px = float(fit.per_view_rms_px[j])
        cv = per_view_cv[chosen][j]
        views[i].cv_rms_px = float(cv) if np.isfinite(cv) else None
    res.corners_used = int(sum(len(d) for d in used))
    res.corners_rejected = int(sum(len(d) for d in dets) - res.corners_used)
    res.coverage = coverage_stats(np.concatenate([d.image_points for d in used]), size)
    res.warnings = _warnings(res, fit, len(dets))
    res.camera = fit.camera(size, **res.report_dict())
    return res


def _robust_view_errors(det: Detection, K, dist, rvec, tvec, rounds: int = 2) -> np.ndarray:
    """(N,) corner errors (px) of one view against a pose refitted without its worst corners.

    A least-squares pose is pulled by the view's own bad corners, which then
    inflate all its residuals; refitting the pose (intrinsics fixed) on the
    corners within 3x the median error (at least 0.5 px) undoes that.
    """
    import cv2

    rvec, tvec = np.array(rvec, dtype=float).ravel(), np.array(tvec, dtype=float).ravel()
    err = np.linalg.norm(_residuals(det, rvec, tvec, K, dist), axis=1)
    for _ in range(rounds):
        keep = err <= max(3.0 * float(np.median(err)), 0.5)
        if keep.sum() < 6 or keep.all():
            break
        _, rvec, tvec = cv2.solvePnP(det.object_points[keep], det.image_points[keep], K, dist, rvec, tvec,
                                     useExtrinsicGuess=True, flags=cv2.SOLVEPNP_ITERATIVE)
        err = np.linalg.norm(_residuals(det, rvec, tvec, K, dist), axis=1)
    return err


def _subset(d: Detection, mask) -> Detection:
    return Detection(d.name, d.image_size, d.ids[mask], d.image_points[mask], d.object_points[mask], d.n_markers)


def _warnings(res: CalibrationResult, fit: ModelFit, n_inputs: int) -> list:
    out = []
    n = res.views_used
    if n < ADVISED_VIEWS:
        out.append(f"only {n} usable views: {ADVISED_VIEWS}-20 views with the board tilted in different "
                   "directions and placed all over the frame give a reliable calibration")
    empty = res.coverage.get("empty_corner_zones", [])
    if empty:
        out.append(f"poor coverage: no corners near the {', '.join(empty)} corner(s) of the image; the "
                   "distortion there is extrapolated. Add views with the board in those corners")
    elif res.coverage.get("grid_cells_covered", 1.0) < 0.5:
        out.append(f"poor coverage: corners reach only {100 * res.coverage['grid_cells_covered']:.0f} % of the "
                   "frame; add views with the board near the edges")
    if res.cv_rms_px is not None and res.cv_rms_px > 1.5 * fit.rms_px + 0.02:
        out.append(f"cross-validation error {res.cv_rms_px:.3f} px is far above the fit error "
                   f"{fit.rms_px:.3f} px: the calibration does not predict views it has not seen (too few or "
                   "too similar views, a board that moved or bent, or changed focus/zoom)")
    rel = res.std.get("fx", 0.0) / max(fit.K[0, 0], 1e-9)
    if rel > 0.005:
        out.append(f"focal length uncertain (fx +- {100 * rel:.1f} %): tilt the board more (30-50 deg) in "
                   "several directions")
    if res.views_rejected > 0.3 * n_inputs:
        out.append(f"{res.views_rejected} of {n_inputs} views were not used (see the per-view table)")
    return out


def _legacy_hint(dets, board: Board, items) -> str:
    """When markers are found but no corners, the board's legacy_pattern flag is the usual culprit."""
    cand = [i for i, d in enumerate(dets) if d.n_markers >= 4 and len(d) < 8
            and not isinstance(items[i], Detection)][:3]
    if not cand:
        return ""
    from dataclasses import replace

    other = replace(board, legacy_pattern=not board.legacy_pattern)
    cvo = (other.cv_board(), None)
    found = [len(_as_detection(items[i], other, cvo, i)) for i in cand]
    if max(found) >= 8 and sum(found) > 2 * sum(len(dets[i]) for i in cand):
        flag = str(other.legacy_pattern).lower()
        return (f"with legacy_pattern {flag} the board is found ({max(found)} corners in one view): "
                f"set \"legacy_pattern\": {flag} in the board file")
    return ""
