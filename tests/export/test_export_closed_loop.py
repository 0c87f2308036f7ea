"""The exported controller (compiled C library, FMU) in the full-vehicle closed loop against the in-graph run."""

import shutil

import pytest

from efclab.errors import InputError
from efclab.export.closed_loop import run_exported_evaluation
from efclab.export.commands import write_strategy_config
from efclab.simulate.evaluation_settings import settings_for
from efclab.simulate.full_vehicle_runs import run_evaluation

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
INDEX_NAMES = ("sperling", "jerk_rms_m_per_s3", "deflection_rms_mm", "track_shift_force_max_kN")


@pytest.fixture(scope="module")
def settings():
    # short: 1 s lead-in, one 5 s Sperling segment; with measurement noise, so the noise path is the same too
    return settings_for(duration_s=5.0, lead_in_s=1.0, fade_in_s=0.5, noise=True)


def assert_same_indices(exported, in_graph, tolerance=1e-9):
    for name in INDEX_NAMES:
        assert getattr(exported, name) == pytest.approx(getattr(in_graph, name), rel=tolerance), name


@pytest.mark.parametrize(("strategy", "kind"), [("efc", "c"), ("sh", "fmu")])
def test_exported_controller_in_the_loop_gives_the_in_graph_indices(strategy, kind, settings, tmp_path):
    config = tmp_path / f"{strategy}.toml"
    write_strategy_config(strategy, str(config))  # the default (identified MR) damper's inverse model
    controller = config
    if kind == "fmu":
        from efclab.export.fmu import build_fmu

        controller = build_fmu(config, tmp_path / f"{strategy}.fmu")
    in_graph = run_evaluation("lm", 80.0, strategy, seed=3, settings=settings)
    exported, info = run_exported_evaluation("lm", 80.0, controller, seed=3, settings=settings)
    assert_same_indices(exported.indices, in_graph.indices)
    assert info.steps == round(settings.total_s / settings.control_step_s)
    # the commands went through the damper model: the applied currents are the in-graph run's
    applied = exported.result["damper_1_applied_current_A"]
    assert applied == pytest.approx(in_graph.result["damper_1_applied_current_A"], abs=1e-9)
    assert 0 < info.plant_reruns < info.steps  # the command changed on some steps, not on all


def test_a_transport_delay_is_one_more_step_of_command_delay_and_a_wrong_damper_kind_is_refused(settings, tmp_path):
    import dataclasses

    from efclab.control.strategies import make_strategy
    from efclab.export.config import config_for_strategy
    from efclab.simulate.damper_choice import load_damper

    config = tmp_path / "pdd.toml"
    write_strategy_config("pdd", str(config))
    direct, _ = run_exported_evaluation("lm", 80.0, config, seed=1, settings=settings)
    delayed, _ = run_exported_evaluation("lm", 80.0, config, seed=1, settings=settings, transport_delay_steps=1)
    assert delayed.indices.jerk_rms_m_per_s3 != pytest.approx(direct.indices.jerk_rms_m_per_s3, rel=1e-9)
    # independent: the in-graph loop whose MR current driver waits 1 ms longer (its delay buffer one step longer)
    damper = load_damper(None)
    later = dataclasses.replace(damper, lag=dataclasses.replace(damper.lag, delay_s=damper.lag.delay_s + 1e-3))
    in_graph = run_evaluation("lm", 80.0, "pdd", seed=1, damper=later, settings=settings)
    assert_same_indices(delayed.indices, in_graph.indices)
    ideal = tmp_path / "ideal.toml"
    config_for_strategy(make_strategy("pdd")).write(ideal)  # commands a damping, N*s/m
    with pytest.raises(InputError, match="damping_Ns_per_m"):
        run_exported_evaluation("lm", 80.0, ideal, seed=1, settings=settings)
    with pytest.raises(InputError, match="config"):
        run_exported_evaluation("lm", 80.0, tmp_path / "missing.txt", seed=1, settings=settings)


def test_evaluate_dispatches_to_the_exported_controller(tmp_path, capsys):
    from efclab.cli import main

    command = ["evaluate", "--profile", "lm", "--speed", "60", "--controller", str(tmp_path / "efc.mat")]
    assert main(command) == 2
    assert "give a controller config (.toml) or an FMU (.fmu)" in capsys.readouterr().err


@pytest.mark.slow
def test_evaluate_with_an_exported_controller_prints_both_runs(tmp_path, capsys):
    import json

    from efclab.cli import main

    config = tmp_path / "add.toml"
    assert main(["export", "--strategy", "add", "--write-config", str(config)]) == 0
    capsys.readouterr()
    command = ["evaluate", "--profile", "lm", "--speed", "60", "--duration", "5", "--controller", str(config)]
    assert main([*command, "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["exported"]["strategy"] == payload["in_graph"]["strategy"] == "add"
    assert max(payload["relative_difference"].values()) <= 1e-9
