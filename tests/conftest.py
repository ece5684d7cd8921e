"""Fixtures shared by every test package.

``shared_data``: the research data folder (``BODYCORR_SHARED_DATA`` or ``<repo>/../shared/data``);
tests that use it are skipped, with the reason, when it is absent.
``default_template``: the template shipped with bodycorr.
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def shared_data_path() -> Path:
    """Where the shared research data is expected (it may not exist)."""
    env = os.environ.get("BODYCORR_SHARED_DATA")
    return Path(env) if env else (REPO.parent / "shared" / "data")


@pytest.fixture(scope="session")
def shared_data() -> Path:
    path = shared_data_path()
    if not path.is_dir():
        pytest.skip(f"shared research data not found at {path} "
                    "(set BODYCORR_SHARED_DATA to the folder holding faust_dev/, scape/, tosca/)")
    return path


@pytest.fixture(scope="session")
def default_template():
    from bodycorr.assets import default_template as load

    return load()
