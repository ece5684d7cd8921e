"""An evenly meshed copy of a template: same body, skeleton, weights and landmarks, new triangles.

Why: the paper's shape distance (and how well the fitted template covers a scan) is measured at
the template's vertices. A template whose vertices bunch on the face and hands and are 2 cm apart
on the legs (MakeHuman's base mesh) leaves scan points far from any template vertex there: on FAUST,
scan -> template accounts for ~4.9 of the ~3.1 mm symmetric distance. Remeshing the same surface
evenly (pymeshlab's adaptive isotropic remeshing, which keeps shorter edges where the surface bends)
spreads the vertices over the body. The skinning weights are carried over barycentrically from the
closest point of the original surface, the joints are kept, and each landmark moves to the new
vertex nearest to it (a few millimetres).
"""
from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np

from data_schema.template import Template

from .correspondence import closest_points_on_mesh

log = logging.getLogger(__name__)


def remesh_template(template: Template, edge_length: float = 0.016, *, iterations: int = 5,
                    adaptive: bool = True, name: str | None = None) -> Template:
    """``template`` remeshed with edges of about ``edge_length`` meters (shorter where it curves).

    Parameters
    ----------
    template : the template to remesh (meters).
    edge_length : target edge length in meters (0.016 gives ~8.4k vertices on the default template).
    iterations : remeshing passes.
    adaptive : let pymeshlab shorten edges where the surface curves (fingers, face, toes).
    name : the new template's name (default ``"<name>-even<mm>"``).

    Returns
    -------
    Template
        Same joints; weights interpolated from the closest points of the original surface (rows
        renormalised); landmark ids of the nearest new vertices; ``meta["remeshed_from"]`` records
        the source, the edge length and the landmark shifts (mm).
    """
    import pymeshlab

    if not 0.001 <= edge_length <= 0.1:
        raise ValueError(f"edge_length is in meters and must be within 1-100 mm, got {edge_length}")
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(np.asarray(template.vertices, float), np.asarray(template.faces, np.int32)))
    ms.meshing_isotropic_explicit_remeshing(targetlen=pymeshlab.PureValue(float(edge_length)),
                                            iterations=int(iterations), adaptive=bool(adaptive))
    ms.meshing_remove_unreferenced_vertices()
    m = ms.current_mesh()
    v = np.asarray(m.vertex_matrix(), float)
    f = np.asarray(m.face_matrix(), np.int64)
    _, tri, bary, _ = closest_points_on_mesh(template.vertices, template.faces, v)
    w = np.einsum("kj,kjb->kb", bary.clip(0.0, 1.0), template.weights[template.faces[tri]])
    w /= w.sum(axis=1, keepdims=True)
    old = template.landmarks
    ids = np.array([int(np.argmin(np.linalg.norm(v - p, axis=1))) for p in old], dtype=np.int64)
    shift_mm = [round(1000 * float(d), 2) for d in np.linalg.norm(v[ids] - old, axis=1)]
    log.info("remeshed %s: %d -> %d vertices; landmarks moved %.1f mm at most", template.name,
             len(template.vertices), len(v), max(shift_mm))
    meta = dict(template.meta)
    meta["remeshed_from"] = {"template": template.name, "vertices": int(len(template.vertices)),
                             "edge_length_m": float(edge_length), "adaptive": bool(adaptive),
                             "landmark_shift_mm": shift_mm}
    inside = None
    if template.interior is not None:   # a new vertex is in a cavity when mostly over cavity vertices
        inside = np.einsum("kj,kj->k", bary.clip(0.0, 1.0), template.interior[template.faces[tri]]) >= 0.5
    out = replace(template, vertices=v, faces=f, landmark_ids=ids, weights=w, source_vertex_ids=None, interior=inside,
                  name=name or f"{template.name}-even{round(1000 * edge_length)}mm", meta=meta)
    return out


__all__ = ["remesh_template"]
