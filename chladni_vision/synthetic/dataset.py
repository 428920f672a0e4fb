"""Datasets from recipes (synthetic/*.toml): a seeded grid or random draw of scenes, rendered.

A recipe (TOML):

    name = "quick"
    seed = 1                    # dataset seed: case i uses SeedSequence([seed, i])
    count = 20                  # random cases (when there is no [grid])
    repeat = 1                  # cases per grid point (with a [grid])
    image_size = [1600, 1200]
    format = "jpg"              # jpg | png | tiff | dng; or a list to cycle through
    [ranges]                    # any key of DEFAULT_RANGES (a [lo, hi] range or one value)
    models = ["clamped-membrane", "free-plate"]
    tilt_deg = [0, 30]
    [grid]                      # cartesian product; each value fixes that range for the case
    model = ["clamped-membrane", "clamped-plate"]
    m = [0, 2, 4]
    tilt_deg = [0, 45]

Writes STEM.<fmt> + .rig.json + .camera.json + .truth.json per case and index.csv.
"""
from __future__ import annotations

import csv
import io
import itertools
import json
import tomllib
from pathlib import Path

import numpy as np

from .. import _atomic
from ..errors import FormatError
from .scene import DEFAULT_RANGES, random_scene

_TOP_KEYS = {"name", "description", "seed", "count", "repeat", "image_size", "format", "ranges", "grid",
             "stem"}
INDEX_COLUMNS = ("stem", "file", "format", "model", "m", "n", "nodal_diameters", "nodal_circles",
                 "particles", "single_mode", "tilt_deg", "roll_deg", "tags_visible", "rim_visible",
                 "radius_px", "n_grains", "noise", "defocus_px", "jpeg_quality", "seed", "superposition")


def load_recipe(path) -> dict:
    """Read and check a recipe; FormatError names the file and the field."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            rec = tomllib.load(fh)
    except FileNotFoundError:
        raise FormatError("recipe file not found", path) from None
    except tomllib.TOMLDecodeError as exc:
        raise FormatError(f"not valid TOML ({exc})", path) from None
    unknown = set(rec) - _TOP_KEYS
    if unknown:
        raise FormatError(f"unknown key(s) {sorted(unknown)}", path)
    for part in ("ranges", "grid"):
        if part in rec:
            if not isinstance(rec[part], dict):
                raise FormatError("must be a table", path, part)
            bad = set(rec[part]) - set(DEFAULT_RANGES) - {"model"}
            if bad:
                raise FormatError(f"unknown key(s) {sorted(bad)}; known: {sorted(DEFAULT_RANGES)}", path, part)
    for k, v in rec.get("grid", {}).items():
        if not isinstance(v, list) or not v:
            raise FormatError("must be a non-empty list of values", path, f"grid.{k}")
    size = rec.get("image_size", [1600, 1200])
    if not (isinstance(size, list) and len(size) == 2 and all(isinstance(x, int) and 64 <= x <= 12000 for x in size)):
        raise FormatError("must be [width, height] in px (64..12000)", path, "image_size")
    fmts = rec.get("format", "jpg")
    for f in ([fmts] if isinstance(fmts, str) else fmts):
        if f not in ("jpg", "png", "tiff", "dng"):
            raise FormatError(f"{f!r} is not jpg, png, tiff or dng", path, "format")
    rec.setdefault("name", path.stem)
    rec["_path"] = str(path)
    return rec


def recipe_cases(rec: dict) -> list[dict]:
    """The cases of a recipe: [{"stem", "ranges", "seed_seq", "format"}], deterministic."""
    base = dict(rec.get("ranges", {}))
    base["image_size"] = tuple(rec.get("image_size", [1600, 1200]))
    grid = rec.get("grid", {})
    fmts = rec.get("format", "jpg")
    fmts = [fmts] if isinstance(fmts, str) else list(fmts)
    points = []
    if grid:
        keys = list(grid)
        for combo in itertools.product(*(grid[k] for k in keys)):
            for _ in range(int(rec.get("repeat", 1))):
                points.append(dict(zip(keys, combo)))
    else:
        points = [{} for _ in range(int(rec.get("count", 10)))]
    stem = rec.get("stem", rec["name"])
    cases = []
    for i, fixed in enumerate(points):
        r = dict(base)
        for k, v in fixed.items():
            if k == "model":
                r["models"] = (v,)
            elif k in ("m", "n", "jpeg_quality"):
                r[k] = (int(v), int(v))
            else:
                r[k] = v
        for k, v in list(r.items()):
            if isinstance(v, list):
                r[k] = tuple(v)
        cases.append({"stem": f"{stem}{i:04d}", "ranges": r, "index": i,
                      "format": fmts[i % len(fmts)], "fixed": fixed})
    return cases


def _render_case(args):
    from .renderer import render, write

    case, seed, out_dir = args
    ss = np.random.SeedSequence([int(seed), int(case["index"])])
    scene_rng, render_seed = np.random.default_rng(ss.spawn(1)[0]), int(ss.generate_state(1)[0])
    scene = random_scene(scene_rng, **case["ranges"])
    rendered = render(scene, render_seed)
    paths = write(rendered, out_dir, case["stem"], case["format"])
    t = rendered.truth
    sc = scene
    return {"stem": case["stem"], "file": Path(paths["photo"]).name, "format": case["format"],
            "model": sc.model, "m": sc.m, "n": sc.n, "nodal_diameters": t["nodal_diameters"],
            "nodal_circles": t["nodal_circles"], "particles": sc.sand.particles,
            "single_mode": t["single_mode"], "tilt_deg": round(sc.pose.tilt_deg, 2),
            "roll_deg": round(sc.pose.roll_deg, 2), "tags_visible": t["tags_visible"],
            "rim_visible": t["rim"]["fully_visible"], "radius_px": round(t["plate"]["radius_px"], 2),
            "n_grains": t["grains"]["total"], "noise": round(sc.degrade.noise, 3),
            "defocus_px": round(sc.degrade.defocus_px, 3), "jpeg_quality": sc.degrade.jpeg_quality,
            "seed": render_seed,
            "superposition": "" if t["superposition"] is None else t["superposition"]["kind"]}


def render_dataset(recipe, out_dir, *, limit: int | None = None, workers: int = 1, progress=None) -> Path:
    """Render every case of a recipe (path or loaded dict) into out_dir; returns index.csv's path."""
    rec = load_recipe(recipe) if not isinstance(recipe, dict) else recipe
    cases = recipe_cases(rec)
    if limit is not None:
        cases = cases[: int(limit)]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(c, int(rec.get("seed", 0)), str(out)) for c in cases]
    rows = []
    if workers > 1 and len(jobs) > 1:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(int(workers)) as pool:
            for row in pool.imap(_render_case, jobs):
                rows.append(row)
                if progress:
                    progress(row)
    else:
        for j in jobs:
            row = _render_case(j)
            rows.append(row)
            if progress:
                progress(row)
    buf = io.StringIO()
    wr = csv.DictWriter(buf, fieldnames=INDEX_COLUMNS, lineterminator="\n")
    wr.writeheader()
    for row in rows:
        wr.writerow(row)
    idx = out / "index.csv"
    _atomic.write_text(idx, buf.getvalue())
    meta = {k: v for k, v in rec.items() if not k.startswith("_")}
    _atomic.write_text(out / "recipe.json", json.dumps(meta, indent=1, default=str) + "\n")
    return idx
