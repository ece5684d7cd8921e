"""Length units and their detection from the extent of a human body."""
from __future__ import annotations

import numpy as np

from .errors import UnitsError

#: Meters per unit.
UNIT_SCALE: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}
_ALIASES = {
    "m": "m", "meter": "m", "meters": "m", "metre": "m", "metres": "m",
    "cm": "cm", "centimeter": "cm", "centimeters": "cm", "centimetre": "cm", "centimetres": "cm",
    "mm": "mm", "millimeter": "mm", "millimeters": "mm", "millimetre": "mm", "millimetres": "mm",
    "in": "in", "inch": "in", "inches": "in",
}
#: The largest extent (bounding box's biggest side) a human in any posture can have, in meters. Low end:
#: the fit's shortest person (1.40 m standing, fitting.posture) kneeling on the heels is ~0.8 m tall
#: (sitting height ~0.52 of the stature plus the folded legs); anything smaller would be fitted at
#: the height bound, so a 0.5 m "body" is refused here with a hint to --units instead.
HUMAN_EXTENT_M = (0.75, 2.5)
#: Where two units both give a human extent, the one nearest this (m, a typical standing height) wins.
TYPICAL_EXTENT_M = 1.7


def normalize_units(units: str) -> str:
    """Canonical short name ('m', 'cm', 'mm', 'in') of a unit name; raises UnitsError if unknown."""
    key = str(units).strip().lower()
    if key not in _ALIASES:
        raise UnitsError(f"unknown units {units!r}", hint="use one of m, cm, mm, in (or auto)")
    return _ALIASES[key]


def detect_units(vertices: np.ndarray, path: object | None = None) -> str:
    """Units in which a human body of this extent is 0.75-2.5 m (:data:`HUMAN_EXTENT_M`) in its largest dimension.

    The candidates m, in, cm, mm have scale ratios 39.4, 2.54 and 10, so the ranges overlap a little;
    where two fit, the one that puts the extent nearest :data:`TYPICAL_EXTENT_M` (a typical standing
    height) wins.
    """
    extent = float(np.max(np.ptp(np.asarray(vertices, dtype=float), axis=0)))
    fits = []
    for unit, scale in UNIT_SCALE.items():
        e = extent * scale
        if HUMAN_EXTENT_M[0] <= e <= HUMAN_EXTENT_M[1]:
            fits.append((abs(np.log(e / TYPICAL_EXTENT_M)), unit))
    if not fits:
        lo, hi = HUMAN_EXTENT_M
        raise UnitsError(
            f"a body whose largest extent is {extent:g} file units ({extent:g} m in meters) is not "
            f"{lo:g}-{hi:g} m tall in m, cm, mm or inches",
            path=path, hint="give the file's units with --units m|cm|mm|in, or rescale the scan to a person's size")
    return min(fits)[1]
