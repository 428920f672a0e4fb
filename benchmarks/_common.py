"""Shared helpers of benchmarks/accuracy.py and benchmarks/speed.py: the machine record,
percentiles that tolerate empty samples, markdown tables, and atomic output files.

Only the standard library and numpy at import time, so both scripts start fast.
"""
from __future__ import annotations

import json
import math
import os
import platform
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if line.lower().startswith(("model name", "hardware", "cpu model")):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _mem_total_gb() -> float | None:
    try:
        with open("/proc/meminfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("MemTotal:"):
                    return round(int(line.split()[1]) / 1024 ** 2, 1)
    except OSError:
        pass
    return None


def code_version() -> dict:
    """The commit measured and whether the tree had local changes (read-only git calls)."""
    import subprocess

    def git(*a):
        try:
            return subprocess.run(["git", *a], cwd=REPO, capture_output=True, text=True, timeout=10).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    commit = git("rev-parse", "--short", "HEAD")
    return {"commit": commit or None, "local_changes": bool(git("status", "--porcelain", "--untracked-files=no"))
            if commit else None}


def machine_info() -> dict:
    """Where the numbers came from: platform, CPU, cores, memory and library versions."""
    import cv2
    import scipy
    import skimage

    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        usable = os.cpu_count()
    try:
        from chladni_vision import __version__ as cv_version
    except ImportError:  # pragma: no cover
        cv_version = None
    return {"platform": platform.platform(), "python": platform.python_version(), "cpu": _cpu_model(),
            "cores": os.cpu_count(), "usable_cores": usable, "memory_gb": _mem_total_gb(),
            "numpy": np.__version__, "opencv": cv2.__version__, "opencv_threads": cv2.getNumThreads(),
            "scipy": scipy.__version__, "scikit_image": skimage.__version__,
            "chladni_vision": cv_version,
            "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE"), **code_version()}


def machine_line(m: dict) -> str:
    code = ""
    if m.get("commit"):
        code = f"; code {m['commit']}{' + local changes' if m.get('local_changes') else ''}"
    return (f"{m['cpu']}, {m['usable_cores']} of {m['cores']} cores, {m['memory_gb']} GB; {m['platform']}; "
            f"Python {m['python']}, numpy {m['numpy']}, OpenCV {m['opencv']} ({m['opencv_threads']} threads), "
            f"SciPy {m['scipy']}, scikit-image {m['scikit_image']}{code}")


def percentile(values, q: float) -> float | None:
    """q-th percentile (0..100) of the finite values, or None when there are none."""
    a = np.asarray([v for v in values if v is not None], dtype=float)
    a = a[np.isfinite(a)]
    return float(np.percentile(a, q)) if a.size else None


def median(values) -> float | None:
    return percentile(values, 50.0)


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a rate k / n (honest for small n and rates near 0 or 1)."""
    if n <= 0:
        return (0.0, 1.0)
    p = k / n
    d = 1.0 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def fmt(v, nd: int = 2, *, pct: bool = False, empty: str = "-") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return empty
    if pct:
        return f"{100.0 * v:.{nd}f}"
    return f"{v:.{nd}f}"


def md_table(headers, rows, align=None) -> str:
    """A GitHub markdown table; ``align``: one of 'l', 'r' per column (default: first l, rest r)."""
    align = align or ["l"] + ["r"] * (len(headers) - 1)
    sep = ["---" if a == "l" else "---:" for a in align]
    lines = ["| " + " | ".join(map(str, headers)) + " |", "| " + " | ".join(sep) + " |"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def write_text(path, text: str) -> None:
    from chladni_vision import _atomic

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    _atomic.write_text(path, text)


def write_bytes(path, data: bytes) -> None:
    from chladni_vision import _atomic

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    _atomic.write_bytes(path, data)


def write_json(path, obj) -> None:
    write_text(path, json.dumps(obj, indent=1, default=_json_default) + "\n")


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def eprint(*a, **kw) -> None:
    """Progress and messages go to stderr; stdout carries the data."""
    print(*a, file=sys.stderr, flush=True, **kw)
