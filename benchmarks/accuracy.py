"""Accuracy of ``chladni_vision.analyse`` on rendered photos with ground truth (issue 6).

    python benchmarks/accuracy.py --quick          # ~200 photos of 2.4 MP, a few minutes on 2 cores
    python benchmarks/accuracy.py --heldout        # the same groups, other seeds: confirms what --quick tuned
    python benchmarks/accuracy.py --full           # ~1100 photos, mostly 12 MP: one to two hours
    python benchmarks/accuracy.py --recipe synthetic/bench_hard.toml --out /tmp/hard

Renders a suite of recipes (synthetic/*.toml, seeded, so the same photos every time), analyses
every photo in parallel (--workers processes, OpenCV single-threaded in each), compares each
result with its truth file and writes to --out (default benchmarks/results/accuracy-SUITE):

  accuracy.md                 the tables: issue-4 targets, condition groups, top confusions
  summary.json                the same numbers for tracking (plus the machine and the command)
  cases.jsonl                 one compact line per photo (truth, answer, errors, conditions)
  confusion.png               confusion of m, of the interior-circle count and of the model
  accuracy_vs_conditions.png  exact (m, n) rate against tilt, noise and sand density
  worst/NN_STEM.jpg           overlays (chladni_vision.overlay) of the worst cases

Each photo is analysed as a user would: with its rig file (markers, or only the plate for the
rim-only cases) and its camera file. Metrics (docs/benchmarks.md): the exact (m, n) rate in the
truth model's convention; nodal counts (diameters and interior circles, model-free); nodal
radii error over a (when the circle count is right); diameter angle error in degrees, each
measured diameter against the nearest true one modulo 180 (the m-fold symmetry), only when
rectified by markers (the rim alone fixes no orientation); plate centre error (px, photo frame)
and radius error (%); confident wrong answers: a wrong (m, n) whose confidence is at least the
5th percentile of the right answers' confidences (issue 4 wants none); visibility d' of the
truth pattern in each photo, from the photo and its truth only, with the exact rate by
visibility and over the legible photos (d' >= VIS_LEGIBLE) as an extra view beside the targets.
"""
from __future__ import annotations

import argparse
import json
import functools
import math
import os
import shutil
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402

SYNTH = C.REPO / "synthetic"
FREE_EDGE = ("free-plate", "centre-held-plate")

ISSUE4_GROUPS = ("bench_easy", "bench_hard", "bench_rim", "bench_bolted", "bench_superpos")


def _redraw(seed0: int, count: int = 40, superpos_count: int = 16) -> list:
    """The issue-4 groups drawn with seeds seed0, seed0 + 1, ... (count photos each)."""
    return [(name, {"seed": seed0 + i, "count": superpos_count if name == "bench_superpos" else count})
            for i, name in enumerate(ISSUE4_GROUPS)]


# name -> [(recipe, overrides)]; overrides: count, image_size, limit, repeat.
SUITES = {
    "quick": [("bench_grid", {}), ("bench_easy", {}), ("bench_hard", {}), ("bench_rim", {}),
              ("bench_bolted", {}), ("bench_superpos", {})],
    "full": [("full", {}), ("bench_easy", {"count": 120, "image_size": [4000, 3000]}),
             ("bench_hard", {"count": 120, "image_size": [4000, 3000]}),
             ("bench_rim", {"count": 120, "image_size": [4000, 3000]}),
             ("bench_bolted", {"count": 80, "image_size": [4000, 3000]}),
             ("bench_superpos", {"count": 48, "image_size": [4000, 3000]})],
    # The quick suite's groups drawn again with other seeds: tune on quick, confirm here.
    "heldout": _redraw(962),
    # Drawn once more with seeds nobody has looked at: for a final confirmation only, never tuning.
    "fresh": _redraw(972),
    # Fresh was looked at in the fourth round (its misses read by category): fresh2 is the new
    # unseen set, for the final confirmation only.
    "fresh2": _redraw(992),
    # A larger development set (seeds 982-986, 60 per group): tune here on many photos at once,
    # so a rule must help a group, not one photo; confirm on heldout and fresh.
    "dev": _redraw(982, count=60, superpos_count=24),
    # Session five: a second development set (seeds 1012-1016) so a rule is tuned on 500+ photos,
    # and fresh3 (seeds 1002-1006), unseen, for the final check after fresh2 was used to choose.
    "dev2": _redraw(1012, count=60, superpos_count=24),
    "fresh3": _redraw(1002),
    # Session six: fresh3 was read photo by photo while comparing changes, so fresh4 (seeds
    # 1022-1026) is the unseen set, run once at the end.
    "fresh4": _redraw(1022),
    "tiny": [(r, {"limit": 1, "image_size": [640, 480]}) for r in
             ("bench_grid", "bench_easy", "bench_rim", "bench_bolted")],
}

#: The suite flags, in --help order (each one a key of SUITES).
SUITE_HELP = {
    "quick": "the quick suite (default): ~200 photos of 2.4 MP",
    "full": "the full suite: synthetic/full.toml and larger groups, mostly 12 MP",
    "heldout": "the quick suite's groups with other seeds (~180 photos): confirm what quick tuned",
    "fresh": "the same groups with seeds never tuned on (~180 photos): a final check",
    "fresh2": "seeds 992-996 (~180 photos), unseen: the final check since fresh was read",
    "dev2": "a second development set, seeds 1012-1016",
    "fresh3": "seeds 1002-1006 (~180 photos): unseen until session six compared changes on it",
    "fresh4": "unseen set for the final check (seeds 1022-1026): never tune on it",
    "dev": "a larger development set (~260 photos, seeds 982-986): tune here",
    "tiny": "4 small photos: a smoke test of the benchmark itself",
}

# Issue 4 "Accuracy and speed to reach": (label, group, metric, op, target).
TARGETS = [
    ("markers, tilt <= 20, moderate noise: exact (m, n)", "easy", "exact", ">=", 0.98),
    ("markers, tilt <= 40, distortion + camera, sparse, wide, strong noise: exact (m, n)", "hard", "exact",
     ">=", 0.92),
    ("rim only, the same hard conditions: exact (m, n)", "rim", "exact", ">=", 0.85),
    ("centre-held free-edge plates: nodal counts right", "bolted", "counts", ">=", 0.90),
    ("centre-held free-edge plates: model named a free-edge plate", "bolted", "free_edge", ">=", 0.90),
    ("median nodal radius error (over a), m <= 6, n <= 4", "target range", "radius_med", "<=", 0.005),
    ("median diameter angle error (deg), m <= 6, n <= 4", "target range", "angle_med", "<=", 1.0),
    ("wrong (m, n) with confidence >= p5 of right ones (share of wrong)", "single modes", "confident_wrong_share",
     "<=", 0.0),
]


# ------------------------------------------------------------------------------ rendering

def load_suite(args) -> list[dict]:
    """Recipes (loaded dicts, overrides applied) of the chosen suite or of --recipe files."""
    from chladni_vision.synthetic.dataset import load_recipe

    if args.recipe:
        items = [(p, {}) for p in args.recipe]
    else:
        items = SUITES[args.suite]
        if args.group:
            items = [it for it in items if Path(str(it[0])).stem.removeprefix("bench_") in args.group]
            if not items:
                raise SystemExit(f"--group: none of {args.group} in the {args.suite} suite")
    recs = []
    for name, over in items:
        path = Path(name) if str(name).endswith(".toml") else SYNTH / f"{name}.toml"
        rec = load_recipe(path)
        over = dict(over)
        limit = over.pop("limit", None)
        if args.limit is not None:
            limit = args.limit if limit is None else min(limit, args.limit)
        rec.update(over)
        if args.size:
            rec["image_size"] = list(args.size)
        rec["_limit"] = limit
        recs.append(rec)
    return recs


def _group_name(rec) -> str:
    n = rec["name"]
    return n[len("bench_"):] if n.startswith("bench_") else n


def render_suite(recs, data_dir: Path, workers: int) -> list[dict]:
    """Render (or reuse) each recipe into data_dir/<name>; returns the index rows + paths."""
    from chladni_vision.synthetic.dataset import render_dataset

    cases = []
    for rec in recs:
        folder = data_dir / rec["name"]
        meta = {k: v for k, v in rec.items() if not k.startswith("_")}
        meta["_limit"] = rec["_limit"]
        stamp = folder / "bench-recipe.json"
        idx = folder / "index.csv"
        if not (idx.exists() and stamp.exists() and json.loads(stamp.read_text()) == json.loads(
                json.dumps(meta, default=str))):
            t0 = time.perf_counter()
            done = [0]

            def progress(row, _n=rec["name"]):
                done[0] += 1
                if done[0] % 10 == 0:
                    C.eprint(f"  rendered {done[0]} of {_n}")

            clean = {k: v for k, v in rec.items() if k != "_limit"}
            idx = render_dataset(clean, folder, limit=rec["_limit"], workers=workers, progress=progress)
            C.write_json(stamp, meta)
            C.eprint(f"rendered {rec['name']}: {done[0]} photos in {time.perf_counter() - t0:.0f} s")
        import csv

        with open(idx, newline="", encoding="utf-8") as fh:
            for row in csv.DictReader(fh):
                stem = row["stem"]
                cases.append({"group": _group_name(rec), "stem": stem, "photo": str(folder / row["file"]),
                              "rig": str(folder / f"{stem}.rig.json"),
                              "camera": str(folder / f"{stem}.camera.json"),
                              "truth": str(folder / f"{stem}.truth.json")})
    return cases


# ------------------------------------------------------------------------------ analysis

def _init_worker() -> None:
    import cv2

    cv2.setNumThreads(1)  # one process per core: OpenCV's own threads would only contend
    # Import the stages now, so the first photo's time is not the imports'.
    from chladni_vision import geometry, identify, pipeline, rectify, segment  # noqa: F401
    from chladni_vision.rectify import rim  # noqa: F401


def analyse_case(case: dict) -> dict:
    """Analyse one photo; never raises (a crash is a benchmark result too)."""
    from chladni_vision.errors import ChladniError
    from chladni_vision.pipeline import analyse

    t0 = time.perf_counter()
    try:
        res = analyse(case["photo"], rig=case["rig"], camera=case.get("camera")).to_dict()
    except ChladniError as exc:
        res = {"status": getattr(exc, "status", "invalid_input"), "error": str(exc)}
    except Exception as exc:  # a bug in the analysis: record it, go on
        res = {"status": "crash", "error": f"{type(exc).__name__}: {exc}"}
    keep = {k: res.get(k) for k in ("status", "m", "n", "model", "confidence", "nodal_diameters", "nodal_circles",
                                     "circle_radii_over_a", "diameter_angles_deg", "plate", "rectification",
                                     "particles", "error")}
    keep["timings_ms"] = (res.get("details") or {}).get("timings_ms")
    keep["confidence_evidence"] = ((res.get("details") or {}).get("confidence") or {}).get("evidence")
    keep["seconds"] = time.perf_counter() - t0
    # Legibility of the photo, from the photo and its truth only (never the analysis's output).
    t1 = time.perf_counter()
    try:
        with open(case["truth"], encoding="utf-8") as fh:
            vis = visibility(case["photo"], json.load(fh))
    except Exception as exc:  # noqa: BLE001 - a measure of the photo must not stop the benchmark
        vis = Visibility(None, None, reason=f"{type(exc).__name__}: {exc}")
    return {**case, "result": keep, "visibility": vis, "visibility_ms": 1000 * (time.perf_counter() - t1)}


def analyse_all(cases, workers: int) -> list[dict]:
    t0 = time.perf_counter()
    out = []
    if workers <= 1 or len(cases) <= 1:
        _init_worker()
        for c in cases:
            out.append(analyse_case(c))
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_init_worker) as ex:
            for i, r in enumerate(ex.map(analyse_case, cases, chunksize=1)):
                out.append(r)
                if (i + 1) % 20 == 0:
                    C.eprint(f"  analysed {i + 1} of {len(cases)}")
    C.eprint(f"analysed {len(cases)} photos in {time.perf_counter() - t0:.0f} s ({workers} workers)")
    return out


# ------------------------------------------------------------------------------ visibility

VIS_GRID = 256        # top-view side (px) over the plate's diameter: 1 px = a / 128
VIS_R_RANGE = (0.05, 0.94)  # centre (lines converge) and rim (edge, frame) left out
VIS_BG_SIGMA = 0.08   # background (light gradient, vignetting) scale, over a
VIS_LEGIBLE = 3.0     # d' at and above which a person reads the pattern (docs/benchmarks.md)
VIS_EDGES = [0.0, 1.5, 3.0, 6.0, math.inf]


@dataclass(frozen=True)
class Visibility:
    """Contrast-to-noise of the truth pattern in a photo; falsy (d_prime None) with a reason."""
    d_prime: float | None          # best colour axis, unsigned
    d_prime_grey: float | None     # grey, signed: > 0 when the sand is brighter than the plate
    n_on: int = 0
    n_off: int = 0
    reason: str = ""

    def __bool__(self) -> bool:
        return self.d_prime is not None


@functools.lru_cache(maxsize=256)
def _radial_table(model, m, n, hub_ratio, nu=0.3, size=2049):
    """(mode, r, R(r)) on [0, 1]; cached: the same modes come back photo after photo."""
    from chladni_vision import physics

    kw = {} if model in physics.MEMBRANE_MODELS else {"nu": nu}
    if hub_ratio is not None:
        kw["hub_ratio"] = hub_ratio
    mode = physics.get_mode(model, int(m), int(n), **kw)
    rr = np.linspace(0.0, 1.0, size)
    return mode, rr, physics.radial_shape(mode, rr)


def truth_masks(truth: dict, grid: int = VIS_GRID) -> tuple[np.ndarray, np.ndarray] | None:
    """(on, off) boolean masks of the top view (grid x grid over [-a, a]^2, plate frame axes)
    where the truth mode's sand lies and where it does not: heavy sand within 0.4 line widths
    of a nodal line / farther than 1.5 widths; powder where the lobe-normalised |u| > 0.85 /
    < 0.5. None for superpositions and non-circular plates (no single template)."""
    sc = truth["scene"]
    if not truth.get("single_mode", True) or truth["plate"].get("shape", "circle") != "circle":
        return None
    mode, rr, R = _radial_table(truth["model"], truth["m"], truth["n"], sc.get("hub_ratio"), sc.get("nu", 0.3))
    c = (np.arange(grid) + 0.5) / grid * 2 - 1
    X, Y = np.meshgrid(c, c)
    r = np.hypot(X, Y)
    th = np.arctan2(Y, X) - math.radians(sc.get("phi_deg") or 0.0)
    m = int(truth["m"])
    cm, sm = np.cos(m * th), np.sin(m * th)
    lo, hi = VIS_R_RANGE
    inner = max(lo, (sc.get("hub_ratio") or 0.0) + 0.03,
                ((sc.get("look") or {}).get("bolt_mm") or 0.0) / truth["plate"]["radius_mm"] + 0.03)
    keep = (r >= inner) & (r <= hi)
    rc = np.minimum(r, 1.0)
    if sc["sand"]["particles"] == "antinodes":
        # Powder gathers at every antinode: each lobe of R (between nodal circles) peaks at 1.
        edges = np.concatenate([[0.0], mode.circle_radii_over_a, [1.0 + 1e-9]])
        lobe = np.clip(np.searchsorted(edges, rr, side="right") - 1, 0, len(edges) - 2)
        peak = np.maximum(np.array([np.abs(R[lobe == k]).max(initial=0.0) for k in range(len(edges) - 1)]), 1e-6)
        A = np.abs(np.interp(rc, rr, R / peak[lobe]) * cm)
        return keep & (A > 0.85), keep & (A < 0.5)
    dR = np.gradient(R, rr)
    Rv, dRv = np.interp(rc, rr, R), np.interp(rc, rr, dR)
    grad = np.hypot(dRv * cm, m * Rv * sm / np.maximum(r, 1e-3))
    d = np.abs(Rv * cm) / np.maximum(grad, 1e-9)  # distance to the nearest nodal line, over a
    w = float(sc["sand"]["line_width_over_a"])
    return keep & (d < 0.4 * w), keep & (d > 1.5 * w)


def _plate_to_image(truth: dict, pts_mm: np.ndarray) -> np.ndarray:
    """Plate points (mm, z = 0) to photo px: through the lens (distortion) when the truth has the
    pose and camera, else through the undistorted homography H_img_from_plate."""
    import cv2

    pose, cam = truth.get("camera_pose"), (truth.get("scene") or {}).get("camera")
    if pose and cam:
        p3 = np.column_stack([pts_mm, np.zeros(len(pts_mm))]).astype(np.float64)
        out, _ = cv2.projectPoints(p3, np.asarray(pose["rvec"], float), np.asarray(pose["t_cam_from_plate_mm"], float),
                                   np.asarray(cam["camera_matrix"], float), np.asarray(cam["dist_coeffs"], float))
        return out.reshape(-1, 2)
    H = np.asarray(truth["H_img_from_plate"], float)
    return cv2.perspectiveTransform(pts_mm.reshape(-1, 1, 2).astype(np.float64), H).reshape(-1, 2)


def _robust_d(p_on: np.ndarray, p_off: np.ndarray, floor: float) -> float:
    """(mean on - median off) / (1.4826 MAD off): the mean on, so sparse grains count by their
    share of a line; the median and MAD off, so stray grains do not inflate the noise. ``floor``
    (8-bit quantisation, 1 / sqrt(12) of a level) keeps a clipped, flat plate from dividing by 0."""
    med = float(np.median(p_off))
    mad = 1.4826 * float(np.median(np.abs(p_off - med)))
    return (float(p_on.mean()) - med) / math.hypot(mad, floor)


def top_view(photo_path: str, truth: dict, grid: int = VIS_GRID) -> np.ndarray | None:
    """The photo as a BGR float32 top view, grid x grid over [-a, a]^2 in the plate frame, through
    the truth pose and lens; None when the photo cannot be read."""
    import cv2

    a = float(truth["plate"]["radius_mm"])
    # Decode at a reduced size when the plate is much larger than the top view (cheap, and the
    # decoder's own averaging is the area filter the top view needs).
    px_per_cell = float(truth.get("px_per_mm_at_center") or 1.0) * 2 * a / grid
    red = next((k for k in (8, 4, 2) if px_per_cell >= 0.8 * k), 1)
    flag = {1: cv2.IMREAD_COLOR, 2: cv2.IMREAD_REDUCED_COLOR_2, 4: cv2.IMREAD_REDUCED_COLOR_4,
            8: cv2.IMREAD_REDUCED_COLOR_8}[red]
    img = cv2.imread(str(photo_path), flag)
    if img is None:
        return None
    f = px_per_cell / red
    if f > 1.2:  # still larger: average it down to about one top-view cell per pixel
        img = cv2.resize(img, None, fx=1 / f, fy=1 / f, interpolation=cv2.INTER_AREA)
    # The lens map is smooth: project the centres of a 4x coarser grid and resize (OpenCV's
    # half-pixel convention makes that an exact bilinear interpolation between them).
    gc = grid // 4
    c = ((np.arange(gc) + 0.5) / gc * 2 - 1) * a
    X, Y = np.meshgrid(c, c)
    uv = _plate_to_image(truth, np.column_stack([X.ravel(), Y.ravel()]))
    size = ((truth.get("scene") or {}).get("camera") or {}).get("image_size") \
        or [img.shape[1] * red, img.shape[0] * red]
    uv = (uv + 0.5) * np.array([img.shape[1] / size[0], img.shape[0] / size[1]]) - 0.5  # to the decoded size
    mx, my = (cv2.resize(uv[:, k].reshape(gc, gc).astype(np.float32), (grid, grid), interpolation=cv2.INTER_LINEAR)
              for k in (0, 1))
    return cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).astype(np.float32)


def visibility(photo_path: str, truth: dict, grid: int = VIS_GRID) -> Visibility:
    """How legible the truth pattern is in the photo, from the photo and its truth only.

    The photo is viewed as a top view (truth pose and lens) with the plate 2 a = grid px across,
    the large-scale light (a blur of the off-pattern pixels, scale VIS_BG_SIGMA a) removed, and
    d' = (mean on - median off) / robust std off of the pixels on and off the truth pattern,
    along grey and along the colour axis that separates them best (Fisher's, from the off
    pixels' covariance)."""
    import cv2

    masks = truth_masks(truth, grid)
    if masks is None:
        return Visibility(None, None, reason="no single-mode template (superposition or non-circular plate)")
    on, off = masks
    if on.sum() < 50 or off.sum() < 50:
        return Visibility(None, None, int(on.sum()), int(off.sum()),
                          reason="too few template pixels (no nodal line or antinode inside 0.94 a)")
    top = top_view(photo_path, truth, grid)
    if top is None:
        return Visibility(None, None, reason=f"cannot read {photo_path}")
    grey = cv2.cvtColor(top, cv2.COLOR_BGR2GRAY)[..., None]
    stack = np.concatenate([top, grey], axis=2)
    # Background from the off pixels only (normalised convolution), so the sand does not lift it.
    s = VIS_BG_SIGMA * grid / 2
    wt = off.astype(np.float32)
    den = cv2.GaussianBlur(wt, (0, 0), s)
    bg = cv2.GaussianBlur(stack * wt[..., None], (0, 0), s) / np.maximum(den, 1e-6)[..., None]
    res = stack - bg
    r_on, r_off = res[on].astype(np.float64), res[off].astype(np.float64)
    d_grey = _robust_d(r_on[:, 3], r_off[:, 3], 12 ** -0.5)
    col_on, col_off = r_on[:, :3], r_off[:, :3]
    delta = col_on.mean(axis=0) - np.median(col_off, axis=0)
    cov = np.cov(col_off, rowvar=False) + 1e-3 * np.eye(3)
    w = np.linalg.solve(cov, delta)
    d_col = abs(_robust_d(col_on @ w, col_off @ w, 12 ** -0.5 * float(np.abs(w).sum()))) if np.any(w) else 0.0
    return Visibility(max(d_col, abs(d_grey)), d_grey, int(on.sum()), int(off.sum()))


# ------------------------------------------------------------------------------ scoring

def angle_errors_deg(measured, truth) -> list[float]:
    """Each measured diameter against the nearest true one, modulo 180 deg.

    The m true diameters are 180/m apart, so the nearest one is the right partner whenever the
    error is below 90/m; lists need not be in the same order or wrap the same way at 0/180.
    """
    if not len(measured) or not len(truth):
        return []
    d = (np.asarray(measured, float)[:, None] - np.asarray(truth, float)[None, :] + 90.0) % 180.0 - 90.0
    return np.abs(d).min(axis=1).tolist()


def conditions(truth: dict, group: str, camera_given: bool) -> dict:
    sc = truth["scene"]
    rig = sc.get("rig")
    dist = (sc.get("camera") or {}).get("dist_coeffs") or [0.0]
    return {"group": group, "model": truth["model"], "m": truth["m"], "n": truth["n"],
            "single_mode": bool(truth.get("single_mode", True)),
            "markers": bool(rig and rig.get("markers")), "camera_file": camera_given,
            "tilt_deg": float(sc["pose"]["tilt_deg"]), "noise": float(sc["degrade"]["noise"]),
            "n_grains": int(sc["sand"]["n_grains"]), "line_width_over_a": float(sc["sand"]["line_width_over_a"]),
            "particles": sc["sand"]["particles"], "k1": float(dist[0]),
            "defocus_px": float(sc["degrade"]["defocus_px"]), "motion_px": float(sc["degrade"]["motion_px"]),
            "jpeg_quality": int(sc["degrade"]["jpeg_quality"]), "hub_ratio": sc.get("hub_ratio"),
            "image_size": list(sc["camera"]["image_size"]),
            "sand_colour": sc["sand"].get("colour"), "plate_look": (sc.get("look") or {}).get("plate"),
            "in_target_range": truth["m"] <= 6 and truth["n"] <= 4}


def implied_circles(model, m, n) -> int | None:
    """Interior nodal circles of ``model``'s mode (m, n), or None for no such mode."""
    from chladni_vision.physics import counts_from_index

    try:
        return int(counts_from_index(model, int(m), int(n)))
    except (TypeError, ValueError):
        return None


def score_case(c: dict) -> dict:
    """One compact record: conditions, truth, answer and its errors."""
    with open(c["truth"], encoding="utf-8") as fh:
        t = json.load(fh)
    r = c["result"]
    rec = conditions(t, c["group"], c.get("camera") is not None)
    ok = r.get("status") == "ok"
    rec.update({"stem": c["stem"], "photo": c["photo"], "status": r.get("status"), "got_m": r.get("m"),
                "got_n": r.get("n"), "got_model": r.get("model"), "confidence": float(r.get("confidence") or 0.0),
                "got_diameters": r.get("nodal_diameters"), "got_circles": r.get("nodal_circles"),
                "got_particles": r.get("particles"), "true_circles": t["nodal_circles"], "seconds": round(r["seconds"], 3),
                "rect_method": (r.get("rectification") or {}).get("method"), "error": r.get("error"),
                # what the confidence was made of (inference only: benchmarks/fit_confidence.py)
                "confidence_evidence": r.get("confidence_evidence")})
    # The answer's (m, n) in the truth model's convention: its m, and the interior circles its
    # own model's (m, n) implies (a clamped membrane's (2,3) is a plate's (2,2): same pattern).
    vis = c.get("visibility")
    rec["visibility"] = vis.d_prime if vis else None
    rec["visibility_grey"] = vis.d_prime_grey if vis else None
    rec["visibility_ms"] = round(c.get("visibility_ms") or 0.0, 1)
    rec["exact"] = (ok and r.get("m") == t["m"]
                    and implied_circles(r.get("model"), r.get("m"), r.get("n")) == t["nodal_circles"])
    rec["label"] = ok and (r.get("model"), r.get("m"), r.get("n")) == (t["model"], t["m"], t["n"])
    rec["counts"] = (ok and r.get("nodal_diameters") == t["nodal_diameters"]
                     and r.get("nodal_circles") == t["nodal_circles"])
    rec["model_ok"] = ok and r.get("model") == t["model"]
    # polarity (heavy sand on nodes / powder on antinodes), judged whenever segmentation gave one
    rec["polarity_ok"] = None if r.get("particles") is None else r.get("particles") == rec["particles"]
    rec["free_edge"] = ok and r.get("model") in FREE_EDGE
    rec["wrong"] = ok and not rec["exact"]
    got_r = sorted(r.get("circle_radii_over_a") or [])
    true_r = sorted(t["circle_radii_over_a"] or [])
    rec["radius_err_over_a"] = (np.abs(np.subtract(got_r, true_r)).tolist()
                                if got_r and len(got_r) == len(true_r) else [])
    ang = r.get("diameter_angles_deg") or []
    rec["angle_err_deg"] = (angle_errors_deg(ang, t["diameter_angles_deg"])
                            if t["m"] > 0 and len(ang) == t["m"] and rec["rect_method"] in ("markers", "board")
                            else [])
    plate = r.get("plate") or {}
    tp = t["plate"]
    rec["centre_err_px"] = (float(math.hypot(plate["center_px"][0] - tp["center_px"][0],
                                             plate["center_px"][1] - tp["center_px"][1]))
                            if plate.get("center_px") else None)
    rec["plate_radius_err_pct"] = (100.0 * abs(plate["radius_px"] - tp["radius_px"]) / tp["radius_px"]
                                   if plate.get("radius_px") else None)
    return rec


def confidence_threshold(records) -> float | None:
    """5th percentile of the right answers' confidences (single modes)."""
    return C.percentile([r["confidence"] for r in records if r["exact"] and r["single_mode"]], 5.0)


def summarise(records, thr) -> dict:
    n = len(records)
    if n == 0:
        return {"n": 0}
    k = sum(r["exact"] for r in records)
    wrong = [r for r in records if r["wrong"]]
    cw = [r for r in wrong if thr is not None and r["confidence"] >= thr]
    rad = [e for r in records for e in r["radius_err_over_a"]]
    ang = [e for r in records for e in r["angle_err_deg"]]
    cen = [r["centre_err_px"] for r in records if r["centre_err_px"] is not None]
    prad = [r["plate_radius_err_pct"] for r in records if r["plate_radius_err_pct"] is not None]
    lo, hi = C.wilson_interval(k, n)
    return {"n": n, "exact": k / n, "exact_ci": [lo, hi], "counts": sum(r["counts"] for r in records) / n,
            "label": sum(r["label"] for r in records) / n,
            "model": sum(r["model_ok"] for r in records) / n, "free_edge": sum(r["free_edge"] for r in records) / n,
            "answered": sum(r["status"] == "ok" for r in records) / n, "wrong": len(wrong),
            "polarity": (sum(bool(r.get("polarity_ok")) for r in records if r.get("polarity_ok") is not None)
                         / max(1, sum(r.get("polarity_ok") is not None for r in records))),
            "confident_wrong": len(cw), "confident_wrong_share": (len(cw) / len(wrong)) if wrong else 0.0,
            "confident_wrong_rate": len(cw) / n,
            "radius_med": C.median(rad), "radius_p95": C.percentile(rad, 95), "n_radii": len(rad),
            "angle_med": C.median(ang), "angle_p95": C.percentile(ang, 95), "n_angles": len(ang),
            "centre_med": C.median(cen), "centre_p95": C.percentile(cen, 95),
            "plate_radius_med": C.median(prad), "plate_radius_p95": C.percentile(prad, 95),
            "seconds_med": C.median([r["seconds"] for r in records]),
            "statuses": dict(Counter(r["status"] for r in records))}


def _bands(records, key, edges, fmt_edge):
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = [r for r in records if lo <= r[key] < hi]
        out.append((f"{key} {fmt_edge(lo)}-{fmt_edge(hi)}", sel))
    return out


TILT_EDGES = [0, 20, 40, 60.001]
NOISE_EDGES = [0, 1.5, 3, 6, 100]
GRAIN_EDGES = [0, 15000, 40000, 10 ** 7]
WIDTH_EDGES = [0, 0.025, 0.045, 1]


def condition_rows(single) -> list[tuple[str, list]]:
    rows = [(f"model {m}", [r for r in single if r["model"] == m])
            for m in sorted({r["model"] for r in single})]
    rows += [("markers", [r for r in single if r["markers"]]), ("rim only", [r for r in single if not r["markers"]])]
    rows += _bands(single, "tilt_deg", TILT_EDGES, lambda v: f"{v:.0f}")
    rows += _bands(single, "noise", NOISE_EDGES, lambda v: f"{v:g}")
    rows += _bands(single, "n_grains", GRAIN_EDGES, lambda v: "inf" if v >= 10 ** 7 else f"{v / 1000:g}k")
    rows += _bands(single, "line_width_over_a", WIDTH_EDGES, lambda v: f"{v:g}")
    rows += [("|k1| < 0.05", [r for r in single if abs(r["k1"]) < 0.05]),
             ("|k1| >= 0.05", [r for r in single if abs(r["k1"]) >= 0.05]),
             ("defocus < 1 px", [r for r in single if r["defocus_px"] < 1]),
             ("defocus >= 1 px", [r for r in single if r["defocus_px"] >= 1]),
             ("JPEG q < 80", [r for r in single if r["jpeg_quality"] < 80]),
             ("JPEG q >= 80", [r for r in single if r["jpeg_quality"] >= 80]),
             ("particles nodes", [r for r in single if r["particles"] == "nodes"]),
             ("particles antinodes", [r for r in single if r["particles"] == "antinodes"]),
             ("m <= 6, n <= 4", [r for r in single if r["in_target_range"]]),
             ("m 7-8 or n 5-6", [r for r in single if not r["in_target_range"]])]
    return [(name, sel) for name, sel in rows if sel]


def _pair(a, b, nd):
    return f"{C.fmt(a, nd)} / {C.fmt(b, nd)}"


def group_table(rows) -> str:
    head = ["group", "N", "exact (m,n) % [95% CI]", "label %", "counts %", "model %", "answered %",
            "polarity %", "radii err / a med / p95",
            "angle err deg med / p95", "centre err px med / p95", "radius err % med / p95", "confident wrong",
            "s / photo"]
    body = []
    for name, s in rows:
        if not s.get("n"):
            continue
        ci = s["exact_ci"]
        body.append([name, s["n"], f"{100 * s['exact']:.1f} [{100 * ci[0]:.0f}-{100 * ci[1]:.0f}]",
                     C.fmt(s["label"], 1, pct=True), C.fmt(s["counts"], 1, pct=True),
                     C.fmt(s["model"], 1, pct=True),
                     C.fmt(s["answered"], 1, pct=True), C.fmt(s.get("polarity"), 1, pct=True),
                     _pair(s["radius_med"], s["radius_p95"], 4),
                     _pair(s["angle_med"], s["angle_p95"], 2), _pair(s["centre_med"], s["centre_p95"], 1),
                     _pair(s["plate_radius_med"], s["plate_radius_p95"], 2),
                     f"{s['confident_wrong']} of {s['wrong']}", C.fmt(s["seconds_med"], 2)])
    return C.md_table(head, body)


def evaluate_targets(stats: dict) -> list[dict]:
    out = []
    for label, group, metric, op, target in TARGETS:
        s = stats.get(group) or {}
        v = s.get(metric) if s.get("n") else None
        passed = None if v is None else (v >= target if op == ">=" else v <= target)
        out.append({"target": label, "group": group, "metric": metric, "value": v, "op": op, "goal": target,
                    "n": s.get("n", 0), "pass": passed})
    return out


def targets_table(tg) -> str:
    body = []
    for t in tg:
        pct = t["metric"] in ("exact", "counts", "free_edge", "confident_wrong_share")
        val = C.fmt(t["value"], 1, pct=True) + " %" if pct and t["value"] is not None else C.fmt(t["value"], 4)
        goal = f"{t['op']} {100 * t['goal']:.0f} %" if pct else f"{t['op']} {t['goal']:g}"
        mark = "-" if t["pass"] is None else ("yes" if t["pass"] else "**no**")
        body.append([t["target"], t["n"], val, goal, mark])
    return C.md_table(["issue-4 target", "N", "measured", "goal", "met"], body)


# ------------------------------------------------------------------------------ pictures

def _label_key(v):
    return (0, v, "") if isinstance(v, (int, float)) else (1, 0, str(v))


def plot_confusion(single, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4.6), dpi=70)
    panels = [("m (nodal diameters)", "m", "got_m"), ("interior nodal circles", "true_circles", "got_circles"),
              ("model", "model", "got_model")]
    for ax, (title, tk, gk) in zip(axes, panels):
        ok = single
        tv = sorted({r[tk] for r in ok}, key=_label_key)
        gv = sorted({r[gk] for r in ok if r["status"] == "ok" and r[gk] is not None} | set(tv), key=_label_key)
        cols = gv + ["no answer"]
        M = np.zeros((len(tv), len(cols)), int)
        for r in ok:
            j = cols.index(r[gk]) if r["status"] == "ok" and r[gk] in cols else len(cols) - 1
            M[tv.index(r[tk]), j] += 1
        ax.imshow(M / np.maximum(M.sum(axis=1, keepdims=True), 1), cmap="Blues", vmin=0, vmax=1)
        for (i, j), v in np.ndenumerate(M):
            if v:
                ax.text(j, i, str(v), ha="center", va="center", fontsize=7,
                        color="white" if v > 0.6 * M[i].sum() else "black")
        short = [str(c).replace("-membrane", "-mem").replace("-plate", "-pl").replace("simply-supported", "ss")
                 for c in cols]
        ax.set_xticks(range(len(cols)), short, rotation=60, ha="right", fontsize=7)
        ax.set_yticks(range(len(tv)), [short[cols.index(v)] for v in tv], fontsize=7)
        ax.set_xlabel("analysis")
        ax.set_ylabel("truth")
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=70)
    plt.close(fig)


def plot_conditions(single, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from matplotlib.ticker import FixedLocator, FuncFormatter, NullLocator

    specs = [("tilt_deg", [0, 10, 20, 30, 40, 50, 60.001], None, "tilt (deg)"),
             ("noise", [0.5, 1, 2, 3, 4.5, 6, 8.001], [0.5, 1, 2, 4, 8], "noise (ISO-like gain)"),
             ("n_grains", [4000, 10000, 20000, 40000, 80000, 400000], [5e3, 1e4, 2e4, 5e4, 1e5, 2e5],
              "sand grains on the plate")]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), dpi=70)
    for ax, (key, edges, logx, label) in zip(axes, specs):
        for name, sel, style in (("all", single, "k-o"), ("markers", [r for r in single if r["markers"]], "b--s"),
                                 ("rim only", [r for r in single if not r["markers"]], "r:^")):
            xs, ys, lo, hi = [], [], [], []
            for a, b in zip(edges[:-1], edges[1:]):
                s = [r for r in sel if a <= r[key] < b]
                if not s:
                    continue
                k = sum(r["exact"] for r in s)
                ci = C.wilson_interval(k, len(s))
                xs.append(math.sqrt(a * b) if logx else 0.5 * (a + b))
                ys.append(100 * k / len(s))
                # max(0, .): at k = 0 or k = n the interval's end equals the rate up to rounding
                lo.append(max(0.0, 100 * (k / len(s) - ci[0])))
                hi.append(max(0.0, 100 * (ci[1] - k / len(s))))
            if xs:
                ax.errorbar(xs, ys, yerr=[lo, hi], fmt=style, ms=4, capsize=2, label=name, lw=1)
        if logx:
            ax.set_xscale("log")
            ax.xaxis.set_major_locator(FixedLocator(logx))
            ax.xaxis.set_minor_locator(NullLocator())
            ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v / 1000:g}k" if v >= 1000 else f"{v:g}"))
        ax.set_ylim(0, 102)
        ax.set_xlabel(label)
        ax.set_ylabel("exact (m, n) %")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="lower left")
    fig.suptitle("exact (m, n) rate, single-mode renders (95 % Wilson intervals)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=70)
    plt.close(fig)


def worst_cases(records, thr, k: int) -> list[dict]:
    """Confident wrong answers first, then other wrong ones, failures, then the largest radius errors."""
    single = [r for r in records if r["single_mode"]]

    def key(r):
        if r["wrong"]:
            return (0 if thr is not None and r["confidence"] >= thr else 1, -r["confidence"])
        if r["status"] != "ok":
            return (2, 0.0)
        return (3, -max(r["radius_err_over_a"] or [0.0]))

    ranked = sorted(single, key=key)
    return ranked[:k]


def draw_worst(cases_by_stem, worst, out_dir: Path) -> list[str]:
    import cv2

    from chladni_vision.overlay import draw_overlay
    from chladni_vision.pipeline import run_stages

    out_dir.mkdir(parents=True, exist_ok=True)
    for old in out_dir.glob("*.jpg"):
        old.unlink()
    names = []
    for i, r in enumerate(worst):
        c = cases_by_stem[r["stem"]]
        try:
            img = draw_overlay(run_stages(c["photo"], rig=c["rig"], camera=c.get("camera")))
        except Exception as exc:  # noqa: BLE001 - a picture is a courtesy: keep going
            C.eprint(f"overlay of {r['stem']} failed: {exc}")
            continue
        s = min(1.0, 1200 / img.shape[1])
        img = cv2.resize(img, (round(img.shape[1] * s), round(img.shape[0] * s)), interpolation=cv2.INTER_AREA)
        banner = np.full((34, img.shape[1], 3), 255, np.uint8)
        txt = (f"truth {r['model']} ({r['m']},{r['n']})  got {r['status']} {r['got_model']} "
               f"({r['got_m']},{r['got_n']}) conf {r['confidence']:.2f}  tilt {r['tilt_deg']:.0f}  "
               f"noise {r['noise']:.1f}  {'markers' if r['markers'] else 'rim'}  d' {C.fmt(r.get('visibility'), 1)}")
        cv2.putText(banner, txt, (6, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        name = f"{i:02d}_{r['stem']}.jpg"
        ok, buf = cv2.imencode(".jpg", np.vstack([banner, img]), [cv2.IMWRITE_JPEG_QUALITY, 75])
        C.write_bytes(out_dir / name, buf.tobytes())
        names.append(name)
    return names


# ------------------------------------------------------------------------------ report

def build_report(records, args, machine, elapsed) -> tuple[str, dict]:
    thr = confidence_threshold(records)
    single = [r for r in records if r["single_mode"]]
    groups = sorted({r["group"] for r in records}, key=lambda g: [r["group"] for r in records].index(g))
    stats = {"all single modes": summarise(single, thr), "single modes": summarise(single, thr),
             "target range": summarise([r for r in single if r["in_target_range"]], thr)}
    for g in groups:
        stats[g] = summarise([r for r in records if r["group"] == g], thr)
    tg = evaluate_targets(stats)
    cond = [(name, summarise(sel, thr)) for name, sel in condition_rows(single)]

    sup = [r for r in records if not r["single_mode"]]
    conf_ok_sup = sum(r["status"] == "ok" and thr is not None and r["confidence"] >= thr for r in sup)
    confusions = Counter((r["model"], r["m"], r["n"], r["got_model"], r["got_m"], r["got_n"])
                         for r in single if r["wrong"])
    cmd = "python benchmarks/accuracy.py " + " ".join(args.argv)
    lines = [f"# Accuracy benchmark: {args.suite_label}", "",
             f"Made by `{cmd.strip()}` in {elapsed / 60:.1f} min on {C.machine_line(machine)}; load average "
             f"{machine.get('load_average', [float('nan')])[0]:.1f} at the end (times per photo grow on a busy "
             "machine; the accuracy does not change).", "",
             f"{len(records)} rendered photos ({len(single)} single modes, {len(sup)} superpositions), "
             f"{args.workers} worker processes. Confidence threshold (5th percentile of right answers): "
             f"{C.fmt(thr, 3)}.", "", "## Issue-4 targets", "", targets_table(tg),
             "## Condition groups (recipes)", "",
             "`exact (m,n)`: the answer's mode in the truth model's convention (its m, and the interior "
             "circles its own model's (m, n) implies) equals the truth; `label`: model, m and n all as in the "
             "truth file; `counts`: the reported nodal_diameters and nodal_circles (model-free) are right. "
             "`target range`: every single-mode photo with m <= 6, n <= 4. Errors: radii over the plate "
             "radius a (when the circle count is right), diameter angles (markers only), plate centre in "
             "photo px, plate radius in %. `confident wrong`: wrong (m, n) at or above the threshold, of all "
             "wrong answers.", "",
             group_table([(name, stats[name]) for name in ["all single modes", "target range"] + groups]),
             "## By condition (all single-mode photos)", "", group_table(cond)]
    if sup:
        lines += [f"Superpositions: {conf_ok_sup} of {len(sup)} came back `ok` with a confidence at or above the "
                  f"threshold (should be 0); statuses {dict(Counter(r['status'] for r in sup))}.", ""]
    if confusions:
        lines += ["## Most frequent wrong answers", "",
                  C.md_table(["truth", "answer", "count"],
                             [[f"{mo} ({m},{n})", f"{gmo} ({gm},{gn})", k]
                              for (mo, m, n, gmo, gm, gn), k in confusions.most_common(12)])]
    lines += visibility_section(single, groups, thr)
    lines += ["## Pictures", "", "![accuracy against conditions](accuracy_vs_conditions.png)", "",
              "![confusion](confusion.png)", ""]
    summary = {"suite": args.suite_label, "command": cmd.strip(), "machine": machine, "elapsed_s": round(elapsed, 1),
               "photos": len(records), "confidence_threshold": thr, "targets": tg, "groups": stats,
               "conditions": {name: s for name, s in cond},
               "superpositions_confident_ok": conf_ok_sup, "superpositions": len(sup),
               "visibility_legible_threshold": VIS_LEGIBLE,
               "by_visibility": {name: summarise(sel, thr) for name, sel in visibility_rows(single)},
               "legible_groups": {g: summarise([r for r in single if (g == "all single modes" or r["group"] == g)
                                                and r["visibility"] is not None and r["visibility"] >= VIS_LEGIBLE],
                                               thr) for g in ["all single modes"] + list(groups)}}
    return "\n".join(lines), summary


def _vis_bin_name(lo, hi) -> str:
    return f"d' {lo:g}-{hi:g}" if math.isfinite(hi) else f"d' >= {lo:g}"


def visibility_rows(single) -> list[tuple[str, list]]:
    """Single-mode photos by visibility bin (VIS_EDGES), then those without a measure."""
    rows = [(_vis_bin_name(lo, hi), [r for r in single if r["visibility"] is not None and lo <= r["visibility"] < hi])
            for lo, hi in zip(VIS_EDGES[:-1], VIS_EDGES[1:])]
    rows.append(("no measure (no line inside 0.94 a)", [r for r in single if r["visibility"] is None]))
    return [(n, sel) for n, sel in rows if sel]


def visibility_section(single, groups, thr) -> list[str]:
    """The exact rate by legibility, and each issue-4 group over its legible photos only (an extra
    view: the headline targets above stay over all photos)."""
    if not single:
        return []
    rows = [(name, summarise(sel, thr)) for name, sel in visibility_rows(single)]
    body = []
    for g in ["all single modes"] + list(groups):
        sel = [r for r in single if g == "all single modes" or r["group"] == g]
        if not sel:
            continue
        leg = [r for r in sel if r["visibility"] is not None and r["visibility"] >= VIS_LEGIBLE]
        s_all, s_leg = summarise(sel, thr), summarise(leg, thr)
        body.append([g, s_all["n"], C.fmt(s_all["exact"], 1, pct=True), s_leg.get("n", 0),
                     C.fmt(s_leg.get("exact"), 1, pct=True) if leg else "-",
                     C.fmt(s_leg.get("counts"), 1, pct=True) if leg else "-",
                     f"{s_leg.get('confident_wrong', 0)} of {s_leg.get('wrong', 0)}",
                     len(sel) - len(leg)])
    ms = [r["visibility_ms"] for r in single if r.get("visibility_ms")]
    return ["## By visibility (single-mode photos)", "",
            "`d'`: contrast-to-noise of the truth pattern in the photo, from the photo and its truth only "
            "(top view through the truth pose and lens, plate 256 px across, large-scale light removed; "
            "(mean on the truth pattern - median off it) / robust std off it, on grey or the best colour "
            "axis). Below 1.5 a person sees no pattern; 1.5-3 faint or partial; at 3 and above most are "
            f"readable (docs/benchmarks.md). Median cost {C.fmt(C.median(ms), 0)} ms per photo.", "",
            group_table(rows),
            f"Issue-4 groups over the legible photos only (d' >= {VIS_LEGIBLE:g}): **an extra view; the "
            "targets above stay over all photos**. Superpositions have no single template and are left out.", "",
            C.md_table(["group", "N all", "exact % all", f"N d' >= {VIS_LEGIBLE:g}", "exact % legible",
                        "counts % legible", "confident wrong legible", "not legible or unmeasured"], body)]


def _rounded(v, nd: int = 5):
    """Floats to nd decimals (cases.jsonl stays small; nothing it carries is finer)."""
    if isinstance(v, float):
        return round(v, nd)
    if isinstance(v, dict):
        return {k: _rounded(x, nd) for k, x in v.items()}
    if isinstance(v, list):
        return [_rounded(x, nd) for x in v]
    return v


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    size = ap.add_mutually_exclusive_group()
    for name, text in SUITE_HELP.items():
        size.add_argument(f"--{name}", dest="suite", action="store_const", const=name, help=text)
    size.add_argument("--recipe", action="append", metavar="TOML", help="instead: these recipe files")
    ap.add_argument("--out", type=Path, help="output folder (default benchmarks/results/accuracy-SUITE)")
    ap.add_argument("--data", type=Path, help="keep the renders here and reuse them next time "
                                              "(default: a temporary folder, removed at the end)")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="processes (default 2)")
    ap.add_argument("--group", action="append", metavar="NAME",
                    help="only this group of the suite (easy, hard, rim, bolted, superpos, grid); repeatable")
    ap.add_argument("--limit", type=int, help="at most N photos per recipe")
    ap.add_argument("--size", type=int, nargs=2, metavar=("W", "H"), help="override every recipe's image size")
    ap.add_argument("--no-camera", action="store_true", help="analyse without the camera files")
    ap.add_argument("--worst", type=int, default=6, help="overlays of the N worst cases (default 6)")
    args = ap.parse_args(argv)
    args.argv = argv
    if not args.recipe and not args.suite:
        args.suite = "quick"
    args.suite_label = args.suite or "+".join(Path(p).stem for p in args.recipe)
    out = args.out or C.RESULTS / f"accuracy-{args.suite_label}"
    t_start = time.perf_counter()
    tmp = None
    data = args.data
    if data is None:
        tmp = Path(tempfile.mkdtemp(prefix="chladni-accuracy-"))
        data = tmp
    try:
        recs = load_suite(args)
        # Tiny renders are cheaper than a pool's start-up; the analysis still uses the pool.
        cases = render_suite(recs, data, 1 if args.suite == "tiny" else args.workers)
        if args.no_camera:
            for c in cases:
                c["camera"] = None
        done = analyse_all(cases, args.workers)
        records = [score_case(c) for c in done]
        machine = C.machine_info()
        machine["load_average"] = list(os.getloadavg())
        out.mkdir(parents=True, exist_ok=True)
        single = [r for r in records if r["single_mode"]]
        plot_conditions(single, out / "accuracy_vs_conditions.png")
        plot_confusion(single, out / "confusion.png")
        thr = confidence_threshold(records)
        by_stem = {c["stem"]: c for c in done}
        worst = worst_cases(records, thr, args.worst)
        names = draw_worst(by_stem, worst, out / "worst") if args.worst > 0 else []
        elapsed = time.perf_counter() - t_start
        report, summary = build_report(records, args, machine, elapsed)
        if names:
            report += "\n## Worst cases\n\n" + "".join(f"- [{n}](worst/{n})\n" for n in names)
        C.write_text(out / "accuracy.md", report)
        C.write_json(out / "summary.json", summary)
        lines = (json.dumps(_rounded({k: v for k, v in r.items() if k != "photo"}), default=C._json_default)
                 for r in records)
        C.write_text(out / "cases.jsonl", "".join(f"{line}\n" for line in lines))
        print(report)
        C.eprint(f"wrote {out}/accuracy.md, summary.json, cases.jsonl, 2 plots, {len(names)} overlays")
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
