"""One module per `chladni` subcommand: ``register(subparsers, common)`` adds the parser.

Keep these modules light: import heavy libraries inside ``run``.
"""
from __future__ import annotations

import os
from pathlib import Path


def check_output(path, flag: str, *, folder: bool = False) -> None:
    """Refuse, before any work, an output that cannot be written: InputError (exit 2) naming it.

    The folders on the way may be missing (the writers create them), but the nearest one
    that exists must be a writable folder: a path under a file, or in a read-only folder,
    would otherwise fail only after the analysis or the calibration, as an "internal error".
    """
    from ..errors import InputError

    if path is None:
        return
    p = Path(path)
    if folder and p.exists() and not p.is_dir():
        raise InputError(f"{flag} must be a folder, and this is a file", p)
    if not folder and p.is_dir():
        raise InputError(f"{flag} is a folder; give a file name", p)
    a = (p if folder else p.parent).absolute()
    while not a.exists() and a != a.parent:
        a = a.parent
    if not a.is_dir():
        raise InputError(f"{flag}: cannot make a folder under the file {a}", p)
    if not os.access(a, os.W_OK | os.X_OK):
        raise InputError(f"{flag}: the folder {a} is not writable", p)


def add_model_option(p) -> None:
    """``--model NAME`` (repeatable) for analyse and batch: the candidate models, when the rig
    is known (a drum is a membrane; a plate bolted at its centre is centre-held). Radii alone
    cannot tell some models apart (a clamped membrane's and a simply supported plate's lie
    within 1 %), so the user's word is worth more than the fit there."""
    from .modes import MODEL_NAMES

    circular = MODEL_NAMES[:-1]
    p.add_argument("--model", action="append", choices=circular, metavar="MODEL",
                   help="restrict the answer to this model (repeatable; default: all of "
                        + ", ".join(circular) + ")")
