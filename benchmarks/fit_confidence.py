"""Fit the confidence model (chladni_vision/confidence.py) to benchmark results.

    python benchmarks/fit_confidence.py dev=/tmp/dev/cases.jsonl dev2=... quick=... heldout=... \\
        [--features a,b,c] [--out chladni_vision/data/confidence_model.json]

Without --features the features are selected (below). The stored model was made with
--features logit_counts,log_fit,few_diameters,max_z_over3,unmatched_share,pattern_rival --l2 3 on dev,
dev2, quick, heldout and fresh.

P(exact (m, n) right | features) by L2-regularised logistic regression (scipy.optimize), on
every answered photo (status ok; superpositions answered ok count as wrong). Features are chosen
by greedy forward selection scored ACROSS SETS: each set in turn is left out, the model fitted on
the others, and the left-out set's confident-wrong share (wrong answers at or above the 5th
percentile of right answers' confidence) and AUC are what counts, not the fit. Prints, per
left-out set: exact rate, AUC, confident-wrong share, log-loss and a reliability table
(predicted vs observed in bins), for the chosen model and for the old confidence.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from chladni_vision import confidence as C  # noqa: E402

#: Bins of the reliability table.
BINS = (0.0, 0.1, 0.3, 0.5, 0.7, 0.9, 1.0001)


def load(spec: str):
    """NAME=cases.jsonl (or a folder holding one) -> (name, rows answered ok with evidence)."""
    name, _, path = spec.partition("=")
    p = Path(path or name)
    if p.is_dir():
        p = p / "cases.jsonl"
    rows = [json.loads(line) for line in p.read_text().splitlines() if line.strip()]
    ok = [r for r in rows if r.get("status") == "ok" and r.get("confidence_evidence")]
    missing = sum(r.get("status") == "ok" and not r.get("confidence_evidence") for r in rows)
    if missing:
        raise SystemExit(f"{p}: {missing} answered rows carry no confidence_evidence (an old run?)")
    return (name if path else p.parent.name), ok, len(rows)


def design(rows, names):
    """(X, y): the features ``names`` of each row (computed once per row and cached on it)."""
    for r in rows:
        if "_features" not in r:
            r["_features"] = C.features(r["confidence_evidence"])
    X = np.array([[r["_features"][n] for n in names] for r in rows], float)
    y = np.array([bool(r["exact"]) for r in rows], float)
    return X.reshape(len(rows), len(names)), y


def fit(X, y, l2: float, names=None):
    """(intercept, coef, mean, scale) of the L2 logistic regression on standardised X, each
    coefficient held to its feature's sign (confidence.SIGNS) when ``names`` are given."""
    mu = X.mean(axis=0) if X.size else np.zeros(X.shape[1])
    sd = X.std(axis=0) if X.size else np.ones(X.shape[1])
    sd = np.where(sd > 1e-9, sd, 1.0)
    Z = (X - mu) / sd
    A = np.c_[np.ones(len(Z)), Z]

    def loss(w):
        t = A @ w
        nll = np.sum(np.logaddexp(0.0, t) - y * t)
        g = A.T @ (1.0 / (1.0 + np.exp(-t)) - y)
        g[1:] += l2 * w[1:]
        return nll + 0.5 * l2 * np.sum(w[1:] ** 2), g

    sign = [C.SIGNS.get(n, 0) for n in names] if names is not None else [0] * Z.shape[1]
    bounds = [(None, None)] + [((0.0, None) if s > 0 else (None, 0.0) if s < 0 else (None, None)) for s in sign]
    w = minimize(loss, np.zeros(A.shape[1]), jac=True, method="L-BFGS-B", bounds=bounds).x
    return float(w[0]), w[1:], mu, sd


def prob(model, X):
    b, w, mu, sd = model
    return 1.0 / (1.0 + np.exp(-np.clip(b + ((X - mu) / sd) @ w, -30, 30)))


def auc(p, y) -> float:
    pos, neg = p[y == 1], p[y == 0]
    if not len(pos) or not len(neg):
        return float("nan")
    return float((np.sum(pos[:, None] > neg[None, :]) + 0.5 * np.sum(pos[:, None] == neg[None, :]))
                 / (len(pos) * len(neg)))


def confident_wrong(p, y, single):
    """(share of wrong single-mode answers at or above the right ones' 5th percentile, count, wrong)."""
    right = p[(y == 1) & single]
    wrong = p[(y == 0) & single]
    if not len(right) or not len(wrong):
        return 0.0, 0, len(wrong)
    thr = np.percentile(right, 5.0)
    k = int(np.sum(wrong >= thr))
    return k / len(wrong), k, len(wrong)


def log_loss(p, y) -> float:
    p = np.clip(p, 1e-6, 1 - 1e-6)
    return float(-np.mean(y * np.log(p) + (1 - y) * np.log(1 - p)))


def loso(sets, names, l2):
    """Leave-one-set-out predictions {set: p} for the feature list ``names``."""
    out = {}
    for held in sets:
        tr = [r for s, rows in sets.items() if s != held for r in rows]
        Xt, yt = design(tr, names)
        Xh, _ = design(sets[held], names)
        out[held] = prob(fit(Xt, yt, l2, names), Xh)
    return out


def score(sets, preds) -> dict:
    res = {}
    for s, rows in sets.items():
        y = np.array([bool(r["exact"]) for r in rows], float)
        single = np.array([bool(r.get("single_mode", True)) for r in rows])
        share, k, nw = confident_wrong(preds[s], y, single)
        res[s] = {"auc": auc(preds[s], y), "cw_share": share, "cw": k, "wrong": nw,
                  "log_loss": log_loss(preds[s], y), "n": len(rows), "exact": float(y.mean())}
    return res


#: Selection objectives over the left-out sets' scores (lower is better). "cw": the
#: confident-wrong share with AUC and log-loss as tie-breaks (a share moves by one photo in
#: ~20 wrong ones, so it is noisy); "auc": 1 - mean AUC plus the log-loss; "logloss".
OBJECTIVES = {
    "cw": lambda v: (np.mean([r["cw_share"] for r in v]) - 0.5 * np.mean([r["auc"] for r in v])
                     + 0.2 * np.mean([r["log_loss"] for r in v])),
    "auc": lambda v: 1.0 - np.mean([r["auc"] for r in v]) + 0.2 * np.mean([r["log_loss"] for r in v]),
    "logloss": lambda v: float(np.mean([r["log_loss"] for r in v])),
}
OBJECTIVE = "cw"


def objective(res) -> float:
    return float(OBJECTIVES[OBJECTIVE](list(res.values())))


def select(sets, l2, max_features: int, candidates, min_gain: float):
    chosen, best = [], float("inf")
    while len(chosen) < max_features:
        trials = []
        for f in candidates:
            if f in chosen:
                continue
            names = chosen + [f]
            trials.append((objective(score(sets, loso(sets, names, l2))), f))
        if not trials:
            break
        val, f = min(trials)
        if val > best - min_gain:     # (a gain of one photo's worth is noise)
            break
        chosen.append(f)
        best = val
        print(f"  + {f:22s} objective {val:.4f}", file=sys.stderr)
    return chosen


def reliability(p, y):
    rows = []
    for lo, hi in zip(BINS[:-1], BINS[1:]):
        sel = (p >= lo) & (p < hi)
        if sel.any():
            rows.append((lo, min(hi, 1.0), int(sel.sum()), float(p[sel].mean()), float(y[sel].mean())))
    return rows


def report(title, sets, preds) -> list[str]:
    res = score(sets, preds)
    lines = [f"### {title}", "", "| set | answered | exact | AUC | confident wrong | log-loss |",
             "|---|---|---|---|---|---|"]
    for s, r in res.items():
        lines.append(f"| {s} | {r['n']} | {100 * r['exact']:.1f} % | {r['auc']:.3f} | "
                     f"{r['cw']} of {r['wrong']} ({100 * r['cw_share']:.1f} %) | {r['log_loss']:.3f} |")
    p = np.concatenate([preds[s] for s in sets])
    y = np.concatenate([[bool(r["exact"]) for r in rows] for rows in sets.values()]).astype(float)
    lines += ["", "| confidence bin | photos | mean predicted | observed right |", "|---|---|---|---|"]
    lines += [f"| {lo:.1f}-{hi:.1f} | {n} | {mp:.2f} | {ob:.2f} |" for lo, hi, n, mp, ob in reliability(p, y)]
    return lines + [""]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sets", nargs="+", help="NAME=cases.jsonl (or its folder)")
    ap.add_argument("--features", help="comma-separated feature list (default: greedy selection)")
    ap.add_argument("--max-features", type=int, default=8)
    ap.add_argument("--exclude", default="logit_legacy",
                    help="candidate features left out of the selection (default: the old confidence, "
                         "so that the model rests on the raw evidence)")
    ap.add_argument("--min-gain", type=float, default=0.005,
                    help="smallest gain of the objective for which a feature is added")
    ap.add_argument("--objective", choices=sorted(OBJECTIVES), default="cw",
                    help="what the leave-one-set-out selection minimises")
    ap.add_argument("--l2", type=float, default=1.0, help="L2 weight on the standardised coefficients")
    ap.add_argument("--out", help="write the model JSON here (e.g. chladni_vision/data/confidence_model.json)")
    ap.add_argument("--report", help="write the markdown report here")
    args = ap.parse_args(argv)

    globals()["OBJECTIVE"] = args.objective
    loaded = [load(s) for s in args.sets]
    sets = {name: rows for name, rows, _ in loaded}
    skip = set(filter(None, args.exclude.split(",")))
    names = args.features.split(",") if args.features else select(
        sets, args.l2, args.max_features, [f for f in C.FEATURES if f not in skip], args.min_gain)
    legacy = {s: np.array([C._get(r["confidence_evidence"], "legacy_confidence") for r in rows])
              for s, rows in sets.items()}
    lines = [f"Features: {', '.join(names)} (L2 {args.l2})", ""]
    lines += report("Old confidence (product of hand-set factors)", sets, legacy)
    held_out = loso(sets, names, args.l2)
    lines += report("Model, each set left out of its own fit (leave-one-set-out)", sets, held_out)
    X, y = design([r for rows in sets.values() for r in rows], names)
    model = fit(X, y, args.l2, names)
    lines += report("Model fitted on all sets (in-sample)", sets,
                    {s: prob(model, design(rows, names)[0]) for s, rows in sets.items()})
    b, w, mu, sd = model
    lines += ["| feature | coefficient (per SD) | mean | SD |", "|---|---|---|---|"]
    lines += [f"| {n} | {c:+.3f} | {m:.3f} | {s:.3f} |" for n, c, m, s in zip(names, w, mu, sd)]
    text = "\n".join(lines)
    print(text)
    if args.report:
        Path(args.report).write_text(text + "\n")
    if args.out:
        d = {"version": 1, "kind": "logistic regression, P(exact (m, n) right | features)",
             "features": names, "intercept": round(b, 6), "coef": [round(float(v), 6) for v in w],
             "mean": [round(float(v), 6) for v in mu], "scale": [round(float(v), 6) for v in sd],
             "l2": args.l2, "training_sets": {name: {"answered": len(rows), "photos": total}
                                               for name, rows, total in loaded},
             "leave_one_set_out": {k: {"auc": round(v["auc"], 4), "confident_wrong": v["cw"], "wrong": v["wrong"],
                                       "log_loss": round(v["log_loss"], 4)}
                                   for k, v in score(sets, held_out).items()},
             "date": _dt.date.today().isoformat(), "script": "benchmarks/fit_confidence.py"}
        Path(args.out).write_text(json.dumps(d, indent=1) + "\n")
        print(f"wrote {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
