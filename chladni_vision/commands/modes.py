"""`chladni modes`: the ladder of modes of a model, with frequencies when the parameters fix them."""
from __future__ import annotations

import argparse
import json
import logging
import math
import sys

from ..errors import InputError

log = logging.getLogger("chladni_vision")

MODEL_NAMES = ("clamped-membrane", "free-membrane", "clamped-plate", "simply-supported-plate",
               "free-plate", "centre-held-plate", "rectangular-membrane")  # = physics.MODELS

DESCRIPTION = """\
List the vibration modes of a circular membrane or thin plate (or a rectangular membrane), sorted
by frequency: m (nodal diameters), n (the model's index, see docs/physics.md), the frequency
parameter (alpha = k a for membranes, lambda^2 = omega a^2 sqrt(rho h / D) for plates), the
ratio to the lowest mode, the radii of the interior nodal circles as r/a, and the frequency in Hz
when the physical parameters fix it:
  membranes: --radius-mm and --wave-speed-m-per-s (or --tension-n-per-m and --areal-density-kg-per-m2)
  plates:    --radius-mm, --thickness-mm, --youngs-modulus-gpa and --density-kg-per-m3
             (or --areal-density-kg-per-m2 for the mass per area), --poisson (default 0.3)
  rectangular-membrane: --width-mm, --height-mm (default: square) and the membrane's wave speed."""

EPILOG = """\
examples:
  chladni modes --model clamped-membrane --radius-mm 150 --tension-n-per-m 1200 --areal-density-kg-per-m2 1.39
  chladni modes --model free-plate --radius-mm 120 --thickness-mm 1 --youngs-modulus-gpa 200 \\
                --density-kg-per-m3 7850 --json
  chladni modes --model centre-held-plate --hub-ratio 0.05 --max-m 4 --max-n 3"""


def register(sub, common) -> None:
    p = sub.add_parser("modes", parents=[common], help="list a model's modes and frequencies",
                       description=DESCRIPTION, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", required=True, metavar="MODEL", help="one of: " + ", ".join(MODEL_NAMES))
    p.add_argument("--max-m", metavar="M", type=int, default=None,
                   help="largest m (rectangular: p) listed (default 6)")
    p.add_argument("--max-n", metavar="N", type=int, default=None,
                   help="largest n (rectangular: q) listed (default 4; rectangular 6)")
    g = p.add_argument_group("physical parameters (any that apply)")
    g.add_argument("--radius-mm", metavar="MM", type=float, help="plate or membrane radius a")
    g.add_argument("--wave-speed-m-per-s", metavar="M_PER_S", type=float, help="membrane wave speed c = sqrt(T / sigma)")
    g.add_argument("--tension-n-per-m", metavar="N_PER_M", type=float, help="membrane tension T")
    g.add_argument("--areal-density-kg-per-m2", metavar="KG_PER_M2", type=float,
                   help="mass per unit area (membrane sigma, or plate rho h)")
    g.add_argument("--thickness-mm", metavar="MM", type=float, help="plate thickness h")
    g.add_argument("--youngs-modulus-gpa", metavar="GPA", type=float, help="plate Young's modulus E")
    g.add_argument("--density-kg-per-m3", metavar="KG_PER_M3", type=float, help="plate density rho")
    g.add_argument("--poisson", metavar="NU", type=float, default=None, help="plate Poisson ratio nu (default 0.3)")
    g.add_argument("--hub-ratio", metavar="B_OVER_A", type=float, default=None,
                   help="centre-held-plate: clamped hub radius / plate radius (default: a point support)")
    g.add_argument("--width-mm", metavar="MM", type=float, help="rectangular membrane: side along x")
    g.add_argument("--height-mm", metavar="MM", type=float, help="rectangular membrane: side along y (default: width)")
    p.add_argument("--json", action="store_true", help="print the JSON list of docs/formats.md")
    p.set_defaults(func=run)


# ----------------------------------------------------------------------------------------------

def _positive(args, name: str, optional: bool = True):
    v = getattr(args, name)
    if v is None:
        return None
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"--{name.replace('_', '-')} must be a positive number (got {v:g})")
    return v


def _validate(args) -> None:
    if args.model not in MODEL_NAMES:
        raise InputError(f"--model: unknown model '{args.model}' (expected one of {', '.join(MODEL_NAMES)})")
    for name in ("radius_mm", "wave_speed_m_per_s", "tension_n_per_m", "areal_density_kg_per_m2",
                 "thickness_mm", "youngs_modulus_gpa", "density_kg_per_m3", "width_mm", "height_mm"):
        _positive(args, name)
    if args.poisson is not None and not (-1.0 < args.poisson < 0.5):
        raise InputError(f"--poisson must be in (-1, 0.5) (got {args.poisson:g})")
    if args.hub_ratio is not None:
        if args.model != "centre-held-plate":
            raise InputError(f"--hub-ratio applies only to centre-held-plate, not {args.model}")
        if not (1e-4 <= args.hub_ratio <= 0.5):
            raise InputError(f"--hub-ratio must be in [0.0001, 0.5] (got {args.hub_ratio:g})")
    for name in ("max_m", "max_n"):
        v = getattr(args, name)
        low = 1 if (args.model == "rectangular-membrane") else 0
        if v is not None and not (low <= v <= 60):
            raise InputError(f"--{name.replace('_', '-')} must be in {low}..60 (got {v})")


def _unused(args, names, model) -> None:
    for name in names:
        if getattr(args, name) is not None:
            log.warning("--%s does not apply to %s; ignored", name.replace("_", "-"), model)


def _membrane_speed(args):
    """c in m/s, or None when not fixed; an error when half-given."""
    if args.wave_speed_m_per_s is not None:
        if args.tension_n_per_m is not None or args.areal_density_kg_per_m2 is not None:
            log.warning("--wave-speed-m-per-s given: --tension-n-per-m/--areal-density-kg-per-m2 ignored")
        return args.wave_speed_m_per_s
    t, s = args.tension_n_per_m, args.areal_density_kg_per_m2
    if (t is None) != (s is None):
        missing = "--areal-density-kg-per-m2" if s is None else "--tension-n-per-m"
        raise InputError(f"{missing} is needed with "
                         f"{'--tension-n-per-m' if s is None else '--areal-density-kg-per-m2'}")
    return None if t is None else math.sqrt(t / s)


def _plate_stiffness(args, nu):
    """sqrt(D / (rho h)) in m^2/s, or None when no plate parameter is given."""
    given = {"--thickness-mm": args.thickness_mm, "--youngs-modulus-gpa": args.youngs_modulus_gpa,
             "--density-kg-per-m3 (or --areal-density-kg-per-m2)":
                 args.density_kg_per_m3 if args.density_kg_per_m3 is not None else args.areal_density_kg_per_m2}
    if all(v is None for v in given.values()):
        return None
    missing = [k for k, v in given.items() if v is None]
    if missing:
        raise InputError(f"{missing[0]} is needed to compute plate frequencies")
    from .. import physics

    return physics.plate_stiffness(nu=nu, thickness_m=args.thickness_mm * 1e-3,
                                   youngs_modulus_pa=args.youngs_modulus_gpa * 1e9,
                                   density_kg_per_m3=args.density_kg_per_m3,
                                   areal_density_kg_per_m2=None if args.density_kg_per_m3 is not None
                                   else args.areal_density_kg_per_m2)


def circular_rows(args) -> list[dict]:
    from .. import physics

    model = args.model
    membrane = model in physics.MEMBRANE_MODELS
    nu = 0.3 if args.poisson is None else args.poisson
    _unused(args, ("width_mm", "height_mm"), model)
    if membrane:
        _unused(args, ("thickness_mm", "youngs_modulus_gpa", "density_kg_per_m3", "poisson"), model)
        speed = _membrane_speed(args)
    else:
        _unused(args, ("wave_speed_m_per_s", "tension_n_per_m"), model)
        speed = _plate_stiffness(args, nu)
    if speed is not None and args.radius_mm is None:
        raise InputError("--radius-mm is needed to compute frequencies")
    if speed is None and args.radius_mm is not None:
        log.info("no material parameters: frequencies not computed")
    modes = physics.ladder(model, max_m=6 if args.max_m is None else args.max_m,
                           max_n=4 if args.max_n is None else args.max_n, nu=nu,
                           hub_ratio=args.hub_ratio)
    if not modes:
        return []
    base = modes[0].eigenvalue
    rows = []
    for md in modes:
        row = {"model": model, "m": md.m, "n": md.n, md.eigen_name: md.eigenvalue,
               "ratio_to_fundamental": md.eigenvalue / base,
               "circle_radii_over_a": list(md.circle_radii_over_a),
               "nodal_diameters": md.m, "nodal_circles": md.nodal_circles}
        if not membrane:
            row["nu"] = md.nu
            if md.hub_ratio is not None:
                row["hub_ratio"] = md.hub_ratio
        if speed is not None:
            a = args.radius_mm * 1e-3
            row["frequency_hz"] = (physics.frequency_hz(md, radius_m=a, wave_speed_m_per_s=speed)
                                   if membrane else physics.frequency_hz(md, radius_m=a, stiffness_m2_per_s=speed))
        rows.append(row)
    return rows


def rect_rows(args) -> list[dict]:
    from .. import physics

    _unused(args, ("radius_mm", "thickness_mm", "youngs_modulus_gpa", "density_kg_per_m3", "poisson"),
            args.model)
    width = args.width_mm
    height = args.height_mm if args.height_mm is not None else width
    if width is None and height is not None:
        raise InputError("--width-mm is needed with --height-mm")
    aspect = 1.0 if width is None else height / width
    speed = _membrane_speed(args)
    if speed is not None and width is None:
        raise InputError("--width-mm is needed to compute frequencies")
    modes = physics.rect_modes(aspect, max_p=6 if args.max_m is None else args.max_m,
                               max_q=6 if args.max_n is None else args.max_n)
    base = modes[0].eigenvalue
    rows = []
    for md in modes:
        row = {"model": args.model, "m": md.p, "n": md.q, "p": md.p, "q": md.q, "alpha": md.eigenvalue,
               "ratio_to_fundamental": md.eigenvalue / base, "circle_radii_over_a": [],
               "lines_x_over_lx": list(md.lines_x_over_lx), "lines_y_over_ly": list(md.lines_y_over_ly),
               "degenerate_with": [list(o) for o in md.degenerate_with], "aspect": aspect}
        if speed is not None:
            row["frequency_hz"] = physics.rect_frequency_hz(md.p, md.q, width_m=width * 1e-3,
                                                            height_m=height * 1e-3, wave_speed_m_per_s=speed)
        rows.append(row)
    return rows


def format_table(rows: list[dict]) -> str:
    """An aligned, human-readable table (rows as produced for --json)."""
    if not rows:
        return "(no modes)\n"
    rect = rows[0]["model"] == "rectangular-membrane"
    eig = "alpha" if "alpha" in rows[0] else "lambda_sq"
    has_f = "frequency_hz" in rows[0]
    head = ["p", "q"] if rect else ["m", "n"]
    head += ["alpha" if eig == "alpha" else "lambda^2", "f/f1"]
    head += ["nodal lines x/lx | y/ly", "degenerate with"] if rect else ["nodal circles r/a"]
    if has_f:
        head.append("f (Hz)")
    body = []
    for r in rows:
        cells = [str(r["m"]), str(r["n"]), f"{r[eig]:.6f}", f"{r['ratio_to_fundamental']:.4f}"]
        if rect:
            lines = " ".join(f"{v:.3f}" for v in r["lines_x_over_lx"]) or "-"
            lines += " | " + (" ".join(f"{v:.3f}" for v in r["lines_y_over_ly"]) or "-")
            cells += [lines, " ".join(f"({p},{q})" for p, q in r["degenerate_with"]) or "-"]
        else:
            cells.append(" ".join(f"{v:.4f}" for v in r["circle_radii_over_a"]) or "-")
        if has_f:
            cells.append(f"{r['frequency_hz']:.3f}")
        body.append(cells)
    widths = [max(len(h), *(len(c[i]) for c in body)) for i, h in enumerate(head)]
    text_cols = {len(head) - 1 - has_f} | ({len(head) - 2 - has_f} if rect else set())

    def fmt(cells):
        return "  ".join(c.ljust(w) if i in text_cols else c.rjust(w)
                         for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

    title = rows[0]["model"]
    if "nu" in rows[0]:
        title += f", nu = {rows[0]['nu']:g}"
    if "hub_ratio" in rows[0]:
        title += f", hub b/a = {rows[0]['hub_ratio']:g}"
    if rect:
        title += f", ly/lx = {rows[0]['aspect']:g}"
    lines = [title, fmt(head), fmt(["-" * w for w in widths])] + [fmt(c) for c in body]
    return "\n".join(lines) + "\n"


def run(args) -> int:
    _validate(args)
    try:
        rows = rect_rows(args) if args.model == "rectangular-membrane" else circular_rows(args)
    except ValueError as exc:  # physics validation (should be caught above): one line, exit 2
        raise InputError(str(exc)) from None
    if args.json:
        sys.stdout.write(json.dumps(rows) + "\n")
    else:
        sys.stdout.write(format_table(rows))
    return 0
