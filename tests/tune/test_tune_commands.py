"""The tune, grid and export verbs end to end on the synthetic objective; bad input exits 2 and writes nothing."""

import json

import pytest

from efclab.cli import main
from efclab.export.config import ControllerConfig
from efclab.tune.optimise import TuningResult


def exit_status(argv):
    """main's return value, or the status argparse exits with for a bad option."""
    try:
        return main(argv)
    except SystemExit as exit:
        return exit.code


def test_tune_writes_config_result_and_log_and_prints_json(tmp_path, capsys):
    out = tmp_path / "run" / "efc.toml"
    status = main(
        [
            "tune",
            "--objective",
            "synthetic",
            "--profile",
            "worn",
            "--budget",
            "24",
            "--seed",
            "2",
            "--workers",
            "1",
            "--out",
            str(out),
            "--json",
        ]
    )
    assert status == 0
    summary = json.loads(capsys.readouterr().out)
    assert set(summary["best"]) == {
        "c_sky_Ns_per_m",
        "alpha",
        "beta",
        "k_sc_N_per_m",
        "L_tos",
        "W_tos",
        "J_tos",
        "D_tos",
    }
    assert summary["evaluations"] == 24 and len(summary["starts"]) == 2
    result = TuningResult.load(tmp_path / "run" / "tune.json")
    assert result.best_summary() == summary["best"]
    assert len((tmp_path / "run" / "evaluations.csv").read_text().splitlines()) == 25
    config = ControllerConfig.read(out)
    assert config.strategy.c_sky_Ns_per_m == summary["best"]["c_sky_Ns_per_m"]
    assert config.provenance["objective_value"]["L_tos"] == summary["best"]["L_tos"]
    assert (tmp_path / "run" / "tune.manifest.json").exists()


def test_grid_prints_the_best_point(tmp_path, capsys):
    out = tmp_path / "grid.csv"
    assert (
        main(["grid", "--objective", "synthetic", "--profile", "both", "--workers", "1", "--out", str(out), "--json"])
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    assert summary["best"]["L_tos"] > 0 and summary["evaluations"] == 165
    assert set(summary["profiles"]) == {"lm", "worn"}
    assert (tmp_path / "grid.json").exists()


def test_export_writes_c_sources(tmp_path, capsys):
    out = tmp_path / "efc.toml"
    assert main(["tune", "--objective", "synthetic", "--budget", "5", "--workers", "1", "--out", str(out)]) == 0
    assert main(["export", str(out), "--c-code", str(tmp_path / "c"), "--json"]) == 0
    files = json.loads(capsys.readouterr().out.splitlines()[-1])["files"]
    assert len(files) == 4


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--budget", "0"], "--budget must be at least 1"),
        (["--profile", "new"], "invalid choice: 'new'"),
        (["--damper", "missing.json"], "missing.json: damper file not found"),
        (["--scheduler", "nonsense"], "--scheduler nonsense: cannot connect"),
        (["--workers", "0"], "--workers must be at least 1"),
        (["--fix-beta", "-1"], "beta_bounds must be non-negative"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, arguments, message):
    out = tmp_path / "out" / "efc.toml"
    assert exit_status(["tune", "--objective", "synthetic", *arguments, "--out", str(out)]) == 2
    error = capsys.readouterr().err
    assert message in error and len(error.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_an_unreadable_damper_file_is_an_input_error(tmp_path, capsys):
    damper = tmp_path / "damper.json"
    damper.write_text("{not json")
    status = main(["tune", "--objective", "synthetic", "--damper", str(damper), "--out", str(tmp_path / "e.toml")])
    assert status == 2 and "not valid JSON (line 1, column 2)" in capsys.readouterr().err


def test_tune_can_hold_beta_like_the_paper_grid(tmp_path, capsys):
    out = tmp_path / "efc.toml"
    argv = [
        "tune",
        "--objective",
        "synthetic",
        "--budget",
        "8",
        "--workers",
        "1",
        "--fix-beta",
        "20",
        "--out",
        str(out),
    ]
    assert main([*argv, "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["best"]["beta"] == 20.0
    assert all(start["best"]["beta"] == 20.0 for start in summary["starts"])
