"""Frequency sweep: photos at known drive frequencies -> the spectrum, the model's free parameter.

Pure functions over a list of :class:`Observation` (one photo: its drive frequency and the mode
the analysis identified), so the physics is testable without images:

- :func:`fit_sweep` fits the model's one free parameter (membrane: the wave speed c, so T / sigma
  = c^2; plate: S = sqrt(D / (rho h)), so E for a known thickness and density) by weighted least
  squares on log-frequencies (relative errors, weights = identification confidence), with a
  robust outlier loop (a median start, then k-sigma clipping with a MAD scale), groups photos by
  mode into the measured-versus-analytic table, and finds split modes (the same (m, n), m >= 1,
  at two distinct frequencies) with the orientations of the two patterns.
- :func:`compare_models` fits every candidate model and ranks them.
- Drive frequencies come from a sidecar CSV, the file name or the EXIF text
  (:func:`find_frequency`; docs/physics.md).
"""
from __future__ import annotations

import csv
import json
import logging
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import physics

log = logging.getLogger("chladni_vision")

# suffixes stripped before reading a frequency from a file name
IMAGE_EXTENSIONS = {".jpg", ".jpeg", ".png", ".tif", ".tiff", ".bmp", ".webp",
                    ".cr2", ".cr3", ".nef", ".arw", ".dng", ".raf", ".orf", ".rw2", ".pef", ".srw"}
SIDECAR_NAMES = ("frequencies.csv", "sweep.csv.in")

_CLIP = 0.10  # model comparison: a photo's |relative deviation| counts at most 10 %

# "172.3Hz", "172.3 Hz", "1.2kHz", "f=172.3", "freq=172.3", "frequency = 172.3"
_HZ = re.compile(r"(?<![\d.])(\d+(?:\.\d+)?)\s*([kK]?)[hH][zZ](?![a-zA-Z])")
_FEQ = re.compile(r"(?<![a-zA-Z])(?:f|freq|frequency)\s*=\s*(\d+(?:\.\d+)?)", re.IGNORECASE)
_BARE = re.compile(r"^\s*(\d+(?:\.\d+)?)\s*$")


# ----------------------------------------------------------------------------------------------
# drive frequencies

def frequency_from_text(text: str, *, bare_number: bool = False) -> float | None:
    """A frequency in Hz written in ``text``: "<number>Hz" / "<number> kHz" or "f=<number>" (also
    freq=, frequency=); the last one wins. ``bare_number``: a text that is only a number counts."""
    if not text:
        return None
    hits = [(mt.start(), float(mt.group(1)) * (1000.0 if mt.group(2) else 1.0)) for mt in _HZ.finditer(text)]
    hits += [(mt.start(), float(mt.group(1))) for mt in _FEQ.finditer(text)]
    if hits:
        value = max(hits)[1]
        return value if value > 0 else None
    if bare_number:
        mt = _BARE.match(text)
        if mt and float(mt.group(1)) > 0:
            return float(mt.group(1))
    return None


def frequency_from_name(path) -> float | None:
    """From the file name without its extension: ``plate_172.3Hz.jpg``, ``172.3 Hz.png``, ``f=172.3.jpg``."""
    name = Path(path).name
    stem = name[: -len(Path(name).suffix)] if Path(name).suffix.lower() in IMAGE_EXTENSIONS else name
    return frequency_from_text(stem)


def frequency_from_exif(path) -> float | None:
    """From EXIF ImageDescription (0x010E) or UserComment (0x9286): "172.3 Hz", "f=172.3" or a bare
    number. JPEG/TIFF/PNG/WebP through Pillow; RAW files are not read (use a sidecar or the name)."""
    try:
        from PIL import Image
    except ImportError:  # pragma: no cover
        return None
    try:
        with Image.open(path) as im:
            exif = im.getexif()
            texts = [exif.get(0x010E)]
            texts.append(exif.get_ifd(0x8769).get(0x9286))
    except Exception:  # noqa: BLE001 - no EXIF is not an error here
        return None
    for t in texts:
        if isinstance(t, bytes):
            # UserComment: 8-byte character code, then the text
            code, body = t[:8], t[8:]
            t = body.decode("utf-16" if code.startswith(b"UNICODE") else "latin-1", errors="ignore")
        if isinstance(t, str):
            f = frequency_from_text(t.strip("\x00 "), bare_number=True)
            if f is not None:
                return f
    return None


def read_sidecar(path) -> dict[str, float]:
    """A ``file,frequency_hz`` CSV (header required) -> {file name as written: Hz}."""
    from .errors import FormatError

    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            reader = csv.DictReader(fh)
            if not reader.fieldnames or not {"file", "frequency_hz"} <= set(reader.fieldnames):
                raise FormatError("needs the header 'file,frequency_hz'", path)
            out = {}
            for i, row in enumerate(reader, start=2):
                try:
                    f = float(row["frequency_hz"])
                except (TypeError, ValueError):
                    raise FormatError(f"line {i}: not a number: {row['frequency_hz']!r}", path,
                                      "frequency_hz") from None
                if not (math.isfinite(f) and f > 0):
                    raise FormatError(f"line {i}: must be positive", path, "frequency_hz")
                out[row["file"].strip()] = f
    except OSError as exc:
        from .errors import InputError

        raise InputError(f"cannot read: {exc.strerror}", path) from None
    return out


def _sidecar_lookup(sidecar: dict | None, path: Path, root: Path | None):
    if not sidecar:
        return None
    keys = [path.name, str(path)]
    if root is not None:
        try:
            keys.insert(0, path.relative_to(root).as_posix())
        except ValueError:
            pass
    for k in keys:
        if k in sidecar:
            return sidecar[k]
    return None


def find_frequency(path, sidecar: dict | None = None, root=None) -> tuple[float | None, str]:
    """(frequency_hz, source) for one photo: the sidecar first, then the file name, then EXIF.

    ``source`` is "sidecar", "name", "exif" or "none".
    """
    path = Path(path)
    f = _sidecar_lookup(sidecar, path, Path(root) if root is not None else None)
    if f is not None:
        return f, "sidecar"
    f = frequency_from_name(path)
    if f is not None:
        return f, "name"
    if path.is_file():
        f = frequency_from_exif(path)
        if f is not None:
            return f, "exif"
    return None, "none"


# ----------------------------------------------------------------------------------------------
# observations

@dataclass(frozen=True)
class Observation:
    """One photo of the sweep: drive frequency (Hz) and the identified mode.

    ``m, n`` are in the convention of ``model`` (the analysis' model; None = the sweep's model);
    ``nodal_circles`` (interior circles, model-free) lets the sweep re-index the photo for another
    model. ``diameter_angles_deg`` (plate frame, [0, 180)) gives a pattern's orientation.
    """

    file: str
    frequency_hz: float
    m: int
    n: int | None = None
    model: str | None = None
    confidence: float = 1.0
    diameter_angles_deg: tuple[float, ...] = ()
    nodal_circles: int | None = None

    def circles(self) -> int | None:
        if self.nodal_circles is not None:
            return self.nodal_circles
        if self.model in physics.CIRCULAR_MODELS and self.n is not None:
            return physics.counts_from_index(self.model, self.m, self.n)
        return None

    def index_in(self, model: str) -> int | None:
        """This photo's n in ``model``'s convention (None if unknown)."""
        if self.model in (None, model) and self.n is not None:
            return self.n
        c = self.circles()
        return None if c is None else physics.index_from_counts(model, self.m, c)


def _int(v):
    if v is None or (isinstance(v, str) and not v.strip()):
        return None
    try:
        return int(float(v))
    except (TypeError, ValueError):
        return None


def _float(v, default=None):
    try:
        f = float(v)
    except (TypeError, ValueError):
        return default
    return f if math.isfinite(f) else default


def observation_from_result(d: dict, frequency_hz: float) -> Observation | None:
    """A Result dict (or a batch CSV row) -> Observation; None unless status ok with m known."""
    if str(d.get("status", "ok")) != "ok":
        return None
    m = _int(d.get("m"))
    if m is None:
        m = _int(d.get("nodal_diameters"))
    if m is None:
        return None
    angles = d.get("diameter_angles_deg") or ()
    if isinstance(angles, str):
        angles = [float(a) for a in re.split(r"[;\s]+", angles.strip(" []")) if a]
    model = d.get("model") or None
    return Observation(file=str(d.get("file")), frequency_hz=float(frequency_hz), m=m, n=_int(d.get("n")),
                       model=model if model in physics.CIRCULAR_MODELS else None,
                       confidence=_float(d.get("confidence"), 1.0) or 1.0,
                       diameter_angles_deg=tuple(float(a) for a in angles),
                       nodal_circles=_int(d.get("nodal_circles")))


def _frequency_for(d: dict, base: Path, sidecar) -> tuple[float | None, str]:
    f = _float(d.get("frequency_hz"))
    if f is not None and f > 0:
        return f, "column"
    p = Path(str(d.get("file", "")))
    if not p.is_absolute():
        p = base / p
    return find_frequency(p, sidecar, root=base)


def observations_from_results(path, sidecar: dict | None = None) -> tuple[list[Observation], list[dict]]:
    """Read ``chladni batch`` results (CSV, or JSONL of Result dicts) -> (observations, skipped).

    The frequency comes from a ``frequency_hz`` column/field, else :func:`find_frequency` on the
    file (relative paths are taken relative to the results file's folder).
    """
    from .errors import FormatError, InputError

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", path) from None
    if path.suffix.lower() in (".jsonl", ".json", ".ndjson"):
        rows = []
        for i, line in enumerate(text.splitlines(), start=1):
            if line.strip():
                try:
                    rows.append(json.loads(line))
                except json.JSONDecodeError:
                    raise FormatError(f"line {i} is not JSON", path) from None
    else:
        reader = csv.DictReader(text.splitlines())
        if not reader.fieldnames or "file" not in reader.fieldnames or not (
                {"m", "nodal_diameters"} & set(reader.fieldnames)):
            raise FormatError("not a results CSV (needs file,status,m,n,... columns)", path)
        rows = list(reader)
    obs, skipped = [], []
    for d in rows:
        name = str(d.get("file"))
        if str(d.get("status", "ok")) != "ok":
            skipped.append({"file": name, "reason": f"status {d.get('status')}"})
            continue
        f, _ = _frequency_for(d, path.parent, sidecar)
        if f is None:
            skipped.append({"file": name, "reason": "no drive frequency"})
            continue
        o = observation_from_result(d, f)
        if o is None:
            skipped.append({"file": name, "reason": "no mode"})
        else:
            obs.append(o)
    return obs, skipped


def _photos_in(folder: Path) -> list[Path]:
    from .io import PHOTO_EXTENSIONS  # the batch's list: one definition of "a photo"

    return sorted(p for p in folder.rglob("*") if p.is_file() and p.suffix.lower() in PHOTO_EXTENSIONS
                  and not p.name.startswith("."))


def observations_from_folder(folder, *, rig=None, camera=None, sidecar: dict | None = None,
                             analyse=None) -> tuple[list[Observation], list[dict]]:
    """Analyse every photo under ``folder`` (recursively) -> (observations, skipped).

    ``analyse`` defaults to :func:`chladni_vision.analyse`. A rig or camera file next to a photo
    (``NAME.rig.json``, ``rig.json`` in its folder) applies when none is given. A sidecar
    ``frequencies.csv`` in the folder is read when ``sidecar`` is None.
    """
    from .batch import sidecars_for  # the batch's rig/camera lookup rules (interfaces.md)
    from .errors import ChladniError

    folder = Path(folder)
    if analyse is None:
        from . import analyse as analyse  # noqa: PLW0127 - lazy: the pipeline is heavy
    if sidecar is None:
        for name in SIDECAR_NAMES:
            if (folder / name).is_file():
                sidecar = read_sidecar(folder / name)
                break
    obs, skipped = [], []
    for photo in _photos_in(folder):
        rel = photo.relative_to(folder).as_posix()
        f, source = find_frequency(photo, sidecar, root=folder)
        if f is None:
            skipped.append({"file": rel, "reason": "no drive frequency"})
            continue
        rig_i, camera_i = sidecars_for(photo, rig, camera)
        try:
            res = analyse(photo, rig=rig_i, camera=camera_i)
        except ChladniError as exc:
            skipped.append({"file": rel, "reason": str(exc)})
            continue
        d = res.to_dict() if hasattr(res, "to_dict") else dict(res)
        d["file"] = rel
        o = observation_from_result(d, f)
        if o is None:
            skipped.append({"file": rel, "reason": f"status {d.get('status')}"})
        else:
            log.info("%s: %.3f Hz (%s), mode (%d,%s)", rel, f, source, o.m, o.n)
            obs.append(o)
    return obs, skipped


# ----------------------------------------------------------------------------------------------
# the fit

@dataclass
class SweepFit:
    """The fitted parameter, the table and the flags. Falsy (``ok`` False) with ``reason`` when
    nothing could be fitted."""

    model: str
    ok: bool = True
    reason: str = ""
    parameter_name: str = ""
    value: float = float("nan")
    std: float = float("nan")
    eigen_name: str = ""
    scatter_percent: float = float("nan")   # robust (1.4826 MAD) scatter of the inliers' deviations
    rms_percent: float = float("nan")       # RMS deviation of the inliers
    score_percent: float = float("nan")     # model comparison: clipped RMS over every photo
    modes: list[dict] = field(default_factory=list)
    photos: list[dict] = field(default_factory=list)
    outliers: list[str] = field(default_factory=list)
    splits: list[dict] = field(default_factory=list)
    derived: dict = field(default_factory=dict)
    radius_m: float = float("nan")
    nu: float | None = None
    hub_ratio: float | None = None

    def __bool__(self) -> bool:
        return self.ok

    def predicted_hz(self, mode: physics.Mode) -> float:
        return _kappa(mode, self.radius_m) * self.value


def _kappa(mode: physics.Mode, radius_m: float) -> float:
    """f = kappa * parameter: alpha / (2 pi a) for membranes, lambda_sq / (2 pi a^2) for plates."""
    if mode.is_membrane:
        return mode.eigenvalue / (2.0 * math.pi * radius_m)
    return mode.eigenvalue / (2.0 * math.pi * radius_m * radius_m)


def _wmedian(x: np.ndarray, w: np.ndarray) -> float:
    i = np.argsort(x)
    c = np.cumsum(w[i])
    return float(x[i][np.searchsorted(c, 0.5 * c[-1])])


def _wmean_std(x: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    """Weighted mean and its standard error (relative weights; NaN for one point)."""
    mu = float(np.sum(w * x) / np.sum(w))
    n_eff = np.sum(w) ** 2 / np.sum(w * w)
    if len(x) < 2 or n_eff <= 1.0:
        return mu, float("nan")
    var = np.sum(w * (x - mu) ** 2) / np.sum(w)
    return mu, float(math.sqrt(var / (n_eff - 1.0)))


def _orientation_deg(angles_sets, m: int) -> float | None:
    """Circular mean orientation of m-diameter patterns, in [0, 180/m): the first diameter's angle."""
    z = [np.mean(np.exp(2j * m * np.deg2rad(np.asarray(a)))) for a in angles_sets if len(a)]
    if not z:
        return None
    return float(np.mod(np.rad2deg(np.angle(np.mean(z))) / (2 * m), 180.0 / m))


def fit_sweep(observations, model: str, radius_m: float, *, nu: float = 0.3, hub_ratio: float | None = None,
              outlier_sigma: float = 4.0, min_scatter: float = 0.005, split_min: float = 0.01,
              thickness_m: float | None = None, density_kg_per_m3: float | None = None,
              tension_n_per_m: float | None = None, areal_density_kg_per_m2: float | None = None) -> SweepFit:
    """Fit ``model``'s free parameter to the photos' frequencies.

    Each photo i with mode eigenvalue kappa_i gives an estimate p_i = f_i / kappa_i; log p is
    averaged with weights = confidence (weighted least squares on relative errors). Outliers:
    |log p_i - log p| > ``outlier_sigma`` * max(1.4826 MAD, ``min_scatter``), from a weighted
    median start, iterated to a fixed point. A split: two inlier photos of the same (m >= 1, n)
    whose frequencies differ by more than max(``split_min``, 3 * scatter) (relative).
    ``thickness_m`` + ``density_kg_per_m3`` (plates) give E; ``areal_density_kg_per_m2`` or
    ``tension_n_per_m`` (membranes) give the other of T and sigma.
    """
    physics._check_model(model)
    out = SweepFit(model=model, radius_m=float(radius_m), nu=None if model in physics.MEMBRANE_MODELS else nu,
                   hub_ratio=hub_ratio)
    if not (math.isfinite(radius_m) and radius_m > 0):
        raise ValueError(f"radius_m: must be positive, got {radius_m}")
    membrane = model in physics.MEMBRANE_MODELS
    out.parameter_name = "wave_speed_m_per_s" if membrane else "plate_stiffness_m2_per_s"
    out.eigen_name = "alpha" if membrane else "lambda_sq"
    rows, valid = [], []
    for o in observations:
        row = {"file": o.file, "frequency_hz": float(o.frequency_hz), "m": o.m, "n": None,
               "confidence": float(o.confidence), "status": "ok"}
        n = o.index_in(model)
        mode = None
        if n is None:
            row["status"] = "unknown_mode"
        else:
            row["n"] = n
            try:
                mode = physics.get_mode(model, o.m, n, nu=nu, hub_ratio=hub_ratio)
            except ValueError:
                row["status"] = "no_such_mode"
            else:
                if mode.eigenvalue <= 0:
                    row["status"], mode = "no_such_mode", None
        if not (o.frequency_hz > 0 and math.isfinite(o.frequency_hz)):
            row["status"], mode = "bad_frequency", None
        row["_mode"], row["_angles"] = mode, tuple(o.diameter_angles_deg)
        rows.append(row)
        if mode is not None:
            valid.append(row)
    out.photos = rows
    if not valid:
        out.ok, out.reason = False, f"no photo has a mode of {model} and a drive frequency"
        for r in rows:
            r.pop("_mode"), r.pop("_angles")
        return out
    logp = np.array([math.log(r["frequency_hz"] / _kappa(r["_mode"], radius_m)) for r in valid])
    w = np.array([max(r["confidence"], 0.05) for r in valid])
    inl = np.ones(len(valid), bool)
    centre = _wmedian(logp, w)
    scale, mad = min_scatter, float("nan")
    for it in range(20):
        dev = logp - centre
        mad = float(np.median(np.abs(dev[inl] - np.median(dev[inl])))) if inl.sum() >= 3 else 0.0
        scale = max(1.4826 * mad, min_scatter)
        new = np.abs(dev) <= outlier_sigma * scale
        if not new.any():
            new = np.abs(dev) == np.abs(dev).min()
        if np.array_equal(new, inl) and it > 0:
            break
        inl = new
        centre = _wmean_std(logp[inl], w[inl])[0]
    mu, std_log = _wmean_std(logp[inl], w[inl])
    out.value = math.exp(mu)
    out.std = out.value * std_log if math.isfinite(std_log) else float("nan")
    out.scatter_percent = 100.0 * 1.4826 * mad if inl.sum() >= 3 else float("nan")
    dev_all = np.exp(logp - mu) - 1.0
    out.rms_percent = 100.0 * float(np.sqrt(np.mean(dev_all[inl] ** 2)))
    clipped = np.concatenate([np.minimum(np.abs(dev_all), _CLIP),
                              np.full(len(rows) - len(valid), _CLIP)])
    out.score_percent = 100.0 * float(np.sqrt(np.mean(clipped ** 2)))
    for r, d, ok in zip(valid, dev_all, inl):
        r["predicted_hz"] = _kappa(r["_mode"], radius_m) * out.value
        r["deviation_percent"] = 100.0 * float(d)
        r["outlier"] = not bool(ok)
        if not ok:
            r["status"] = "outlier"
    out.outliers = [r["file"] for r in rows if r["status"] != "ok"]
    out.modes = _mode_table(valid, out)
    out.splits = _splits(valid, max(split_min, 3.0 * scale))
    split_keys = {(s["m"], s["n"]) for s in out.splits}
    for row in out.modes:
        row["split"] = (row["m"], row["n"]) in split_keys
    out.derived = _derived(out, membrane, nu, thickness_m, density_kg_per_m3, tension_n_per_m,
                           areal_density_kg_per_m2)
    for r in rows:
        r.pop("_mode"), r.pop("_angles")
    return out


def _mode_table(valid, fit: SweepFit) -> list[dict]:
    groups: dict = {}
    for r in valid:
        groups.setdefault((r["m"], r["n"]), []).append(r)
    table = []
    for (m, n), rs in groups.items():
        mode = rs[0]["_mode"]
        good = [r for r in rs if not r["outlier"]]
        use = good or rs
        f = np.array([r["frequency_hz"] for r in use])
        pred = _kappa(mode, fit.radius_m) * fit.value
        table.append({"m": m, "n": n, fit.eigen_name: mode.eigenvalue, "nodal_circles": mode.nodal_circles,
                      "predicted_hz": pred, "measured_hz": float(f.mean()),
                      "measured_std_hz": float(f.std(ddof=1)) if len(f) > 1 else None,
                      "deviation_percent": 100.0 * (float(f.mean()) / pred - 1.0),
                      "photos": [r["file"] for r in good],
                      "outlier_photos": [r["file"] for r in rs if r["outlier"]],
                      "count": len(rs)})
    return sorted(table, key=lambda t: (t[fit.eigen_name], t["m"], t["n"]))


def _splits(valid, threshold: float) -> list[dict]:
    """Modes m >= 1 seen at two distinct frequencies (a gap > threshold, relative)."""
    groups: dict = {}
    for r in valid:
        if r["m"] >= 1 and not r["outlier"]:
            groups.setdefault((r["m"], r["n"]), []).append(r)
    out = []
    for (m, n), rs in sorted(groups.items()):
        rs = sorted(rs, key=lambda r: r["frequency_hz"])
        f = np.array([r["frequency_hz"] for r in rs])
        if len(f) < 2:
            continue
        gaps = np.log(f[1:] / f[:-1])
        k = int(np.argmax(gaps))
        if gaps[k] <= threshold:
            continue
        lo, hi = rs[: k + 1], rs[k + 1:]
        f_lo, f_hi = float(f[: k + 1].mean()), float(f[k + 1:].mean())
        o_lo = _orientation_deg([r["_angles"] for r in lo], m)
        o_hi = _orientation_deg([r["_angles"] for r in hi], m)
        rot = None
        if o_lo is not None and o_hi is not None:
            period = 180.0 / m
            d = (o_hi - o_lo) % period
            rot = min(d, period - d)
        out.append({"m": m, "n": n, "frequencies_hz": [f_lo, f_hi], "split_hz": f_hi - f_lo,
                    "split_percent": 100.0 * (f_hi / f_lo - 1.0),
                    "orientations_deg": [o_lo, o_hi], "rotation_deg": rot,
                    "expected_rotation_deg": 90.0 / m,
                    "photos": [[r["file"] for r in lo], [r["file"] for r in hi]]})
    return out


def _derived(fit: SweepFit, membrane: bool, nu, h, rho, tension, sigma) -> dict:
    v, s = fit.value, fit.std
    rel = s / v if math.isfinite(s) else float("nan")
    d = {}
    if membrane:
        d["tension_over_areal_density_m2_per_s2"] = {"value": v * v, "std": 2 * v * v * rel}
        if sigma is not None:
            d["tension_n_per_m"] = {"value": sigma * v * v, "std": 2 * sigma * v * v * rel}
        if tension is not None:
            d["areal_density_kg_per_m2"] = {"value": tension / (v * v), "std": 2 * tension / (v * v) * rel}
    else:
        if h is not None and rho is not None:
            e = 12.0 * (1.0 - nu * nu) * rho * v * v / (h * h)
            d["youngs_modulus_pa"] = {"value": e, "std": 2 * e * rel}
        if sigma is not None:  # rho h given: D itself
            dd = sigma * v * v
            d["bending_stiffness_n_m"] = {"value": dd, "std": 2 * dd * rel}
        elif h is not None and rho is not None:
            dd = rho * h * v * v
            d["bending_stiffness_n_m"] = {"value": dd, "std": 2 * dd * rel}
    return {k: {kk: (None if not math.isfinite(x) else x) for kk, x in val.items()} for k, val in d.items()}


def compare_models(observations, radius_m: float, models=None, *, nu: float = 0.3, hub_ratio=None,
                   **kw) -> list[SweepFit]:
    """Fit every candidate model; best first (lowest clipped RMS deviation over every photo,
    then fewer outliers). ``hub_ratio`` applies to the centre-held-plate only."""
    models = physics.CIRCULAR_MODELS if models is None else models
    fits = [fit_sweep(observations, mdl, radius_m, nu=nu,
                      hub_ratio=hub_ratio if mdl == "centre-held-plate" else None, **kw) for mdl in models]
    return sorted(fits, key=lambda f: (not f.ok, f.score_percent if f.ok else math.inf, len(f.outliers)))


# ----------------------------------------------------------------------------------------------
# output

def _nan_none(x):
    return None if isinstance(x, float) and not math.isfinite(x) else x


def to_json(fit: SweepFit, comparison: list[SweepFit] | None = None, skipped=None) -> dict:
    """The ``chladni sweep --json`` object (interfaces.md), plus details."""
    d = {"model": fit.model, "ok": fit.ok,
         "parameter": {"name": fit.parameter_name, "value": _nan_none(fit.value), "std": _nan_none(fit.std)},
         "modes": fit.modes, "outliers": fit.outliers, "splits": fit.splits, "derived": fit.derived,
         "radius_m": fit.radius_m, "scatter_percent": _nan_none(fit.scatter_percent),
         "rms_percent": _nan_none(fit.rms_percent), "photos": fit.photos}
    if not fit.ok:
        d["error"] = fit.reason
    if fit.nu is not None:
        d["nu"] = fit.nu
    if fit.hub_ratio is not None:
        d["hub_ratio"] = fit.hub_ratio
    if comparison is not None:
        d["model_comparison"] = [
            {"model": c.model, "ok": c.ok, "parameter": {"name": c.parameter_name, "value": _nan_none(c.value),
                                                         "std": _nan_none(c.std)},
             "score_percent": _nan_none(c.score_percent), "rms_percent": _nan_none(c.rms_percent),
             "outliers": len(c.outliers)} for c in comparison]
        if comparison and comparison[0].ok:
            d["best_model"] = comparison[0].model
    if skipped is not None:
        d["skipped"] = skipped
    return d


TABLE_COLUMNS = ("m", "n", "eigenvalue", "predicted_hz", "measured_hz", "measured_std_hz",
                 "deviation_percent", "photos", "outliers", "split")


def table_rows(fit: SweepFit) -> list[dict]:
    """The measured-versus-analytic table as flat rows (the CSV written by ``chladni sweep``)."""
    return [{"m": r["m"], "n": r["n"], "eigenvalue": r[fit.eigen_name], "predicted_hz": r["predicted_hz"],
             "measured_hz": r["measured_hz"], "measured_std_hz": r["measured_std_hz"],
             "deviation_percent": r["deviation_percent"], "photos": len(r["photos"]),
             "outliers": len(r["outlier_photos"]), "split": r["split"]} for r in fit.modes]


def format_table(fit: SweepFit) -> str:
    """Human-readable report: the parameter, then the mode table, outliers and splits."""
    if not fit.ok:
        return f"{fit.model}: no fit: {fit.reason}\n"
    eig = "alpha" if fit.eigen_name == "alpha" else "lambda^2"
    std = f" +- {fit.std:.4g}" if math.isfinite(fit.std) else ""
    what = "wave speed c" if fit.eigen_name == "alpha" else "plate stiffness sqrt(D/(rho h))"
    unit = "m/s" if fit.eigen_name == "alpha" else "m^2/s"
    used = sum(len(r["photos"]) for r in fit.modes)
    scatter = f", scatter {fit.scatter_percent:.2f} %" if math.isfinite(fit.scatter_percent) else ""
    lines = [f"{fit.model}: {what} = {fit.value:.6g}{std} {unit}  ({used} photos{scatter})"]
    for k, v in fit.derived.items():
        s = f" +- {v['std']:.4g}" if v["std"] is not None else ""
        lines.append(f"  {k} = {v['value']:.6g}{s}")
    head = ["m", "n", eig, "predicted Hz", "measured Hz", "spread Hz", "dev %", "photos", "note"]
    body = []
    for r in fit.modes:
        note = []
        if r["outlier_photos"]:
            k = len(r["outlier_photos"])  # not in the mean; "photos" counts the ones used, as the CSV
            note.append(f"+{k} outlier{'s' if k > 1 else ''}")
        if r["split"]:
            note.append("split")
        body.append([str(r["m"]), str(r["n"]), f"{r[fit.eigen_name]:.5f}", f"{r['predicted_hz']:.3f}",
                     f"{r['measured_hz']:.3f}",
                     "-" if r["measured_std_hz"] is None else f"{r['measured_std_hz']:.3f}",
                     f"{r['deviation_percent']:+.2f}", str(len(r["photos"])), ", ".join(note)])
    widths = [max(len(h), *(len(c[i]) for c in body)) for i, h in enumerate(head)]

    def fmt(cells):
        return "  ".join(c.ljust(w) if i == len(head) - 1 else c.rjust(w)
                         for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

    lines += [fmt(head), fmt(["-" * w for w in widths])] + [fmt(c) for c in body]
    for r in fit.photos:
        if r["status"] != "ok":
            extra = f", {r['deviation_percent']:+.1f} % from ({r['m']},{r['n']})" if "deviation_percent" in r else ""
            lines.append(f"outlier: {r['file']} at {r['frequency_hz']:.3f} Hz ({r['status']}{extra})")
    for s in fit.splits:
        rot = "" if s["rotation_deg"] is None else \
            f", patterns rotated {s['rotation_deg']:.1f} deg (theory {s['expected_rotation_deg']:.1f})"
        lines.append(f"split: ({s['m']},{s['n']}) at {s['frequencies_hz'][0]:.3f} and "
                     f"{s['frequencies_hz'][1]:.3f} Hz ({s['split_percent']:.2f} %){rot}")
    return "\n".join(lines) + "\n"


def write_table_csv(fit: SweepFit, path) -> None:
    import io

    from ._atomic import write_text

    buf = io.StringIO()
    wr = csv.DictWriter(buf, fieldnames=TABLE_COLUMNS, lineterminator="\n")
    wr.writeheader()
    for row in table_rows(fit):
        wr.writerow({k: ("" if v is None else (f"{v:.6f}" if isinstance(v, float) else v)) for k, v in row.items()})
    write_text(path, buf.getvalue())


def plot_spectrum(fit: SweepFit, path, *, max_m: int = 6, max_n: int = 4) -> None:
    """Measured frequencies against the model's ladder (PNG, written atomically)."""
    from matplotlib.figure import Figure  # the OO API: no pyplot, no global backend

    from ._atomic import atomic_path

    lad = physics.ladder(fit.model, max_m=max_m, max_n=max_n, nu=fit.nu if fit.nu is not None else 0.3,
                         hub_ratio=fit.hub_ratio)
    pts = [r for r in fit.photos if "predicted_hz" in r]
    ev_of = {(r["m"], r["n"]): physics.get_mode(fit.model, r["m"], r["n"], nu=fit.nu if fit.nu is not None else 0.3,
                                               hub_ratio=fit.hub_ratio).eigenvalue for r in pts}
    # show the ladder a little beyond the highest measured mode
    x_top = 1.15 * max(ev_of.values()) if ev_of else lad[-1].eigenvalue
    slope = _kappa(lad[0], fit.radius_m) * fit.value / lad[0].eigenvalue
    f_top = 1.08 * max([x_top * slope] + [r["frequency_hz"] for r in pts])
    fig = Figure(figsize=(8, 5), dpi=120)
    ax = fig.add_subplot()
    for md in lad:
        if md.eigenvalue <= x_top:
            ax.axvline(md.eigenvalue, color="0.85", lw=0.8, zorder=0)
            ax.text(md.eigenvalue, f_top * 0.99, md.label, rotation=90, fontsize=7, va="top", ha="right",
                    color="0.45")
    ax.plot([0.0, x_top], [0.0, x_top * slope], color="C0", lw=1, label="fitted model (ladder: grey)")
    for flag, style in ((False, dict(color="C1", marker="o", ls="", label="measured")),
                        (True, dict(color="C3", marker="x", ls="", ms=8, label="outlier"))):
        sel = [r for r in pts if r["outlier"] == flag]
        if sel:
            ax.plot([ev_of[(r["m"], r["n"])] for r in sel], [r["frequency_hz"] for r in sel], **style)
    ax.set_xlim(0, x_top)
    ax.set_ylim(0, f_top)
    ax.set_xlabel("alpha = k a" if fit.eigen_name == "alpha" else "lambda^2 = omega a^2 sqrt(rho h / D)")
    ax.set_ylabel("frequency (Hz)")
    what = "c" if fit.eigen_name == "alpha" else "sqrt(D/(rho h))"
    unit = "m/s" if fit.eigen_name == "alpha" else "m^2/s"
    ax.set_title(f"{fit.model}: fitted {what} = {fit.value:.5g} {unit}")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")


def plot_deviations(fit: SweepFit, path) -> None:
    """Deviation (measured - predicted) / predicted in % per photo against the predicted frequency."""
    from matplotlib.figure import Figure  # the OO API: no pyplot, no global backend

    from ._atomic import atomic_path

    pts = [r for r in fit.photos if "predicted_hz" in r]
    fig = Figure(figsize=(8, 4), dpi=120)
    ax = fig.add_subplot()
    ax.axhline(0.0, color="0.5", lw=0.8)
    if math.isfinite(fit.scatter_percent):
        ax.axhspan(-fit.scatter_percent, fit.scatter_percent, color="C0", alpha=0.1, label="robust scatter")
    for flag, style in ((False, dict(color="C1", marker="o", ls="")), (True, dict(color="C3", marker="x", ls="", ms=8))):
        sel = [r for r in pts if r["outlier"] == flag]
        if sel:
            ax.plot([r["predicted_hz"] for r in sel], [r["deviation_percent"] for r in sel],
                    label="outlier" if flag else "photo", **style)
            for r in sel:
                ax.annotate(f"({r['m']},{r['n']})", (r["predicted_hz"], r["deviation_percent"]), fontsize=6,
                            xytext=(3, 3), textcoords="offset points")
    ax.set_xlabel("predicted frequency (Hz)")
    ax.set_ylabel("deviation (%)")
    ax.set_title(f"{fit.model}: measured vs predicted")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
