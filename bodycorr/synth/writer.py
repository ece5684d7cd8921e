"""Byte-deterministic writers for synthetic items: binary PLY meshes and NPZ template maps.

``numpy.savez`` stamps every member of the zip with the current time, so two runs with the same
seed would differ in bytes; :func:`save_npz` writes the same arrays with a fixed timestamp.
Meshes go through trimesh's PLY exporter (float32 vertices, int32 faces, no attributes).
All files are written to a temporary name and renamed (atomic).
"""
from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np

from data_schema.atomic import write_bytes

_EPOCH = (1980, 1, 1, 0, 0, 0)


def ply_bytes(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    """A binary little-endian PLY of a triangle mesh (float32 vertices)."""
    import trimesh

    m = trimesh.Trimesh(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64), process=False)
    return trimesh.exchange.ply.export_ply(m, encoding="binary", vertex_normal=False, include_attributes=False)


def save_ply(path: str | Path, vertices: np.ndarray, faces: np.ndarray) -> Path:
    """Write a binary PLY atomically."""
    return write_bytes(Path(path), ply_bytes(vertices, faces))


def npz_bytes(**arrays: np.ndarray) -> bytes:
    """A compressed NPZ (readable by ``numpy.load``) with fixed member timestamps."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name in arrays:
            member = io.BytesIO()
            np.lib.format.write_array(member, np.ascontiguousarray(arrays[name]), allow_pickle=False)
            info = zipfile.ZipInfo(name + ".npy", date_time=_EPOCH)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, member.getvalue())
    return buf.getvalue()


def save_npz(path: str | Path, **arrays: np.ndarray) -> Path:
    """Write a deterministic compressed NPZ atomically."""
    return write_bytes(Path(path), npz_bytes(**arrays))
