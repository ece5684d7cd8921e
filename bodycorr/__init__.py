"""bodycorr: landmark-free dense correspondence between a rigged human template and body scans."""
__version__ = "0.1.0"


def correspond(scan, template=None, model=None, options=None, units: str = "auto", progress: bool = False):
    """The landmark-free pipeline on a scan given as a file path, a ``trimesh.Trimesh`` or a
    ``data_schema.scan.Scan``; returns a :class:`bodycorr.pipeline.PipelineResult` (``.save(folder)``,
    ``.to_trimesh()``). See :func:`bodycorr.pipeline.correspond`; imported lazily."""
    from .pipeline import correspond as _correspond

    return _correspond(scan, template=template, model=model, options=options, progress=progress, units=units)


def measure(result, definitions=None, template=None) -> dict:
    """Body measurements of a fitted scan in the template's rest posture (a ``correspond`` / ``fit``
    result folder, or a ``PipelineResult``); see :func:`bodycorr.measurements.measure`. Imported
    here lazily so that ``import bodycorr`` stays light."""
    from .measurements import measure as _measure

    return _measure(result, definitions_file=definitions, template=template)
