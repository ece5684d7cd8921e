"""What a batch runs on each scan: the job, its options and its once-per-worker set-up."""
from __future__ import annotations

import importlib
import logging
import os
from collections.abc import Callable
from dataclasses import dataclass, field

from data_schema.result import jsonable

#: The job that runs by default.
DEFAULT_JOB = "bodycorr.pipeline:correspond_file"
#: Loads the template and the landmark model once per worker for the default job.
DEFAULT_SETUP = "bodycorr.batch:load_pipeline_assets"
#: Files a finished result of the default job must hold (when ``report.json`` lists none); any other
#: file of a known kind in the folder (e.g. the optional ``fit.png``) must load too.
DEFAULT_OUTPUTS = ("report.json", "fitted.ply", "posture.ply", "correspondence.npz", "landmarks.json")


def resolve(ref: str | Callable | None) -> Callable | None:
    """A callable from ``"module:function"`` (or the callable itself, or None)."""
    if ref is None or callable(ref):
        return ref
    module, _, attr = str(ref).partition(":")
    obj = importlib.import_module(module)
    for a in attr.split("."):
        obj = getattr(obj, a)
    return obj


@dataclass(frozen=True)
class JobSpec:
    """What each worker runs for each scan.

    Attributes
    ----------
    function : ``"module:function"`` or a picklable module-level callable
        ``f(scan_path, out_dir, **context, **options) -> dict`` that writes its outputs into
        ``out_dir`` and returns the report (raising InputError for bad input). The report
        (``report.json``) follows ``data_schema/schemas/report.schema.json``.
    options : keyword arguments given to every call (``units``, pipeline options, ...).
    setup : ``"module:function"`` or callable ``g(**setup_options) -> dict``, run once per worker
        process; its result (e.g. ``{"template": ..., "model": ...}``) is passed to every call.
    setup_options : keyword arguments of ``setup`` (e.g. template and model paths).
    outputs : files a finished result must hold, unless its ``report.json`` lists them
        (``"outputs"`` or ``"files"``); checked by :func:`bodycorr.batch.validate_result`.
    log_level : logging level inside the workers.
    """

    function: str | Callable = DEFAULT_JOB
    options: dict = field(default_factory=dict)
    setup: str | Callable | None = DEFAULT_SETUP
    setup_options: dict = field(default_factory=dict)
    outputs: tuple[str, ...] = DEFAULT_OUTPUTS
    log_level: int = logging.WARNING

    def describe(self) -> dict:
        """JSON-able description (for the manifest)."""
        def name(r):
            return r if isinstance(r, str) or r is None else f"{r.__module__}:{r.__qualname__}"
        return {"function": name(self.function), "setup": name(self.setup),
                "options": jsonable(self.options), "setup_options": jsonable(self.setup_options)}

    def set_up(self) -> dict:
        """Run the set-up (in a worker process): the context passed to every call."""
        setup = resolve(self.setup)
        return dict(setup(**self.setup_options)) if setup else {}


def load_pipeline_assets(template=None, model=None) -> dict:
    """Set-up of the default job: load the template and the landmark model once per worker.

    ``template`` / ``model``: paths, or None for the shipped ones; objects are passed through.
    Returns ``{"template": Template, "model": LandmarkModel}`` for ``correspond_file``.
    """
    if template is None:
        from bodycorr.assets import default_template
        template = default_template()
    elif isinstance(template, (str, os.PathLike)):
        from data_schema.template import load_template
        template = load_template(template)
    if model is None or isinstance(model, (str, os.PathLike)):
        from bodycorr.model_assets import load_model
        model = load_model(model)
    return {"template": template, "model": model}
