"""Handedness from the surface: true labellings score positive, mirrored ones negative."""
from scipy.spatial import cKDTree

from data_schema.database import shared_database
from data_schema.landmarks import MIRROR_PERMUTATION
from lmnet.chirality import chirality


def test_chirality_tells_bodies_from_mirror_images():
    for name in ("faust_dev/registrations", "scape"):
        db = shared_database(name)
        for item in list(db)[::7]:
            scan = item.load_scan()
            lm = item.landmarks_m
            _, vid = cKDTree(scan.vertices).query(lm)
            n = scan.normals[vid]
            assert chirality(lm, n) > 0.2, item.id
            assert chirality(lm[MIRROR_PERMUTATION], n[MIRROR_PERMUTATION]) < -0.2, item.id
