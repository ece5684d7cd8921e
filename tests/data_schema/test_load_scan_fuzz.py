"""Property-based tests: random malformed meshes fed to load_scan / scan_from_arrays.

Whatever the bytes or arrays, only an InputError (with a message naming the input) may escape, and
whatever loads is a valid Scan (finite float64 vertices, in-range int64 faces, unit normals).
"""
from __future__ import annotations

import struct

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from data_schema import errors, load_scan, scan_from_arrays

FUZZ = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                         HealthCheck.too_slow])

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
coords = st.one_of(st.floats(-3.0, 3.0), floats, st.sampled_from([0.0, 1e300, -1e300, 1e-300]))


def assert_valid(scan) -> None:
    v, f = scan.vertices, scan.faces
    assert v.dtype == np.float64 and v.ndim == 2 and v.shape[1] == 3 and np.isfinite(v).all()
    assert f.dtype == np.int64 and f.ndim == 2 and f.shape[1] == 3 and len(f) > 0
    assert f.min() >= 0 and f.max() < len(v)
    assert np.allclose(np.linalg.norm(scan.normals, axis=1), 1.0)
    assert scan.units in ("m", "cm", "mm", "in")


def check(call, name: str):
    try:
        scan = call()
    except errors.InputError as e:
        # The message names the input (a units argument that is not a unit is about the argument).
        assert str(e).strip() and (name in str(e) or str(e).startswith("unknown units")), str(e)
        return None
    assert_valid(scan)
    return scan


def _body(scale=1.0):
    """A small closed body-sized mesh (a capsule 1.7 m tall), vertices times ``scale``."""
    m = trimesh.creation.capsule(height=1.4, radius=0.15, count=[8, 8])
    return m.vertices * scale, np.asarray(m.faces)


@FUZZ
@given(v=hnp.arrays(np.float64, st.tuples(st.integers(0, 40), st.integers(0, 4)), elements=coords),
       f=hnp.arrays(np.int64, st.tuples(st.integers(0, 40), st.integers(0, 5)), elements=st.integers(-5, 60)))
# found by the fuzzer: the extent's tolerance squared overflowed a Python float (OverflowError)
@example(v=np.array([[0.0, 1.3407807929942597e166, 1.3407807929942597e166]] + [[1.3407807929942597e166] * 3]),
         f=np.array([[0, 1, 1]]))
def test_random_arrays_only_raise_input_errors(v, f):
    check(lambda: scan_from_arrays(v, f, path="fuzz-arrays"), "fuzz-arrays")


@FUZZ
@given(data=st.data())
def test_damaged_bodies_only_raise_input_errors(data):
    """A valid body with NaNs, faces out of range, collapsed vertices, odd units, float/ragged faces."""
    v, f = _body(data.draw(st.sampled_from([1.0, 100.0, 1000.0, 1e-4, 1e6])))
    v, f = v.copy(), f.copy()
    kind = data.draw(st.sampled_from(["nan", "range", "collapse", "float_faces", "lists", "units", "dup", "none"]))
    rows = data.draw(st.lists(st.integers(0, len(v) - 1), min_size=1, max_size=5))
    units = "auto"
    if kind == "nan":
        v[rows, data.draw(st.integers(0, 2))] = data.draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    elif kind == "range":
        f[data.draw(st.integers(0, len(f) - 1)), 0] = data.draw(st.sampled_from([-1, len(v), 10**12]))
    elif kind == "collapse":
        v[:] = v[0]  # every face has zero area
    elif kind == "float_faces":
        f = f.astype(float)
        f[0, 0] = data.draw(st.sampled_from([np.nan, 0.5, np.inf, 1e30]))
    elif kind == "lists":
        f = [list(t) for t in f] + [[0, 1]]  # a ragged face list
    elif kind == "units":
        units = data.draw(st.sampled_from(["parsec", "", "M", "inch", None]))
    elif kind == "dup":
        f = np.concatenate([f, f[:, ::-1]])
    check(lambda: scan_from_arrays(v, f, units=units, path="fuzz-body"), "fuzz-body")


def _xyz(p) -> str:
    return " ".join(repr(float(c)) for c in p)


def _ascii_ply(v, f) -> bytes:
    head = (f"ply\nformat ascii 1.0\nelement vertex {len(v)}\nproperty float x\nproperty float y\nproperty float z\n"
            f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n")
    body = "".join(f"{_xyz(p)}\n" for p in v) + "".join(f"3 {a} {b} {c}\n" for a, b, c in f)
    return (head + body).encode()


def _obj(v, f) -> bytes:
    return ("".join(f"v {_xyz(p)}\n" for p in v) + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in f)).encode()


def _off(v, f) -> bytes:
    return (f"OFF\n{len(v)} {len(f)} 0\n" + "".join(f"{_xyz(p)}\n" for p in v)
            + "".join(f"3 {a} {b} {c}\n" for a, b, c in f)).encode()


def _binary_ply(v, f) -> bytes:
    head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(v)}\nproperty float x\nproperty float y\n"
            f"property float z\nelement face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n").encode()
    body = b"".join(struct.pack("<3f", *p) for p in v) + b"".join(struct.pack("<B3i", 3, *t) for t in f)
    return head + body


def _stl(v, f) -> bytes:
    m = trimesh.Trimesh(v, f, process=False)
    return m.export(file_type="stl")


WRITERS = {".ply": _ascii_ply, ".obj": _obj, ".off": _off, ".stl": _stl, ".bply": _binary_ply}


@FUZZ
@given(data=st.data())
def test_damaged_files_only_raise_input_errors(data, tmp_path_factory):
    """Valid files of every format, then truncated, overwritten with random bytes, given bad numbers."""
    fmt = data.draw(st.sampled_from(sorted(WRITERS)))
    scale = data.draw(st.sampled_from([1.0, 100.0, 1e-5]))
    v, f = _body(scale)
    v, f = v.copy(), f.copy()
    damage = data.draw(st.sampled_from(["truncate", "bytes", "nan", "range", "none"]))
    if damage == "nan":
        v[data.draw(st.integers(0, len(v) - 1)), 1] = data.draw(st.sampled_from([np.nan, np.inf]))
    if damage == "range" and fmt != ".stl":
        f[data.draw(st.integers(0, len(f) - 1)), 2] = data.draw(st.sampled_from([len(v) + 3, -7]))
    raw = WRITERS[fmt](v, f)
    if damage == "truncate":
        raw = raw[: data.draw(st.integers(0, len(raw) - 1))]
    elif damage == "bytes":
        start = data.draw(st.integers(0, len(raw) - 1))
        junk = data.draw(st.binary(min_size=1, max_size=64))
        raw = raw[:start] + junk + raw[start + len(junk):]
    suffix = ".ply" if fmt == ".bply" else fmt
    path = tmp_path_factory.mktemp("fuzz") / f"fuzzed{suffix}"
    path.write_bytes(raw)
    scan = check(lambda: load_scan(path), "fuzzed")
    if damage == "none" and scale != 1e-5:
        assert scan is not None  # an undamaged body loads (1e-5: 17 micrometres tall is a UnitsError)


@FUZZ
@given(raw=st.binary(max_size=2000), suffix=st.sampled_from([".ply", ".obj", ".off", ".stl"]),
       header=st.sampled_from([b"", b"ply\n", b"ply\nformat ascii 1.0\n", b"OFF\n", b"solid x\n", b"v 0 0 0\n",
                               b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
                               b"end_header\n"]))
def test_random_bytes_only_raise_input_errors(raw, suffix, header, tmp_path_factory):
    path = tmp_path_factory.mktemp("bytes") / f"random{suffix}"
    path.write_bytes(header + raw)
    check(lambda: load_scan(path), "random")


def test_fuzz_helpers_make_loadable_bodies(tmp_path):
    """The writers above produce files that load (so the damage, not the writer, is what is tested)."""
    v, f = _body()
    for fmt, write in WRITERS.items():
        p = tmp_path / ("b.ply" if fmt == ".bply" else f"b{fmt}")
        p.write_bytes(write(v, f))
        scan = load_scan(p)
        assert_valid(scan)
        assert scan.units == "m" and len(scan.faces) >= len(f) - 2
    with pytest.raises(errors.InputError):
        scan_from_arrays(v, f, units="parsec")
