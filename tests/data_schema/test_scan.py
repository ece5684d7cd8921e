"""load_scan: real bodies load in the right units; every kind of bad input gets its own clear error."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from data_schema import errors, load_scan, scan_from_arrays
from data_schema.database import shared_data_root
from data_schema.units import detect_units


@pytest.fixture(scope="module")
def data():
    return shared_data_root()


def body_like(height=1.7, subdivisions=3):
    """A closed capsule of human height (meters), standing along +y."""
    m = trimesh.creation.capsule(height=height - 0.3, radius=0.15, count=[24, 24])
    m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    return m


@pytest.mark.parametrize("rel, units, height", [
    ("faust_dev/registrations/tr_reg_000.ply", "m", (1.5, 2.0)),
    ("faust_dev/remeshed_10k/tr_reg_013.ply", "m", (1.4, 2.0)),
    ("scape/mesh000.ply", "m", (1.5, 2.0)),
    ("scape/mesh040.ply", "m", (1.0, 2.0)),
    ("tosca/david0.ply", "cm", (1.4, 2.0)),
    ("tosca/victoria0.ply", "cm", (1.4, 2.0)),
])
def test_shared_sets_load_with_their_units(data, rel, units, height):
    scan = load_scan(data / rel)
    assert scan.units == units
    extent = np.max(np.ptp(scan.vertices, axis=0))
    assert height[0] <= extent <= height[1]
    assert scan.faces.dtype == np.int64 and scan.vertices.dtype == np.float64
    assert np.allclose(np.linalg.norm(scan.normals, axis=1), 1.0)
    # Vertex order is preserved: ground truth by vertex index depends on it.
    raw = trimesh.load(data / rel, process=False)
    assert np.allclose(scan.vertices[:100], raw.vertices[scan.source_ids[:100]] * scan.scale)


def test_normals_point_outward(data):
    scan = load_scan(data / "faust_dev/registrations/tr_reg_000.ply")
    centre = scan.vertices.mean(axis=0)
    # The top of the head's normal points up, away from the body.
    top = np.argmax(scan.vertices[:, 1])
    assert scan.normals[top, 1] > 0.5
    # Reversed winding is repaired.
    flipped = scan_from_arrays(scan.vertices, scan.faces[:, ::-1], units="m")
    assert any("outward" in r for r in flipped.report)
    assert flipped.normals[top, 1] > 0.5
    assert np.dot(scan.vertices[top] - centre, flipped.normals[top]) > 0


@pytest.mark.parametrize("units, factor", [("m", 1.0), ("cm", 100.0), ("mm", 1000.0), ("in", 1 / 0.0254)])
def test_units_detected_from_extent(units, factor):
    v = body_like().vertices * factor
    assert detect_units(v) == units


def test_units_override_and_unknown(tmp_path):
    m = body_like()
    path = tmp_path / "b.ply"
    m.export(path)
    assert load_scan(path, units="m").units == "m"
    # Given units set the scale, but not to an impossible body: 1.7 "cm" tall is refused (issue 14).
    with pytest.raises(errors.UnitsError, match="not the 0.75-2.5 m of a person"):
        load_scan(path, units="centimeters")
    m.apply_scale(100.0)
    m.export(path)
    s = load_scan(path, units="centimeters")
    assert s.units == "cm" and 1.0 < np.ptp(s.vertices, axis=0).max() < 2.5
    with pytest.raises(errors.UnitsError, match="unknown units"):
        load_scan(path, units="furlong")


def test_no_human_extent_is_a_units_error(tmp_path):
    m = trimesh.creation.icosphere()
    m.apply_scale(1e5)
    path = tmp_path / "huge.ply"
    m.export(path)
    with pytest.raises(errors.UnitsError, match="huge.ply.*--units"):
        load_scan(path)


def test_missing_file(tmp_path):
    with pytest.raises(errors.MissingFileError, match="nope.ply: file not found"):
        load_scan(tmp_path / "nope.ply")
    with pytest.raises(errors.MissingFileError, match="is not a file"):
        load_scan(tmp_path)


def test_empty_and_unsupported(tmp_path):
    (tmp_path / "e.ply").write_bytes(b"")
    with pytest.raises(errors.EmptyMeshError, match="0 bytes"):
        load_scan(tmp_path / "e.ply")
    (tmp_path / "x.fbx").write_text("x")
    with pytest.raises(errors.UnsupportedFormatError,
                       match="PLY, OBJ, OFF, STL, GLB or glTF triangle mesh, or a PLY, OBJ, XYZ or PCD point cloud"):
        load_scan(tmp_path / "x.fbx")


@pytest.mark.parametrize("suffix", [".ply", ".obj", ".off", ".stl"])
def test_corrupt_and_truncated_files(tmp_path, suffix):
    m = body_like()
    good = tmp_path / f"good{suffix}"
    m.export(good)
    assert load_scan(good).n_vertices > 100
    data = good.read_bytes()
    bad = tmp_path / f"bad{suffix}"
    bad.write_bytes(data[: len(data) // 3])
    with pytest.raises(errors.InputError) as e:
        load_scan(bad)
    assert "bad" + suffix in str(e.value)
    garbage = tmp_path / f"garbage{suffix}"
    garbage.write_bytes(b"\x00\xff" * 50 + b"not a mesh")
    with pytest.raises(errors.InputError):
        load_scan(garbage)


def test_point_cloud_that_is_not_a_surface(tmp_path):
    """Points filling a volume, or too few points, are refused with one clear error (surfaces: test_inputs)."""
    rng = np.random.default_rng(2)
    path = tmp_path / "cloud.ply"
    trimesh.PointCloud(rng.uniform(0, 1.7, (2000, 3))).export(path)
    with pytest.raises(errors.PointCloudError, match="point cloud.*do not sample one surface"):
        load_scan(path)
    with pytest.raises(errors.PointCloudError, match="too few"):
        scan_from_arrays(body_like().vertices[:50], np.zeros((0, 3), int))
    with pytest.raises(errors.PointCloudError, match="1 distinct points are too few"):
        scan_from_arrays(np.ones((300, 3)), None)  # pymeshlab's normal estimate would crash on these
    with pytest.raises(errors.PointCloudError, match="plane or a line"):
        scan_from_arrays(np.c_[rng.uniform(0, 1.7, (500, 2)), np.zeros(500)], None)


def test_non_finite(tmp_path):
    m = body_like()
    v = m.vertices.copy()
    v[5] = np.nan
    with pytest.raises(errors.NonFiniteError, match="NaN or infinite"):
        scan_from_arrays(v, m.faces)
    v[5] = np.inf
    path = tmp_path / "inf.ply"
    trimesh.Trimesh(v, m.faces, process=False).export(path)
    with pytest.raises(errors.InputError, match="inf.ply"):
        load_scan(path)


def test_quads_are_triangulated(tmp_path):
    m = body_like()
    # Merge pairs of triangles sharing an edge into quads in an OBJ file.
    obj = tmp_path / "quads.obj"
    lines = [f"v {x} {y} {z}" for x, y, z in m.vertices]
    lines.append("f 1 2 3 4")  # a quad among triangles (extra geometry on the surface vertices)
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in m.faces]
    obj.write_text("\n".join(lines) + "\n")
    s = load_scan(obj)
    assert any("non-triangle" in r for r in s.report)
    assert s.faces.shape[1] == 3


def test_degenerate_duplicate_faces_and_unreferenced_vertices():
    m = body_like()
    v = np.vstack([m.vertices, [[5.0, 5.0, 5.0]]])  # one unreferenced vertex
    f = np.vstack([m.faces, m.faces[:3], [[0, 0, 1]], [[0, 1, 1]]])
    s = scan_from_arrays(v, f)
    text = " ".join(s.report)
    assert "3 duplicate faces" in text
    assert "2 degenerate" in text
    assert "1 unreferenced" in text
    assert s.n_vertices == len(m.vertices)
    assert len(s.faces) == len(m.faces)


def test_zero_area_mesh():
    v = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0.0]])
    with pytest.raises(errors.EmptyMeshError, match="no faces of non-zero area"):
        scan_from_arrays(v, [[0, 1, 2], [1, 2, 3]])


def test_debris_removed_and_two_bodies_warned():
    body = body_like()
    debris = trimesh.creation.icosphere(subdivisions=1, radius=0.01)
    debris.apply_translation([0.5, 0.0, 0.0])
    both = trimesh.util.concatenate([body, debris])
    s = scan_from_arrays(both.vertices, both.faces)
    assert s.n_vertices == len(body.vertices)
    assert any("1 debris components" in r for r in s.report)
    assert not any("more than one body" in r for r in s.report)
    # Kept vertices map back to the file's vertex ids.
    assert np.array_equal(s.source_ids, np.arange(len(body.vertices)))
    other = body_like()
    other.apply_translation([1.0, 0, 0])
    two = trimesh.util.concatenate([body, other])
    s2 = scan_from_arrays(two.vertices, two.faces)
    assert any("more than one body" in r for r in s2.report)


def test_truncated_files_are_refused_where_counts_are_declared_and_flagged_where_not(tmp_path):
    """Issue 14: a PLY/OFF cut short of its declared counts is an error; an OBJ that lost 41% of its
    faces (formats without counts) loads with a warning line (which flags a pipeline result)."""
    demo = Path(__file__).resolve().parents[2] / "bodycorr" / "assets" / "demo_scan.ply"
    m = trimesh.load(demo, process=False)
    ply = trimesh.exchange.ply.export_ply(m, encoding="ascii")
    (tmp_path / "cut.ply").write_bytes(ply[: int(0.8 * len(ply))])
    with pytest.raises(errors.CorruptFileError, match="is truncated: it declares"):
        load_scan(tmp_path / "cut.ply")
    off = trimesh.exchange.off.export_off(m)
    (tmp_path / "cut.off").write_text(off[: int(0.7 * len(off))])
    with pytest.raises(errors.CorruptFileError, match="is truncated"):
        load_scan(tmp_path / "cut.off")
    lines = trimesh.exchange.obj.export_obj(m).splitlines()
    faces = [i for i, x in enumerate(lines) if x.startswith("f ")]
    keep = lines[: faces[int(0.59 * len(faces))]]
    (tmp_path / "cut.obj").write_text("\n".join(keep) + "\n")
    scan = load_scan(tmp_path / "cut.obj")
    assert any(x.startswith("warning:") and "truncated" in x for x in scan.report), scan.report
    whole = load_scan(demo)
    assert not any(x.startswith("warning:") for x in whole.report)
