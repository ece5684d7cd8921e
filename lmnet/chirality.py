"""Handedness of a labelled body: is an option the body or its mirror image?

The canonical form cannot tell a body from its mirror image, but the surface can. For a correctly
labelled body, ``F = front_direction(points)`` (``cross(head - crotch, r_shoulder - l_shoulder)``)
points out of the front, so

* the toes lie in front of the heels: ``(toe - heel) . F > 0`` on both feet;
* the outward normal at a toe tip points forwards and at the back of a heel backwards:
  ``n_toe . F > 0 > n_heel . F``.

An option with left and right swapped has ``F`` reversed while its toes and heels stay where they
are physically, so every term changes sign. :func:`chirality` averages the terms into a number in
[-1, 1]: positive for the body's own handedness, negative for the mirror image.
"""
from __future__ import annotations

import numpy as np

from data_schema.landmarks import LANDMARK_INDEX, front_direction

_FEET = [(LANDMARK_INDEX["r_toe"], LANDMARK_INDEX["r_heel"]), (LANDMARK_INDEX["l_toe"], LANDMARK_INDEX["l_heel"])]


def chirality(points: np.ndarray, normals: np.ndarray | None = None) -> float:
    """Handedness score in [-1, 1] of a (14, 3) labelled landmark set (see the module docstring).

    ``normals``: (14, 3) outward unit surface normals at the landmarks (optional).
    """
    p = np.asarray(points, float)
    f = front_direction(p)
    if not np.any(f):
        return 0.0
    terms = []
    for toe, heel in _FEET:
        d = p[toe] - p[heel]
        n = np.linalg.norm(d)
        if n > 0:
            terms.append(float(d @ f) / n)
    if normals is not None:
        nn = np.asarray(normals, float)
        for toe, heel in _FEET:
            terms.append(0.5 * float(nn[toe] @ f - nn[heel] @ f))
    return float(np.mean(terms)) if terms else 0.0
