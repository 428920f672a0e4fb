"""A self-contained HTML report of a batch: overlay thumbnails, a sortable table, matplotlib plots.

One file, nothing fetched: thumbnails and plots are base64-embedded images, the
sorting is a few lines of inline JavaScript. Plots are built on
``matplotlib.figure.Figure`` (no pyplot state), so this works in worker threads
and headless.

    >>> from chladni_vision.batch import read_jsonl
    >>> write_report(read_jsonl("results.jsonl"), "report.html")
"""
from __future__ import annotations

import base64
import html
import io
from collections import Counter
from pathlib import Path

from . import _atomic

THUMB_PX = 240  # longest side of an embedded overlay thumbnail


def _mode_label(row: dict) -> str:
    if row.get("status") != "ok" or row.get("m") is None:
        return ""
    return f"{row.get('model') or '?'} ({row['m']},{row['n']})"


def _fig_png_b64(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _figure(w_in=6.4, h_in=3.6):
    from matplotlib.figure import Figure

    return Figure(figsize=(w_in, h_in), layout="constrained")


def plot_mode_histogram(rows):
    """Bar chart: number of photos per identified mode (and per failure status)."""
    fig = _figure()
    ax = fig.add_subplot()
    modes = Counter(_mode_label(r) for r in rows if _mode_label(r))
    fails = Counter(r.get("status") for r in rows if r.get("status") != "ok")
    labels = sorted(modes, key=lambda k: (-modes[k], k)) + sorted(fails, key=lambda k: (-fails[k], k))
    counts = [modes[k] for k in labels[:len(modes)]] + [fails[k] for k in labels[len(modes):]]
    colours = ["tab:blue"] * len(modes) + ["tab:red"] * len(fails)
    if labels:
        ax.barh(range(len(labels)), counts, color=colours)
        ax.set_yticks(range(len(labels)), labels)
        ax.invert_yaxis()
    ax.set_xlabel("photos")
    ax.set_title("Modes identified (blue) and photos without a mode (red)")
    fig.set_figheight(max(2.0, 0.8 + 0.28 * len(labels)))
    return fig


def plot_confidence(rows):
    """Histogram of the confidence of identified photos, in [0, 1]."""
    import numpy as np

    fig = _figure(6.4, 3.0)
    ax = fig.add_subplot()
    conf = [float(r["confidence"]) for r in rows if r.get("status") == "ok" and r.get("confidence") is not None]
    ax.hist(conf, bins=np.linspace(0.0, 1.0, 21), color="tab:blue", edgecolor="white")
    ax.set_xlim(0.0, 1.0)
    ax.set_xlabel("confidence")
    ax.set_ylabel("photos")
    ax.set_title(f"Confidence of the {len(conf)} identified photos")
    return fig


def theory_radii(row: dict) -> list[float] | None:
    """The identified model's nodal-circle radii r/a for the row's (m, n), or None when not circular."""
    from .physics import CIRCULAR_MODELS, get_mode

    model = row.get("model")
    if row.get("status") != "ok" or model not in CIRCULAR_MODELS or row.get("m") is None:
        return None
    details = row.get("details") or {}
    kw = {k: details[k] for k in ("nu", "hub_ratio") if isinstance(details.get(k), (int, float))}
    try:
        return list(get_mode(model, int(row["m"]), int(row["n"]), **kw).circle_radii_over_a)
    except (ValueError, TypeError):
        return None


def plot_radii_vs_theory(rows):
    """Measured nodal-circle radii r/a against the identified mode's theoretical radii.

    Left: measured against theory (y = x is perfect). Right: measured - theory, where
    errors of a few thousandths of the radius are visible.
    """
    fig = _figure(9.6, 4.4)
    ax, res = fig.subplots(1, 2, width_ratios=(1, 1.25))
    ax.plot([0, 1], [0, 1], color="0.6", lw=1, label="measured = theory")
    res.axhline(0.0, color="0.6", lw=1)
    by_model: dict[str, tuple[list, list]] = {}
    for r in rows:
        th = theory_radii(r)
        meas = r.get("circle_radii_over_a") or []
        if th is None or not meas:
            continue
        xs, ys = by_model.setdefault(r["model"], ([], []))
        for t, m in zip(th, meas):  # innermost first in both
            if m is not None:
                xs.append(t)
                ys.append(m)
    for model, (xs, ys) in sorted(by_model.items()):
        ax.scatter(xs, ys, s=14, alpha=0.75, label=model)
        res.scatter(xs, [y - x for x, y in zip(xs, ys)], s=14, alpha=0.75)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_aspect("equal")
    ax.set_xlabel("theory r/a (identified model and mode)")
    ax.set_ylabel("measured r/a")
    ax.set_title("Nodal circles: measured against theory")
    ax.legend(loc="upper left", fontsize=8)
    res.set_xlim(0, 1)
    res.set_xlabel("theory r/a")
    res.set_ylabel("measured - theory (fraction of the radius a)")
    res.set_title("Radius error")
    return fig


def _thumbnail_b64(path, px: int = THUMB_PX) -> str | None:
    """A JPEG thumbnail of an image file, base64; None when missing or unreadable."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            im.thumbnail((px, px))
            buf = io.BytesIO()
            im.convert("RGB").save(buf, format="JPEG", quality=82)
    except (OSError, UnidentifiedImageError, ValueError):
        return None
    return base64.b64encode(buf.getvalue()).decode("ascii")


_CSS = """
body{font-family:system-ui,sans-serif;margin:1.5em;color:#222}
table{border-collapse:collapse;font-size:13px}
th,td{border:1px solid #ccc;padding:3px 6px;vertical-align:middle;text-align:left}
th{background:#eee;cursor:pointer;user-select:none;position:sticky;top:0}
th.asc::after{content:" \\25B2"} th.desc::after{content:" \\25BC"}
tr.fail td{background:#fff3f3}
td.num{text-align:right;font-variant-numeric:tabular-nums}
img.thumb{display:block;max-width:%dpx;max-height:%dpx}
.plots img{max-width:100%%;margin:0 1em 1em 0;vertical-align:top}
.summary td{border:none;padding:1px 10px 1px 0}
"""

_JS = """
document.querySelectorAll('table.sortable th').forEach(function(th, col){
  th.addEventListener('click', function(){
    var tb = th.closest('table').tBodies[0], rows = Array.from(tb.rows);
    var asc = !th.classList.contains('asc');
    th.parentNode.querySelectorAll('th').forEach(function(h){h.classList.remove('asc','desc');});
    th.classList.add(asc ? 'asc' : 'desc');
    rows.sort(function(a, b){
      var x = a.cells[col].dataset.sort, y = b.cells[col].dataset.sort;
      var nx = parseFloat(x), ny = parseFloat(y);
      var c = (!isNaN(nx) && !isNaN(ny)) ? nx - ny : (x < y ? -1 : x > y ? 1 : 0);
      return asc ? c : -c;
    });
    rows.forEach(function(r){tb.appendChild(r);});
  });
});
"""


def _fmt(v, spec="{:.3f}") -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return spec.format(v)
    return str(v)


def _td(text, sort=None, cls=None) -> str:
    s = html.escape("" if sort is None else str(sort), quote=True)
    c = f' class="{cls}"' if cls else ""
    return f'<td data-sort="{s}"{c}>{text}</td>'


def render_html(rows, *, title: str = "chladni batch report", thumb_px: int = THUMB_PX) -> str:
    """The report as one HTML string (rows: JSONL objects of ``run_batch``)."""
    rows = list(rows)
    n_ok = sum(r.get("status") == "ok" for r in rows)
    modes = Counter(_mode_label(r) for r in rows if _mode_label(r))
    fails = Counter(r.get("status") for r in rows if r.get("status") != "ok")
    e = html.escape

    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           f"<title>{e(title)}</title>", f"<style>{_CSS % (thumb_px, thumb_px)}</style></head><body>",
           f"<h1>{e(title)}</h1>",
           f"<p>{len(rows)} photos: {n_ok} with an identified mode, {len(rows) - n_ok} without.</p>",
           '<table class="summary"><tr><td><b>mode</b></td><td><b>photos</b></td></tr>']
    out += [f"<tr><td>{e(k)}</td><td>{v}</td></tr>" for k, v in modes.most_common()]
    if fails:
        out.append("<tr><td><b>no result (status)</b></td><td></td></tr>")
        out += [f"<tr><td>{e(str(k))}</td><td>{v}</td></tr>" for k, v in fails.most_common()]
    out.append("</table>")

    out.append('<h2>Plots</h2><div class="plots">')
    for make, alt in ((plot_mode_histogram, "mode histogram"), (plot_confidence, "confidence distribution"),
                      (plot_radii_vs_theory, "measured nodal radii against theory")):
        out.append(f'<img alt="{alt}" src="data:image/png;base64,{_fig_png_b64(make(rows))}">')
    out.append("</div>")

    out.append('<h2>Photos</h2><p>Click a column heading to sort.</p><table class="sortable"><thead><tr>')
    heads = ("overlay", "file", "status", "mode (m,n)", "model", "confidence", "diameters", "circles",
             "circle radii r/a", "theory r/a", "rectification", "error")
    out += [f"<th>{h}</th>" for h in heads]
    out.append("</tr></thead><tbody>")
    for i, r in enumerate(rows):
        b = r.get("batch") or {}
        thumb = _thumbnail_b64(b["overlay"], thumb_px) if b.get("overlay") else None
        img = f'<img class="thumb" alt="overlay" src="data:image/jpeg;base64,{thumb}">' if thumb else ""
        ok = r.get("status") == "ok"
        mn = f"({r['m']},{r['n']})" if ok and r.get("m") is not None else ""
        # Mode sorts by (m, n) numerically; failures sort after every mode.
        mn_key = f"{int(r['m']):03d}.{int(r['n']):03d}" if mn else "999"
        radii = " ".join(_fmt(x) for x in (r.get("circle_radii_over_a") or []))
        th = theory_radii(r)
        th_s = " ".join(_fmt(x) for x in th) if th else ""
        rect = r.get("rectification") or {}
        rect_s = rect.get("method") or ""
        if rect.get("markers_used"):
            rect_s += f" ({rect['markers_used']} tags)"
        conf = r.get("confidence")
        cells = [_td(img, i), _td(e(r.get("file", "")), r.get("file", "")),
                 _td(e(str(r.get("status"))), r.get("status")),
                 _td(mn, mn_key), _td(e(r.get("model") or ""), r.get("model") or ""),
                 _td(_fmt(conf, "{:.2f}") if ok else "", conf if ok and conf is not None else -1, "num"),
                 _td(_fmt(r.get("nodal_diameters")), r.get("nodal_diameters") if ok else -1, "num"),
                 _td(_fmt(r.get("nodal_circles")), r.get("nodal_circles") if ok else -1, "num"),
                 _td(radii, radii), _td(th_s, th_s), _td(e(rect_s), rect_s),
                 _td(e(r.get("error") or ""), r.get("error") or "")]
        tr = "<tr>" if ok else '<tr class="fail">'
        out.append(tr + "".join(cells) + "</tr>")
    out.append("</tbody></table>")
    out.append(f"<script>{_JS}</script></body></html>")
    return "\n".join(out)


def write_report(rows, path, *, title: str = "chladni batch report", thumb_px: int = THUMB_PX) -> Path:
    """Write the self-contained HTML report atomically; return its path."""
    path = Path(path)
    _atomic.write_text(path, render_html(rows, title=title, thumb_px=thumb_px))
    return path
