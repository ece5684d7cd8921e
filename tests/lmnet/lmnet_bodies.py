"""Bodies with known landmarks for the landmark-placement tests (tests/lmnet/test_extremes.py,
test_limbs.py): the shipped synthetic demo body and a real FAUST body."""
from data_schema.landmark_io import read_landmarks
from data_schema.scan import load_scan


def demo_body():
    """The shipped synthetic demo body (made by bodycorr's generator) and its known landmarks."""
    from bodycorr.assets import demo_scan_paths

    path, _ = demo_scan_paths()
    truth, _, _ = read_landmarks(path.parent / "demo_scan.landmarks.json")
    return load_scan(path), truth


def faust_body(name: str = "tr_reg_047"):
    """A FAUST registration (default tr_reg_047) and its landmarks (meters)."""
    from data_schema.database import shared_database

    item = shared_database("faust_dev/registrations")[name]
    return item.load_scan(), item.landmarks_m
