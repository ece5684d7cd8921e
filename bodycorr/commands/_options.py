"""``--option KEY=VALUE``: settings beyond the named options, shared by correspond, batch and fit.

Values are parsed as JSON when they can be (``2``, ``true``, ``{"alpha": 2}``), else taken as text;
each is checked against the type of the setting's default, so a wrong value is one line and exit 2
before any work.
"""
from __future__ import annotations

import dataclasses
import inspect
import json
import math

from data_schema.errors import InputError

OPTION_HELP = ("any other setting, KEY=VALUE; VALUE is parsed as JSON if it can be, else taken as a string; "
               "repeatable")
#: The stages whose keyword arguments ``--option STAGE={...}`` sets (as the fields of the same names of
#: :class:`bodycorr.pipeline.PipelineOptions`): the fitting function, and its keywords that are not
#: settings (objects the command makes).
STAGES = {"posture": ("fit_posture", ("limits", "initial")),
          "posture_shape": ("fit_posture_shape", ("posture", "limits")),
          "shape": ("fit_shape", ())}
#: Landmark options the model gives a scan, one per flip of its canonical axes (``lmnet.FLIPS``; not
#: imported here, so that building the parser stays light): ``max_options`` is 1 to this.
N_OPTIONS = 8
#: Keywords of correspond_file that the command line sets itself.
_SET_BY_THE_COMMAND = ("template", "model", "scan_path", "out_dir", "progress")


def add_option_argument(parser, help_text: str) -> None:
    """The repeatable ``--option KEY=VALUE`` argument."""
    parser.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                        help=f"{help_text}; {OPTION_HELP}")


def _not_a_number(name: str):
    raise ValueError(f"{name} is not a value a setting may take")


def parse_options(pairs) -> dict:
    """``["a=1", "b=x"]`` -> ``{"a": 1, "b": "x"}`` (values parsed as JSON when they can be)."""
    out = {}
    for pair in pairs:
        key, sep, value = str(pair).partition("=")
        key = key.strip().replace("-", "_")
        if not sep or not key.isidentifier():
            raise InputError(f"--option {pair!r} is not KEY=VALUE")
        try:
            out[key] = json.loads(value, parse_constant=_not_a_number)
        except ValueError:  # not JSON (or NaN / Infinity): the text itself
            out[key] = value
    return out


def check_value(key: str, value, default) -> None:
    """Refuse (InputError) ``value`` for a setting whose default is ``default`` if its type differs."""
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, (int, float)):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    elif isinstance(default, dict):
        ok = isinstance(value, dict)
    else:
        ok = True
    if isinstance(value, float) and not math.isfinite(value):  # 1e400 parses as infinity
        ok = False
    elif isinstance(default, int) and not isinstance(default, bool) and isinstance(value, float) \
            and not value.is_integer():
        ok = False
    if not ok:
        raise InputError(f"--option {key}={json.dumps(value) if not isinstance(value, str) else value}: expected "
                         f"{type(default).__name__} (like the default {json.dumps(default)})")


def check_keywords(function, values: dict, *, key: str, fixed: tuple[str, ...] = ()) -> dict:
    """``values`` as keyword arguments of ``function``: each a keyword parameter with a default (not
    one of ``fixed``) and of its default's type. Returns them."""
    params = {name: p for name, p in inspect.signature(function).parameters.items()
              if p.default is not inspect.Parameter.empty and name not in fixed}
    for name, value in values.items():
        if name not in params:
            raise InputError(f"--option {key}: {name!r} is not a setting of {function.__name__}",
                             hint="one of: " + ", ".join(sorted(params)))
        default = params[name].default
        if default is not None:
            check_value(f"{key}.{name}", value, default)
    return dict(values)


def stage_options(extra: dict, fixed: dict[str, tuple[str, ...]] | None = None) -> dict:
    """The ``--option`` values of the fitting stages (:data:`STAGES`), each checked against its
    function's keywords (less those in ``fixed[stage]``, which the command sets)."""
    import fitting

    out = {}
    for stage, (function, objects) in STAGES.items():
        if stage in extra:
            value = extra[stage]
            if not isinstance(value, dict):
                raise InputError(f"--option {stage}=...: expected a JSON object of {function} settings",
                                 hint=f'e.g. --option {stage}=\'{{"name": value}}\'')
            out[stage] = check_keywords(getattr(fitting, function), value, key=stage,
                                        fixed=objects + (fixed or {}).get(stage, ()))
    return out


def job_options(args, extra: dict, fixed: tuple[str, ...] = ()) -> dict:
    """Keyword arguments of ``correspond_file`` from the correspond options and ``--option`` pairs:
    fields of :class:`bodycorr.pipeline.PipelineOptions` and keywords of ``correspond_file`` (other
    than those the command sets, and ``fixed``)."""
    from bodycorr.commands.correspond import pipeline_options

    opts = pipeline_options(args)
    fields = {f.name for f in dataclasses.fields(opts)}
    mine = {k: v for k, v in extra.items() if k in fields}
    rest = {k: v for k, v in extra.items() if k not in fields}
    # a field that may be None (e.g. score_margin: no pruning by the ranking) takes null
    optional = {f.name for f in dataclasses.fields(opts) if "None" in str(f.type)}
    for k, v in mine.items():
        if not (v is None and k in optional):
            check_value(k, v, getattr(opts, k))
    stage_options(mine)
    try:
        opts = dataclasses.replace(opts, **mine)
    except TypeError as e:
        raise InputError(f"--option: {e}") from None
    if not 1 <= int(opts.max_options) <= N_OPTIONS:
        raise InputError(f"max_options must be 1-{N_OPTIONS}, got {opts.max_options}")
    for k in (*_SET_BY_THE_COMMAND, *fixed):
        if k in rest:
            named = k in ("template", "model", *fixed)
            raise InputError(f"--option {k}=... is not allowed here" + (f" (use --{k})" if named else ""))
    from bodycorr.pipeline import correspond_file

    params = inspect.signature(correspond_file).parameters
    if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        unknown = sorted(set(rest) - set(params))
        if unknown:
            raise InputError(f"--option {unknown[0]}: not a setting of the pipeline", hint="one of: " + ", ".join(
                sorted(fields | (set(params) - {*_SET_BY_THE_COMMAND, *fixed, "options"}))))
    return {"units": args.units, "options": opts, "picture": not args.no_picture, **rest}
