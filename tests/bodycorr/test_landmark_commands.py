"""The train / landmarks / evaluate-landmarks commands on a small database of real bodies."""
import json

import numpy as np
import pytest

from bodycorr.cli import main
from bodycorr.model_assets import default_model_path
from data_schema.database import open_database, write_manifest
from data_schema.landmark_io import read_landmarks


@pytest.fixture(scope="module")
def faust(shared_data):
    """FAUST registrations (real bodies, read in place from the shared data)."""
    from data_schema.database import shared_database
    return shared_database("faust_dev/registrations", root=shared_data)


@pytest.fixture(scope="module")
def tiny_db(faust, tmp_path_factory):
    """Six FAUST registrations as a database folder in centimeters (exercises unit handling)."""
    import trimesh
    root = tmp_path_factory.mktemp("db")
    (root / "meshes").mkdir()
    items = []
    for item in [faust[f"tr_reg_{k:03d}"] for k in (0, 11, 22, 33, 44, 15)]:
        scan = item.load_scan()
        mesh = f"meshes/{item.id}.ply"
        trimesh.Trimesh(scan.vertices * 100.0, scan.faces, process=False).export(root / mesh)
        items.append({"id": item.id, "mesh": mesh, "landmarks": item.landmarks_m * 100.0, "meta": item.meta})
    write_manifest(root, items, units="cm")
    return root


def test_train_predict_evaluate(tiny_db, tmp_path, capsys):
    model = tmp_path / "tiny.lmnet.npz"
    assert main(["train", str(tiny_db), "--out", str(model), "--samples", "200", "--graph", "tree", "-q"]) == 0
    assert model.is_file()
    scan = tiny_db / "meshes" / "tr_reg_015.ply"
    out = tmp_path / "lm.json"
    assert main(["landmarks", str(scan), "--model", str(model), "--out", str(out), "-q"]) == 0
    points, units, doc = read_landmarks(out)
    assert units == "cm"
    assert len(doc["options"]) == 8
    assert doc["options"][0]["landmarks"] == doc["landmarks"]
    assert {tuple(o["flip"]) for o in doc["options"]} == {(a, b, c) for a in (1, -1) for b in (1, -1) for c in (1, -1)}
    truth = open_database(tiny_db)["tr_reg_015"].landmarks  # cm, this mesh was in the training set
    assert np.linalg.norm(points - truth, axis=1).mean() < 10.0
    ev = tmp_path / "ev"
    assert main(["evaluate-landmarks", str(tiny_db), "--model", str(model), "--out", str(ev), "-q"]) == 0
    res = json.loads((ev / "landmark_eval.json").read_text())
    assert res["n_meshes"] == 6 and set(res["best"]) == set(res["auto"])
    assert res["summary"]["best_mean_mm"] <= res["summary"]["auto_mean_mm"] + 1e-9
    assert "| head |" in (ev / "landmark_eval.md").read_text()
    # the automatic option's landmarks are kept, in meters, and reproduce its errors
    row = next(r for r in res["items"] if r["id"] == "tr_reg_015")
    err = np.linalg.norm(np.array(row["auto_landmarks_m"]) - truth / 100.0, axis=1) * 1000.0
    assert np.allclose(err, row["auto_errors_mm"], atol=0.05)


def test_landmarks_without_model(tiny_db, tmp_path, capsys):
    out = tmp_path / "lm.json"
    code = main(["landmarks", str(tiny_db / "meshes" / "tr_reg_000.ply"), "--out", str(out), "-q"])
    if default_model_path().is_file():
        assert code == 0 and out.is_file()
    else:
        assert code == 2
        assert "ships no default landmark model" in capsys.readouterr().err


def test_bad_inputs_exit_2(tmp_path, capsys):
    assert main(["train", str(tmp_path), "--out", str(tmp_path / "m.npz"), "-q"]) == 2
    assert "manifest.json" in capsys.readouterr().err
    assert main(["landmarks", str(tmp_path / "no.ply"), "--model", str(tmp_path / "no.npz"),
                 "--out", str(tmp_path / "x.json"), "-q"]) == 2
    assert "not found" in capsys.readouterr().err


def test_database_specs_join_and_filter():
    from bodycorr.landmark_eval import open_database_spec
    from data_schema.errors import InputError
    db = open_database_spec("shared:faust_dev/registrations@subject=faust3,faust4+shared:scape")
    assert len(db) == 20 + 70
    assert {it.meta["subject"] for it in db} == {"faust3", "faust4", "scape"}
    with pytest.raises(InputError, match="keeps no mesh"):
        open_database_spec("shared:scape@subject=nobody")
