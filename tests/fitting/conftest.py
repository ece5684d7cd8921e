"""Fixtures of the fitting tests: a FAUST scan and its posture fit (the FAUST template is in tests/conftest.py)."""
from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def faust_scan(shared_data):
    """Another subject (1) in another pose (5), independently remeshed (~10k vertices)."""
    from data_schema.scan import load_scan

    return load_scan(shared_data / "faust_dev/remeshed_10k/tr_reg_015.ply")


@pytest.fixture(scope="session")
def faust_posture(faust_template, faust_scan, faust_ids):
    from fitting import fit_posture

    return fit_posture(faust_template, faust_scan, faust_scan.vertices[faust_ids])
