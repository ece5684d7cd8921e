"""Result folders (issue 14): atomic, marked, never replacing a folder bodycorr did not write; the
report schema stays open; outputs get the user's umask; shape distances are read in meters."""
import os
import stat

import pytest

from data_schema.atomic import write_json
from data_schema.errors import InputError, SchemaError
from data_schema.result_folder import (MARKER, check_output_file, check_output_folder, inside, is_bodycorr_folder,
                                       read_report, remove_folder, shape_distance_m, writing)


def _report(**extra):
    return {"format": "bodycorr-fit-report", "version": 1, "units": "cm", "shape_distance": 0.3, **extra}


def test_a_result_is_renamed_into_place_with_its_marker(tmp_path):
    out = tmp_path / "res"
    with writing(out, "fit") as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith("res.tmp-") and (tmp / MARKER).is_file()
        write_json(tmp / "report.json", _report())
        assert not out.exists()  # nothing that looks finished before the end
    assert is_bodycorr_folder(out) and sorted(p.name for p in tmp_path.iterdir()) == ["res"]


def test_a_failed_write_leaves_nothing_and_the_old_result_alone(tmp_path):
    out = tmp_path / "res"
    with writing(out, "fit") as tmp:
        write_json(tmp / "report.json", _report(n=1))
    with pytest.raises(RuntimeError):
        with writing(out, "fit", overwrite=True) as tmp:
            write_json(tmp / "report.json", _report(n=2))
            raise RuntimeError("killed")
    assert read_report(out)["n"] == 1 and sorted(p.name for p in tmp_path.iterdir()) == ["res"]


def test_user_folders_are_never_replaced(tmp_path):
    mydocs = tmp_path / "mydocs"
    (mydocs / "sub").mkdir(parents=True)
    (mydocs / "important.txt").write_text("keep")
    (mydocs / "sub" / "thesis.tex").write_text("keep too")
    for overwrite in (False, True):
        with pytest.raises(InputError, match="bodycorr did not write"):
            check_output_folder(mydocs, overwrite=overwrite)
        with pytest.raises(InputError, match="bodycorr did not write"):
            with writing(mydocs, "correspond", overwrite=overwrite):
                pass
    assert not remove_folder(mydocs)
    assert (mydocs / "important.txt").read_text() == "keep" and (mydocs / "sub" / "thesis.tex").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mydocs"]  # no temporary folder left either


def test_a_bodycorr_result_is_replaced_only_with_overwrite(tmp_path):
    out = tmp_path / "res"
    with writing(out, "fit") as tmp:
        write_json(tmp / "report.json", _report(n=1))
    with pytest.raises(InputError, match="--overwrite"):
        check_output_folder(out)
    with writing(out, "fit", overwrite=True) as tmp:
        write_json(tmp / "report.json", _report(n=2))
    assert read_report(out)["n"] == 2 and sorted(p.name for p in tmp_path.iterdir()) == ["res"]
    empty = tmp_path / "empty"
    empty.mkdir()
    check_output_folder(empty)  # an empty folder is as good as none
    batch = tmp_path / "batch"
    with writing(batch, "batch") as tmp:
        write_json(tmp / "manifest.json", {"scans": []})
    with pytest.raises(InputError, match="does not replace"):  # one scan's result never replaces a batch
        check_output_folder(batch, overwrite=True)


def test_a_publish_race_keeps_a_user_folder(tmp_path):
    out = tmp_path / "res"
    with pytest.raises(InputError):
        with writing(out, "fit"):
            out.mkdir()
            (out / "photo.jpg").write_bytes(b"x")  # appeared while bodycorr was working
    assert (out / "photo.jpg").read_bytes() == b"x"


def test_output_paths_that_are_files_or_under_files(tmp_path):
    f = tmp_path / "file.txt"
    f.write_text("x")
    with pytest.raises(InputError, match="is a file"):
        check_output_folder(f)
    with pytest.raises(InputError, match="which is a file"):
        check_output_folder(f / "sub")
    with pytest.raises(InputError, match="is a folder"):
        check_output_file(tmp_path)
    with pytest.raises(InputError, match="which is a file"):
        check_output_file(f / "lm.json")
    with pytest.raises(InputError, match="longer than"):
        check_output_folder(tmp_path / ("x" * 250))
    assert f.read_text() == "x"


def test_outputs_follow_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        with writing(tmp_path / "res", "fit") as tmp:
            write_json(tmp / "report.json", _report())
        out = tmp_path / "res"
        assert stat.S_IMODE(out.stat().st_mode) == 0o755
        assert stat.S_IMODE((out / "report.json").stat().st_mode) == 0o644
        assert stat.S_IMODE((out / MARKER).stat().st_mode) == 0o644
        os.umask(0o077)
        write_json(tmp_path / "private.json", {})
        assert stat.S_IMODE((tmp_path / "private.json").stat().st_mode) == 0o600
    finally:
        os.umask(old)


def test_report_schema_types_known_keys_and_stays_open(tmp_path):
    d = tmp_path / "r"
    d.mkdir()
    write_json(d / "report.json", _report(surface_distance_mm={"mean": 1.2}, collapsed_faces=3))
    assert read_report(d)["collapsed_faces"] == 3  # new measures need no schema change
    write_json(d / "report.json", _report(shape_distance="far"))
    with pytest.raises(SchemaError, match="shape_distance"):
        read_report(d)
    (d / "report.json").write_text('{"format": "bodycorr-fit-report", "version": 1, "units": "m", "x": NaN}')
    with pytest.raises(InputError, match="NaN"):
        read_report(d)


def test_shape_distance_in_scan_units_is_converted_to_meters():
    assert shape_distance_m({"shape_distance": 0.3, "units": "cm"}) == pytest.approx(0.003)
    assert shape_distance_m({"shape_distance": 3.0, "scan_units": "mm"}) == pytest.approx(0.003)
    assert shape_distance_m({"shape_distance_mm": 3.0, "shape_distance": 99}) == pytest.approx(0.003)
    assert shape_distance_m({"shape_distance": 0.3}) is None  # units unknown: not guessed as meters
    assert shape_distance_m({"shape_distance_m": float("nan")}) is None


def test_inside(tmp_path):
    assert inside(tmp_path, "a/b.ply") == (tmp_path / "a" / "b.ply").resolve()
    assert inside(tmp_path, "/etc/passwd") is None and inside(tmp_path, "../x") is None
    (tmp_path / "link.ply").symlink_to("/etc/hostname")
    assert inside(tmp_path, "link.ply") is None
