"""`chladni analyse PHOTO`: identify the mode of one photo; a human summary, or --json."""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from . import add_model_option, check_output
from ..errors import EXIT_NO_MODE, EXIT_OK, EXIT_USAGE, ChladniError, InputError

EPILOG = """\
examples:
  chladni analyse samples/clean.jpg --rig samples/clean.rig.json
  chladni analyse photo.jpg --camera camera.json --json | jq .m
  chladni analyse photo.jpg --overlay photo.overlay.png

exit codes: 0 a mode was identified; 3 the photo was read but no mode was
identified (the JSON is still printed, its "status" says why); 2 usage error,
unreadable photo or invalid rig/camera file (one line on stderr)."""

# Formats the overlay writer (cv2.imwrite) can encode; checked before the analysis, so a
# typo in the extension is a usage error up front and not a warning after the work.
OVERLAY_EXTENSIONS = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".webp")

# Statuses that mean the input itself is bad (exit 2), not "read, but no mode" (exit 3).
_INPUT_STATUSES = ("unreadable", "too_large", "too_small", "invalid_input", "invalid_file")


def register(sub, common) -> None:
    p = sub.add_parser("analyse", parents=[common], help="identify the mode of one photo",
                       description="Rectify one photo, find the sand's nodal lines, fit the nodal circles and "
                                   "diameters, and identify the mode (m, n) and the physical model.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("photo", metavar="PHOTO", help="the photo (JPEG, PNG, TIFF, WebP, BMP or camera RAW)")
    p.add_argument("--rig", metavar="RIG", help="rig file (*.rig.json): the plate and its markers")
    p.add_argument("--camera", metavar="CAMERA", help="camera file (camera.json or OpenCV YAML)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout (docs/formats.md)")
    p.add_argument("--overlay", metavar="OUT.png", help="write a picture of what was found")
    add_model_option(p)
    p.set_defaults(func=run)


#: The analysis (None: chladni_vision.pipeline); tests substitute a fake here.
_analyse = None


def _same_path(a, b) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


def run(args) -> int:
    from ..formats import load_camera, load_rig
    from ..result import Result

    from ..batch import markers_not_used, sidecars_for

    photo = Path(args.photo)
    # The same lookup as `chladni batch` (NAME.rig.json beside the photo, else the folder's
    # rig.json; the same for the camera), so one photo gets one answer from both commands.
    rig, camera = sidecars_for(photo, args.rig, args.camera) if photo.is_file() else (args.rig, args.camera)
    found = [(k, f) for k, f, given in (("rig", rig, args.rig), ("camera", camera, args.camera)) if f and not given]
    if args.overlay:
        inputs = [x for x in (args.photo, rig, camera) if x]
        if any(_same_path(args.overlay, i) for i in inputs):
            raise InputError("--overlay would overwrite an input file; choose another path", args.overlay)
        if Path(args.overlay).suffix.lower() not in OVERLAY_EXTENSIONS:
            raise InputError(f"--overlay must end in {', '.join(OVERLAY_EXTENSIONS)} (the picture's format)",
                             args.overlay)
        check_output(args.overlay, "--overlay")
    try:
        # Validate the given files first, so their faults are named before any photo work; pass
        # the paths on, so later faults (a camera for another image size) name the file too.
        if rig:
            load_rig(rig)
        cam_size = tuple(load_camera(camera).image_size) if camera else None
        from ..batch import analyse_photo

        result, overlay_error = analyse_photo(str(photo), rig and str(rig), camera and str(camera),
                                              overlay=args.overlay,
                                              analyse_fn=_analyse, models=args.model)
    except ChladniError as exc:
        _name_the_file(exc, photo)
        if args.json:
            print(json.dumps(Result.failure(exc.status, str(exc), file=photo.name).to_dict()))
        raise
    if not result.file or os.path.isabs(result.file) or result.file == str(photo):
        result.file = photo.name
    if overlay_error:
        overlay_error = " ".join(str(overlay_error).split())  # one line, even for OpenCV's messages
        print(f"chladni analyse: warning: {args.overlay}: {overlay_error}", file=sys.stderr)
    failed = markers_not_used(result.to_dict())
    if failed and not args.quiet:  # a wrong rig file must not pass unnoticed behind the rim fallback
        print(f"chladni analyse: warning: {rig or photo}: the rig's markers were not used ({failed}); "
              "the plate rim was used instead: is it the right rig file?", file=sys.stderr)
    if args.json:
        print(json.dumps(result.to_dict(), default=repr))
    else:
        print(summary_text(result))
        used = (((result.details or {}).get("mapping") or {}).get("camera") or {}).get("image_size")
        if cam_size and used and tuple(used) != cam_size:  # interfaces.md: say when the matrix was scaled
            print(f"  {'camera:':<16} {camera} is for {cam_size[0]} x {cam_size[1]} images, "
                  f"scaled to this photo's {used[0]} x {used[1]}")
        if found:
            print(f"  {'files:':<16} " + ", ".join(f"{k} {f}" for k, f in found) + " (found beside the photo)")
    if result.status == "ok":
        return EXIT_OK
    if result.status in _INPUT_STATUSES:
        if result.error:
            print(f"chladni analyse: error: {result.error}", file=sys.stderr)
        return EXIT_USAGE
    return EXIT_NO_MODE


def _name_the_file(exc: ChladniError, photo) -> None:
    """Every message names a file: a library error raised without one is about the photo."""
    if exc.path is None:
        exc.path = str(photo)
        exc.args = (exc._line(),)


def _nums(xs, spec="{:.4f}") -> str:
    return " ".join(spec.format(x) for x in xs if x is not None) or "-"


def summary_text(result) -> str:
    """A short human summary: mode, model, confidence, radii beside theory's, rectification."""
    from ..batch import markers_not_used
    from ..report import theory_radii

    r = result.to_dict()
    lines = []
    if r["status"] == "ok":
        lines.append(f"{r['file']}: mode ({r['m']},{r['n']}) of a {r['model']}, confidence {r['confidence']:.2f}")
    else:
        lines.append(f"{r['file']}: no mode identified ({r['status']})" + (f": {r['error']}" if r.get("error") else ""))

    def row(key, text):
        lines.append(f"  {key + ':':<16} {text}")

    if r.get("nodal_diameters") is not None:
        ang = ", ".join(f"{a:.1f}" for a in r.get("diameter_angles_deg") or [])
        row("nodal diameters", f"{r['nodal_diameters']}" + (f" at {ang} deg" if ang else ""))
    if r.get("nodal_circles") is not None:
        row("nodal circles", f"{r['nodal_circles']} interior")
        radii = r.get("circle_radii_over_a") or []
        if radii:
            row("  r/a measured", _nums(radii))
            th = theory_radii(r)
            if th:
                row("  r/a theory", f"{_nums(th)}   ({r['model']} ({r['m']},{r['n']}))")
    rect = r.get("rectification") or {}
    if rect:
        bits = [f"{rect['markers_used']} tags" if rect.get("markers_used") else None,
                f"residual {rect['residual_mm']:.2f} mm" if rect.get("residual_mm") is not None else None]
        bits = [b for b in bits if b]
        row("rectification", f"{rect.get('method') or '?'}" + (f" ({', '.join(bits)})" if bits else ""))
    failed = markers_not_used(r)
    if failed:
        row("markers", f"not used: {failed}")
    plate = r.get("plate") or {}
    if plate.get("center_px") and plate.get("radius_px") is not None:
        cx, cy = plate["center_px"]
        mm = f" = {plate['radius_mm']:.1f} mm" if plate.get("radius_mm") is not None else ""
        row("plate", f"{plate.get('shape', 'circle')}, centre ({cx:.1f}, {cy:.1f}) px, "
                     f"radius {plate['radius_px']:.1f} px{mm}")
    alts = r.get("alternatives") or []
    if alts:
        row("alternatives", "; ".join(f"{a.get('model')} ({a.get('m')},{a.get('n')}) score {a.get('score', 0):.2f}"
                                      for a in alts[:3]))
    if r.get("particles"):
        row("sand on", r["particles"])
    return "\n".join(lines)
