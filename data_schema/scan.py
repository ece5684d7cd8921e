"""Scans: loading, validation and repair of triangle meshes of human bodies.

:func:`load_scan` reads the files of :data:`SCAN_SUFFIXES` (PLY, OBJ, OFF, STL, glTF/GLB meshes; PLY,
OBJ, XYZ and PCD point clouds, whose surface is reconstructed by :mod:`data_schema.reconstruct`) and returns
a :class:`Scan` in **meters**, in the file's own frame, with what was repaired listed in
``Scan.report``. Anything it cannot repair raises an :class:`~data_schema.errors.InputError` subclass
with a one-line message.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from .errors import (CorruptFileError, EmptyMeshError, InputError, MissingFileError, NonFiniteError,
                     PointCloudError, UnitsError, UnsupportedFormatError)
from .mesh import face_normals, handles, mesh_components, open_edges, signed_volume, triangle_areas
from .single_view import ONE_SIDED_SHARE, complete_single_view, one_sidedness
from .units import HUMAN_EXTENT_M, UNIT_SCALE, detect_units, normalize_units

log = logging.getLogger(__name__)

#: The scan files bodycorr reads (the one list: the commands, the batch and the viewer use it).
SCAN_SUFFIXES = (".ply", ".obj", ".off", ".stl", ".glb", ".gltf", ".xyz", ".pcd")
#: How the accepted inputs are named to users (error hints, --help).
SCAN_FORMATS_TEXT = "a PLY, OBJ, OFF, STL, GLB or glTF triangle mesh, or a PLY, OBJ, XYZ or PCD point cloud"
#: The scan argument's help of the commands that read one.
SCAN_HELP = (f"{SCAN_FORMATS_TEXT} of one person (a point cloud's surface is reconstructed; parts it joins "
             "that keep the landmarks from being read, such as palms pressed together, are cut off)")


@dataclass(frozen=True, eq=False)
class Scan:
    """A validated triangle mesh of one body.

    Attributes
    ----------
    vertices : float64 (n, 3), meters, in the file's frame.
    faces : int64 (m, 3), outward-facing triangles.
    normals : float64 (n, 3), unit outward vertex normals.
    units : the file's units ('m', 'cm', 'mm', 'in'); outputs are written back in them.
    source_ids : int64 (n,), index of each vertex in the file as read (before debris and
        unreferenced vertices were removed), so results can be mapped back to the user's vertices;
        for a surface reconstructed from a point cloud, the index of the file's point nearest each
        vertex (``meta["reconstructed"]`` is then True).
    path : the file it came from ('' for arrays).
    report : what was repaired or noticed, one sentence each.
    meta : ``"reconstructed"`` / ``"input_points"`` for a point cloud's surface, with ``"cell"`` (meters,
        the reconstruction's resolution) and ``"joined"`` (:attr:`data_schema.reconstruct.Reconstruction.joined`
        in meters), and ``"cut_rims"`` (vertex ids on the rims where :func:`cut_away` cut parts off);
        ``"single_view"`` for a
        body seen from one side (:mod:`data_schema.single_view`): ``{"vertices", "faces", "invented"}``,
        the body completed behind it, whose first ``n`` vertices are these, and ``"camera"``, the unit
        direction (3,) towards the camera.
    """

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    units: str = "m"
    source_ids: np.ndarray | None = None
    path: str = ""
    report: tuple[str, ...] = ()
    meta: dict = field(default_factory=dict)

    @property
    def scale(self) -> float:
        """Meters per file unit."""
        return UNIT_SCALE[self.units]

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    def to_file_units(self, points: np.ndarray) -> np.ndarray:
        """Points in meters expressed in the scan's own units."""
        return np.asarray(points, dtype=float) / self.scale

    @property
    def area(self) -> float:
        return float(triangle_areas(self.vertices, self.faces).sum())

    @cached_property
    def kdtree(self) -> cKDTree:
        """A kd-tree of the vertices, built on first use and shared by every stage's nearest-vertex
        queries (the options' posture fits and distances all search the same scan)."""
        return cKDTree(self.vertices)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (zero-area neighbourhoods get +y)."""
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    fn = face_normals(v, f, normalize=False)  # length twice the area: the weights
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    length = np.linalg.norm(n, axis=1)
    bad = length <= 1e-20
    n[bad] = (0.0, 1.0, 0.0)
    length[bad] = 1.0
    return n / length[:, None]


@dataclass(frozen=True)
class PointCloud:
    """Points read from a file without faces: (k, 3) positions and, when the file has them, normals."""

    points: np.ndarray
    normals: np.ndarray | None = None


def _file_normals(path: Path, count: int) -> np.ndarray | None:
    """The per-point normals a PLY or XYZ point cloud stores (trimesh drops them), or None.

    pymeshlab reads them; an OBJ's ``vn`` lines belong to face corners, so points without faces have none.
    """
    if path.suffix.lower() not in (".ply", ".xyz"):
        return None
    import pymeshlab

    try:
        ms = pymeshlab.MeshSet()
        ms.load_new_mesh(str(path))
        m = ms.current_mesh()
        if m.vertex_number() != count:
            return None
        n = np.asarray(m.vertex_normal_matrix(), dtype=np.float64)
    except pymeshlab.PyMeshLabException:
        return None
    return n if np.all(np.linalg.norm(n, axis=1) > 1e-12) else None


def _weld_close_vertices(mesh, distance: float):
    """``mesh`` with vertices closer than ``distance`` merged (first of each group kept).

    trimesh's merge rounds coordinates, which splits pairs straddling a rounding step, and pymeshlab's
    merge works in float32; pairs from a k-d tree joined into groups have neither problem."""
    import scipy.sparse as sp
    import trimesh
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    v = np.asarray(mesh.vertices, dtype=np.float64)
    pairs = cKDTree(v).query_pairs(distance, output_type="ndarray")
    if len(pairs) == 0:
        return mesh
    graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(v), len(v)))
    _, label = connected_components(graph, directed=False)
    _, first, inverse = np.unique(label, return_index=True, return_inverse=True)
    order = np.argsort(first)  # groups in the order of their first vertex: the file's order is kept
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return trimesh.Trimesh(v[np.sort(first)], rank[inverse][np.asarray(mesh.faces)], process=False)


def _read_pcd(path: Path) -> PointCloud:
    """A PCL point cloud file (ascii, binary or binary_compressed), with its normals when it has
    ``normal_x/y/z`` fields; read by pypcd4 (trimesh does not read PCD)."""
    from pypcd4 import PointCloud as PCD

    try:
        pc = PCD.from_path(str(path))
        fields = set(pc.fields)
        if not {"x", "y", "z"} <= fields:
            raise ValueError(f"no x, y, z fields (it has {', '.join(pc.fields) or 'none'})")
        points = np.asarray(pc.numpy(("x", "y", "z")), dtype=np.float64)
        normals = None
        if {"normal_x", "normal_y", "normal_z"} <= fields:
            normals = np.asarray(pc.numpy(("normal_x", "normal_y", "normal_z")), dtype=np.float64)
    except (MemoryError, KeyboardInterrupt):
        raise
    except Exception as e:  # pypcd4 raises many types for a damaged header or body
        raise CorruptFileError(f"cannot be read as PCD ({type(e).__name__}: {e})", path=path,
                               hint="check that the file is complete and a valid PCD point cloud") from None
    keep = np.all(np.isfinite(points), axis=1)  # an organised cloud marks missing points with NaN
    points = points[keep]
    if normals is not None:
        normals = normals[keep]
        if not np.all(np.isfinite(normals)) or not np.all(np.linalg.norm(normals, axis=1) > 1e-12):
            normals = None
    return PointCloud(points, normals)


def _read_mesh(path: Path):
    import trimesh

    if path.suffix.lower() == ".pcd":
        return _read_pcd(path)
    source, kind = str(path), None
    if path.suffix.lower() in (".obj", ".off"):
        # Text formats: trimesh needs the optional charset_normalizer for text that is not UTF-8 and
        # fails with ModuleNotFoundError without it; binary garbage is reported as such here.
        import io

        data = path.read_bytes()
        try:
            data.decode("utf-8")
        except UnicodeDecodeError:
            text = data.decode("latin-1")
            probe = text[:TEXT_PROBE_CHARS]
            if sum(c < " " and c not in "\t\r\n\f" for c in probe) > MAX_CONTROL_SHARE * len(probe):
                raise CorruptFileError(f"holds binary data, not {path.suffix[1:].upper()} text", path=path,
                                       hint="check that the file is complete and a valid mesh") from None
            source, kind = io.BytesIO(text.encode("utf-8")), path.suffix[1:].lower()
    try:
        loaded = trimesh.load(source, file_type=kind, process=False, maintain_order=True)
    except (MemoryError, KeyboardInterrupt):
        raise
    except Exception as e:  # trimesh raises many types for corrupt files; report them all the same way
        raise CorruptFileError(f"cannot be read as {path.suffix[1:].upper()} ({type(e).__name__}: {e})".strip(),
                               path=path, hint="check that the file is complete and a valid mesh") from None
    if isinstance(loaded, trimesh.Scene):
        # A glTF/GLB (or multi-object) scene: its meshes placed by their node transforms, in one mesh.
        geoms = loaded.dump()
        meshes = [g for g in geoms if isinstance(g, trimesh.Trimesh) and len(g.faces)]
        if not meshes:
            clouds = [g for g in geoms if isinstance(g, trimesh.PointCloud)]
            if clouds:
                return PointCloud(np.concatenate([np.asarray(c.vertices, float) for c in clouds]))
            raise EmptyMeshError("holds no mesh", path=path)
        loaded = trimesh.util.concatenate(meshes) if len(meshes) > 1 else meshes[0]
        if len(meshes) > 1:
            # Parts exported as separate meshes share their seams' positions (to float32 round-off after
            # their node transforms), not their vertices: weld them.
            loaded = _weld_close_vertices(loaded, SEAM_WELD * float(np.ptp(loaded.vertices, axis=0).max()))
            loaded.metadata["bodycorr_note"] = f"{len(meshes)} meshes of the scene were joined"
    if isinstance(loaded, trimesh.PointCloud) or (isinstance(loaded, trimesh.Trimesh) and len(loaded.faces) == 0
                                                  and len(loaded.vertices)):
        points = np.asarray(loaded.vertices, dtype=np.float64)
        return PointCloud(points, _file_normals(path, len(points)))
    if not isinstance(loaded, trimesh.Trimesh):
        raise UnsupportedFormatError(f"holds a {type(loaded).__name__}, not a triangle mesh", path=path)
    return loaded


#: Seam vertices of a scene's meshes closer than this share of the extent (~2 micrometres on a body)
#: are one vertex.
SEAM_WELD = 1e-6
#: More vertices outside every face than this share flags the scan (real scans: none).
MAX_LOOSE_VERTEX_SHARE = 0.05
#: Total length of open (one-face) edges over the largest extent above which the scan is flagged.
MAX_OPEN_BOUNDARY = 4.0
#: A face whose sides' cross product is shorter than (this share of the extent) squared has no area
#: but round-off, and is removed.
DEGENERATE_FACE_SHARE = 1e-12
#: Below this total (doubled) face area over the extent squared the mesh has no surface but
#: round-off (a body's area is about 0.6 times its extent squared).
MIN_SURFACE_SHARE = 2e-5
#: A second component above this share of the body's area is reported (it may be a second body).
SECOND_BODY_SHARE = 0.25
#: A point cloud's reconstruction with at least this many handles (``data_schema.mesh.handles``: 0 for
#: a body) has joined body parts that touch, and its result is flagged: on FAUST's 100 point clouds (with
#: the contacts cut apart, :func:`data_schema.reconstruct.separate_contacts`) the wrong results had 1-13,
#: 12 of the 15 at least 6, the right ones 0-10, 11 of the 85 at least 6; with the torn-fit flag 14 of the
#: 15 wrong results are flagged, 19 of the 85 right ones (benchmarks/RESULTS.md, "touching parts").
MAX_RECONSTRUCTED_HANDLES = 6
#: A single view whose removed components hold more than this share of its area has lost a body part
#: (a camera in front of FAUST bodies: the head cut off by the chin's shadow, 8% of the area; the
#: specks of a whole scan: under 0.3%).
DETACHED_PART_SHARE = 0.02
#: Lines of a PLY header read for its element counts (a real header has a dozen or two).
MAX_PLY_HEADER_LINES = 200
#: Characters of a non-UTF-8 OBJ or OFF looked at, and the share of control characters among them
#: above which the file is binary data rather than text in another encoding.
TEXT_PROBE_CHARS = 65536
MAX_CONTROL_SHARE = 0.01


def _declared_counts(path: Path) -> tuple[int | None, int | None]:
    """(vertices, faces) a PLY or OFF header declares, and the faces (polygons) an OBJ lists; None
    where the format declares nothing or the header cannot be read. Used to tell whether trimesh split
    polygons (more faces) and whether the file was cut short (fewer elements than declared)."""
    suffix = path.suffix.lower()
    counts: dict[bytes, int] = {}
    try:
        if suffix == ".ply":
            with open(path, "rb") as fh:
                for _ in range(MAX_PLY_HEADER_LINES):
                    line = fh.readline()
                    if not line or line.startswith(b"end_header"):
                        break
                    parts = line.split()
                    if len(parts) == 3 and parts[0] == b"element" and parts[1] in (b"vertex", b"face"):
                        counts[parts[1]] = int(parts[2])
            return counts.get(b"vertex"), counts.get(b"face")
        if suffix == ".off":
            with open(path, "rb") as fh:
                tokens: list[bytes] = []
                for line in fh:
                    tokens += line.split(b"#")[0].split()
                    numbers = tokens[1:] if tokens and tokens[0].upper().endswith(b"OFF") else tokens
                    if len(numbers) >= 2:  # "OFF" (optional), then vertex and face counts
                        return int(numbers[0]), int(numbers[1])
            return None, None
        if suffix == ".obj":
            with open(path, "rb") as fh:
                return None, sum(1 for line in fh if line.startswith(b"f "))
    except (OSError, ValueError):
        pass
    return None, None


def load_scan(path: str | Path, units: str = "auto") -> Scan:
    """Load, validate and repair a scan of a human body.

    Parameters
    ----------
    path : a file of :data:`SCAN_SUFFIXES` (:data:`SCAN_FORMATS_TEXT`).
    units : 'auto' (detected from the body's extent), or 'm', 'cm', 'mm', 'in'.

    Returns
    -------
    Scan, in meters, with ``report`` listing every repair (triangulation, removed duplicate or
    degenerate faces, unreferenced vertices, debris components, flipped orientation).

    Raises
    ------
    InputError subclasses, naming the file and what to do.
    """
    path = Path(path)
    try:
        if not path.exists():
            raise MissingFileError("file not found", path=path)
        if not path.is_file():
            raise MissingFileError("is not a file", path=path)
    except OSError as e:  # a folder without permission, a name over 255 bytes, a loop of links
        raise MissingFileError(f"cannot be read ({e.strerror or e})", path=path) from None
    if path.suffix.lower() not in SCAN_SUFFIXES:
        raise UnsupportedFormatError(f"unsupported format '{path.suffix}'", path=path,
                                     hint=f"give {SCAN_FORMATS_TEXT}")
    try:
        with open(path, "rb") as fh:
            head = fh.read(1)
    except OSError as e:
        raise MissingFileError(f"cannot be read ({e.strerror})", path=path) from None
    if not head:
        raise EmptyMeshError("is empty (0 bytes)", path=path)
    mesh = _read_mesh(path)
    n_read = len(mesh.points if isinstance(mesh, PointCloud) else mesh.vertices)  # before a soup is welded
    declared_v, declared = _declared_counts(path)
    if isinstance(mesh, PointCloud):
        if path.suffix.lower() == ".ply" and declared_v is not None and n_read < declared_v:
            raise CorruptFileError(f"is truncated: it declares {declared_v} vertices and holds {n_read}",
                                   path=path, hint="the file is incomplete; copy or export it again")
        if path.suffix.lower() in (".obj", ".xyz"):
            # Text without faces: an OBJ mesh cut short in its vertex list reads as a point cloud; the
            # sign of the cut is a last line without its newline (writers end every line).
            with open(path, "rb") as fh:
                fh.seek(-1, 2)
                if fh.read(1) not in (b"\n", b"\r"):
                    raise CorruptFileError("has no faces and ends mid-line: the file looks cut short", path=path,
                                           hint="copy or export it again (a point cloud's last line ends with a "
                                                "newline)")
        return scan_from_arrays(mesh.points, None, units=units, path=str(path), normals=mesh.normals)
    report = []
    note = mesh.metadata.get("bodycorr_note")
    if note:
        report.append(note)
    if len(mesh.faces) and len(mesh.vertices) >= 3 * len(mesh.faces):
        # A triangle soup (STL always is): weld coincident corners so the surface is connected.
        mesh.merge_vertices(merge_tex=True, merge_norm=True)
        report.append("coincident vertices of a triangle soup were welded (vertex ids are not the file's)")
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    # PLY and OFF declare their counts: fewer elements than declared is a file cut short (trimesh
    # reads what is there without complaint). Polygons split into triangles only add faces.
    if path.suffix.lower() in (".ply", ".off"):
        if declared_v is not None and n_read < declared_v:
            raise CorruptFileError(f"is truncated: it declares {declared_v} vertices and holds {n_read}",
                                   path=path, hint="the file is incomplete; copy or export it again")
        if declared is not None and len(faces) < declared:
            raise CorruptFileError(f"is truncated: it declares {declared} faces and holds {len(faces)}",
                                   path=path, hint="the file is incomplete; copy or export it again")
    if declared is not None and declared < len(faces):
        report.append(f"{len(faces) - declared} extra triangles came from splitting non-triangle faces")
    return scan_from_arrays(vertices, faces, units=units, path=str(path), report=report)


def scan_from_arrays(vertices, faces, units: str = "auto", path: str = "", report=None,
                     normals=None) -> Scan:
    """Validate and repair arrays as :func:`load_scan` does (vertices in ``units``).

    ``faces`` None or empty: ``vertices`` are a point cloud (``normals`` (k, 3) optional) whose surface
    :func:`data_schema.reconstruct.reconstruct_surface` reconstructs first.
    """
    name = path or "<arrays>"
    report = list(report or [])
    try:
        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces if faces is not None else np.zeros((0, 3), np.int64))
    except (ValueError, TypeError) as e:  # ragged lists, non-numbers
        raise CorruptFileError(f"vertices or faces are not a numeric array ({e})", path=name) from None
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise EmptyMeshError("has no vertices", path=name)
    nearest_point, n_points, joined, cell = None, 0, (), 0.0
    if f.size == 0:
        from .reconstruct import reconstruct_surface

        try:
            rec = reconstruct_surface(v, normals)
        except ValueError as e:
            raise PointCloudError(f"is a point cloud of {len(v)} points whose surface cannot be reconstructed: {e}",
                                  path=name, hint="give a triangle mesh or a denser point cloud of the body") from None
        n_points = len(v)
        v, f, nearest_point = rec.vertices, rec.faces, rec.nearest_point
        joined, cell = rec.joined, rec.cell
        report += list(rec.notes)
    if f.ndim != 2 or f.shape[1] < 3:
        raise CorruptFileError(f"faces have shape {f.shape}, expected (m, 3)", path=name)
    if f.shape[1] > 3:  # fan-triangulate polygons given as arrays
        f = np.concatenate([f[:, [0, k, k + 1]] for k in range(1, f.shape[1] - 1)])
        report.append("non-triangle faces were triangulated")
    if not np.issubdtype(f.dtype, np.integer):
        if (not np.issubdtype(f.dtype, np.number) or not np.all(np.isfinite(f)) or np.any(f != np.round(f))
                or np.abs(f).max() >= 2**62):
            raise CorruptFileError("faces are not integer vertex indices", path=name)
    f = f.astype(np.int64)
    if f.min() < 0 or f.max() >= len(v):
        raise CorruptFileError("faces refer to vertices that do not exist", path=name)
    finite = np.all(np.isfinite(v), axis=1)
    if not finite.all():
        used = np.zeros(len(v), bool)
        used[f.ravel()] = True
        if np.any(~finite & used):
            raise NonFiniteError(f"{int((~finite).sum())} vertices have NaN or infinite coordinates", path=name,
                                 hint="repair or re-export the scan")
    # Degenerate faces (repeated index or zero area) and duplicates.
    rep = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
    vf = np.where(finite[:, None], v, 0.0)
    area2 = 2.0 * triangle_areas(vf, f)  # the sides' cross product's length
    scale_ref = float(np.max(np.ptp(vf[np.unique(f)], axis=0))) if len(f) else 0.0
    # squares as products: a Python float's ** raises OverflowError where * gives inf (huge coordinates)
    degenerate = rep | (area2 <= (DEGENERATE_FACE_SHARE * scale_ref) * (DEGENERATE_FACE_SHARE * scale_ref))
    if degenerate.any():
        report.append(f"{int(degenerate.sum())} degenerate (zero-area) faces were removed")
        f = f[~degenerate]
    if len(f):
        key = np.sort(f, axis=1)
        _, first = np.unique(key, axis=0, return_index=True)
        if len(first) < len(f):
            report.append(f"{len(f) - len(first)} duplicate faces were removed")
            f = f[np.sort(first)]
    # No surface left but round-off (e.g. every vertex on one line, stored as float32).
    if len(f) == 0 or area2[~degenerate].sum() <= MIN_SURFACE_SHARE * scale_ref * scale_ref:
        raise EmptyMeshError("has no faces of non-zero area", path=name,
                             hint="the mesh is degenerate; re-export the scan")
    # Vertices no face uses: an OBJ lists its vertices first, so one cut short during its faces
    # leaves many (formats with declared counts are checked in load_scan).
    in_faces = np.zeros(len(v), bool)
    in_faces[f.ravel()] = True
    loose = 1.0 - in_faces.mean()
    if loose > MAX_LOOSE_VERTEX_SHARE and nearest_point is None:  # trimmed reconstructions leave some
        report.append(f"warning: {100 * loose:.0f}% of the vertices are in no face: the file may be truncated")
    # Connected components (through shared vertices): keep the largest by area, report debris.
    n = len(v)
    ncomp, label = mesh_components(f, n)
    face_label = label[f[:, 0]]
    area = triangle_areas(v, f)
    used_labels = np.unique(face_label)
    share = 0.0
    if len(used_labels) > 1:
        comp_area = np.bincount(face_label, weights=area, minlength=ncomp)
        keep = int(np.argmax(comp_area))
        debris = comp_area[used_labels]
        share = 1.0 - comp_area[keep] / comp_area.sum()
        second = np.sort(debris)[-2] / comp_area[keep]
        report.append(f"{len(used_labels) - 1} debris components ({100 * share:.2g}% of the area) were removed")
        if second > SECOND_BODY_SHARE:
            report.append(f"warning: a second large component ({100 * second:.0f}% of the body's area) was removed; "
                          "the file may hold more than one body")
        f = f[face_label == keep]
    # Unreferenced vertices.
    used = np.zeros(n, bool)
    used[f.ravel()] = True
    source_ids = np.flatnonzero(used)
    n_unref = n - len(source_ids)
    if n_unref:
        remap = -np.ones(n, np.int64)
        remap[source_ids] = np.arange(len(source_ids))
        f = remap[f]
        v = v[source_ids]
        if nearest_point is None:
            report.append(f"{n_unref} unreferenced or debris vertices were dropped")
    if nearest_point is not None:
        source_ids = nearest_point[source_ids]
        report += _handles_warning(f)
    # Units.
    if units == "auto" or units is None:
        u = detect_units(v, path=name)
        report.append(f"units detected as {u} (height {np.max(np.ptp(v, axis=0)) * UNIT_SCALE[u]:.2f} m)")
    else:
        u = normalize_units(units)
        size = float(np.max(np.ptp(v, axis=0))) * UNIT_SCALE[u]
        if not HUMAN_EXTENT_M[0] <= size <= HUMAN_EXTENT_M[1]:
            # Given units are trusted for the scale, not for an impossible body (1.77 km, 1.77 mm).
            raise UnitsError(f"in {u} this body's largest extent is {size:g} m, not the "
                             f"{HUMAN_EXTENT_M[0]:g}-{HUMAN_EXTENT_M[1]:g} m of a person", path=name,
                             hint="check --units (or use --units auto)")
    v = v * UNIT_SCALE[u]
    # Orientation: make the winding consistent and outward.
    f, flipped = _orient_outward(v, f)
    if flipped:
        report.append(flipped)
    # Open boundaries: scans have holes (armpits, soles: up to 1.8 times the body's extent in all on
    # the synthetic bodies, 0.3 on FAUST/SCAPE/TOSCA); far more is a file that lost faces, or a body
    # seen from one side only.
    border = open_edges(f)
    extent = float(np.ptp(v, axis=0).max())
    open_ratio = float(np.linalg.norm(v[border[:, 0]] - v[border[:, 1]], axis=1).sum()) / extent if extent else 0.0
    single_view = None
    if open_ratio > MAX_OPEN_BOUNDARY and one_sidedness(v, f)[0] >= ONE_SIDED_SHARE:
        cv, cf, _, invented = complete_single_view(v, f, vertex_normals(v, f), np.unique(border))
        cf, _ = _orient_outward(cv, cf)
        f = cf[: len(f)]    # the visible side's faces, wound as the closed body's: outward
        # the seen side's faces, wound outward, face the camera on the whole
        single_view = {"vertices": cv, "faces": cf, "invented": invented, "camera": one_sidedness(v, f)[1]}
        report.append("the scan shows one side of the body only (a single view): its landmarks are predicted on the "
                      "body completed by mirroring the visible side through its silhouette "
                      f"({int(invented.sum())} vertices made up), and the fit follows the visible side only")
        if share > DETACHED_PART_SHARE:
            report.append(f"warning: {100 * share:.0f}% of the seen surface is not joined to the body (a part "
                          "seen apart from it, such as the head above a chin that hides the neck) and was left out")
    elif open_ratio > MAX_OPEN_BOUNDARY:
        report.append(f"warning: the surface has open edges {open_ratio:.0f} times its extent long: "
                      "the file may be truncated or the scan badly incomplete")
    normals = vertex_normals(v, f)
    for line in report:
        log.info("%s: %s", name, line)
    return Scan(vertices=np.ascontiguousarray(v), faces=np.ascontiguousarray(f), normals=normals, units=u,
                source_ids=source_ids, path=path, report=tuple(report),
                meta={**({"reconstructed": True, "input_points": n_points, "cell": cell * UNIT_SCALE[u],
                          "joined": tuple(np.asarray(g) * UNIT_SCALE[u] for g in joined)}
                         if nearest_point is not None else {}),
                      **({"single_view": single_view} if single_view is not None else {})})


HANDLES_WARNING = "warning: the surface reconstructed from the points has"


def _handles_warning(faces: np.ndarray) -> list[str]:
    """The loader's warning about a reconstructed surface's handles (none under
    ``MAX_RECONSTRUCTED_HANDLES``)."""
    loops = handles(faces)
    if loops < MAX_RECONSTRUCTED_HANDLES:
        return []
    return [f"{HANDLES_WARNING} {loops} handles: where body parts touch (hands together, a foot against a knee) "
            "their points were joined into one surface, and the landmarks and the fit may be wrong there"]


def cut_away(scan: Scan, around: np.ndarray, radius: float, note: str) -> Scan:
    """The scan without its surface within ``radius`` (meters) of the points ``around`` (c, 3), and
    without the pieces this cuts off the body (the largest piece by area is kept); the cut's rims are
    left open, their vertex ids in ``meta["cut_rims"]``, and ``note`` is added to the report (whose
    warning about a reconstructed surface's handles is counted again).

    For a part that cannot be told apart from another, such as two hands a point cloud's surface
    joined into one (:mod:`bodycorr.joined`): without it the scan is a body that lacks the part.
    """
    v = scan.vertices
    near = cKDTree(np.asarray(around, float).reshape(-1, 3)).query(v, distance_upper_bound=radius)[0] < radius
    cut = np.any(near[scan.faces], axis=1)
    on_cut = np.zeros(len(v), bool)
    on_cut[scan.faces[cut].ravel()] = True
    f = scan.faces[~cut]
    if len(f) == 0:
        raise EmptyMeshError("has no surface left after the cut", path=scan.path)
    ncomp, label = mesh_components(f, len(v))
    face_label = label[f[:, 0]]
    f = f[face_label == np.argmax(np.bincount(face_label, weights=triangle_areas(v, f), minlength=ncomp))]
    used = np.unique(f)
    remap = -np.ones(len(v), np.int64)
    remap[used] = np.arange(len(used))
    f = remap[f]
    kept = remap >= 0
    rims = remap[on_cut & kept]  # the kept corners of the faces cut away stand on the new rims
    previous = np.asarray(scan.meta.get("cut_rims", ()), np.int64)
    previous = remap[previous[kept[previous]]]
    vv = v[used]
    return Scan(vertices=np.ascontiguousarray(vv), faces=np.ascontiguousarray(f), normals=vertex_normals(vv, f),
                units=scan.units, source_ids=None if scan.source_ids is None else scan.source_ids[used],
                path=scan.path, report=tuple(line for line in scan.report if not line.startswith(HANDLES_WARNING))
                + (note,) + tuple(_handles_warning(f) if scan.meta.get("reconstructed") else ()),
                meta={**scan.meta, "cut_rims": np.union1d(previous, rims)})


def _orient_outward(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, str]:
    """Consistent, outward winding. Returns the faces and a note if they were changed."""
    import trimesh

    mesh = trimesh.Trimesh(v, f, process=False)
    note = ""
    if not mesh.is_winding_consistent:
        trimesh.repair.fix_winding(mesh)
        note = "face winding was made consistent"
    # Signed volume (valid for closed meshes, a good indicator for scans with small holes).
    vol = signed_volume(v, mesh.faces)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if vol < 0:
        faces = faces[:, ::-1].copy()
        note = (note + "; " if note else "") + "faces were flipped to point outward"
    return faces, note


__all__ = ["Scan", "load_scan", "scan_from_arrays", "vertex_normals", "SCAN_SUFFIXES", "InputError"]
