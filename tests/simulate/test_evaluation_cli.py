"""The ``evaluate``, ``compare`` and ``calibrate-track`` verbs: JSON contract, error handling, divergence report."""

import json

import pytest

from efclab.cli import main
from efclab.simulate import damper_choice, evaluation_settings, full_vehicle_runs, loop_cache


def test_evaluate_json_gives_the_paper_indices(capsys):
    code = main(["evaluate", "--profile", "lm", "--speed", "80", "--strategies", "efc", "--duration", "5", "--json"])
    assert code == 0
    payload = json.loads(capsys.readouterr().out)
    assert [row["strategy"] for row in payload["results"]] == ["efc"]
    row = payload["results"][0]
    for key in ("sperling", "jerk_rms_m_per_s3", "deflection_rms_mm", "track_shift_force_max_kN"):
        assert isinstance(row[key], float) and row[key] > 0
    expected = full_vehicle_runs.evaluate_indices("lm", 80.0, "efc", duration_s=5.0)
    soft = full_vehicle_runs.evaluate_indices("lm", 80.0, "soft", duration_s=5.0)
    assert row["sperling"] == expected.sperling
    assert row["change_against_soft_percent"]["sperling"] == pytest.approx(
        100 * (soft.sperling - expected.sperling) / soft.sperling
    )
    assert payload["critical_speed_km_per_h"] == pytest.approx(359.7, abs=0.1)


def test_evaluate_prints_a_table_against_soft(capsys):
    assert main(["evaluate", "--profile", "lm", "--speed", "80", "--strategies", "soft,efc", "--duration", "5"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[2].startswith("soft") and lines[3].startswith("efc") and "%" in lines[3]


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--profile", "new", "--speed", "80"], "unknown wheel profile 'new'"),
        (["--profile", "lm", "--speed", "80", "--strategies", "soft,lqr"], "unknown strategy 'lqr'"),
        (["--profile", "lm", "--speed", "0"], "speed must be positive"),
        (["--profile", "worn", "--speed", "158"], "critical speed for the worn profile (157.5 km/h)"),
        (["--profile", "lm", "--speed", "80", "--duration", "2"], "shorter than one Sperling segment"),
        (["--profile", "lm", "--speed", "80", "--seed", "-1"], "--seed"),
        (["--profile", "lm", "--speed", "80", "--damper", "missing.toml"], "missing.toml: damper file not found"),
    ],
)
def test_evaluate_refuses_bad_input_in_one_line(arguments, message, capsys):
    assert main(["evaluate", *arguments]) == 2
    error = capsys.readouterr().err
    assert message in error and error.count("\n") == 1


def test_a_damper_file_that_fails_its_schema_is_refused(tmp_path, capsys):
    damper = tmp_path / "damper.toml"
    damper.write_text("[damper]\nseries_stiffness_N_per_m = 2e7\n", encoding="utf-8")
    assert main(["evaluate", "--profile", "lm", "--speed", "80", "--damper", str(damper)]) == 2
    error = capsys.readouterr().err
    assert str(damper) in error and error.count("\n") == 1
    damper.write_text("not toml [", encoding="utf-8")
    assert main(["evaluate", "--profile", "lm", "--speed", "80", "--damper", str(damper)]) == 2


def test_compare_with_bad_input_writes_nothing(tmp_path, capsys):
    out = tmp_path / "results"
    assert main(["compare", "--out", str(out), "--strategies", "soft,foo"]) == 2
    assert main(["compare", "--out", str(out), "--skip", "tables"]) == 2
    assert not out.exists()
    capsys.readouterr()


@pytest.fixture
def tiny_state_limit(monkeypatch):
    """Every closed loop built now counts anything beyond 1 micrometre as diverged."""
    from efclab.simulate.closed_loop import SimulationSettings

    def settings(self, substeps):
        return SimulationSettings(control_step_s=self.control_step_s, substeps=substeps, state_limit=1e-6)

    loop_cache.clear_cache()
    monkeypatch.setattr(evaluation_settings.EvaluationSettings, "simulation_settings", settings)
    yield
    loop_cache.clear_cache()


def test_a_divergent_simulation_is_reported_with_its_time(tiny_state_limit, capsys):
    assert main(["evaluate", "--profile", "lm", "--speed", "80", "--strategies", "soft", "--duration", "5"]) == 3
    error = capsys.readouterr().err
    assert "simulation diverged" in error and "diverged at t = " in error and error.count("\n") == 1


def test_calibrate_track_writes_a_file_that_gives_the_target(tmp_path, capsys):
    out = tmp_path / "track.toml"
    assert main(["calibrate-track", "--out", str(out), "--seeds", "1", "--target", "2.25", "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["mean_sperling"] == pytest.approx(2.25, rel=1e-3)
    track = evaluation_settings.read_track_settings(out)
    assert track.amplitude_factor == pytest.approx(payload["amplitude_factor"])
    # calibrated on the default damper, the MR damper's shipped file, which the track file names with its hash
    from efclab.fileio import sha256_of_file

    assert payload["damper_file"] == "damper/mr_damper.json"
    assert payload["damper_sha256"] == sha256_of_file(damper_choice.default_damper_file())
    assert f'damper_sha256 = "{payload["damper_sha256"]}"' in out.read_text(encoding="utf-8")
    settings = evaluation_settings.EvaluationSettings(track=track)
    assert full_vehicle_runs.evaluate_indices("lm", 80.0, "soft", seed=0, settings=settings).sperling == pytest.approx(
        2.25, rel=1e-3
    )
