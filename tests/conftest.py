"""Fixtures shared by every test package.

``shared_data``: the research data folder (``BODYCORR_SHARED_DATA`` or ``<repo>/../shared/data``,
found by :func:`data_schema.database.shared_data_root`). Without it, every test that needs it is
skipped with one reason: those that take the ``shared_data`` fixture, and those that fail because
they read the missing folder (through ``shared_database``, ``shared:`` names, or a path inside it),
see :func:`pytest_runtest_makereport`.
``default_template``: the template shipped with bodycorr.
``faust_ids``, ``faust_template``: FAUST's 14 landmark vertex ids and a template rigged from a FAUST
registration (for the fitting tests and ``bodycorr fit``'s).
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


def shared_data_path() -> Path:
    """Where the shared research data is, or, when it is absent, where it was looked for first."""
    from data_schema.database import shared_data_root
    from data_schema.errors import MissingFileError

    try:
        return shared_data_root()
    except MissingFileError as e:
        return Path(e.path)


def have_shared_data() -> bool:
    from data_schema.database import shared_data_root
    from data_schema.errors import MissingFileError

    try:
        shared_data_root()
    except MissingFileError:
        return False
    return True


def _skip_reason() -> str:
    return (f"shared research data not found at {shared_data_path()} "
            "(set BODYCORR_SHARED_DATA to the folder holding faust_dev/, scape/, tosca/)")


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not have_shared_data():
        pytest.skip(_skip_reason())
    return shared_data_path()


def _reads_missing_data(exc: BaseException) -> bool:
    """True if ``exc`` says that the (absent) research data could not be read."""
    from data_schema.database import SHARED_DATA_MISSING
    from data_schema.errors import MissingFileError

    if isinstance(exc, MissingFileError) and exc.problem == SHARED_DATA_MISSING:
        return True
    where = getattr(exc, "filename", None) or getattr(exc, "path", None)
    if not where:
        return False
    root = shared_data_path().absolute()
    p = Path(os.fsdecode(where)).absolute()
    return p == root or root in p.parents


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """Without the research data, a test (or fixture) that fails because it reads that data is
    reported as skipped with the one reason, like the tests that take ``shared_data``; any other
    failure stays a failure."""
    outcome = yield
    report = outcome.get_result()
    if report.failed and call.excinfo is not None and not have_shared_data() \
            and _reads_missing_data(call.excinfo.value):
        report.outcome = "skipped"
        report.longrepr = (str(item.path), item.location[1] or 0, f"Skipped: {_skip_reason()}")


@pytest.fixture(scope="session")
def default_template():
    from bodycorr.assets import default_template as load

    return load()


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
