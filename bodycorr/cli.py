"""The ``bodycorr`` command line.

Each subcommand lives in its own module under ``bodycorr/commands/`` and defines

* ``NAME`` (the subcommand), ``HELP`` (one line for the overview),
* ``add_arguments(parser)`` and ``run(args) -> int`` (the exit code).

Bad input raises :class:`data_schema.errors.InputError`; it is printed as one line and the
command exits with code 2, never with a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import logging
import pkgutil
import sys

from data_schema.errors import InputError

from . import commands as _commands

DESCRIPTION = """\
bodycorr finds dense point-to-point correspondences between a rigged human template and
3D scans of people in any posture, with no manual landmarks: it predicts 14 anthropometric
landmarks, fits the template's skeleton posture, then its shape, and keeps the best of 8
symmetric options.
"""
EPILOG = "Run 'bodycorr COMMAND --help' for the options of one command. Exit codes: 0 ok, 1 some results failed, 2 bad input."


def _command_modules():
    mods = []
    for info in pkgutil.iter_modules(_commands.__path__):
        if info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"{_commands.__name__}.{info.name}")
        if hasattr(mod, "NAME") and hasattr(mod, "run"):
            mods.append(mod)
    return sorted(mods, key=lambda m: getattr(m, "ORDER", 50))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bodycorr", description=DESCRIPTION, epilog=EPILOG,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    from . import __version__
    parser.add_argument("--version", action="version", version=f"bodycorr {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands")
    for mod in _command_modules():
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        p.add_argument("-q", "--quiet", action="store_true", help="no progress bars or log messages")
        p.add_argument("-v", "--verbose", action="store_true", help="log every step")
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 0
    level = logging.WARNING if args.quiet else logging.DEBUG if args.verbose else logging.INFO
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    for noisy in ("pgmpy", "matplotlib", "PIL", "trimesh", "distributed", "numba"):
        logging.getLogger(noisy).setLevel(logging.WARNING)
    try:
        return int(args._run(args) or 0)
    except InputError as e:
        print(f"bodycorr {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"bodycorr {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
