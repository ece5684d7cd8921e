"""Reading the NPZ files bodycorr writes: every broken file is one InputError naming it."""
import numpy as np
import pytest

from data_schema.errors import CorruptFileError, MissingFileError, SchemaError
from data_schema.npz_files import reading_npz
from data_schema.shape_space import load_shape_space
from data_schema.template import load_template, save_template


def test_a_good_file_is_read(tmp_path):
    np.savez_compressed(tmp_path / "a.npz", x=np.arange(3))
    with reading_npz(tmp_path / "a.npz", "thing") as z:
        assert np.array_equal(z["x"], np.arange(3))


def test_missing_folder_truncated_foreign_and_incomplete_files(tmp_path):
    with pytest.raises(MissingFileError, match="thing file not found"):
        with reading_npz(tmp_path / "none.npz", "thing"):
            pass
    with pytest.raises(MissingFileError, match="is not a file"):
        with reading_npz(tmp_path, "thing"):
            pass
    np.savez_compressed(tmp_path / "a.npz", x=np.random.default_rng(0).normal(size=1000))
    data = (tmp_path / "a.npz").read_bytes()
    cases = {"truncated": data[: len(data) // 2], "zip_magic": b"PK\x03\x04garbage", "text": b"hello",
             "empty": b""}
    for name, content in cases.items():
        (tmp_path / f"{name}.npz").write_bytes(content)
        with pytest.raises(CorruptFileError, match=r"not a bodycorr thing file \(\w+"):
            with reading_npz(tmp_path / f"{name}.npz", "thing", error=CorruptFileError) as z:
                z["x"]
    with pytest.raises(SchemaError, match="KeyError"):  # a member the reader needs is missing
        with reading_npz(tmp_path / "a.npz", "thing") as z:
            z["header"]


def test_readers_of_templates_and_shape_spaces_use_it(tmp_path, default_template):
    path = save_template(default_template, tmp_path / "t.template.npz")
    cut = tmp_path / "cut.npz"
    cut.write_bytes(path.read_bytes()[:5000])
    with pytest.raises(SchemaError, match="not a bodycorr template file"):
        load_template(cut)
    with pytest.raises(SchemaError, match="not a bodycorr shape space file"):
        load_shape_space(cut)
    with pytest.raises(MissingFileError, match="shape space file not found"):
        load_shape_space(tmp_path / "none.npz")
