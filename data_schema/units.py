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
#: The largest extent (bounding-box diagonal's biggest side) a human in any posture can have, in meters.
HUMAN_EXTENT_M = (0.5, 2.5)


def normalize_units(units: str) -> str:
    """Canonical short name ('m', 'cm', 'mm', 'in') of a unit name; raises UnitsError if unknown."""
    key = str(units).strip().lower()
    if key not in _ALIASES:
        raise UnitsError(f"unknown units {units!r}", hint="use one of m, cm, mm, in (or auto)")
    return _ALIASES[key]


def detect_units(vertices: np.ndarray, path: object | None = None) -> str:
    """Units in which a human body of this extent is 0.5-2.5 m in its largest dimension.

    The candidates m, in, cm, mm have scale ratios 39.4, 2.54 and 10, so the ranges overlap a little;
    where two fit, the one that puts the extent nearest 1.7 m (a typical standing height) wins.
    """
    extent = float(np.max(np.ptp(np.asarray(vertices, dtype=float), axis=0)))
    fits = []
    for unit, scale in UNIT_SCALE.items():
        e = extent * scale
        if HUMAN_EXTENT_M[0] <= e <= HUMAN_EXTENT_M[1]:
            fits.append((abs(np.log(e / 1.7)), unit))
    if not fits:
        raise UnitsError(
            f"a body whose largest extent is {extent:g} file units is not 0.5-2.5 m tall in m, cm, mm or inches",
            path=path, hint="pass --units if the scale is right, or check that the file is a human body")
    return min(fits)[1]
