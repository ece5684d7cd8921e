"""bodycorr: landmark-free dense correspondence between a rigged human template and body scans."""
__version__ = "0.1.0"


def measure(result, definitions=None, template=None) -> dict:
    """Body measurements of a fitted scan in the template's rest posture (a ``correspond`` / ``fit``
    result folder, or a ``PipelineResult``); see :func:`bodycorr.measurements.measure`. Imported
    here lazily so that ``import bodycorr`` stays light."""
    from .measurements import measure as _measure

    return _measure(result, definitions_file=definitions, template=template)
