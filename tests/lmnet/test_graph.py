import json

import pytest

from data_schema.errors import InputError
from lmnet.graph import PRESETS, load_graph


def test_presets_are_connected_and_named():
    for name in PRESETS:
        g = load_graph(name)
        assert g.name == name
        assert len(g.edges) >= 13


def test_paper_chains_the_limbs():
    names = set(map(tuple, map(sorted, load_graph("paper").edge_names)))
    for a, b in [("r_elbow", "r_shoulder"), ("r_elbow", "r_hand"), ("r_heel", "r_knee"), ("r_heel", "r_toe"),
                 ("crotch", "l_knee"), ("head", "l_shoulder")]:
        assert tuple(sorted((a, b))) in names


def test_json_edge_list(tmp_path):
    p = tmp_path / "g.json"
    edges = [["head", "crotch"]] + [["crotch", n] for n in ("r_shoulder", "r_elbow", "r_hand", "l_shoulder", "l_elbow",
                                                           "l_hand", "r_knee", "r_heel", "r_toe", "l_knee", "l_heel",
                                                           "l_toe")]
    p.write_text(json.dumps({"name": "star", "edges": edges}))
    g = load_graph(str(p))
    assert g.name == "star" and len(g.edges) == 13


def test_bad_graphs_raise_input_errors(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text(json.dumps({"edges": [["head", "nose"]]}))
    with pytest.raises(InputError, match="unknown landmark 'nose'"):
        load_graph(str(p))
    p.write_text(json.dumps({"edges": [["head", "crotch"]]}))
    with pytest.raises(InputError, match="not connected"):
        load_graph(str(p))
    with pytest.raises(InputError, match="not found"):
        load_graph(str(tmp_path / "missing.json"))
