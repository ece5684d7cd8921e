"""Scans as they come: point clouds (PLY, XYZ, OBJ; with and without normals), glTF/GLB scenes, and
bodies at an impossible scale, on real FAUST bodies."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from data_schema import errors, load_scan
from data_schema.scan import SCAN_SUFFIXES


@pytest.fixture(scope="module")
def body(shared_data):
    """FAUST remeshed_10k tr_reg_000 (10000 vertices, meters), as read."""
    return trimesh.load(shared_data / "faust_dev" / "remeshed_10k" / "tr_reg_000.ply", process=False,
                        maintain_order=True)


def surface_gap(scan, body) -> np.ndarray:
    """Distance (m) of each of the scan's vertices to the body's true surface."""
    return trimesh.proximity.closest_point(body, scan.vertices)[1]


def test_ply_point_cloud_is_reconstructed_close_to_the_body(body, tmp_path):
    path = tmp_path / "cloud.ply"
    trimesh.PointCloud(body.vertices).export(path)
    scan = load_scan(path)
    assert scan.meta["reconstructed"] and scan.meta["input_points"] == len(body.vertices)
    assert any("reconstructed from 10000 points: normals estimated" in r for r in scan.report), scan.report
    assert scan.units == "m" and len(scan.faces) > 10000
    gap = surface_gap(scan, body)
    assert np.percentile(gap, 95) < 0.005, np.percentile(gap, [50, 95, 99])
    assert abs(scan.area / body.area - 1) < 0.05
    # Outward: the top of the head's normal points up.
    assert scan.normals[np.argmax(scan.vertices[:, 1]), 1] > 0.5
    # source_ids: the input point nearest each vertex.
    d = np.linalg.norm(body.vertices[scan.source_ids] - scan.vertices, axis=1)
    assert scan.source_ids.max() < len(body.vertices) and np.percentile(d, 95) < 0.015


def test_xyz_with_normals_uses_them_and_obj_vertices_only_loads(body, tmp_path):
    xyz = tmp_path / "cloud.xyz"
    np.savetxt(xyz, np.c_[body.vertices, body.vertex_normals])
    scan = load_scan(xyz)
    assert any("with the file's normals" in r for r in scan.report), scan.report
    assert np.percentile(surface_gap(scan, body), 95) < 0.005
    obj = tmp_path / "cloud.obj"
    obj.write_text("".join(f"v {x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in body.vertices * 100))  # in cm
    scan = load_scan(obj)
    assert scan.units == "cm" and any("normals estimated" in r for r in scan.report)
    assert np.percentile(surface_gap(scan, body), 95) < 0.005
    # The same OBJ cut short in its vertex list (its last line incomplete) is refused, not reconstructed.
    cut = obj.read_text()[: len(obj.read_text()) // 2 - 3]
    obj.write_text(cut)
    with pytest.raises(errors.CorruptFileError, match="ends mid-line"):
        load_scan(obj)


def test_noisy_sparse_cloud_still_gives_the_body(body, tmp_path):
    rng = np.random.default_rng(0)
    keep = rng.choice(len(body.vertices), 8000, replace=False)
    path = tmp_path / "noisy.ply"
    trimesh.PointCloud(body.vertices[keep] + rng.normal(0, 0.001, (8000, 3))).export(path)
    scan = load_scan(path)
    assert np.percentile(surface_gap(scan, body), 95) < 0.006
    assert abs(scan.area / body.area - 1) < 0.06


def test_glb_and_gltf_scenes(body, tmp_path):
    assert {".glb", ".gltf", ".xyz"} <= set(SCAN_SUFFIXES)
    glb = tmp_path / "body.glb"
    body.export(glb)
    scan = load_scan(glb)
    assert scan.n_vertices == len(body.vertices)
    assert np.abs(scan.vertices - body.vertices).max() < 1e-6  # float32 in the file
    # A scene of two meshes (upper and lower body), the lower one placed by its node transform:
    # joined at the seam into one body.
    upper = body.triangles_center[:, 1] > 0.2
    top = body.submesh([np.flatnonzero(upper)], append=True)
    bottom = body.submesh([np.flatnonzero(~upper)], append=True)
    bottom.apply_translation([0.0, -1.0, 0.0])
    scene = trimesh.Scene()
    scene.add_geometry(top, node_name="top")
    scene.add_geometry(bottom, node_name="bottom", transform=trimesh.transformations.translation_matrix([0, 1.0, 0]))
    gltf = tmp_path / "scene.gltf"
    scene.export(gltf)
    scan = load_scan(gltf)
    assert any("2 meshes of the scene were joined" in r for r in scan.report), scan.report
    assert not any("debris" in r for r in scan.report), scan.report
    assert scan.n_vertices == len(body.vertices)
    assert abs(scan.area - body.area) < 1e-3 * body.area


@pytest.mark.parametrize("height", [0.5, 7.0])
def test_a_body_of_impossible_size_is_refused_with_a_hint_to_units(body, tmp_path, height):
    small = body.copy()
    small.apply_scale(height / np.ptp(body.vertices, axis=0).max())
    path = tmp_path / f"body_{height:g}m.ply"
    small.export(path)
    with pytest.raises(errors.UnitsError, match="--units") as e:
        load_scan(path)
    assert len(str(e.value).splitlines()) == 1
    with pytest.raises(errors.UnitsError, match="not the 0.75-2.5 m of a person"):
        load_scan(path, units="m")


def test_pcd_point_cloud_with_normals_is_reconstructed(body, tmp_path):
    """A FAUST body as a PCL point cloud (binary, with its normals; and ascii without): read through
    pypcd4 and reconstructed like a PLY point cloud."""
    import numpy as np
    from pypcd4 import Encoding, PointCloud

    from data_schema.scan import load_scan, vertex_normals

    v = np.asarray(body.vertices, np.float32)
    n = vertex_normals(np.asarray(body.vertices, float), np.asarray(body.faces)).astype(np.float32)
    fields = ("x", "y", "z", "normal_x", "normal_y", "normal_z")
    with_normals = tmp_path / "body.pcd"
    PointCloud.from_points(np.hstack([v, n]), fields, (np.float32,) * 6).save(with_normals, encoding=Encoding.BINARY)
    plain = tmp_path / "plain.pcd"
    PointCloud.from_xyz_points(v).save(plain, encoding=Encoding.ASCII)
    for path, said in ((with_normals, "the file's normals"), (plain, "normals estimated")):
        scan = load_scan(path)
        assert any(said in line for line in scan.report), scan.report
        d = np.linalg.norm(scan.vertices[:, None] - v[None, ::50], axis=2).min(axis=0)
        assert np.median(d) < 0.005, np.median(d)          # the surface passes through the body's points
        assert 1.5 < float(np.ptp(scan.vertices, axis=0).max()) < 2.0


def test_a_damaged_pcd_is_one_clear_error(tmp_path):
    import pytest

    from data_schema.errors import CorruptFileError
    from data_schema.scan import load_scan

    bad = tmp_path / "bad.pcd"
    bad.write_bytes(b"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 10\nDATA binary\n\x00\x01")
    with pytest.raises(CorruptFileError, match="PCD"):
        load_scan(bad)


def test_handles_count_the_loops_of_a_surface():
    from data_schema.mesh import handles

    assert handles(trimesh.creation.icosphere(3).faces) == 0
    assert handles(trimesh.creation.torus(1.0, 0.3).faces) == 1
    open_sphere = trimesh.creation.icosphere(3)
    assert handles(open_sphere.faces[5:]) == 0          # a hole is a boundary loop, not a handle


def test_a_point_cloud_whose_touching_parts_were_joined_is_warned_about(body, shared_data, tmp_path):
    # FAUST tr_reg_027: hands together over the head, a foot against the standing knee; the surface
    # made of its points joins them (15 handles) and the landmarks went wrong (benchmarks/RESULTS.md)
    touching = trimesh.load(shared_data / "faust_dev" / "remeshed_10k" / "tr_reg_027.ply", process=False)
    for mesh, warned in ((body, False), (touching, True)):
        path = tmp_path / "cloud.ply"
        trimesh.PointCloud(mesh.vertices).export(path)
        scan = load_scan(path)
        assert any("handles: where body parts touch" in r for r in scan.report) == warned, scan.report


def test_touching_parts_of_a_point_cloud_are_cut_apart(shared_data, tmp_path, monkeypatch):
    # FAUST tr_reg_047: the left foot against the right knee. Screened Poisson closes one surface
    # around both, so along it the heel is 0.86 m from the knee instead of the mesh's 1.14 (through
    # the crotch); separate_contacts cuts the two apart again (1.12 m).
    import json

    import potpourri3d as pp3d
    from scipy.spatial import cKDTree

    from data_schema import reconstruct

    mesh = trimesh.load(shared_data / "faust_dev" / "remeshed_10k" / "tr_reg_047.ply", process=False)
    ids = json.loads((shared_data / "faust_dev" / "landmarks.json").read_text())["vertex_ids"]
    heel, knee = mesh.vertices[ids["l_heel"]], mesh.vertices[ids["r_knee"]]

    def heel_to_knee(vertices, faces):
        near = cKDTree(vertices).query([heel, knee])[1]
        return pp3d.MeshHeatMethodDistanceSolver(vertices, faces).compute_distance(near[0])[near[1]]

    on_mesh = heel_to_knee(mesh.vertices, mesh.faces)
    path = tmp_path / "cloud.ply"
    trimesh.PointCloud(mesh.vertices).export(path)
    separated = load_scan(path)
    assert any("cut apart where body parts touch" in r for r in separated.report), separated.report
    assert heel_to_knee(separated.vertices, separated.faces) > 0.9 * on_mesh
    # the premise: without the cut the surface joins them
    monkeypatch.setattr(reconstruct, "separate_contacts", lambda v, f, *rest: (v, f, ""))
    fused = load_scan(path)
    assert heel_to_knee(fused.vertices, fused.faces) < 0.8 * on_mesh


def test_an_unevenly_sampled_point_cloud_keeps_its_surface(shared_data, tmp_path):
    # TOSCA david0's vertices as points: an artist's mesh, dense on the face and hands, sparse on the trunk
    # and limbs (a depth camera's density falls off the same way). Trimmed at the cloud's median spacing,
    # 57% of the surface went (the sparse parts), leaving pieces taken for a single view in inches; at the
    # points' own spacing around each face the body stays whole.
    mesh_path = shared_data / "tosca" / "david0.ply"
    path = tmp_path / "cloud.ply"
    trimesh.PointCloud(trimesh.load(mesh_path, process=False).vertices).export(path)
    cloud, mesh = load_scan(path), load_scan(mesh_path)
    assert cloud.units == "cm" and "single_view" not in cloud.meta
    assert abs(cloud.area / mesh.area - 1.0) < 0.1, (cloud.area, mesh.area)
    assert not [line for line in cloud.report if line.startswith("warning:")], cloud.report
