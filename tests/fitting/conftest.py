"""Fixtures of the fitting tests: a template rigged from a FAUST registration, and FAUST scans."""
from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="session")
def faust_ids(shared_data):
    from data_schema.landmark_io import read_vertex_id_table

    ids, _ = read_vertex_id_table(shared_data / "faust_dev/landmarks.json")
    return ids


@pytest.fixture(scope="session")
def faust_template(shared_data, faust_ids):
    """Subject 0, pose 0 of FAUST, rigged automatically by fitting.rig."""
    import trimesh

    from fitting import template_from_mesh

    m = trimesh.load(shared_data / "faust_dev/registrations/tr_reg_000.ply", process=False)
    return template_from_mesh(np.asarray(m.vertices), np.asarray(m.faces), faust_ids, name="faust000")


@pytest.fixture(scope="session")
def faust_scan(shared_data):
    """Another subject (1) in another pose (5), independently remeshed (~10k vertices)."""
    from data_schema.scan import load_scan

    return load_scan(shared_data / "faust_dev/remeshed_10k/tr_reg_015.ply")


@pytest.fixture(scope="session")
def faust_posture(faust_template, faust_scan, faust_ids):
    from fitting import fit_posture

    return fit_posture(faust_template, faust_scan, faust_scan.vertices[faust_ids])
