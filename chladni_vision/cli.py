"""`chladni`: one entry point, one module per subcommand (chladni_vision/commands/).

This module holds no logic of its own. Each command module exposes
``register(subparsers)`` which adds its parser and sets ``func`` to a
``run(args) -> int`` callable. Command modules import OpenCV, SciPy and
scikit-image only inside ``run`` so that ``chladni --help`` stays instant.
"""
from __future__ import annotations

import argparse
import importlib
import logging
import sys

from .errors import EXIT_INTERNAL, EXIT_USAGE, ChladniError

# Order shown in --help: the three jobs users come for first.
COMMANDS = ("analyse", "batch", "calibrate", "board", "rig", "modes", "synth", "sweep")

log = logging.getLogger("chladni_vision")


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("chladni-vision")
    except PackageNotFoundError:  # running from a source tree
        from . import __version__

        return __version__


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="chladni",
        description="Measure Chladni patterns from photographs of sand on a vibrating plate or membrane.",
        epilog="Run 'chladni COMMAND --help' for a command's options and an example.",
    )
    parser.add_argument("--version", action="version", version=f"chladni-vision {_version()}")
    # The common options are accepted before the command too (`chladni --debug batch ...`): the
    # commands' copies default to SUPPRESS so that, when not given there, they keep the value
    # parsed before the command instead of resetting it.
    _common_options(parser, default=True)
    common = argparse.ArgumentParser(add_help=False)
    _common_options(common, default=False)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f".commands.{name}", __package__)
        except ModuleNotFoundError as exc:  # a command not built yet
            if exc.name != f"{__package__}.commands.{name}":
                raise
            continue
        module.register(sub, common)
    return parser


def _common_options(parser, *, default: bool) -> None:
    d = (lambda v: v) if default else (lambda v: argparse.SUPPRESS)
    parser.add_argument("-v", "--verbose", action="count", default=d(0), help="more messages on stderr")
    parser.add_argument("-q", "--quiet", action="store_true", default=d(False), help="only errors on stderr")
    parser.add_argument("--debug", action="store_true", default=d(False), help="show tracebacks")


def _setup_logging(args) -> None:
    level = logging.WARNING
    if getattr(args, "quiet", False):
        level = logging.ERROR
    elif getattr(args, "verbose", 0) >= 2:
        level = logging.DEBUG
    elif getattr(args, "verbose", 0) == 1:
        level = logging.INFO
    logging.basicConfig(level=level, format="chladni: %(message)s", stream=sys.stderr)


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    _setup_logging(args)
    try:
        return int(args.func(args) or 0)
    except ChladniError as exc:
        if args.debug:
            raise
        print(f"chladni {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("chladni: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except OSError as exc:  # the file system refused (disk full, read-only, a path under a file): not a bug
        if args.debug:
            raise
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"chladni {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE
    except Exception as exc:  # a bug: one line, not a traceback, unless --debug
        if args.debug:
            raise
        print(f"chladni {args.command}: internal error ({type(exc).__name__}: {exc}); "
              "run again with --debug for the traceback, and please report it", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
