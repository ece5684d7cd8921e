"""The command line's conventions: -q / -v anywhere, quiet by default, one name for "no picture",
``--option KEY=VALUE`` on correspond, batch and fit."""
from __future__ import annotations

import json

import pytest

from bodycorr.assets import demo_scan_paths
from bodycorr.cli import build_parser, main
from data_schema.errors import InputError

DEMO_SCAN = demo_scan_paths()[0]
DEMO_LANDMARKS = DEMO_SCAN.with_name("demo_scan.landmarks.json")


@pytest.mark.parametrize("argv", [["-q", "template"], ["template", "-q"]])
def test_quiet_before_or_after_the_command(argv, tmp_path, capsys):
    assert main([*argv, "--out", str(tmp_path / "t")]) == 0
    out, err = capsys.readouterr()
    assert out == "" and err == ""
    assert (tmp_path / "t" / "template.ply").is_file()


def test_a_plain_command_prints_nothing_on_stderr_and_v_logs_the_steps(tmp_path, capsys):
    assert main(["template", "--out", str(tmp_path / "a")]) == 0
    assert capsys.readouterr().err == ""
    assert main(["-v", "template", "--out", str(tmp_path / "b")]) == 0
    err = capsys.readouterr().err
    assert "INFO" in err and "template.ply" in err and "DEBUG" not in err
    args = build_parser().parse_args(["-v", "template", "-v", "--out", "x"])
    assert args.verbose >= 1 and not args.quiet
    assert build_parser().parse_args(["-vv", "template", "--out", "x"]).verbose == 2


def test_progress_bars_only_on_a_terminal(tmp_path, capsys):
    """Under pytest stderr is not a terminal: the landmark prediction shows no bar."""
    assert main(["landmarks", str(DEMO_SCAN), "--out", str(tmp_path / "l.json")]) == 0
    out, err = capsys.readouterr()
    assert err == "" and "8 options" in out


@pytest.mark.parametrize("command", ["correspond", "fit", "evaluate", "transfer", "batch"])
def test_no_picture_is_one_name_everywhere(command):
    parser = build_parser()
    sub = parser._subparsers._group_actions[0].choices[command]
    names = {s for a in sub._actions for s in a.option_strings if a.help != "==SUPPRESS=="}
    assert "--no-picture" in names and "--no-png" not in names and "--png" not in names


def test_old_picture_spellings_still_work_hidden():
    p = build_parser()
    assert p.parse_args(["fit", "s.ply", "--landmarks", "l.json", "--out", "o", "--no-png"]).no_picture
    assert p.parse_args(["view", "out", "--png"]).picture
    assert p.parse_args(["view", "out", "--picture"]).picture


def test_option_on_correspond_reaches_the_pipeline():
    from bodycorr.commands._options import job_options, parse_options

    args = build_parser().parse_args(["correspond", str(DEMO_SCAN), "--out", "o", "--option", "prune_ratio=2",
                                      "--option", 'shape={"max_rounds": 3}', "--no-picture"])
    settings = job_options(args, parse_options(args.option), fixed=("overwrite",))
    assert settings["options"].prune_ratio == 2 and settings["options"].shape == {"max_rounds": 3}
    assert settings["picture"] is False


def test_option_on_evaluate_reaches_every_scan_of_the_pipeline():
    from bodycorr.commands.evaluate import pipeline_settings

    args = build_parser().parse_args(["evaluate", "shared:scape", "--out", "o", "--max-options", "4",
                                      "--option", "tip_gamma=3", "--option", 'shape={"max_rounds": 6}'])
    opts = pipeline_settings(args)
    assert opts.tip_gamma == 3 and opts.max_options == 4 and opts.shape == {"max_rounds": 6}
    # a setting that may be None takes null (score_margin: every option fitted); others do not
    args = build_parser().parse_args(["evaluate", "shared:scape", "--out", "o", "--option", "score_margin=null"])
    assert pipeline_settings(args).score_margin is None
    args = build_parser().parse_args(["evaluate", "shared:scape", "--out", "o", "--option", "tip_gamma=null"])
    with pytest.raises(InputError, match="expected float"):
        pipeline_settings(args)


@pytest.mark.parametrize("command, option, message", [
    ("evaluate", "tip_gamma=abc", "expected float"),
    ("evaluate", "units=m", "not a setting of the pipeline"),
    ("correspond", "prune_ratio=abc", "expected float"),
    ("correspond", 'shape={"no_such": 1}', "'no_such' is not a setting of fit_shape"),
    ("correspond", "shape=3", "expected dict"),
    ("correspond", "overwrite=true", "use --overwrite"),
    ("fit", 'shape={"alpha": "big"}', "shape.alpha"),
    ("fit", 'shape={"landmarks": 1}', "'landmarks' is not a setting of fit_shape"),
    ("fit", "prune_ratio=2", "not a setting of fit"),
    ("fit", "nokeyvalue", "is not KEY=VALUE"),
])
def test_bad_option_is_one_line_and_exit_2_before_any_work(command, option, message, tmp_path, capsys):
    extra = ["--landmarks", str(DEMO_LANDMARKS)] if command == "fit" else []
    out = tmp_path / "out"
    assert main([command, str(DEMO_SCAN), *extra, "--out", str(out), "--option", option]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not out.exists()


def test_fit_option_sets_a_stage_keyword(tmp_path, capsys):
    """``fit --option shape={"max_rounds": 1}``: one round of the dense fit, recorded in the report."""
    out = tmp_path / "fit"
    assert main(["fit", str(DEMO_SCAN), "--landmarks", str(DEMO_LANDMARKS), "--out", str(out), "-q",
                 "--no-picture", "--option", 'shape={"max_rounds": 1}']) == 0
    report = json.loads((out / "report.json").read_text())
    assert len(report["shape_betas"]) == 1 and len(report["energies"]["shape"]) == 1  # one round (default: up to 10)
    assert not (out / "fit.png").exists()
    # the keys correspond reports use for the same things
    assert report["timings"] == report["timings_s"] and report["flagged"] == bool(report["flags"])
    assert report["posture_distance_m"] == pytest.approx(report["posture_distance"] * {"m": 1.0}[report["units"]])


def test_max_options_range_is_the_models_number_of_options(tmp_path, capsys):
    from bodycorr.commands._options import N_OPTIONS
    from lmnet import FLIPS

    assert N_OPTIONS == len(FLIPS)
    for k in (0, N_OPTIONS + 1):
        out = tmp_path / f"out{k}"
        assert main(["correspond", str(DEMO_SCAN), "--out", str(out), "--max-options", str(k)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"1-{N_OPTIONS}" in err[0], err
        assert not out.exists()
