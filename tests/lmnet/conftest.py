import os

import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")


@pytest.fixture(scope="session")
def faust():
    """FAUST registrations (real bodies, read in place from ../shared/data)."""
    from data_schema.database import shared_database
    return shared_database("faust_dev/registrations")


@pytest.fixture(scope="session")
def small_params():
    """Small feature parameters so the tests run in seconds (decimated to 3000 vertices)."""
    from lmnet import FeatureParams
    return FeatureParams(n_samples=250, max_vertices=3000)


@pytest.fixture(scope="session")
def feature_cache():
    from lmnet import FeatureCache
    return FeatureCache()


@pytest.fixture(scope="session")
def trained(faust, small_params, feature_cache):
    """A model trained on 20 FAUST meshes of subjects 0-3 (every other pose), small features.

    Subject 4 is held out for testing."""
    from lmnet import LandmarkModel
    train = faust.subset(lambda it: it.meta["subject"] != "faust4" and int(it.id[-1]) % 2 == 0)
    model = LandmarkModel(graph="paper", features=small_params, n_candidates=40)
    return model.fit(train, cache=feature_cache)
