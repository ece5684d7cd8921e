"""Landmark files, vertex-id tables, template records and landmark databases round-trip and validate."""
from __future__ import annotations

import json

import numpy as np
import pytest

from data_schema import errors, skeleton
from data_schema.database import open_database, shared_data_root, shared_database, write_manifest
from data_schema.landmark_io import read_landmarks, read_vertex_id_table, write_landmarks
from data_schema.landmarks import LANDMARK_NAMES, LR_PAIRS, MIRROR_PERMUTATION, as_array, front_direction
from data_schema.template import Template, load_template, save_template


@pytest.fixture(scope="module")
def faust():
    return shared_database("faust_dev/registrations")


def test_landmark_definition():
    assert len(LANDMARK_NAMES) == 14 and LANDMARK_NAMES[0] == "head" and LANDMARK_NAMES[-1] == "l_toe"
    assert np.array_equal(MIRROR_PERMUTATION[MIRROR_PERMUTATION], np.arange(14))
    assert len(LR_PAIRS) == 6
    assert skeleton.N_BONES == 17 and skeleton.N_JOINTS == 18
    assert skeleton.BONE_PARENTS[0] == -1
    assert all(skeleton.BONE_PARENTS[b] < b for b in range(1, 17))


@pytest.mark.parametrize("name", ["faust_dev/registrations", "scape", "tosca"])
def test_front_direction_convention_holds_on_real_sets(name):
    """U x R points out of the front: in most postures the toes lie in front of the heels."""
    db = shared_database(name)
    i = {n: k for k, n in enumerate(LANDMARK_NAMES)}
    ahead = []
    for item in db:
        p = item.landmarks
        f = front_direction(p)
        ahead += [np.dot(p[i["r_toe"]] - p[i["r_heel"]], f) > 0, np.dot(p[i["l_toe"]] - p[i["l_heel"]], f) > 0]
    assert np.mean(ahead) > 0.8


def test_landmark_file_round_trip(tmp_path):
    pts = np.random.default_rng(5).normal(0.0, 0.5, (len(LANDMARK_NAMES), 3))
    option = {"landmarks": {n: [0, 0, 0] for n in LANDMARK_NAMES}, "score": 1.0, "flip": [1, -1, 1]}
    path = write_landmarks(tmp_path / "lm.json", pts, "m", options=[option], meta={"a": 1})
    back, units, doc = read_landmarks(path)
    assert units == "m" and np.allclose(back, pts)
    assert doc["meta"] == {"a": 1} and doc["options"][0]["flip"] == [1, -1, 1]
    record = read_landmarks(path)  # a named record as well as a tuple
    assert record.units == "m" and np.allclose(record.points, pts) and record.document == doc


def test_landmark_file_errors(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(errors.CorruptFileError, match="bad.json: not valid JSON"):
        read_landmarks(p)
    p.write_text(json.dumps({"units": "m", "landmarks": {"head": [0, 0, 0]}}))
    with pytest.raises(errors.SchemaError, match="crotch"):
        read_landmarks(p)
    p.write_text(json.dumps({"units": "parsec", "landmarks": {n: [0, 0, 0] for n in LANDMARK_NAMES}}))
    with pytest.raises(errors.SchemaError, match="units"):
        read_landmarks(p)
    with pytest.raises(errors.LandmarkError, match="missing landmarks: crotch"):
        as_array({n: [0, 0, 0] for n in LANDMARK_NAMES if n != "crotch"})
    with pytest.raises(errors.MissingFileError):
        read_landmarks(tmp_path / "none.json")


def test_vertex_id_tables():
    root = shared_data_root()
    ids, units = read_vertex_id_table(root / "faust_dev" / "landmarks.json")
    assert ids.shape == (14,) and units == "m" and ids.max() < 6890
    ids, units = read_vertex_id_table(root / "tosca" / "david_landmarks.json")
    assert units == "cm"


def _toy_template():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(40, 3))
    f = np.array([[i, i + 1, i + 2] for i in range(38)])
    w = rng.random((40, 17))
    w /= w.sum(axis=1, keepdims=True)
    j = rng.normal(size=(18, 3))
    return Template(vertices=v, faces=f, landmark_ids=np.arange(14), joints=j, weights=w, name="toy",
                    meta={"source": "test"})


def test_template_round_trip(tmp_path):
    t = _toy_template()
    path = save_template(t, tmp_path / "toy.template.npz")
    u = load_template(path)
    for a in ("vertices", "faces", "landmark_ids", "joints", "weights"):
        assert np.array_equal(getattr(t, a), getattr(u, a))
    assert u.name == "toy" and u.meta["source"] == "test"


def test_template_validation(tmp_path):
    t = _toy_template()
    bad = t.weights.copy()
    bad[0] *= 2
    with pytest.raises(errors.SchemaError, match="sum to 1"):
        Template(vertices=t.vertices, faces=t.faces, landmark_ids=t.landmark_ids, joints=t.joints, weights=bad)
    with pytest.raises(errors.SchemaError, match="landmark_ids"):
        Template(vertices=t.vertices, faces=t.faces, landmark_ids=np.arange(13), joints=t.joints, weights=t.weights)
    (tmp_path / "x.template.npz").write_bytes(b"junk")
    with pytest.raises(errors.SchemaError, match="not a bodycorr template"):
        load_template(tmp_path / "x.template.npz")
    with pytest.raises(errors.MissingFileError):
        load_template(tmp_path / "none.template.npz")


def test_shared_databases_present_the_sets_without_copying():
    faust = shared_database("faust_dev/remeshed_10k")
    assert len(faust) == 50
    assert {it.meta["subject"] for it in faust} == {f"faust{k}" for k in range(5)}
    scape = shared_database("scape")
    assert len(scape) == 70
    tosca = shared_database("tosca")
    assert len(tosca) == 19 and tosca.units == "cm"
    # Landmarks of the registration and the remeshed scan coincide (same first 6890 vertices).
    reg = shared_database("faust_dev/registrations")
    assert np.allclose(reg["tr_reg_011"].landmarks, faust["tr_reg_011"].landmarks, atol=1e-6)
    # TOSCA heights in cm.
    h = np.linalg.norm(tosca[0].landmarks[0] - tosca[0].landmarks[9])  # head to right heel, cm
    assert 100 < h < 220
    sub = faust.subset(lambda it: it.meta["subject"] in ("faust3", "faust4"))
    assert len(sub) == 20
    assert len(reg + scape) == 120
    with pytest.raises(errors.InputError, match="unknown shared set"):
        shared_database("faust_dev/nothing")


def test_database_manifest_round_trip(tmp_path, faust):
    items = [{"id": it.id, "mesh": str(it.mesh), "landmarks": it.landmarks, "meta": dict(it.meta)}
             for it in list(faust)[:3]]
    write_manifest(tmp_path, items, units="m")
    db = open_database(tmp_path)
    assert db.ids == [it.id for it in list(faust)[:3]]
    assert np.allclose(db[1].landmarks, faust[1].landmarks)
    assert db[2].load_scan().n_vertices == 6890
    assert open_database("shared:scape").name == "scape"
    with pytest.raises(errors.MissingFileError, match="no manifest.json"):
        open_database(tmp_path / "nothing")
    (tmp_path / "manifest.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(errors.SchemaError, match="landmark_db"):
        open_database(tmp_path)
