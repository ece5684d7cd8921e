"""The Section 7.1 experiment (training sets varying shape / posture / both), end to end and small."""
from __future__ import annotations

import json

import numpy as np
import pytest


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    from bodycorr.experiments import training_sets
    from bodycorr.pipeline import PipelineOptions
    from bodycorr.synth import synthesize
    from data_schema.database import open_database

    root = tmp_path_factory.mktemp("sets")
    synthesize(1, root / "test_db", seed=11, variation="both", progress=False)
    test = open_database(root / "test_db")
    # small and quick: the stages and their bookkeeping are under test, not the accuracy
    opts = PipelineOptions(max_options=1, posture={"nn_rounds": 2}, shape={"max_rounds": 4})
    res = training_sets(test, root / "out", n=3, seed=3, options=opts, picture=False, progress=False)
    return root, test, res, opts


def test_three_training_sets_trained_and_evaluated(experiment):
    from data_schema.database import open_database
    from lmnet import LandmarkModel

    root, test, res, _ = experiment
    assert list(res) == ["shape", "posture", "both"]
    metas = {}
    for v in res:
        db = open_database(root / "out" / v / "db")
        assert len(db) == 3
        metas[v] = [it.meta for it in db]
        model = LandmarkModel.load(root / "out" / v / "model.lmnet.npz")
        assert f"--variation {v}" in model.info_["database"]
        s = res[v]["summary"]
        assert s["n_results"] == 1 == s["n_items"]
        assert np.isfinite(s["shape_distance_mm"]["mean"]) and s["shape_distance_mm"]["mean"] > 0
        assert (root / "out" / v / "eval" / "evaluation.json").exists()
    # the sets vary what they say: every shape item a new subject in a standard standing posture;
    # the posture items in as many different postures of the library
    from bodycorr.synth.population import STANDARD_POSTURES

    assert len({m["subject"] for m in metas["shape"]}) == 3
    assert {m["pose"] for m in metas["shape"]} <= set(STANDARD_POSTURES)
    assert len({m["pose"] for m in metas["posture"]}) == 3
    md = (root / "out" / "training_sets.md").read_text()
    assert "| success rate |" in md and "| shape | posture | both |" in md.replace("| | ", "| ")
    doc = json.loads((root / "out" / "training_sets.json").read_text())
    assert set(doc["results"]) == {"shape", "posture", "both"}


def test_rerun_resumes_without_redoing(experiment):
    from bodycorr.experiments import training_sets

    root, test, res, opts = experiment
    model = root / "out" / "both" / "model.lmnet.npz"
    before = model.stat().st_mtime_ns
    again = training_sets(test, root / "out", n=3, seed=3, variations=("both",), options=opts, picture=False,
                          progress=False)
    assert model.stat().st_mtime_ns == before
    assert again["both"]["summary"]["shape_distance_mm"] == res["both"]["summary"]["shape_distance_mm"]
