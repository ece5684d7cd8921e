"""Scans as they come, through the commands: a FAUST body given as a point cloud gets its landmarks,
a body of impossible size is one clear error with a hint to --units, and --help names the inputs."""
from __future__ import annotations


import numpy as np
import pytest
import trimesh

from bodycorr.cli import main as cli_main
from bodycorr.evaluation import is_mirrored
from data_schema.landmark_io import read_landmarks, read_vertex_id_table


@pytest.fixture(scope="module")
def faust(shared_data):
    m = trimesh.load(shared_data / "faust_dev" / "remeshed_10k" / "tr_reg_013.ply", process=False,
                     maintain_order=True)
    ids, _ = read_vertex_id_table(shared_data / "faust_dev" / "landmarks.json")
    return m, np.asarray(m.vertices)[ids]


def test_landmarks_on_a_point_cloud_of_a_real_body(faust, tmp_path, capsys):
    body, truth = faust
    cloud = tmp_path / "cloud.xyz"
    np.savetxt(cloud, body.vertices * 1000)  # millimetres, no normals
    out = tmp_path / "lm.json"
    assert cli_main(["landmarks", str(cloud), "--out", str(out), "-q"]) == 0, capsys.readouterr().err
    points, units, doc = read_landmarks(out)
    assert units == "mm"
    found = points * 0.001
    err = np.linalg.norm(found - truth, axis=1)
    # The shipped model's mean on FAUST meshes is 3.3 cm; the surface made of the points is as good.
    assert err.mean() < 0.06 and not is_mirrored(found, truth), err
    # vertex_ids name the input points (the ones nearest the landmarks).
    ids = np.asarray(doc["meta"]["vertex_ids"] if "meta" in doc else doc["vertex_ids"])
    assert ids.max() < len(body.vertices)
    assert np.percentile(np.linalg.norm(body.vertices[ids] - found, axis=1), 50) < 0.02


@pytest.mark.parametrize("height", [0.5, 7.0])
def test_a_body_of_impossible_size_is_one_line_and_exit_2(faust, tmp_path, capsys, height):
    body, _ = faust
    scaled = body.copy()
    scaled.apply_scale(height / np.ptp(body.vertices, axis=0).max())
    path = tmp_path / f"body_{height:g}.ply"
    scaled.export(path)
    for argv in (["landmarks", str(path), "--out", str(tmp_path / "lm.json")],
                 ["correspond", str(path), "--out", str(tmp_path / "c")]):
        assert cli_main(argv + ["-q"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "--units" in err and "Traceback" not in err, err
    assert not (tmp_path / "c").exists()


def test_help_names_the_accepted_inputs(capsys):
    from data_schema.scan import SCAN_SUFFIXES

    for cmd in ("correspond", "landmarks", "fit", "batch"):
        with pytest.raises(SystemExit):
            cli_main([cmd, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        words = SCAN_SUFFIXES if cmd == "batch" else (
            "PLY", "OBJ", "OFF", "STL", "GLB", "glTF", "XYZ", "PCD", "point cloud")
        for word in words:
            assert word in text, (cmd, word)


def test_a_turned_point_cloud_fits_like_the_upright_mesh(faust, tmp_path):
    """The same FAUST body as an upright mesh and as a point cloud turned by a random rotation (no
    faces, no normals): both fits put every template vertex within a few centimetres of each other."""
    from scipy.spatial.transform import Rotation

    from bodycorr.pipeline import correspond

    mesh, _ = faust
    R = Rotation.random(random_state=7).as_matrix()
    cloud = tmp_path / "turned.ply"
    trimesh.PointCloud(np.asarray(mesh.vertices) @ R.T).export(cloud)
    upright = correspond(mesh)
    turned = correspond(cloud)
    assert any("reconstructed" in line for line in turned.report()["scan_repairs"])
    back = turned.fitted_vertices @ R                       # into the upright frame
    d = np.linalg.norm(back - upright.fitted_vertices, axis=1)
    assert np.median(d) < 0.02 and d.mean() < 0.03, (np.median(d), d.mean())
