"""`chladni sweep`: photos taken at a series of drive frequencies -> spectrum and fitted parameter."""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from ..errors import EXIT_NO_MODE, InputError
from .modes import MODEL_NAMES

CIRCULAR = MODEL_NAMES[:-1]

DESCRIPTION = """\
Fit the model's one free parameter to a frequency sweep: the wave speed c of a membrane (T/sigma =
c^2), or sqrt(D/(rho h)) of a plate (hence E for a known thickness and density), by weighted least
squares over every identified mode, with its uncertainty. Prints the measured-versus-analytic
table (mode, Bessel zero or lambda^2, predicted f, measured f and spread, deviation), flags
outliers (a photo far from its mode's predicted frequency: a likely misidentification or an
off-resonance pattern), reports split modes (same (m,n), m >= 1, at two frequencies, with the
orientations of the two patterns) and ranks every circular model by how well it explains the
frequencies.

INPUT is a folder of photos (each is analysed) or the results of `chladni batch` (CSV, or JSONL
for the diameter angles). Drive frequencies, first found wins: a sidecar CSV `file,frequency_hz`
(--frequencies, or frequencies.csv in the folder), a frequency_hz column in the results, the file
name (`plate_172.3Hz.jpg`, `172.3 Hz.png`, `f=172.3.jpg`), the EXIF ImageDescription or
UserComment ("172.3 Hz", "f=172.3" or a bare number).

Exit status: 0 a fit; 3 no photo could be used (the JSON is still printed); 2 bad input
(a folder without photos, an unknown model, a file that is not batch results)."""

EPILOG = """\
examples:
  chladni sweep photos/ --model clamped-membrane --radius-mm 150 --areal-density-kg-per-m2 1.39 --out sweep/
  chladni sweep results.jsonl --model free-plate --radius-mm 120 --thickness-mm 1 --density-kg-per-m3 7850 --json"""


def register(sub, common) -> None:
    p = sub.add_parser("sweep", parents=[common], help="fit a model to photos taken at many frequencies",
                       description=DESCRIPTION, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("input", metavar="FOLDER_OR_RESULTS", help="folder of photos, or batch results .csv/.jsonl")
    p.add_argument("--model", required=True, metavar="MODEL", help="one of: " + ", ".join(CIRCULAR))
    p.add_argument("--radius-mm", metavar="MM", type=float, required=True, help="plate or membrane radius a")
    p.add_argument("--out", metavar="DIR", help="write sweep_table.csv, sweep.json and two PNG plots here")
    p.add_argument("--json", action="store_true", help="print the JSON object of docs/formats.md")
    p.add_argument("--frequencies", metavar="CSV", help="sidecar CSV with columns file,frequency_hz")
    p.add_argument("--rig", metavar="RIG", help="rig file for every photo (folder input)")
    p.add_argument("--camera", metavar="CAMERA", help="camera file for every photo (folder input)")
    g = p.add_argument_group("model and material")
    g.add_argument("--poisson", metavar="NU", type=float, default=0.3, help="plate Poisson ratio (default 0.3)")
    g.add_argument("--hub-ratio", metavar="B_OVER_A", type=float, help="centre-held-plate: clamped hub b/a")
    g.add_argument("--thickness-mm", metavar="MM", type=float, help="plate thickness (with density: E)")
    g.add_argument("--density-kg-per-m3", metavar="KG_PER_M3", type=float, help="plate density")
    g.add_argument("--areal-density-kg-per-m2", metavar="KG_PER_M2", type=float,
                   help="membrane sigma (gives T) or plate rho h (gives D)")
    g.add_argument("--tension-n-per-m", metavar="N_PER_M", type=float, help="membrane tension (gives sigma)")
    g.add_argument("--outlier-sigma", metavar="K", type=float, default=4.0,
                   help="flag photos more than K robust standard deviations off (default 4)")
    g.add_argument("--compare", metavar="MODELS", default=",".join(CIRCULAR),
                   help="comma-separated models to rank (default: every circular model)")
    p.set_defaults(func=run)


def _check(args) -> None:
    from . import check_output

    check_output(args.out, "--out", folder=True)  # before a folder's photos are analysed
    if args.model not in CIRCULAR:
        raise InputError(f"--model: unknown or non-circular model '{args.model}' "
                         f"(expected one of {', '.join(CIRCULAR)})")
    for name in ("radius_mm", "thickness_mm", "density_kg_per_m3", "areal_density_kg_per_m2",
                 "tension_n_per_m", "outlier_sigma"):
        v = getattr(args, name)
        if v is not None and not (math.isfinite(v) and v > 0):
            raise InputError(f"--{name.replace('_', '-')} must be a positive number (got {v:g})")
    if not (-1.0 < args.poisson < 0.5):
        raise InputError(f"--poisson must be in (-1, 0.5) (got {args.poisson:g})")
    if args.hub_ratio is not None and not (1e-4 <= args.hub_ratio <= 0.5):
        raise InputError(f"--hub-ratio must be in [0.0001, 0.5] (got {args.hub_ratio:g})")
    if args.hub_ratio is not None and args.model != "centre-held-plate":
        raise InputError(f"--hub-ratio applies only to centre-held-plate, not {args.model}")
    bad = [m for m in args.compare.split(",") if m and m not in CIRCULAR]
    if bad:
        raise InputError(f"--compare: unknown model '{bad[0]}'")


def run(args) -> int:
    _check(args)
    from .. import sweep as sw

    src = Path(args.input)
    sidecar = sw.read_sidecar(args.frequencies) if args.frequencies else None
    if src.is_dir():
        from ..batch import find_photos

        if not find_photos(src):  # as `chladni batch`: nothing to measure is a usage error, not "no fit"
            raise InputError("no photos found in this folder", src)
        obs, skipped = sw.observations_from_folder(src, rig=args.rig, camera=args.camera, sidecar=sidecar)
    elif src.is_file():
        obs, skipped = sw.observations_from_results(src, sidecar=sidecar)
    else:
        raise InputError("no such file or folder", src)
    kw = dict(nu=args.poisson, outlier_sigma=args.outlier_sigma,
              thickness_m=None if args.thickness_mm is None else args.thickness_mm * 1e-3,
              density_kg_per_m3=args.density_kg_per_m3, tension_n_per_m=args.tension_n_per_m,
              areal_density_kg_per_m2=args.areal_density_kg_per_m2)
    a = args.radius_mm * 1e-3
    fit = sw.fit_sweep(obs, args.model, a, hub_ratio=args.hub_ratio, **kw)
    models = [m for m in args.compare.split(",") if m]
    comparison = sw.compare_models(obs, a, models, hub_ratio=args.hub_ratio, **kw)
    result = sw.to_json(fit, comparison, skipped)

    if args.out:
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise InputError("--out must be a folder", out)
        targets = {"table": out / "sweep_table.csv", "json": out / "sweep.json",
                   "spectrum": out / "sweep_spectrum.png", "deviations": out / "sweep_deviations.png"}
        inputs = {p.resolve() for p in (src, Path(args.frequencies) if args.frequencies else src)}
        clash = [t for t in targets.values() if t.resolve() in inputs]
        if clash:
            raise InputError("would overwrite an input", clash[0])
        from .._atomic import write_text

        write_text(targets["json"], json.dumps(result, indent=1) + "\n")
        if fit:
            sw.write_table_csv(fit, targets["table"])
            sw.plot_spectrum(fit, targets["spectrum"])
            sw.plot_deviations(fit, targets["deviations"])

    if args.json:
        sys.stdout.write(json.dumps(result) + "\n")
    else:
        sys.stdout.write(sw.format_table(fit))
        if comparison:
            sys.stdout.write("model comparison (clipped RMS deviation over every photo):\n")
            for c in comparison:
                score = f"{c.score_percent:6.2f} %" if c.ok else "   no fit"
                sys.stdout.write(f"  {c.model:24s} {score}  outliers {len(c.outliers)}\n")
        for s in skipped:
            print(f"chladni sweep: skipped {s['file']}: {s['reason']}", file=sys.stderr)
    if not fit:
        print(f"chladni sweep: {fit.reason}", file=sys.stderr)
        return EXIT_NO_MODE
    return 0
