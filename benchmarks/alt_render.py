"""A second, independent renderer and a cross-check of the analysis on its photos.

The product is tuned on renders of chladni_vision.synthetic; it will be judged on photos from
other renderers and real cameras. This script shares no code with chladni_vision.synthetic: it
takes the mode shapes from the independently computed tables in ../shared/reference (plates:
J_m + C I_m with the tables' lambda and C; membranes: scipy's Bessel zeros), moves grains by a
different physical model (each grain hops with a step proportional to the local amplitude |w|,
so heavy sand drifts to the nodes by itself and the line width comes out of the statistics;
light powder climbs |w| to the antinodes), prints the project's own rig sheet around the plate
and photographs the scene with a pinhole camera, lighting, blur, noise and JPEG of its own.

    python benchmarks/alt_render.py --out /tmp/alt --count 40 --seed 11

renders 40 photos with the rig's tags (calibration/rig.json) and 40 without, with a truth file
each, analyses each with chladni_vision.analyse (markers: with the rig; rim only: with nothing)
and writes accuracy.md and cases.jsonl. The photos are kept: a second run with the same --out
analyses them again with the code of the day, so two versions meet the same photos.
Nothing here is tuned to the analysis; the parameter ranges are those of a tidy lab photo.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
REFERENCE = REPO.parent / "shared" / "reference"
RIG = REPO / "calibration" / "rig.json"
MODELS = ("clamped-membrane", "free-membrane", "clamped-plate", "simply-supported-plate", "free-plate",
          "centre-held-plate")
FREE_EDGE = ("free-plate", "centre-held-plate")


# ------------------------------------------------------------------------------ mode shapes

def _plate_rows(name: str, reference: Path) -> list:
    with open(reference / name, newline="") as fh:
        return [r for r in csv.DictReader(fh)]


def mode_table(reference: Path = REFERENCE, max_m: int = 6, max_circles: int = 3) -> list:
    """[(model, m, interior circles k, radial shape kind, params)] for every mode in range.

    kind "J": J_m(x r); "JI": J_m(x r) + C I_m(x r); "P0": (J_0 - I_0)(x r) + C G_0(x r), the
    point-held m = 0 family (G_0 = Y_0 + 2/pi K_0, the tables' convention)."""
    from scipy import special
    out = []
    for m in range(max_m + 1):
        for n in range(1, max_circles + 2):
            out.append(("clamped-membrane", m, n - 1, "J", (float(special.jn_zeros(m, n)[-1]),)))
        for n in range(1, max_circles + 2):
            k = n if m == 0 else n - 1
            if k <= max_circles:
                out.append(("free-membrane", m, k, "J", (float(special.jnp_zeros(m, n)[-1]),)))
    files = {"clamped-plate": "plate_clamped.csv", "simply-supported-plate": "plate_simply_supported_nu0.3.csv",
             "free-plate": "plate_free_nu0.3.csv"}
    for model, name in files.items():
        for r in _plate_rows(name, reference):
            m, k = int(r["m_nodal_diameters"]), int(r["n_nodal_circles"])
            if m <= max_m and k <= max_circles:
                out.append((model, m, k, "JI", (float(r["lambda"]), float(r["C_shape"]))))
    for r in _plate_rows("plate_centre_point_supported_free_edge_nu0.3.csv", reference):
        m, k = int(r["m_nodal_diameters"]), int(r["n_nodal_circles"])
        if m == 0 and k <= max_circles:
            out.append(("centre-held-plate", 0, k, "P0", (float(r["lambda"]), float(r["C_shape"]))))
    return out


def radial(kind: str, params: tuple, m: int, r: np.ndarray) -> np.ndarray:
    from scipy import special
    x = params[0] * r
    if kind == "J":
        return special.jv(m, x)
    if kind == "JI":
        return special.jv(m, x) + params[1] * special.iv(m, x)
    # Point-held m = 0: the concentrated reaction's Green term, finite at the centre.
    xs = np.maximum(x, 1e-9)
    g0 = special.y0(xs) + 2.0 / np.pi * special.k0(xs)
    return special.j0(x) - special.i0(x) + params[1] * g0


def interior_zeros(kind: str, params: tuple, m: int) -> np.ndarray:
    """Radii (over a) where the radial shape changes sign in 0.01 < r < 0.995: the truth circles."""
    r = np.linspace(0.01, 0.995, 20000)
    f = radial(kind, params, m, r)
    i = np.flatnonzero(np.sign(f[1:]) != np.sign(f[:-1]))
    return r[i]


# ------------------------------------------------------------------------------ grains

def settle_grains(w_grid: np.ndarray, n_grains: int, steps: int, hop: float, jitter: float,
                  powder: bool, free_edge: bool, rng: np.random.Generator) -> np.ndarray:
    """Grain positions (x, y in units of a) after `steps` hops on the normalised amplitude grid.

    Heavy sand: a grain hops a Gaussian step of hop * |w| (the plate throws it in proportion to
    its local amplitude) plus a small jitter; it comes to rest where |w| is small. Powder: it
    climbs the gradient of |w| (air currents carry it to the antinodes) with the same jitter.
    A grain thrown off a free edge is lost; a clamped rim is a node, so few get there."""
    from scipy import ndimage
    g = w_grid.shape[0]
    amp = np.abs(w_grid)
    r = np.sqrt(rng.uniform(0, 1, n_grains))
    t = rng.uniform(0, 2 * np.pi, n_grains)
    p = np.stack([r * np.cos(t), r * np.sin(t)], axis=1)
    if powder:
        gy, gx = np.gradient(ndimage.gaussian_filter(amp, 2.0))
        norm = np.hypot(gx, gy).max() + 1e-12
        gx, gy = (gx / norm).astype(np.float32), (gy / norm).astype(np.float32)

    def sample(field, q):  # nearest grid value: the grid is finer than the jitter
        iy = np.clip(np.rint((q[:, 1] + 1) * 0.5 * (g - 1)), 0, g - 1).astype(np.intp)
        ix = np.clip(np.rint((q[:, 0] + 1) * 0.5 * (g - 1)), 0, g - 1).astype(np.intp)
        return field[iy, ix]

    p = p.astype(np.float32)
    amp = amp.astype(np.float32)
    keep = np.ones(n_grains, bool)
    for _ in range(steps):
        noise = rng.standard_normal(size=p.shape, dtype=np.float32)
        if powder:
            step = hop * np.stack([sample(gx, p), sample(gy, p)], axis=1) + jitter * noise
        else:
            step = (hop * sample(amp, p) + jitter)[:, None] * noise
        p += step
        rr = np.hypot(p[:, 0], p[:, 1])
        out = rr > 0.995
        if free_edge:
            keep &= ~out
        # Grains at a clamped edge stay on the plate (they hit the clamp and drop back in).
        p[out] *= (0.99 / rr[out])[:, None]
    return p[keep]


# ------------------------------------------------------------------------------ scene

LOOKS = {  # plate base colour (BGR), texture strength
    "aluminium": ((165, 168, 170), 10), "black-paint": ((38, 38, 42), 4), "brass": ((70, 140, 185), 8),
    "white-drum": ((225, 228, 230), 3), "steel": ((120, 122, 125), 8), "green": ((60, 110, 50), 5),
}
SANDS = {  # grain colour (BGR): chosen per plate so a person sees the pattern
    "white": (235, 238, 240), "beige": (150, 190, 215), "black": (25, 25, 25), "red": (40, 40, 190),
    "blue": (170, 90, 30), "salt": (250, 250, 250),
}
GOOD_SANDS = {"aluminium": ("black", "blue", "red"), "black-paint": ("white", "beige", "salt"),
              "brass": ("black", "white", "blue"), "white-drum": ("black", "red", "blue"),
              "steel": ("white", "black", "salt"), "green": ("white", "beige", "red")}


def _tex_noise(shape, sigma_px, rng):
    import cv2
    n = rng.normal(size=shape).astype(np.float32)
    n = cv2.GaussianBlur(n, (0, 0), sigma_px)
    return n / (n.std() + 1e-6)


def draw_plane(rig: dict, mode, truth: dict, rng: np.random.Generator, px_per_mm: float, markers: bool):
    """The plate plane as a BGR float image at px_per_mm, and the plane half-extent E (mm):
    texture pixel (u, v) is plate point ((u - c) / s, (v - c) / s) with c = E * s."""
    import cv2
    model, m, k, kind, params = mode
    radius_mm = float(rig["plate"]["radius_mm"])
    truth["plate_radius_mm"] = radius_mm
    tags = rig["markers"]["tags"]
    size_mm = float(rig["markers"]["size_mm"])
    extent = max(abs(float(v)) for xy in tags.values() for v in xy) + size_mm / 2 + 25.0
    s = px_per_mm
    npx = int(round(2 * extent * s)) | 1
    c = (npx - 1) / 2.0
    yy, xx = np.mgrid[0:npx, 0:npx].astype(np.float32)
    x_mm, y_mm = (xx - c) / s, (yy - c) / s
    r_mm = np.hypot(x_mm, y_mm)

    # Table (wood-ish or dark cloth), then the printed sheet with the rig's tags.
    table = np.array(rng.choice([(60, 80, 110), (40, 40, 45), (90, 110, 140), (130, 130, 130)]), np.float32)
    img = table[None, None, :] * (1 + 0.08 * _tex_noise((npx, npx), 6 * s, rng))[..., None]
    if markers:
        half = extent - 10.0
        sheet = (np.abs(x_mm) < half) & (np.abs(y_mm) < half)
        paper = rng.uniform(225, 245)
        img[sheet] = paper
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, rig["markers"]["dictionary"]))
        side = int(round(size_mm * s))
        for tid, (tx, ty) in tags.items():
            tag = cv2.aruco.generateImageMarker(dictionary, int(tid), side)
            u0 = int(round(c + (float(tx) - size_mm / 2) * s))
            v0 = int(round(c + (float(ty) - size_mm / 2) * s))
            ink = 20 + 0.85 * tag.astype(np.float32) * (paper - 20) / 255.0
            img[v0:v0 + side, u0:u0 + side] = ink[..., None]
    # A clamp ring for clamped edges (half the time), a soft contact shadow otherwise.
    edge = model in ("clamped-membrane", "clamped-plate", "simply-supported-plate")
    if edge and rng.random() < 0.5:
        ring = (r_mm >= radius_mm) & (r_mm < radius_mm + rng.uniform(8, 18))
        img[ring] = np.array(rng.choice([(70, 70, 75), (160, 160, 165), (30, 30, 30)]), np.float32)
    else:
        shadow = np.clip((r_mm - radius_mm) / 6.0, 0, 1)
        img *= (0.75 + 0.25 * shadow)[..., None]
    # The plate: base colour, brushed or mottled texture, a bevel line at the rim.
    look = truth["plate_look"]
    base, tex = LOOKS[look]
    plate = r_mm < radius_mm
    brush = _tex_noise((npx, npx), 1.5 * s, rng) if rng.random() < 0.5 else _tex_noise((npx, npx), 4 * s, rng)
    col = np.array(base, np.float32)[None, :] + tex * brush[plate][:, None]
    img[plate] = col
    bevel = plate & (r_mm > radius_mm - 1.2)
    img[bevel] *= rng.uniform(0.6, 1.3)
    if model in FREE_EDGE and (m >= 1 or model == "centre-held-plate") and rng.random() < 0.7:
        bolt = r_mm < rng.uniform(6, 11)
        img[bolt] = np.array(rng.choice([(150, 150, 150), (90, 90, 95), (200, 200, 200)]), np.float32)
        truth["bolt"] = True

    # Sand: settle grains on the mode's amplitude, then splat them as small grains.
    g = 1201
    ax = np.linspace(-1, 1, g)
    gx, gy = np.meshgrid(ax, ax)
    rr, th = np.hypot(gx, gy), np.arctan2(gy, gx)
    phi = np.deg2rad(truth["phi_deg"])
    w = radial(kind, params, m, np.minimum(rr, 1.0)) * np.cos(m * (th - phi))
    w = w / (np.abs(w[rr <= 1]).max() + 1e-12)
    p = settle_grains(w, truth["n_grains"], truth["steps"], truth["hop"], truth["jitter"],
                      truth["particles"] == "antinodes", model in FREE_EDGE or model == "free-membrane", rng)
    u = c + p[:, 0] * radius_mm * s
    v = c + p[:, 1] * radius_mm * s
    dens, _, _ = np.histogram2d(v, u, bins=(npx, npx), range=((-0.5, npx - 0.5), (-0.5, npx - 0.5)))
    grain_px = truth["grain_mm"] * s
    dens = cv2.GaussianBlur(dens.astype(np.float32), (0, 0), max(0.5, grain_px / 2))
    cover = 1 - np.exp(-dens * (np.pi * (grain_px / 2) ** 2 + 0.3))
    sand = np.array(SANDS[truth["sand"]], np.float32)
    shade = (1 + 0.12 * _tex_noise((npx, npx), 0.7, rng))[..., None]
    img = img * (1 - cover[..., None]) + (sand[None, None, :] * shade) * cover[..., None]
    return np.clip(img, 0, 255), extent, s


def photograph(plane: np.ndarray, extent_mm: float, s: float, truth: dict, rng: np.random.Generator,
               size=(3000, 2000)):
    """Pinhole view of the plane: tilt about a random axis, lighting, blur, noise; uint8 BGR."""
    import cv2
    wpx, hpx = size
    f = rng.uniform(0.9, 1.4) * wpx
    K = np.array([[f, 0, wpx / 2 - 0.5 + rng.uniform(-20, 20)], [0, f, hpx / 2 - 0.5 + rng.uniform(-20, 20)],
                  [0, 0, 1]])
    tilt = np.deg2rad(truth["tilt_deg"])
    az = rng.uniform(0, 2 * np.pi)
    axis = np.array([np.cos(az), np.sin(az), 0.0])
    R, _ = cv2.Rodrigues(axis * tilt)
    spin, _ = cv2.Rodrigues(np.array([0, 0, rng.uniform(-np.pi, np.pi)]))
    R = R @ spin
    z = 2 * extent_mm * f / (0.9 * hpx)
    t = np.array([rng.uniform(-0.03, 0.03) * z, rng.uniform(-0.03, 0.03) * z, z])
    H_img_from_plate = K @ np.column_stack([R[:, 0], R[:, 1], t])
    c = (plane.shape[0] - 1) / 2.0
    T_plate_from_tex = np.array([[1 / s, 0, -c / s], [0, 1 / s, -c / s], [0, 0, 1]])
    H = H_img_from_plate @ T_plate_from_tex
    # Pre-blur the plane where it is shrunk, so the warp does not alias the grains.
    scale = np.sqrt(abs(np.linalg.det(H[:2, :2] / H[2, 2])))
    src = cv2.GaussianBlur(plane, (0, 0), max(0.01, 0.5 / max(scale, 1e-3))) if scale < 0.8 else plane
    img = cv2.warpPerspective(src.astype(np.float32), H, (wpx, hpx), flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=(50, 50, 50))
    yy, xx = np.mgrid[0:hpx, 0:wpx].astype(np.float32)
    rn = np.hypot(xx - wpx / 2, yy - hpx / 2) / np.hypot(wpx / 2, hpx / 2)
    light = (1 - truth["vignette"] * rn ** 2) * (1 + truth["gradient"] * (xx / wpx - 0.5))
    img = img * light[..., None] * truth["exposure"]
    if truth["glare"]:
        gx0, gy0 = rng.uniform(0.3, 0.7) * wpx, rng.uniform(0.3, 0.7) * hpx
        img += 70 * np.exp(-((xx - gx0) ** 2 + (yy - gy0) ** 2) / (2 * (0.06 * wpx) ** 2))[..., None]
    img = cv2.GaussianBlur(img, (0, 0), truth["blur_px"])
    img = img + rng.normal(0, truth["noise"], img.shape).astype(np.float32)
    ctr = H_img_from_plate @ np.array([0, 0, 1.0])
    truth["plate_center_px"] = [float(ctr[0] / ctr[2]), float(ctr[1] / ctr[2])]
    t_rim = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    radius_mm = truth["plate_radius_mm"]
    rim = H_img_from_plate @ np.stack([radius_mm * np.cos(t_rim), radius_mm * np.sin(t_rim), np.ones(360)])
    rim = rim[:2] / rim[2]
    # The rim's image is an ellipse: its mean distance from the centre's image, for a check in px.
    truth["plate_radius_px"] = float(np.hypot(rim[0] - truth["plate_center_px"][0], rim[1] - truth["plate_center_px"][1]).mean())
    return np.clip(img, 0, 255).astype(np.uint8)


def draw_truth(i: int, seed: int, modes: list, markers: bool) -> tuple:
    rng = np.random.default_rng([seed, i])
    mode = modes[rng.integers(len(modes))]
    model, m, k, kind, params = mode
    look = str(rng.choice(list(LOOKS)))
    powder = rng.random() < 0.2
    truth = {
        "model": model, "m": m, "circles": k, "circle_radii_over_a": [round(float(r), 5) for r in
                                                                        interior_zeros(kind, params, m)],
        "particles": "antinodes" if powder else "nodes", "markers": markers, "plate_look": look,
        "sand": "beige" if powder and look in ("black-paint", "steel", "green") else
        ("black" if powder else str(rng.choice(GOOD_SANDS[look]))),
        "phi_deg": float(rng.uniform(0, 180)), "n_grains": int(rng.integers(40_000, 160_000)),
        # Powder: a total drift of 0.06-0.32 a, from broad mounds filling the loops to tight heaps.
        "steps": int(rng.integers(15, 80) if powder else rng.integers(100, 250)),
        "hop": 0.004 if powder else float(rng.uniform(0.03, 0.06)),
        "jitter": float(rng.uniform(0.0015, 0.004)), "grain_mm": float(rng.uniform(0.3, 0.7)),
        "tilt_deg": float(rng.uniform(0, 20 if markers else 15)), "vignette": float(rng.uniform(0, 0.35)),
        "gradient": float(rng.uniform(-0.3, 0.3)), "exposure": float(rng.uniform(0.8, 1.1)),
        "glare": bool(rng.random() < 0.25), "blur_px": float(rng.uniform(0.4, 1.4)),
        "noise": float(rng.uniform(1, 5)), "jpeg_quality": int(rng.integers(75, 96)), "bolt": False,
    }
    if truth["sand"] == "black" and look == "black-paint":
        truth["sand"] = "white"
    return mode, truth, rng


def render_one(args) -> dict:
    i, seed, out, markers, size = args
    import cv2
    stem = f"{'markers' if markers else 'rim'}{i:04d}"
    if (out / f"{stem}.jpg").is_file() and (out / f"{stem}.truth.json").is_file():
        return {"stem": stem, **json.loads((out / f"{stem}.truth.json").read_text())}  # rendered before
    modes = mode_table()
    rig = json.loads(RIG.read_text())
    mode, truth, rng = draw_truth(i, seed, modes, markers)
    plane, extent, s = draw_plane(rig, mode, truth, rng, px_per_mm=4.0, markers=markers)
    img = photograph(plane, extent, s, truth, rng, size=size)
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, truth["jpeg_quality"]])
    (out / f"{stem}.jpg").write_bytes(buf.tobytes())
    (out / f"{stem}.truth.json").write_text(json.dumps(truth, indent=1))
    return {"stem": stem, **truth}


def analyse_one(args) -> dict:
    path, truth = args
    import chladni_vision as cv
    t0 = time.perf_counter()
    try:
        res = cv.analyse(str(path), rig=str(RIG) if truth["markers"] else None)
        d = res.to_dict()
    except Exception as exc:  # a crash is a result of the check, not a reason to stop it
        d = {"status": "crash", "error": f"{type(exc).__name__}: {exc}"}
    row = {"stem": path.stem, "truth_model": truth["model"], "m": truth["m"], "circles": truth["circles"],
           "particles": truth["particles"], "markers": truth["markers"], "look": truth["plate_look"],
           "sand": truth["sand"], "tilt_deg": round(truth["tilt_deg"], 1), "bolt": truth["bolt"],
           "status": d.get("status"), "got_model": d.get("model"), "got_diameters": d.get("nodal_diameters"),
           "got_circles": d.get("nodal_circles"), "confidence": d.get("confidence"),
           "got_particles": d.get("particles"), "seconds": round(time.perf_counter() - t0, 2)}
    row["counts"] = row["status"] == "ok" and (row["got_diameters"], row["got_circles"]) == (row["m"], row["circles"])
    fam = lambda mod: "free-edge" if mod in FREE_EDGE else mod  # noqa: E731 - the two are told apart by m = 0 only
    row["model_ok"] = row["counts"] and fam(row["got_model"]) == fam(row["truth_model"])
    return row


def summarise(rows: list) -> str:
    def pct(x, n):
        return f"{100 * x / n:.1f} %" if n else "-"
    lines = ["| group | N | ok status | counts right | counts + model right | polarity right |",
             "| --- | ---: | ---: | ---: | ---: | ---: |"]
    groups = {"all": rows, "markers": [r for r in rows if r["markers"]], "rim only": [r for r in rows if not r["markers"]],
              "heavy sand": [r for r in rows if r["particles"] == "nodes"],
              "powder": [r for r in rows if r["particles"] == "antinodes"]}
    for mod in MODELS:
        groups[f"model {mod}"] = [r for r in rows if r["truth_model"] == mod]
    for name, g in groups.items():
        n = len(g)
        lines.append(f"| {name} | {n} | {pct(sum(r['status'] == 'ok' for r in g), n)} | "
                     f"{pct(sum(r['counts'] for r in g), n)} | {pct(sum(r['model_ok'] for r in g), n)} | "
                     f"{pct(sum(r['got_particles'] == r['particles'] for r in g), n)} |")
    right = sorted(r["confidence"] or 0 for r in rows if r["counts"])
    wrong = [r for r in rows if r["status"] == "ok" and not r["counts"]]
    if right:
        thr = right[int(0.05 * (len(right) - 1))]
        cw = sum((r["confidence"] or 0) >= thr for r in wrong)
        lines.append("")
        lines.append(f"Confident wrong (ok status, counts wrong, confidence >= p5 of right ones = {thr:.3f}): "
                     f"{cw} of {len(wrong)}.")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="folder for the photos (reused) and the results")
    ap.add_argument("--results", type=Path, help="write accuracy.md and cases.jsonl here (default --out)")
    ap.add_argument("--count", type=int, default=60, help="photos per group (markers, rim only)")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--size", type=int, nargs=2, default=(3000, 2000), metavar=("W", "H"))
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--no-rim", action="store_true", help="markers photos only")
    a = ap.parse_args(argv)
    if not REFERENCE.is_dir():
        print(f"alt_render: {REFERENCE}: the reference tables are missing", file=sys.stderr)
        return 2
    a.out.mkdir(parents=True, exist_ok=True)
    jobs = [(i, a.seed, a.out, True, tuple(a.size)) for i in range(a.count)]
    if not a.no_rim:
        jobs += [(i, a.seed + 1, a.out, False, tuple(a.size)) for i in range(a.count)]
    t0 = time.time()
    with ProcessPoolExecutor(a.workers) as ex:
        truths = list(ex.map(render_one, jobs))
    print(f"rendered {len(truths)} photos in {time.time() - t0:.0f} s")
    t0 = time.time()
    with ProcessPoolExecutor(a.workers) as ex:
        rows = list(ex.map(analyse_one, [(a.out / f"{t['stem']}.jpg", t) for t in truths]))
    print(f"analysed in {time.time() - t0:.0f} s")
    res_dir = a.results or a.out
    res_dir.mkdir(parents=True, exist_ok=True)
    with open(res_dir / "cases.jsonl", "w") as fh:
        for r in rows:
            fh.write(json.dumps(r) + "\n")
    text = summarise(rows)
    (res_dir / "accuracy.md").write_text(f"# Cross-check on an independent renderer (seed {a.seed})\n\n{text}\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
