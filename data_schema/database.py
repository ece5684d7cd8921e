"""Landmark databases: meshes with their 14 landmarks, for training and evaluation.

On disk a database is a folder with ``manifest.json``::

    {"format": "bodycorr-landmark-db", "version": 1, "units": "m",
     "landmark_order": ["head", ...],
     "items": [{"id": "s0001", "mesh": "meshes/s0001.ply",
                "landmarks": {"head": [x, y, z], ...}, "meta": {...}}]}

Mesh paths are relative to the folder; landmarks are points in the database's units, in each
mesh's own frame. The schema is ``schemas/landmark_db.schema.json``. Meshes are read lazily, only
when an item's scan is asked for.

``meta`` is free-form. Keys bodycorr understands:

* ``subject``, ``pose``: who and in which posture (used for inter/intra-subject evaluation);
* ``gt_group`` and ``gt_count``: items of the same group correspond by vertex index for their first
  ``gt_count`` vertices (as read from the file, before any repair); see
  ``../shared/data/README.md``;
* ``template_map``: path (relative to the folder) of an NPZ with ``face`` (n,) and ``bary`` (n, 3):
  for each mesh vertex, the template face and barycentric weights it came from (synthetic data).

The adapters :func:`shared_database` present the research sets of ``../shared/data`` (FAUST, SCAPE,
TOSCA) as such databases without copying anything: landmark points are read from the vertex-id tables.
"""
from __future__ import annotations

import json
import os
import re
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from .atomic import write_json
from .errors import InputError, MissingFileError, SchemaError
from .landmark_io import read_vertex_id_table
from .landmarks import LANDMARK_NAMES, as_array, as_dict
from .schemas import validate
from .units import UNIT_SCALE, normalize_units

DB_FORMAT = "bodycorr-landmark-db"
DB_VERSION = 1
MANIFEST = "manifest.json"


@dataclass(frozen=True, eq=False)
class DatabaseItem:
    """One mesh of a database. ``landmarks`` are (14, 3) in ``units``; ``landmarks_m`` in meters."""

    id: str
    mesh: Path
    units: str
    meta: dict = field(default_factory=dict)
    points: np.ndarray | None = None
    loader: Callable[[], np.ndarray] | None = field(default=None, repr=False)

    @cached_property
    def landmarks(self) -> np.ndarray:
        if self.points is not None:
            return np.asarray(self.points, dtype=float)
        return np.asarray(self.loader(), dtype=float)

    @property
    def landmarks_m(self) -> np.ndarray:
        return self.landmarks * UNIT_SCALE[self.units]

    def load_scan(self, repair: bool = True):
        """The item's mesh as a validated :class:`~data_schema.scan.Scan` (in meters)."""
        from .scan import load_scan
        return load_scan(self.mesh, units=self.units)


class LandmarkDatabase:
    """A sequence of :class:`DatabaseItem`; index by position or id; ``subset`` filters."""

    def __init__(self, items: Iterable[DatabaseItem], units: str, root: Path | None = None, name: str = ""):
        self.items = list(items)
        self.units = units
        self.root = root
        self.name = name or (root.name if root else "database")
        self._by_id = {it.id: it for it in self.items}
        if len(self._by_id) != len(self.items):
            raise SchemaError("item ids are not unique", path=root)

    def __len__(self) -> int:
        return len(self.items)

    def __iter__(self) -> Iterator[DatabaseItem]:
        return iter(self.items)

    def __getitem__(self, key: int | str) -> DatabaseItem:
        return self._by_id[key] if isinstance(key, str) else self.items[key]

    def __repr__(self) -> str:
        return f"LandmarkDatabase({self.name!r}, {len(self)} items, units={self.units!r})"

    @property
    def ids(self) -> list[str]:
        return [it.id for it in self.items]

    def subset(self, keep: Callable[[DatabaseItem], bool] | Iterable[str], name: str | None = None) -> LandmarkDatabase:
        """The items for which ``keep(item)`` is true, or whose id is in ``keep``."""
        if callable(keep):
            items = [it for it in self.items if keep(it)]
        else:
            wanted = set(keep)
            items = [it for it in self.items if it.id in wanted]
        return LandmarkDatabase(items, self.units, self.root, name or self.name)

    def spread(self, limit: int | None) -> LandmarkDatabase:
        """``limit`` items taken evenly over the database (every k-th, so subjects and poses stay
        mixed), or the whole database when ``limit`` is None or not smaller than it."""
        if not limit or limit >= len(self):
            return self
        step = len(self) / limit
        return self.subset([self.items[int(k * step)].id for k in range(limit)])

    def __add__(self, other: LandmarkDatabase) -> LandmarkDatabase:
        """Concatenate two databases (landmarks of both are kept in their own units per item)."""
        return LandmarkDatabase(self.items + other.items, self.units, self.root, f"{self.name}+{other.name}")


def write_manifest(root: str | Path, items: list[dict], units: str = "m", extra: dict | None = None) -> Path:
    """Write ``root/manifest.json`` atomically. ``items``: dicts with id, mesh, landmarks ((14,3) or dict), meta."""
    root = Path(root)
    out = []
    for it in items:
        lm = it["landmarks"]
        lm = lm if isinstance(lm, dict) else as_dict(np.asarray(lm))
        out.append({"id": str(it["id"]), "mesh": str(it["mesh"]), "landmarks": lm, "meta": it.get("meta", {})})
    doc = {"format": DB_FORMAT, "version": DB_VERSION, "units": normalize_units(units),
           "landmark_order": list(LANDMARK_NAMES), "items": out}
    doc.update(extra or {})
    validate(doc, "landmark_db", path=root / MANIFEST)
    write_json(root / MANIFEST, doc)
    return root / MANIFEST


def open_database(path: str | Path) -> LandmarkDatabase:
    """Open a database folder (with ``manifest.json``), or a shared set named ``shared:<name>``.

    ``shared:`` names are those of :data:`SHARED_SETS`, read from ``$BODYCORR_SHARED_DATA`` or
    ``../shared/data``.
    """
    text = str(path)
    if text.startswith("shared:"):
        return shared_database(text[len("shared:"):])
    root = Path(path)
    manifest = root / MANIFEST if root.is_dir() else root
    if not manifest.is_file():
        raise MissingFileError(f"no {MANIFEST} found", path=root,
                               hint="give a folder written by 'bodycorr synth' or a shared:<set> name "
                                    f"({', '.join(SHARED_SETS)})")
    root = manifest.parent
    try:
        doc = json.loads(manifest.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise SchemaError(f"not valid JSON ({e})", path=manifest) from None
    validate(doc, "landmark_db", path=manifest)
    if doc["version"] != DB_VERSION:
        raise SchemaError(f"database version {doc['version']} is not supported (expected {DB_VERSION})", path=manifest)
    if list(doc["landmark_order"]) != list(LANDMARK_NAMES):
        raise SchemaError("landmark_order differs from bodycorr's 14 landmarks", path=manifest)
    units = normalize_units(doc["units"])
    items = []
    for it in doc["items"]:
        items.append(DatabaseItem(id=it["id"], mesh=root / it["mesh"], units=units, meta=it.get("meta", {}),
                                  points=as_array(it["landmarks"])))
    return LandmarkDatabase(items, units, root)


# ---------------------------------------------------------------------------------------------
# Adapters for ../shared/data (research-only: read in place, never copied).

SHARED_SETS = ("faust_dev/registrations", "faust_dev/remeshed_10k", "scape", "tosca", "tosca/david",
               "tosca/victoria")


#: The problem named when the shared research data is not on this machine.
SHARED_DATA_MISSING = "the shared research data was not found"
#: Vertices shared by index across the registrations of a research set (its ground truth), and
#: FAUST's poses per subject (registration k is subject k // 10 in pose k % 10).
FAUST_VERTICES = 6890
SCAPE_VERTICES = 12500
FAUST_POSES = 10


def shared_data_root() -> Path:
    """``$BODYCORR_SHARED_DATA`` when set (only there), else ``../shared/data`` from the working
    directory or this checkout."""
    env = os.environ.get("BODYCORR_SHARED_DATA")
    if env:
        candidates = [Path(env)]  # an explicit setting is not silently replaced by another folder
    else:
        candidates = [Path.cwd() / ".." / "shared" / "data", Path(__file__).resolve().parents[2] / "shared" / "data"]
    for c in candidates:
        if (c / "README.md").is_file():
            return c.resolve()
    raise MissingFileError(SHARED_DATA_MISSING, path=candidates[0],
                           hint="set BODYCORR_SHARED_DATA to the folder holding faust_dev/, scape/ and tosca/")


def _ply_vertices_loader(mesh: Path, ids: np.ndarray) -> Callable[[], np.ndarray]:
    def load() -> np.ndarray:
        import trimesh
        m = trimesh.load(str(mesh), process=False, maintain_order=True)
        return np.asarray(m.vertices, dtype=float)[ids]
    return load


def shared_database(name: str, root: str | Path | None = None) -> LandmarkDatabase:
    """One set of the shared research data as a :class:`LandmarkDatabase` (read in place).

    Names: ``faust_dev/registrations``, ``faust_dev/remeshed_10k`` (items ``tr_reg_SSP``, meta subject
    S and pose P, ground truth by vertex index over 6890 vertices), ``scape`` (one subject, 70 poses),
    ``tosca`` (david and victoria, centimeters), ``tosca/david``, ``tosca/victoria``.
    """
    base = Path(root) if root else shared_data_root()
    name = name.strip("/")
    items: list[DatabaseItem] = []
    if name.startswith("faust_dev/"):
        sub = name.split("/", 1)[1]
        if sub not in ("registrations", "remeshed_10k"):
            raise InputError(f"unknown shared set {name!r}", hint=f"use one of {', '.join(SHARED_SETS)}")
        ids, units = read_vertex_id_table(base / "faust_dev" / "landmarks.json")
        for mesh in sorted((base / "faust_dev" / sub).glob("tr_reg_*.ply")):
            subject, pose = divmod(int(mesh.stem.split("_")[-1]), FAUST_POSES)
            items.append(DatabaseItem(id=mesh.stem, mesh=mesh, units=units,
                                      meta={"subject": f"faust{subject}", "pose": f"faust_pose{pose}",
                                            "gt_group": "faust", "gt_count": FAUST_VERTICES, "dataset": "faust"},
                                      loader=_ply_vertices_loader(mesh, ids)))
        return LandmarkDatabase(items, units, base / name, name)
    if name == "scape":
        ids, units = read_vertex_id_table(base / "scape" / "landmarks.json")
        for mesh in sorted((base / "scape").glob("mesh*.ply")):
            items.append(DatabaseItem(id=f"scape_{mesh.stem}", mesh=mesh, units=units,
                                      meta={"subject": "scape", "pose": mesh.stem, "gt_group": "scape",
                                            "gt_count": SCAPE_VERTICES, "dataset": "scape"},
                                      loader=_ply_vertices_loader(mesh, ids)))
        return LandmarkDatabase(items, units, base / name, name)
    if name in ("tosca", "tosca/david", "tosca/victoria"):
        people = ["david", "victoria"] if name == "tosca" else [name.split("/")[1]]
        units = "cm"
        for person in people:
            ids, units = read_vertex_id_table(base / "tosca" / f"{person}_landmarks.json")
            meshes = sorted((base / "tosca").glob(f"{person}*.ply"),
                            key=lambda p: int(re.sub(r"\D", "", p.stem) or 0))
            for mesh in meshes:
                items.append(DatabaseItem(id=f"tosca_{mesh.stem}", mesh=mesh, units=units,
                                          meta={"subject": person, "pose": mesh.stem, "gt_group": f"tosca_{person}",
                                                "dataset": "tosca"},
                                          loader=_ply_vertices_loader(mesh, ids)))
        return LandmarkDatabase(items, units, base / "tosca", name.replace("/", "_"))
    raise InputError(f"unknown shared set {name!r}", hint=f"use one of {', '.join(SHARED_SETS)}")
