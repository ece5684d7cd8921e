"""bodycorr's data layer: formats, I/O, validation, the 14 landmarks, template and result records."""
from . import skeleton
from .errors import InputError
from .landmark_io import LandmarkFile, read_landmarks, read_vertex_id_table, write_landmarks
from .landmarks import LANDMARK_NAMES, N_LANDMARKS
from .scan import Scan, load_scan, scan_from_arrays
from .template import Template, load_template, save_template

__all__ = [
    "InputError", "LANDMARK_NAMES", "LandmarkFile", "N_LANDMARKS", "Scan", "Template", "load_scan", "load_template",
    "read_landmarks", "read_vertex_id_table", "save_template", "scan_from_arrays", "skeleton", "write_landmarks",
]
