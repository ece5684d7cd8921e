"""Atomic writes: the target is either untouched or complete, whatever the writer does."""
import json

import numpy as np
import pytest
import trimesh

from data_schema.atomic import atomic_path, write_json, write_text


def test_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "report.json"
    write_json(target, {"ok": 1})
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text('{"half": ')
            raise RuntimeError("killed mid-write")
    assert json.loads(target.read_text()) == {"ok": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.json"]


def test_format_picking_writers_write_the_target_itself(tmp_path):
    # numpy appends ".npz" and trimesh picks the format from the name: the temporary file keeps the suffix
    with atomic_path(tmp_path / "sub" / "a.npz") as tmp:
        np.savez(tmp, x=np.arange(3))
    assert np.array_equal(np.load(tmp_path / "sub" / "a.npz")["x"], np.arange(3))
    with atomic_path(tmp_path / "m.ply") as tmp:
        trimesh.creation.box().export(tmp)
    assert len(trimesh.load(tmp_path / "m.ply").faces) == 12
    write_text(tmp_path / "t.md", "é\n", fsync=True)
    assert (tmp_path / "t.md").read_text(encoding="utf-8") == "é\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.ply", "sub", "t.md"]
    assert [p.name for p in (tmp_path / "sub").iterdir()] == ["a.npz"]
