"""Quick accuracy check of analyse() on fresh renders, over the issue's condition groups.

    /work/venv/bin/python benchmarks/accuracy_quick.py --n 12 --size 1600x1200 --seed 0

Groups (issue 4, "Accuracy and speed to reach"; m <= 6, n <= 4, single modes):
  easy      markers, tilt <= 20 deg, moderate noise
  hard      markers, tilt <= 40 deg, lens distortion with its camera file, sparse sand, wide
            lines, strong noise
  rim       no markers (rim only), the same hard conditions
  bolted    free-edge plates held by a centre bolt (hub or point support)
  superpos  superpositions (a second mode mixed in): should not come back as a confident 'ok'

Per group: exact (m, n) rate (in the truth model's convention), exact_or_twin (also counting
the clamped membrane / simply supported plate read in each other's convention: the two share
their nodal radii), counts rate (m and the identified mode's number of interior circles,
model-free), model rate, median |radius error| (over a, when the counts
agree) and |angle error| (deg), the confident-wrong rate (wrong answers whose confidence is at
least the 5th percentile of the right ones'), statuses and the median analysis time; pooled
over the single-mode groups: the same confident-wrong rate and the reliability (exact rate per
confidence bin). Nothing is tuned here; it only measures. Renders go to memory, never to the
repository. identify's factors and thresholds were chosen at --seed 0; --seed 1 and 2 are
the held-out sets quoted in docs/analysis.md.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter

import numpy as np

HARD = dict(tilt_deg=(0.0, 40.0), k1=(-0.15, 0.08), n_grains=(8000, 25000),
            line_width_over_a=(0.035, 0.06), noise=(3.0, 6.0))
GROUPS = {
    "easy": dict(tilt_deg=(0.0, 20.0), k1=(-0.05, 0.03), noise=(0.5, 2.0), no_markers_p=0.0),
    "hard": dict(HARD, no_markers_p=0.0),
    "rim": dict(HARD, no_markers_p=1.0),
    "bolted": dict(models=("centre-held-plate",), tilt_deg=(0.0, 30.0), no_markers_p=0.0),
    "superpos": dict(superposition_p=1.0, no_markers_p=0.0, tilt_deg=(0.0, 20.0)),
}
COMMON = dict(m=(0, 6), n=(1, 4), superposition_p=0.0)


def _angle_err(meas, truth):
    if len(meas) != len(truth) or not truth:
        return None
    d = np.abs(((np.asarray(meas)[:, None] - np.asarray(truth)[None, :]) + 90.0) % 180.0 - 90.0)
    return float(np.max(d.min(axis=0)))


def run_group(name, n, size, seed, camera_file=True):
    from chladni_vision.pipeline import analyse
    from chladni_vision.synthetic import random_scene, render

    ranges = {**COMMON, **GROUPS[name], "image_size": size}
    rows = []
    for i in range(n):
        rng = np.random.default_rng([seed, i, sum(map(ord, name))])
        scene = random_scene(rng, **ranges)
        rend = render(scene, seed=int(rng.integers(2**31)))
        import cv2

        img = cv2.imdecode(np.frombuffer(rend.jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)
        t0 = time.perf_counter()
        res = analyse(img, rig=rend.rig, camera=rend.camera if camera_file else None)
        dt = time.perf_counter() - t0
        tr = rend.truth
        k_true = len(tr["circle_radii_over_a"])
        k_got = len((res.details.get("identify") or {}).get("predicted_radii_over_a") or [])
        counts_ok = res.status == "ok" and res.m == tr["m"] and k_got == k_true
        # The clamped membrane and the simply supported plate share their radii (< 0.006 a):
        # the same pattern read in the twin's convention (n differs by one).
        twin = {"clamped-membrane": "simply-supported-plate",
                "simply-supported-plate": "clamped-membrane"}.get(scene.model)
        r_err = None
        if res.nodal_circles == k_true and k_true:
            r_err = float(np.max(np.abs(np.asarray(res.circle_radii_over_a) - np.asarray(tr["circle_radii_over_a"]))))
        rows.append(dict(
            model=scene.model, m=tr["m"], n=tr["n"], got=(res.model, res.m, res.n), status=res.status,
            exact=res.status == "ok" and (res.m, res.n) == (tr["m"], tr["n"]), counts=counts_ok,
            exact_or_twin=res.status == "ok" and ((res.m, res.n) == (tr["m"], tr["n"])
                                                  or (counts_ok and res.model == twin)),
            model_ok=res.model == scene.model,
            free_edge=res.model in ("free-plate", "centre-held-plate"),
            conf=float(res.confidence), r_err=r_err,
            a_err=_angle_err(res.diameter_angles_deg, tr["diameter_angles_deg"]) if res.nodal_diameters == tr["m"] else None,
            seconds=dt, single=tr.get("single_mode", True),
            purity=(res.details.get("geometry") or {}).get("angular_purity"),
            max_z=(res.details.get("identify") or {}).get("max_z")))
    return rows


def summarise(name, rows):
    ex = np.array([r["exact"] for r in rows])
    conf = np.array([r["conf"] for r in rows])
    out = {"group": name, "n": len(rows), "exact_mn": float(ex.mean()),
           "exact_or_twin": float(np.mean([r["exact_or_twin"] for r in rows])),
           "counts": float(np.mean([r["counts"] for r in rows])),
           "model": float(np.mean([r["model_ok"] for r in rows])),
           "statuses": dict(Counter(r["status"] for r in rows)),
           "median_seconds": float(np.median([r["seconds"] for r in rows]))}
    rerr = [r["r_err"] for r in rows if r["r_err"] is not None]
    aerr = [r["a_err"] for r in rows if r["a_err"] is not None]
    out["median_radius_err_over_a"] = float(np.median(rerr)) if rerr else None
    out["median_angle_err_deg"] = float(np.median(aerr)) if aerr else None
    if ex.any() and (~ex).any():
        t = float(np.percentile(conf[ex], 5))
        out["confident_wrong"] = float(np.mean(conf[~ex] >= t))
        out["conf_5pct_right"] = t
    if name == "bolted":
        out["free_edge_named"] = float(np.mean([r["free_edge"] for r in rows]))
    if name == "superpos":
        out["confident_ok"] = float(np.mean([(r["status"] == "ok") and r["conf"] >= 0.8 for r in rows]))
    pur = [r["purity"] for r in rows if r.get("purity") is not None]
    out["angular_purity_quartiles"] = [round(float(q), 3) for q in np.percentile(pur, [25, 50, 75])] if pur else None
    out["wrong"] = [f"{r['model']} ({r['m']},{r['n']}) -> {r['got']} {r['status']} conf {r['conf']:.2f}"
                    for r in rows if not r["exact"]]
    return out


CONF_BINS = (0.0, 0.2, 0.4, 0.6, 0.8, 0.9, 1.0)


def pooled(rows):
    """Over single-mode rows: exact rate, confident-wrong rate and reliability per confidence bin."""
    ex = np.array([r["exact"] for r in rows], bool)
    conf = np.array([r["conf"] for r in rows])
    out = {"n": len(rows), "exact_mn": float(ex.mean()) if len(ex) else None}
    if ex.any() and (~ex).any():
        t = float(np.percentile(conf[ex], 5))
        out.update(conf_5pct_right=t, confident_wrong=float(np.mean(conf[~ex] >= t)),
                   wrong_at_0_8=float(np.mean(conf[~ex] >= 0.8)))
    rel = {}
    for lo, hi in zip(CONF_BINS[:-1], CONF_BINS[1:]):
        sel = (conf >= lo) & ((conf < hi) if hi < 1.0 else (conf <= hi))
        rel[f"{lo:.1f}-{hi:.1f}"] = [round(float(ex[sel].mean()), 3) if sel.any() else None, int(sel.sum())]
    out["reliability"] = rel   # bin -> [exact rate, count]
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=12, help="renders per group")
    ap.add_argument("--size", default="1600x1200", help="image size WxH")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--groups", default=",".join(GROUPS))
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    size = tuple(int(v) for v in a.size.lower().split("x"))
    results, single = [], []
    for g in a.groups.split(","):
        rows = run_group(g, a.n, size, a.seed)
        if g != "superpos":
            single += rows
        s = summarise(g, rows)
        results.append(s)
        if not a.json:
            keys = [k for k in s if k not in ("group", "wrong")]
            print(f"[{g}] " + ", ".join(f"{k}={s[k]:.3f}" if isinstance(s[k], float) else f"{k}={s[k]}"
                                        for k in keys), flush=True)
            for w in s["wrong"]:
                print(f"    {w}")
    if single:
        pool = {"group": "pooled single-mode", **pooled(single)}
        results.append(pool)
        if not a.json:
            print("[pooled] " + ", ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}"
                                          for k, v in pool.items() if k != "group"))
    if a.json:
        print(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
