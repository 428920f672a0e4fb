"""Calibration report: a plain-text summary and diagnostic figures (matplotlib, Agg)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import _atomic

__all__ = ["format_report", "write_plots"]


def _fmt(v, nd=3):
    return "-" if v is None or not np.isfinite(v) else f"{v:.{nd}f}"


def format_report(res) -> str:
    """The calibration report as text (what ``chladni calibrate`` prints on stdout)."""
    lines = []
    if not res:
        lines.append(f"calibration failed: {res.reason}")
    else:
        cam = res.camera
        w, h = res.image_size
        lines.append(f"camera {w} x {h}, model {res.model} (chosen by held-out error: "
                     + ", ".join(f"{m} {v:.4f} px" for m, v in res.model_scores.items()) + ")")
        lines.append(f"RMS {res.rms_px:.4f} px; leave-one-view-out RMS {_fmt(res.cv_rms_px, 4)} px; "
                     f"plain OpenCV (5 terms, no rejection) {_fmt(res.opencv_plain_rms_px, 4)} px")
        s = res.std
        lines.append(f"fx {cam.fx:.2f} +- {s.get('fx', float('nan')):.2f}   fy {cam.fy:.2f} +- "
                     f"{s.get('fy', float('nan')):.2f}   cx {cam.cx:.2f} +- {s.get('cx', float('nan')):.2f}   "
                     f"cy {cam.cy:.2f} +- {s.get('cy', float('nan')):.2f}  (px, 1 sigma)")
        names = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")
        lines.append("dist " + "  ".join(f"{n} {v:+.5f}" + (f" +- {s[n]:.5f}" if n in s else "")
                                         for n, v in zip(names, cam.dist.ravel())))
        lines.append(f"views used {res.views_used} of {len(res.views)}; corners used {res.corners_used}, "
                     f"rejected {res.corners_rejected}; frame coverage "
                     f"{100 * res.coverage.get('grid_cells_covered', 0):.0f} % of grid cells")
    lines.append("")
    lines.append(f"{'view':<40} {'found':>5} {'used':>5} {'rms_px':>7} {'cv_px':>7}  note")
    for v in res.views:
        name = v.name if len(v.name) <= 40 else "..." + v.name[-37:]
        lines.append(f"{name:<40} {v.corners_detected:>5} {v.corners_used:>5} {_fmt(v.rms_px):>7} "
                     f"{_fmt(v.cv_rms_px):>7}  {'' if v.used else 'NOT USED: '}{v.reason}")
    for wmsg in res.warnings:
        lines.append(f"warning: {wmsg}")
    return "\n".join(lines) + "\n"


def write_plots(res, folder) -> list:
    """Write coverage.png, residuals.png and per_view.png into ``folder``; return their paths."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    w, h = res.image_size
    paths = []
    used = [(res.detections[i], m) for i, m in zip(res.used_index, res.used_masks)]

    # Coverage: every detected corner, used ones coloured by view; the corner zones the warning checks.
    fig = Figure(figsize=(8, 8 * h / w + 0.6))
    ax = fig.add_subplot()
    for d in res.detections:
        if len(d):
            ax.plot(d.image_points[:, 0], d.image_points[:, 1], ".", color="0.75", ms=2)
    cmap = matplotlib.colormaps["tab20"]
    for k, (d, m) in enumerate(used):
        ax.plot(d.image_points[m, 0], d.image_points[m, 1], ".", color=cmap(k % 20), ms=3)
    z = res.coverage.get("corner_zone_frac", 1 / 6)
    from matplotlib.patches import Rectangle

    for x, y in ((0, 0), (w * (1 - z), 0), (0, h * (1 - z)), (w * (1 - z), h * (1 - z))):
        ax.add_patch(Rectangle((x, y), w * z, h * z, fill=False, ls="--", ec="tab:red", lw=0.8))
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)
    ax.set_aspect("equal")
    ax.set_title(f"corner coverage ({res.views_used} views; grey: not used; dashed: corner zones)")
    ax.set_xlabel("x (px)")
    ax.set_ylabel("y (px)")
    paths.append(_savefig(fig, folder / "coverage.png"))

    # Residual vectors of the final fit, magnified.
    fig = Figure(figsize=(8, 8 * h / w + 0.6))
    ax = fig.add_subplot()
    if res.fit is not None and used:
        pts = np.concatenate([d.image_points[m] for d, m in used])
        r = np.concatenate(res.fit.residuals)
        rms = max(float(np.sqrt(np.mean(np.sum(r * r, 1)))), 1e-6)
        scale = 0.03 * w / rms          # an RMS-sized residual drawn 3 % of the width long
        q = ax.quiver(pts[:, 0], pts[:, 1], r[:, 0], r[:, 1], np.linalg.norm(r, axis=1), angles="xy",
                      scale_units="xy", scale=1 / scale, cmap="viridis", width=0.002)
        fig.colorbar(q, ax=ax, label="residual (px)", shrink=0.7)
        ax.set_title(f"residuals (projected - detected) x {scale:.0f}; RMS {res.rms_px:.3f} px, model {res.model}")
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)
    ax.set_aspect("equal")
    paths.append(_savefig(fig, folder / "residuals.png"))

    # Per-view errors: fit and held-out.
    fig = Figure(figsize=(max(6, 0.35 * len(res.views) + 2), 4))
    ax = fig.add_subplot()
    x = np.arange(len(res.views))
    fit_e = [v.rms_px if v.rms_px is not None else np.nan for v in res.views]
    cv_e = [v.cv_rms_px if v.cv_rms_px is not None else np.nan for v in res.views]
    ax.bar(x - 0.2, fit_e, 0.4, label="fit RMS")
    ax.bar(x + 0.2, cv_e, 0.4, label="held-out RMS")
    for i, v in enumerate(res.views):
        if not v.used:
            ax.axvspan(i - 0.5, i + 0.5, color="tab:red", alpha=0.15, lw=0)
    ax.set_xticks(x, [str(i) for i in x])
    ax.set_xlabel("view (input order; red: not used)")
    ax.set_ylabel("px")
    ax.legend()
    ax.set_title("per-view reprojection error")
    paths.append(_savefig(fig, folder / "per_view.png"))
    return paths


def _savefig(fig, path: Path) -> str:
    fig.tight_layout()
    with _atomic.atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    return str(path)
