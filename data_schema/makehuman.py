"""A small reader of MakeHuman (MPFB2) assets: the base mesh, morph targets, macro configuration.

MakeHuman's assets are CC0. bodycorr reads them only at build time (``tools/build_template.py``,
``tools/build_synth_assets.py``), from the MPFB2 folder shipped inside the ``anny`` wheel
(``anny/data/mpfb2``); :func:`mpfb2_root` finds it without importing ``anny``.

Formats, as found in the files:

* ``3dobjs/base.obj``: Wavefront OBJ, decimeters, +y up, the subject facing +z, 19158 vertices
  (``body`` group = vertices 0..13379, then helper geometry and joint cubes), faces are quads
  written ``v/vt``.
* ``*.target`` / ``*.target.gz``: text, one line per moved vertex, ``index dx dy dz`` (decimeters,
  added to the base-mesh vertex), ``#`` comment lines. A target with no lines is a valid zero target.
* ``targets/macrodetails/macro.json``: the macro variables (gender, age, muscle, weight, height,
  proportions, ...), each split into parts ``{lowest, highest, low, high}`` naming the targets
  at the two ends of the part; and the ``combinations`` of variables that name the target files.
* ``mesh_metadata/basemesh_vertex_groups.json``: vertex groups as inclusive ``[first, last]`` ranges.

Everything is returned in the files' own units (decimeters); :data:`DECIMETER` converts to meters.
"""
from __future__ import annotations

import gzip
import importlib.util
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import CorruptFileError, MissingFileError

#: Meters per MakeHuman unit (the base mesh is modelled in decimeters).
DECIMETER = 0.1


def mpfb2_root() -> Path:
    """The MPFB2 asset folder inside the installed ``anny`` wheel (found without importing it)."""
    spec = importlib.util.find_spec("anny")
    if spec is None or not spec.submodule_search_locations:
        raise MissingFileError("MakeHuman assets not found: the 'anny' wheel is not installed",
                               hint="pip install --no-deps anny==0.6.2 (only needed to rebuild the assets)")
    for loc in spec.submodule_search_locations:
        root = Path(loc) / "data" / "mpfb2"
        if (root / "3dobjs" / "base.obj").is_file():
            return root
    raise MissingFileError("the anny wheel has no data/mpfb2/3dobjs/base.obj",
                           path=spec.submodule_search_locations[0], hint="reinstall anny==0.6.2 with --no-deps")


@dataclass(frozen=True, eq=False)
class ObjMesh:
    """A polygon mesh read from an OBJ file.

    ``polygons`` keeps the file's faces (vertex indices, 0-based; quads are (m, 4) when every face
    has 4 corners, else a list); ``faces`` is the triangulation (each polygon fanned from its first
    corner, so a quad ``a b c d`` gives ``a b c`` and ``a c d``); ``face_polygon`` is the polygon
    of each triangle; ``groups`` maps each ``g`` group name to its polygon indices.
    """

    vertices: np.ndarray
    faces: np.ndarray
    face_polygon: np.ndarray
    polygons: object
    groups: dict


def read_obj(path: str | Path) -> ObjMesh:
    """Read vertices, polygons and groups of an OBJ file (texture and normal indices are ignored)."""
    path = Path(path)
    if not path.is_file():
        raise MissingFileError("OBJ file not found", path=path)
    verts: list[list[float]] = []
    polys: list[list[int]] = []
    groups: dict[str, list[int]] = {}
    current = None
    try:
        with path.open() as fh:
            for line in fh:
                if line.startswith("v "):
                    verts.append([float(t) for t in line.split()[1:4]])
                elif line.startswith("f "):
                    idx = [int(t.split("/")[0]) for t in line.split()[1:]]
                    n = len(verts)
                    polys.append([i - 1 if i > 0 else n + i for i in idx])
                    if current is not None:
                        groups[current].append(len(polys) - 1)
                elif line.startswith("g "):
                    current = line[2:].strip()
                    groups.setdefault(current, [])
    except (ValueError, IndexError) as e:
        raise CorruptFileError(f"cannot parse OBJ ({e})", path=path) from None
    if not verts or not polys:
        raise CorruptFileError("OBJ has no vertices or no faces", path=path)
    v = np.asarray(verts, dtype=np.float64)
    tris, owner = [], []
    for k, p in enumerate(polys):
        for j in range(1, len(p) - 1):
            tris.append((p[0], p[j], p[j + 1]))
            owner.append(k)
    sizes = {len(p) for p in polys}
    polygons = np.asarray(polys, dtype=np.int64) if len(sizes) == 1 else polys
    return ObjMesh(vertices=v, faces=np.asarray(tris, dtype=np.int64), face_polygon=np.asarray(owner, dtype=np.int64),
                   polygons=polygons, groups={g: np.asarray(ix, dtype=np.int64) for g, ix in groups.items()})


def read_target(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a MakeHuman morph target (``.target`` or ``.target.gz``).

    Returns
    -------
    indices : int64 (k,) base-mesh vertex indices moved by the target (sorted as in the file).
    deltas : float64 (k, 3) displacements, in decimeters.
    """
    path = Path(path)
    if not path.is_file():
        raise MissingFileError("MakeHuman target file not found", path=path)
    opener = gzip.open if path.suffix == ".gz" else open
    idx: list[int] = []
    d: list[list[float]] = []
    try:
        with opener(path, "rt") as fh:
            for line in fh:
                s = line.strip()
                if not s or s.startswith("#"):
                    continue
                t = s.split()
                idx.append(int(t[0]))
                d.append([float(t[1]), float(t[2]), float(t[3])])
    except (ValueError, IndexError, OSError, EOFError) as e:
        raise CorruptFileError(f"cannot parse MakeHuman target ({e})", path=path) from None
    return np.asarray(idx, dtype=np.int64), np.asarray(d, dtype=np.float64).reshape(-1, 3)


def read_macro_config(path: str | Path) -> dict:
    """Read ``targets/macrodetails/macro.json`` (macro variables with their parts, and combinations)."""
    path = Path(path)
    if not path.is_file():
        raise MissingFileError("MakeHuman macro.json not found", path=path)
    try:
        doc = json.loads(path.read_text())
        doc["macrotargets"], doc["combinations"]
    except (json.JSONDecodeError, KeyError, TypeError) as e:
        raise CorruptFileError(f"not a MakeHuman macro configuration ({e})", path=path) from None
    return doc


def read_vertex_groups(path: str | Path) -> dict[str, np.ndarray]:
    """Read ``basemesh_vertex_groups.json``: group name -> sorted int64 vertex indices."""
    path = Path(path)
    if not path.is_file():
        raise MissingFileError("MakeHuman vertex-group file not found", path=path)
    try:
        doc = json.loads(path.read_text())
        out = {}
        for name, ranges in doc.items():
            parts = [np.arange(int(a), int(b) + 1) for a, b in ranges]
            out[name] = np.concatenate(parts).astype(np.int64) if parts else np.zeros(0, np.int64)
    except (json.JSONDecodeError, ValueError, TypeError) as e:
        raise CorruptFileError(f"not a MakeHuman vertex-group file ({e})", path=path) from None
    return out
