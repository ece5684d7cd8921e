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
EPILOG = ("Run 'bodycorr COMMAND --help' for the options of one command. "
          "Exit codes: 0 ok, 1 some results failed, 2 bad input.")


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


def _add_verbosity(parser, default_quiet, default_verbose) -> None:
    parser.add_argument("-q", "--quiet", action="store_true", default=default_quiet,
                        help="no progress bars and no summary; only warnings and errors")
    parser.add_argument("-v", "--verbose", action="count", default=default_verbose,
                        help="log the steps (INFO); -vv: every detail (DEBUG)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="bodycorr", description=DESCRIPTION, epilog=EPILOG,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    from . import __version__
    parser.add_argument("--version", action="version", version=f"bodycorr {__version__}")
    _add_verbosity(parser, False, 0)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands")
    for mod in _command_modules():
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        # -q / -v after the command too; SUPPRESS keeps a -q / -v given before the command.
        _add_verbosity(p, argparse.SUPPRESS, argparse.SUPPRESS)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run, progress=False)
    return parser


def log_level(verbose: int) -> int:
    """WARNING by default (a plain command prints nothing on stderr unless something is wrong),
    INFO with -v, DEBUG with -vv."""
    return logging.DEBUG if verbose >= 2 else logging.INFO if verbose == 1 else logging.WARNING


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
    # Progress bars only for a person watching (a terminal), never in logs or pipes.
    args.progress = not args.quiet and sys.stderr.isatty()
    root = logging.getLogger()
    console = logging.StreamHandler(sys.stderr)
    console.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    saved_level = root.level
    root.addHandler(console)
    root.setLevel(log_level(args.verbose))
    for noisy in ("pgmpy", "matplotlib", "PIL", "trimesh", "distributed", "numba"):
        logging.getLogger(noisy).setLevel(logging.WARNING)
    try:
        with warnings.catch_warnings():
            # numpy's floating-point RuntimeWarnings raised inside trimesh on odd meshes are not the
            # user's business (the loader reports what it repaired); other warnings still show.
            warnings.filterwarnings("ignore", category=RuntimeWarning, module=r"trimesh(\..*)?$")
            return int(args._run(args) or 0)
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
        root.removeHandler(console)
        root.setLevel(saved_level)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
