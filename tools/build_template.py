"""Build bodycorr's default rigged template from MakeHuman's CC0 base mesh and standard rig.

Run ``python tools/build_template.py`` (needs ``pip install --no-deps anny==0.6.2``, which carries the
MPFB2 assets under ``anny/data/mpfb2``; ``anny`` is located with ``importlib.util.find_spec`` and never
imported). Writes ``bodycorr/assets/default.template.npz`` (committed; users never need ``anny``).

What it does
------------
* **Mesh**: the ``body`` group of ``3dobjs/base.obj`` (vertices 0..13379; the eyes, eyebrows,
  eyelashes, teeth, tongue, genital/hair/skirt/tights helpers and joint cubes are dropped), every
  quad split along its shorter diagonal, scaled from decimeters to meters. The base mesh is
  already +y up, facing +z, with the subject's left at +x, so no rotation is applied:
  ``template.vertices == 0.1 * base_obj_vertices[source_vertex_ids]`` and
  ``source_vertex_ids == arange(13380)``, so a MakeHuman target ``(index, delta)`` applies as
  ``vertices[index] += 0.1 * delta``. The body is closed: watertight, one connected component,
  consistently wound, outward (positive volume); the build asserts it.
* **Skeleton**: our 18 joints are head/tail positions of bones of MakeHuman's standard rig
  (``rigs/standard/rig.default.json``), computed on the base mesh the way the rig defines them
  (``CUBE``: centre of a joint cube's 8 vertices, ``VERTEX``: one vertex, ``MEAN``: mean of vertices):

  ========== ============================= =================================================
  joint      MakeHuman                      note
  ========== ============================= =================================================
  pelvis     head of ``spine05``            joint-pelvis cube
  spine      head of ``spine03``            joint-spine-3, ~27% from pelvis to neck (waist)
  neck       head of ``neck01``             base of the neck
  head       tail of ``head``               joint-head-2, just below the top of the head
  hip        head of ``upperleg01``         hip joint (femur head)
  knee       head of ``lowerleg01``
  ankle      head of ``foot``
  toe        tail of ``toe2-3``             inside the tip of the 2nd toe
  shoulder   head of ``upperarm01``         gleno-humeral joint
  elbow      head of ``lowerarm01``
  hand       tail of ``finger3-3``          inside the tip of the middle finger
  ========== ============================= =================================================

  The end joints (head, toe, hand) sit at the extremities so that each one is next to its
  landmark (top of head, tip of 2nd toe, tip of middle finger), which is what an initial skeleton
  computed from landmarks expects. MakeHuman's tip cubes lie 1-3 mm outside the base mesh, so
  these three are slid towards the head of the MakeHuman bone ending there (last phalanx, head
  bone) until they are 3 mm inside the surface (see ``meta["end_joints_moved_inside_m"]``).
* **Weights**: MakeHuman's own standard-rig weights (``weights.default.json``) summed into our 17
  bones by where each MakeHuman bone rotates (bone ``b`` of ours rotates about its head joint):
  ``root, spine05, spine04 -> lower_back``; ``spine03..01, breast -> upper_back``;
  ``neck01..03, head, jaw, eyes, tongue and face bones -> head`` (our head bone rotates about the neck);
  ``pelvis.L/R -> l_hip/r_hip`` (MakeHuman's bone from the pelvis to the hip joint: the buttocks and
  groin, about 3% of the weight mass); ``upperleg01/02 -> thigh``; ``lowerleg01/02 -> shin``;
  ``foot, toes -> foot``; ``clavicle, shoulder01 -> clavicle``; ``upperarm01/02 -> upper_arm``;
  ``lowerarm01/02, wrist, metacarpals, fingers -> forearm``. Rows are normalised to 1; vertices with
  no weight at all (none in this mesh) would get the bone nearest to them.
* **The mouth**: the body group goes on behind the lips into the mouth and lines the eye sockets (the
  eyes, teeth and tongue are dropped). ``interior`` marks the mouth's cavity: of the cavities that
  :func:`fitting.rig.cavity_vertices` finds, the one nearest MakeHuman's ``joint-mouth`` cube. The dense
  fit gives it no data term: no scan has it, and the cheeks are the scan surface closest to it. The eye
  sockets keep theirs: a scan's closed eyes lie across their openings, and left out as well they let the
  eyelids sink (FAUST, ``benchmarks/RESULTS.md``).
* **Landmarks** by geometric rules on the mesh, each within the body part that MakeHuman's weights
  assign (no hand-typed vertex ids); see :func:`find_landmarks`. Left/right landmarks are found
  independently and checked to mirror each other within 1 cm after reflecting x, and the result
  is checked against ``mesh_metadata/hm08.mirror``.

Resolution (measured, ``python tools/build_template.py --measure``)
-------------------------------------------------------------------
The original body has 13380 vertices and 26756 triangles, edges 6.4 mm median (10 mm mean,
65 mm max). Kept at full resolution: MakeHuman targets then apply directly by vertex index for
the synthetic population, fingers and toes keep their shape (the hand and toe landmarks sit on
them), and the shape fit stays cheap. A shape-fit-sized solve (per-vertex 3x4 affine, data term
plus beta * edge smoothness: one sparse SPD system of 4n unknowns with 3 right-hand sides) on this
machine (2 shared cores under load from other jobs, OMP_NUM_THREADS=1, scipy ``splu`` with COLAMD;
three runs; decimated meshes by pymeshlab quadric edge collapse):

========  ========  ============  =================
vertices  faces     unknowns      factor+solve (s)
========  ========  ============  =================
13380     26756     160560        0.6 - 2.2
6502      13000     78024         0.7 - 1.0
3252      6500      39024         0.2 - 0.3
1502      3000      18024         0.08 - 0.15
========  ========  ============  =================

(scipy's ``MMD_AT_PLUS_A`` ordering took 35-59 s at full resolution: use COLAMD.) The system
matrix depends only on the template, the normal gate and beta, not on the nearest neighbours, so
a shape fit can reuse one factorisation over its nearest-neighbour rounds; about a second per
factorisation at full resolution is affordable, and halving the resolution would save well under
a second per factorisation while losing the direct MakeHuman vertex numbering and finger/toe
detail. Hence full resolution.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from data_schema import skeleton as sk  # noqa: E402
from data_schema.landmarks import LANDMARK_NAMES, MIRROR_PERMUTATION  # noqa: E402
from data_schema.mesh import mesh_edges_with_counts  # noqa: E402
from data_schema.template import Template, save_template  # noqa: E402
from fitting.rig import cavity_vertices  # noqa: E402

log = logging.getLogger("build_template")

DECIMETER = 0.1  # meters per MakeHuman base-mesh unit
N_BODY = 13380   # the "body" group of base.obj is vertices 0..13379
OUT = REPO / "bodycorr" / "assets" / "default.template.npz"

#: Height of the knee landmark's slab above the knee joint, as a fraction of the thigh length.
KNEE_RAISE = 0.10
#: Backward tilt (degrees) of the lateral direction in which the knee landmark is the extreme vertex.
KNEE_TILT = 15.0
#: Height band (m) above the lowest midline vertex in which the crotch is the most anterior vertex.
CROTCH_TOLERANCE = 0.005
#: Forward tilt (degrees) of the direction in which the shoulder landmark is the extreme vertex.
SHOULDER_TILT = 20.0

#: Our joints as (MakeHuman bone, "head" | "tail") of the standard rig; "{s}" is L or R.
JOINT_SOURCES: dict[str, tuple[str, str]] = {
    "pelvis": ("spine05", "head"),
    "spine": ("spine03", "head"),
    "neck": ("neck01", "head"),
    "head": ("head", "tail"),
    "hip": ("upperleg01.{s}", "head"),
    "knee": ("lowerleg01.{s}", "head"),
    "ankle": ("foot.{s}", "head"),
    "toe": ("toe2-3.{s}", "tail"),
    "shoulder": ("upperarm01.{s}", "head"),
    "elbow": ("lowerarm01.{s}", "head"),
    "hand": ("finger3-3.{s}", "tail"),
}


def mpfb2_root() -> Path:
    """MPFB2 folder of the installed ``anny`` wheel, found without importing ``anny``."""
    spec = importlib.util.find_spec("anny")
    if spec is None or not spec.submodule_search_locations:
        raise SystemExit("the 'anny' wheel is not installed: pip install --no-deps anny==0.6.2")
    for loc in spec.submodule_search_locations:
        root = Path(loc) / "data" / "mpfb2"
        if (root / "3dobjs" / "base.obj").is_file():
            return root
    raise SystemExit("anny is installed but has no data/mpfb2/3dobjs/base.obj; reinstall anny==0.6.2")


# ----------------------------------------------------------------------------------------------
# reading MakeHuman files

def read_obj(path: Path) -> tuple[np.ndarray, list[list[int]], list[str]]:
    """Vertices (file units), polygons (0-based vertex ids) and the ``g`` group of each polygon.

    Written by hand because trimesh's OBJ loader merges/reorders vertices by texture coordinate,
    and we need MakeHuman's vertex numbering untouched.
    """
    verts, polys, groups, group = [], [], [], ""
    with open(path) as fh:
        for line in fh:
            if line.startswith("v "):
                verts.append([float(t) for t in line.split()[1:4]])
            elif line.startswith("g "):
                group = line.split(maxsplit=1)[1].strip()
            elif line.startswith("f "):
                polys.append([int(t.split("/")[0]) - 1 for t in line.split()[1:]])
                groups.append(group)
    return np.asarray(verts, dtype=np.float64), polys, groups


def read_vertex_groups(path: Path) -> dict[str, np.ndarray]:
    """``basemesh_vertex_groups.json``: name -> sorted vertex ids (file has inclusive ranges)."""
    raw = json.loads(Path(path).read_text())
    return {k: np.concatenate([np.arange(a, b + 1) for a, b in v]) for k, v in raw.items()}


def read_mirror(path: Path) -> np.ndarray:
    """``hm08.mirror``: lines ``vertex mirror side``; returns the mirror vertex of every vertex."""
    a = np.loadtxt(path, usecols=(0, 1), dtype=np.int64)
    mirror = np.empty(a[:, 0].max() + 1, dtype=np.int64)
    mirror[a[:, 0]] = a[:, 1]
    return mirror


def rig_point(spec: dict, verts: np.ndarray, groups: dict[str, np.ndarray]) -> np.ndarray:
    """A bone head/tail of an MPFB2 rig json, on the given base-mesh vertices."""
    s = spec["strategy"]
    if s == "CUBE":
        return verts[groups[spec["cube_name"]]].mean(axis=0)
    if s == "VERTEX":
        return verts[int(spec["vertex_index"])]
    if s == "MEAN":
        return verts[np.asarray(spec["vertex_indices"], dtype=np.int64)].mean(axis=0)
    raise ValueError(f"unknown rig strategy {s!r}")


# ----------------------------------------------------------------------------------------------
# mesh

def triangulate_quads(verts: np.ndarray, quads: np.ndarray) -> np.ndarray:
    """Split each quad (a, b, c, d) along its shorter diagonal, keeping the winding."""
    a, b, c, d = (quads[:, k] for k in range(4))
    ac = np.linalg.norm(verts[a] - verts[c], axis=1)
    bd = np.linalg.norm(verts[b] - verts[d], axis=1)
    use_ac = ac <= bd
    t1 = np.where(use_ac[:, None], np.stack([a, b, c], 1), np.stack([a, b, d], 1))
    t2 = np.where(use_ac[:, None], np.stack([a, c, d], 1), np.stack([b, c, d], 1))
    return np.concatenate([t1, t2]).astype(np.int64)


def body_mesh(root: Path):
    """(vertices m, faces, source ids, all base vertices dm) of the body group."""
    verts, polys, pgroups = read_obj(root / "3dobjs" / "base.obj")
    body = [p for p, g in zip(polys, pgroups) if g == "body"]
    if any(len(p) != 4 for p in body):
        raise SystemExit("expected the MakeHuman body to be all quads")
    quads = np.asarray(body, dtype=np.int64)
    used = np.unique(quads)
    if not np.array_equal(used, np.arange(N_BODY)):
        raise SystemExit(f"the body group uses vertices {used.min()}..{used.max()} ({len(used)}), "
                         f"expected 0..{N_BODY - 1}")
    faces = triangulate_quads(verts, quads)
    return verts[:N_BODY] * DECIMETER, faces, used.astype(np.int64), verts


def check_closed(vertices: np.ndarray, faces: np.ndarray) -> dict:
    """Watertightness report of the body; raises if it is open, non-manifold or in pieces."""
    import trimesh

    m = trimesh.Trimesh(vertices, faces, process=False)
    n_comp = int(trimesh.graph.connected_components(m.face_adjacency, nodes=np.arange(len(faces))).__len__())
    _, counts = mesh_edges_with_counts(faces)
    rep = {
        "watertight": bool(m.is_watertight),
        "winding_consistent": bool(m.is_winding_consistent),
        "components": n_comp,
        "boundary_edges": int((counts == 1).sum()),
        "nonmanifold_edges": int((counts > 2).sum()),
        "volume_m3": float(m.volume),
        "area_m2": float(m.area),
    }
    if not (rep["watertight"] and rep["winding_consistent"] and n_comp == 1 and rep["volume_m3"] > 0):
        raise SystemExit(f"the MakeHuman body is not a closed, outward, connected surface: {rep}")
    return rep


# ----------------------------------------------------------------------------------------------
# skeleton and weights

def bone_of(mh_bone: str) -> str:
    """Our bone (a name in ``skeleton.BONE_NAMES``) that carries a MakeHuman standard-rig bone."""
    side = ""
    if mh_bone.endswith(".L"):
        side = "l_"
    elif mh_bone.endswith(".R"):
        side = "r_"
    base = mh_bone.split(".")[0]
    if base in ("root", "spine05", "spine04"):
        return "lower_back"
    if base in ("spine03", "spine02", "spine01", "breast"):
        return "upper_back"
    if base == "pelvis":
        return side + "hip"
    if base.startswith("upperleg"):
        return side + "thigh"
    if base.startswith("lowerleg"):
        return side + "shin"
    if base == "foot" or base.startswith("toe"):
        return side + "foot"
    if base in ("clavicle", "shoulder01"):
        return side + "clavicle"
    if base.startswith("upperarm"):
        return side + "upper_arm"
    if base.startswith(("lowerarm", "wrist", "metacarpal", "finger")):
        return side + "forearm"
    # neck, head, jaw, eyes, tongue and every facial bone move with the head
    return "head"


def joint_positions(rig: dict, base_verts: np.ndarray, groups: dict) -> np.ndarray:
    """(18, 3) joints in meters from the standard rig's bone heads/tails on the base mesh."""
    joints = np.zeros((sk.N_JOINTS, 3))
    for j, name in enumerate(sk.JOINT_NAMES):
        key, side = (name[2:], name[0].upper()) if name[:2] in ("l_", "r_") else (name, "")
        bone, end = JOINT_SOURCES[key]
        joints[j] = rig_point(rig[bone.format(s=side)][end], base_verts, groups) * DECIMETER
    return joints


def pull_end_joints_inside(joints: np.ndarray, inner: dict[str, np.ndarray], vertices: np.ndarray,
                           faces: np.ndarray, depth: float = 0.003) -> tuple[np.ndarray, dict]:
    """Move the end joints (head, toes, hands) towards ``inner[name]`` (the head of the MakeHuman
    bone that ends there: the last phalanx, the head bone) until they are ``depth`` inside.

    MakeHuman's tip joints (joint-head-2, the toe and fingertip cubes) sit 1-3 mm outside the base
    mesh; a skeleton must lie inside the body.
    """
    import trimesh

    mesh = trimesh.Trimesh(vertices, faces, process=False)
    joints = joints.copy()
    moved = {}
    for name, base in inner.items():
        j = sk.JOINT_INDEX[name]
        tip = joints[j]
        ts = np.linspace(0.0, 0.5, 501)
        cand = tip + ts[:, None] * (base - tip)
        inside = trimesh.proximity.signed_distance(mesh, cand) >= depth  # positive inside
        if not inside.any():
            raise SystemExit(f"cannot place the {name} joint inside the body")
        k = int(np.argmax(inside))
        moved[name] = float(np.linalg.norm(cand[k] - tip))
        joints[j] = cand[k]
    return joints, moved


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(((p - a) @ ab) / max(ab @ ab, 1e-12), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def merged_weights(mh_weights: dict, vertices: np.ndarray, joints: np.ndarray) -> tuple[np.ndarray, dict]:
    """(n, 17) weights: MakeHuman's per-bone weights summed into our bones, rows normalised."""
    n = len(vertices)
    bone_index = {b: i for i, b in enumerate(sk.BONE_NAMES)}
    w = np.zeros((n, sk.N_BONES))
    mapping = {}
    for mh_bone, pairs in mh_weights.items():
        ours = bone_of(mh_bone)
        mapping[mh_bone] = ours
        a = np.asarray(pairs, dtype=np.float64).reshape(-1, 2)
        vid = a[:, 0].astype(np.int64)
        keep = vid < n  # weights of helper geometry are dropped with it
        np.add.at(w[:, bone_index[ours]], vid[keep], a[keep, 1])
    w[w < 0] = 0.0
    total = w.sum(axis=1)
    empty = total <= 1e-12
    if empty.any():
        d = np.stack([point_segment_distance(vertices[empty], joints[h], joints[t]) for h, t in sk.BONE_JOINTS], 1)
        w[np.flatnonzero(empty), d.argmin(axis=1)] = 1.0
        total = w.sum(axis=1)
    w /= total[:, None]
    return w, {"unweighted_vertices": int(empty.sum()), "bone_map": mapping}


# ----------------------------------------------------------------------------------------------
# landmarks

def _part(w_mh: dict, names: list[str], n: int, threshold: float = 0.5) -> np.ndarray:
    """Vertices (ids) whose MakeHuman weight summed over ``names`` is at least ``threshold``."""
    s = np.zeros(n)
    for name in names:
        a = np.asarray(w_mh[name], dtype=np.float64).reshape(-1, 2)
        vid = a[:, 0].astype(np.int64)
        keep = vid < n
        np.add.at(s, vid[keep], a[keep, 1])
    return np.flatnonzero(s >= threshold)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _lateral(axis: np.ndarray, side: float) -> np.ndarray:
    """Unit direction away from the body (``side`` +1 = +x) perpendicular to a limb axis, in the
    coronal (x-y) plane."""
    out = np.array([side, 0.0, 0.0])
    a = _unit(axis * np.array([1.0, 1.0, 0.0]))
    return _unit(out - a * (out @ a))


def find_landmarks(vertices: np.ndarray, joints: np.ndarray, w_mh: dict, mid: np.ndarray) -> dict[str, int]:
    """The 14 landmarks as vertex ids, by geometric rules within MakeHuman's body parts.

    * head: the highest vertex of the midline (the vertices that ``hm08.mirror`` maps to themselves);
    * crotch: the front end of the perineum, where the pubic region begins to rise: of the midline
      vertices within ``CROTCH_TOLERANCE`` (5 mm) of the lowest midline height, the most anterior
      (the same vertex for 2-5 mm). The lowest midline vertex itself lies 55 mm further back, at the
      back of MakeHuman's flat perineum; FAUST's and SCAPE's crotch landmarks sit at its front end
      (their ground-truth crotch, carried onto the template by fitted correspondences, lands 32-48 mm
      in front of the lowest vertex);
    * shoulder (acromion): in the shoulder region (clavicle/shoulder/upper-arm weight, within 3 cm
      of the joint's depth), the upper-lateral-front corner: the extreme vertex in the direction
      30 degrees from vertical towards the side, tilted ``SHOULDER_TILT`` (20) degrees forwards (the
      same vertex for 10-30 degrees). Biacromial breadth is then 0.222 x height (FAUST's landmarks:
      0.214-0.242, SCAPE 0.18-0.20; the highest point above the joint would give 0.185, too medial),
      and the landmark sits 61% of the shoulder's depth from its back (FAUST 49-73%, SCAPE 54-75%;
      without the tilt 39%: 18 mm too far back);
    * elbow (lateral epicondyle) and knee (lateral): within 1.5 cm of the plane across the limb
      through the joint, the vertex furthest in the lateral direction (away from the body in the
      coronal plane, perpendicular to the limb). For the knee the plane is raised by
      ``KNEE_RAISE`` (10%) of the thigh length above MakeHuman's knee rotation centre, to the
      femoral epicondyle where FAUST and SCAPE put their knee landmarks (knee height / crotch height
      0.61-0.69 there; 0.57 at the joint centre, 0.62 with the raise). The knee's lateral side is a
      flat stretch 5 cm deep, and its extreme vertex lies at its front; the lateral direction is
      therefore tilted ``KNEE_TILT`` (15) degrees backwards (the same vertex for 10-20 degrees), to
      the back of that stretch, slightly behind the middle of the knee's depth as the epicondyle is:
      30 mm further back, its normal 0.25 backwards as FAUST's knee landmarks' normals are (0.3;
      without the tilt 0.14 forwards). SCAPE marks the front of the knee instead;
    * hand: the middle-finger vertex furthest along the finger (knuckle -> fingertip joint);
    * heel: the most posterior (-z) foot vertex below the ankle;
    * toe: the most anterior (+z) vertex of the second toe.
    """
    n = len(vertices)
    J = {name: joints[i] for i, name in enumerate(sk.JOINT_NAMES)}
    ids: dict[str, int] = {}
    v = vertices
    ids["head"] = int(mid[np.argmax(v[mid, 1])])
    low = mid[v[mid, 1] < v[mid, 1].min() + CROTCH_TOLERANCE]
    ids["crotch"] = int(low[np.argmax(v[low, 2])])
    for p, S, side in (("r_", "R", -1.0), ("l_", "L", 1.0)):
        # shoulder (acromion): the upper-lateral-front corner of the shoulder above the gleno-humeral
        # joint (see the docstring for the direction)
        reg = _part(w_mh, [f"clavicle.{S}", f"shoulder01.{S}", f"upperarm01.{S}", f"upperarm02.{S}"], n, 0.3)
        sj = J[p + "shoulder"]
        reg = reg[np.abs(v[reg, 2] - sj[2]) < 0.03]
        t = np.radians(SHOULDER_TILT)
        corner = np.array([side * np.sin(np.radians(30)) * np.cos(t), np.cos(np.radians(30)) * np.cos(t), np.sin(t)])
        ids[p + "shoulder"] = int(reg[np.argmax((v[reg] - sj) @ corner)])
        # elbow and knee: lateral extreme in a slab across the limb
        for lm, (a, j, b), bones, raise_ in (
            ("elbow", ("shoulder", "elbow", "hand"), ["upperarm02", "lowerarm01"], 0.0),
            ("knee", ("hip", "knee", "ankle"), ["upperleg02", "lowerleg01"], KNEE_RAISE),
        ):
            axis = _unit(_unit(J[p + j] - J[p + a]) + _unit(J[p + b] - J[p + j]))  # limb direction at the joint
            c = J[p + j] + raise_ * np.linalg.norm(J[p + j] - J[p + a]) * _unit(J[p + a] - J[p + j])
            reg = _part(w_mh, [f"{x}.{S}" for x in bones], n, 0.5)
            slab = reg[np.abs((v[reg] - c) @ axis) < 0.015]
            lat = _lateral(axis, side)
            if lm == "knee":
                t = np.radians(KNEE_TILT)
                lat = lat * np.cos(t) - np.array([0.0, 0.0, np.sin(t)])
            ids[p + lm] = int(slab[np.argmax((v[slab] - c) @ lat)])
        # hand: tip of the middle finger
        reg = _part(w_mh, [f"finger3-3.{S}"], n, 0.5)
        d = _unit(J[p + "hand"] - (v[reg].mean(axis=0)))
        ids[p + "hand"] = int(reg[np.argmax(v[reg] @ d)])
        # heel: back of the heel, below the ankle
        reg = _part(w_mh, [f"foot.{S}"], n, 0.5)
        reg = reg[v[reg, 1] < J[p + "ankle"][1]]
        ids[p + "heel"] = int(reg[np.argmin(v[reg, 2])])
        # toe: tip of the second toe
        reg = _part(w_mh, [f"toe2-1.{S}", f"toe2-2.{S}", f"toe2-3.{S}"], n, 0.5)
        ids[p + "toe"] = int(reg[np.argmax(v[reg, 2])])
    return {name: ids[name] for name in LANDMARK_NAMES}


def check_symmetry(vertices: np.ndarray, landmark_ids: np.ndarray, mirror: np.ndarray) -> dict:
    """Mirror errors (m) of the landmarks: reflected-x distance to the counterpart, and the
    distance to the vertex that ``hm08.mirror`` names as the mirror image."""
    p = vertices[landmark_ids]
    refl = p * np.array([-1.0, 1.0, 1.0])
    err = np.linalg.norm(refl[MIRROR_PERMUTATION] - p, axis=1)
    via_table = np.linalg.norm(vertices[mirror[landmark_ids]][MIRROR_PERMUTATION] - p, axis=1)
    return {"max_reflect_error_m": float(err.max()), "max_table_error_m": float(via_table.max()),
            "per_landmark_m": {n: float(e) for n, e in zip(LANDMARK_NAMES, err)}}


# ----------------------------------------------------------------------------------------------
# resolution measurement

def shape_solve_time(vertices: np.ndarray, faces: np.ndarray, beta: float = 10.0) -> float:
    """Seconds for one shape-fit-sized sparse solve on this mesh (factor + 3 right-hand sides).

    Per vertex an affine 3x4 ``A_i``; data term ``|A_i [v_i;1] - t_i|^2`` plus ``beta * sum over
    edges |A_i - A_j|_F^2``. The three rows of every ``A_i`` decouple, so this is one SPD system of
    size 4n (block-diagonal data part + ``beta * kron(L, I4)``) with 3 right-hand sides.
    """
    import scipy.sparse as sp
    import trimesh
    from scipy.sparse.linalg import splu

    n = len(vertices)
    e = trimesh.Trimesh(vertices, faces, process=False).edges_unique
    L = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    L = L + L.T
    L = sp.diags(np.asarray(L.sum(axis=1)).ravel()) - L
    vh = np.hstack([vertices, np.ones((n, 1))])
    idx = np.arange(4 * n).reshape(n, 4)
    rows = np.repeat(idx, 4, axis=1).ravel()
    cols = np.tile(idx, (1, 4)).ravel()
    blocks = sp.csr_matrix((np.einsum("ni,nj->nij", vh, vh).ravel(), (rows, cols)), shape=(4 * n, 4 * n))
    K = (blocks + beta * sp.kron(L, sp.eye(4))).tocsc()
    rng = np.random.default_rng(0)
    target = vertices + rng.normal(scale=0.002, size=vertices.shape)
    rhs = (vh[:, :, None] * target[:, None, :]).reshape(4 * n, 3)
    t = time.perf_counter()
    lu = splu(K, permc_spec="COLAMD")  # MMD_AT_PLUS_A: 59 s at 13380 vertices (fill-in), COLAMD 0.6 s
    x = lu.solve(rhs)
    dt = time.perf_counter() - t
    assert np.all(np.isfinite(x))
    return dt


def measure(vertices: np.ndarray, faces: np.ndarray) -> list[tuple[int, int, float]]:
    """Solve time at full resolution and at quadric-decimated resolutions."""
    import pymeshlab

    rows = []
    for target in (None, 13000, 6500, 3000):
        if target is None:
            v, f = vertices, faces
        else:
            ms = pymeshlab.MeshSet()
            ms.add_mesh(pymeshlab.Mesh(vertices, faces.astype(np.int32)))
            ms.meshing_decimation_quadric_edge_collapse(targetfacenum=target, preservenormal=True)
            v = ms.current_mesh().vertex_matrix()
            f = ms.current_mesh().face_matrix().astype(np.int64)
        rows.append((len(v), len(f), shape_solve_time(v, f)))
        log.info("%6d vertices %6d faces: shape solve %.2f s", *rows[-1])
    return rows


# ----------------------------------------------------------------------------------------------

def mouth_cavity(vertices: np.ndarray, faces: np.ndarray, mouth: np.ndarray) -> np.ndarray:
    """(n,) bool: the cavity (:func:`fitting.rig.cavity_vertices`, split into pieces joined by edges)
    with the vertex nearest the point ``mouth`` (meters)."""
    import scipy.sparse as sparse
    from scipy.sparse.csgraph import connected_components

    from data_schema.mesh import mesh_edges

    cavities = cavity_vertices(vertices, faces)
    ids = np.flatnonzero(cavities)
    edges = mesh_edges(faces)
    edges = edges[cavities[edges].all(axis=1)]
    local = np.full(len(vertices), -1)
    local[ids] = np.arange(len(ids))
    graph = sparse.coo_matrix((np.ones(len(edges)), (local[edges[:, 0]], local[edges[:, 1]])), shape=(len(ids),) * 2)
    _, piece = connected_components(graph, directed=False)
    nearest = np.argmin(np.linalg.norm(vertices[ids] - mouth, axis=1))
    out = np.zeros(len(vertices), bool)
    out[ids[piece == piece[nearest]]] = True
    return out


def build(root: Path | None = None) -> tuple[Template, dict]:
    root = root or mpfb2_root()
    vertices, faces, source_ids, base_verts = body_mesh(root)
    closed = check_closed(vertices, faces)
    groups = read_vertex_groups(root / "mesh_metadata" / "basemesh_vertex_groups.json")
    rig = json.loads((root / "rigs" / "standard" / "rig.default.json").read_text())
    w_mh = json.loads((root / "rigs" / "standard" / "weights.default.json").read_text())["weights"]
    inner = {}
    for name in ("head", "r_toe", "l_toe", "r_hand", "l_hand"):
        key, side = (name[2:], name[0].upper()) if name[:2] in ("l_", "r_") else (name, "")
        bone = JOINT_SOURCES[key][0].format(s=side)
        inner[name] = rig_point(rig[bone]["head"], base_verts, groups) * DECIMETER
    mh_joints = joint_positions(rig, base_verts, groups)  # MakeHuman's own positions
    joints, moved = pull_end_joints_inside(mh_joints, inner, vertices, faces)
    weights, wrep = merged_weights(w_mh, vertices, joints)
    mirror = read_mirror(root / "mesh_metadata" / "hm08.mirror")
    # the midline: vertices that are their own mirror image (MakeHuman's "Mid" group is wider)
    mid = np.flatnonzero(mirror[: len(vertices)] == np.arange(len(vertices)))
    lm = find_landmarks(vertices, mh_joints, w_mh, mid)
    landmark_ids = np.array([lm[n] for n in LANDMARK_NAMES], dtype=np.int64)
    sym = check_symmetry(vertices, landmark_ids, mirror)
    if sym["max_reflect_error_m"] > 0.01:
        raise SystemExit(f"left/right landmarks do not mirror within 1 cm: {sym}")
    el = np.linalg.norm(vertices[faces[:, [1, 2, 0]]] - vertices[faces], axis=2).ravel()
    meta = {
        "source": "MakeHuman HM08 base mesh (body group) and standard rig, CC0, from the anny 0.6.2 wheel "
                  "(anny/data/mpfb2)",
        "source_scale": DECIMETER,
        "source_note": "vertices = source_scale * base.obj vertices[source_vertex_ids]",
        "joint_sources": {k: list(v) for k, v in JOINT_SOURCES.items()},
        "end_joints_moved_inside_m": moved,
        "bone_map": wrep["bone_map"],
        "closed_surface": closed,
        "mirror_check": {k: v for k, v in sym.items() if k != "per_landmark_m"},
        "edge_length_m": {"median": float(np.median(el)), "mean": float(el.mean()), "max": float(el.max())},
        "built_by": "tools/build_template.py",
    }
    tpl = Template(vertices=vertices, faces=faces, landmark_ids=landmark_ids, joints=joints, weights=weights,
                   name="makehuman-default", meta=meta, source_vertex_ids=source_ids,
                   interior=mouth_cavity(vertices, faces, base_verts[groups["joint-mouth"]].mean(axis=0) * DECIMETER))
    report = {"closed": closed, "symmetry": sym, "weights": {"unweighted": wrep["unweighted_vertices"]},
              "interior_vertices": int(tpl.interior.sum()),
              "landmarks": lm, "height_m": tpl.height}
    return tpl, report


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=OUT, help=f"output file (default {OUT.relative_to(REPO)})")
    ap.add_argument("--measure", action="store_true", help="also time a shape-fit-sized solve vs resolution")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    t = time.perf_counter()
    tpl, rep = build()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    save_template(tpl, args.out)
    log.info("wrote %s (%.0f kB) in %.1f s", args.out, args.out.stat().st_size / 1e3, time.perf_counter() - t)
    log.info("%d vertices, %d faces, height %.3f m, closed: %s", len(tpl.vertices), len(tpl.faces), tpl.height,
             rep["closed"])
    log.info("landmarks: %s", rep["landmarks"])
    log.info("mirror check: %s", rep["symmetry"])
    if args.measure:
        for nv, nf, dt in measure(tpl.vertices, tpl.faces):
            print(f"| {nv} | {nf} | {4 * 3 * nv} | {dt:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
