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
import warnings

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


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line (like every other bad input), exit code 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="bodycorr", description=DESCRIPTION, epilog=EPILOG,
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


class _HeldBack(logging.Handler):
    """Holds the INFO/DEBUG lines of a command back until it has not failed on bad input: a
    command that exits 2 prints its one error line, not the loader's notes before it."""

    def __init__(self, target: logging.Handler):
        super().__init__(logging.DEBUG)
        self.target = target
        self.records: list[logging.LogRecord] = []
        self.addFilter(lambda r: r.levelno < logging.WARNING)

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)

    def replay(self) -> None:
        for r in self.records:
            self.target.handle(r)
        self.records.clear()


def _tolerant_streams() -> None:
    """A file name that is not UTF-8 (kept by Python as surrogate escapes) must not crash a print
    to a strict UTF-8 stdout after the work is done: such characters are written escaped."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.reconfigure(errors="backslashreplace")
        except (AttributeError, ValueError, OSError):  # not a TextIOWrapper (e.g. replaced in tests)
            pass


def _os_error_line(e: OSError) -> str:
    """One line for an operating-system error bodycorr did not foresee with its own message."""
    where = f"{e.filename}: " if e.filename else ""
    return f"{where}{e.strerror or type(e).__name__}"


def main(argv: list[str] | None = None) -> int:
    _tolerant_streams()
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 0
    level = logging.WARNING if args.quiet else logging.DEBUG if args.verbose else logging.INFO
    root = logging.getLogger()
    console = logging.StreamHandler(sys.stderr)
    console.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    held = None
    if args.verbose or args.quiet:
        handlers = [console]
    else:
        console.setLevel(logging.WARNING)
        held = _HeldBack(console)
        handlers = [console, held]
    saved_level = root.level
    for h in handlers:
        root.addHandler(h)
    root.setLevel(level)
    for noisy in ("pgmpy", "matplotlib", "PIL", "trimesh", "distributed", "numba"):
        logging.getLogger(noisy).setLevel(logging.WARNING)
    code = 2
    try:
        with warnings.catch_warnings():
            # numpy's floating-point RuntimeWarnings raised inside trimesh on odd meshes are not the
            # user's business (the loader reports what it repaired); other warnings still show.
            warnings.filterwarnings("ignore", category=RuntimeWarning, module=r"trimesh(\..*)?$")
            code = int(args._run(args) or 0)
        return code
    except InputError as e:
        print(f"bodycorr {args.command}: error: {e}", file=sys.stderr)
        return 2
    except (OSError, RecursionError) as e:
        # A file the checks could not foresee (a disk full, a permission changed mid-run): one line.
        msg = _os_error_line(e) if isinstance(e, OSError) else "input nested too deeply"
        print(f"bodycorr {args.command}: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"bodycorr {args.command}: interrupted", file=sys.stderr)
        return 130
    finally:
        if held is not None:
            if code != 2:
                held.replay()
            held.records.clear()
        for h in handlers:
            root.removeHandler(h)
        root.setLevel(saved_level)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
