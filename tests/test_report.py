"""chladni_vision.report: one self-contained HTML page (thumbnails, sortable table, plots)."""
from __future__ import annotations

import base64
import re

import numpy as np
import pytest
from scipy.special import jn_zeros

from chladni_vision import report


def row(file, status="ok", m=2, n=3, model="clamped-membrane", conf=0.9, radii=None, overlay=None, error=None):
    if status != "ok":
        return {"file": file, "status": status, "m": None, "n": None, "model": None, "confidence": 0.0,
                "circle_radii_over_a": [], "error": error or "no plate found", "batch": {"overlay": overlay}}
    return {"file": file, "status": "ok", "m": m, "n": n, "nodal_diameters": m, "model": model,
            "confidence": conf, "circle_radii_over_a": radii or [],
            "rectification": {"method": "markers", "markers_used": 4}, "batch": {"overlay": overlay}}


@pytest.fixture
def rows(tmp_path):
    import cv2

    ov = tmp_path / "a.jpg.overlay.png"
    cv2.imwrite(str(ov), np.full((600, 900, 3), 128, np.uint8))
    z = jn_zeros(2, 3)
    return [row("a.jpg", radii=[z[0] / z[2] + 0.003, z[1] / z[2] - 0.002], overlay=str(ov), conf=0.95),
            row("b.jpg", m=0, n=2, conf=0.55, radii=[jn_zeros(0, 2)[0] / jn_zeros(0, 2)[1]]),
            row("<script>alert(1)</script>.jpg", status="no_plate", error="x <b>bold</b>"),
            row("d.jpg", status="unreadable", overlay=str(tmp_path / "missing.png"), error="truncated JPEG")]


def test_report_is_self_contained_and_escaped(rows, tmp_path):
    out = report.write_report(rows, tmp_path / "r" / "report.html", title="run & check")
    text = out.read_text()
    assert text.startswith("<!DOCTYPE html>") and text.rstrip().endswith("</html>")
    # Nothing fetched from anywhere: no external src/href, no linked scripts or styles.
    assert not re.search(r'(src|href)\s*=\s*"(?!data:)', text)
    assert "<link" not in text and "<script src" not in text
    assert "<script>alert(1)</script>" not in text and "&lt;script&gt;alert(1)&lt;/script&gt;.jpg" in text
    assert "x &lt;b&gt;bold&lt;/b&gt;" in text and "run &amp; check" in text
    # Three plots and one thumbnail (the missing overlay is skipped, not an error), all decodable.
    pngs = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', text)
    jpgs = re.findall(r'src="data:image/jpeg;base64,([A-Za-z0-9+/=]+)"', text)
    assert len(pngs) == 3 and len(jpgs) == 1
    assert all(base64.b64decode(p)[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)
    thumb = base64.b64decode(jpgs[0])
    import cv2

    t = cv2.imdecode(np.frombuffer(thumb, np.uint8), cv2.IMREAD_COLOR)
    assert max(t.shape[:2]) == report.THUMB_PX and abs(t.shape[1] / t.shape[0] - 1.5) < 0.01
    # Sortable table: one row per photo, sort keys for mode and confidence.
    body = text.split("<tbody>")[1].split("</tbody>")[0]
    assert body.count("<tr") == 4 and 'class="sortable"' in text and "addEventListener('click'" in text
    assert 'data-sort="002.003"' in body and 'data-sort="000.002"' in body and 'data-sort="0.95"' in body
    assert not list(out.parent.glob(".*"))  # no temp file left beside it


def test_theory_radii_match_bessel_zeros():
    z = jn_zeros(3, 3)
    got = report.theory_radii({"status": "ok", "model": "clamped-membrane", "m": 3, "n": 3})
    assert np.allclose(got, z[:2] / z[2], atol=1e-9)
    assert report.theory_radii({"status": "ok", "model": "rectangular-membrane", "m": 1, "n": 2}) is None
    assert report.theory_radii({"status": "no_plate", "model": None, "m": None, "n": None}) is None


def test_radii_plot_pairs_measured_with_theory(rows):
    fig = report.plot_radii_vs_theory(rows)
    pts = np.vstack([c.get_offsets() for c in fig.axes[0].collections])
    z2, z0 = jn_zeros(2, 3), jn_zeros(0, 2)
    want = np.array([[z2[0] / z2[2], z2[0] / z2[2] + 0.003], [z2[1] / z2[2], z2[1] / z2[2] - 0.002],
                     [z0[0] / z0[1], z0[0] / z0[1]]])
    assert pts.shape == (3, 2)
    assert np.allclose(np.sort(pts, axis=0), np.sort(want, axis=0), atol=1e-9)
    err = np.vstack([c.get_offsets() for c in fig.axes[1].collections])  # the residual panel
    assert np.allclose(np.sort(err[:, 1]), [-0.002, 0.0, 0.003], atol=1e-9)


def test_mode_histogram_counts(rows):
    fig = report.plot_mode_histogram(rows)
    ax = fig.axes[0]
    widths = sorted(p.get_width() for p in ax.patches)
    labels = [t.get_text() for t in ax.get_yticklabels()]
    assert widths == [1, 1, 1, 1] and "clamped-membrane (2,3)" in labels and "unreadable" in labels


def test_empty_report(tmp_path):
    text = report.write_report([], tmp_path / "e.html").read_text()
    assert "0 photos" in text and text.count("data:image/png;base64,") == 3


def test_inline_script_is_valid_javascript(rows, tmp_path):
    import shutil
    import subprocess

    node = shutil.which("node")
    if node is None:
        pytest.skip("node not installed (needed only to syntax-check the inline script)")
    text = report.render_html(rows)
    js = text.split("<script>")[1].split("</script>")[0]
    (tmp_path / "sort.js").write_text(js)
    r = subprocess.run([node, "--check", str(tmp_path / "sort.js")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
