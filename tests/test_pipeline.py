"""``efclab run``: stages call the verbs' library functions, failures are recorded, the manifest and PDF come last."""

from __future__ import annotations

import json
import sys
import types
from pathlib import Path

import pytest
from reports_testkit import page_texts, sweep_frame

import efclab.pipeline as run_module
from efclab.cli import main
from efclab.errors import InputError
from efclab.pipeline import QUICK, RunSettings, StageSkipped, run_main_job


def _only(monkeypatch, replacements):
    """Replace stage functions by name (the others keep the real ones)."""
    stages = tuple((name, replacements.get(name, stage)) for name, stage in run_module.STAGES)
    monkeypatch.setattr(run_module, "STAGES", stages)


def test_run_skips_absent_stages_records_failures_and_reports_what_exists(tmp_path, monkeypatch):
    def fake_sweep(context):
        sweep_frame(("soft", "sh", "efc")).to_csv(context.path("sweep/sweep.csv"), index=False)
        context.input_files.append(context.path("sweep/sweep.csv"))
        return "3 strategies"

    def absent(context):
        raise StageSkipped("no tuned controller config")

    def broken(context):
        raise InputError("data/damper/step.csv: row 3, column 'current_A': 1.5 outside [0, 1]")

    _only(monkeypatch, {"identify": broken, "sweep": fake_sweep, "compare": absent, "tune": absent, "export": absent})
    directory = tmp_path / "results"
    outcome = run_main_job(directory, RunSettings(quick=True, seed=3, progress=False))
    statuses = {stage.name: stage.status for stage in outcome.stages}
    assert statuses == {
        "identify": "failed",
        "sweep": "done",
        "compare": "skipped",
        "tune": "skipped",
        "export": "skipped",
        "report": "done",
    }
    assert [stage.name for stage in outcome.failed] == ["identify"]
    assert "current_A" in outcome.stages[0].detail
    manifest = json.loads((directory / "manifest.json").read_text())
    assert manifest["command"] == "efclab run --quick" and manifest["seed"] == 3
    assert manifest["settings"]["budgets"]["tune_budget"] == QUICK.tune_budget
    assert [stage["status"] for stage in manifest["settings"]["stages"]] == list(statuses.values())
    assert manifest["inputs"][0]["file"].endswith("sweep/sweep.csv")
    texts = page_texts(outcome.report)
    assert "efclab run --quick" in texts[0] and manifest["inputs"][0]["sha256"] in texts[0]
    assert "Half-vehicle sweep" in texts[1] and "absent" in texts[1]


def test_cli_run_exits_zero_or_names_its_failures(tmp_path, monkeypatch, capsys):
    # With only stages that skip, the run succeeds, writes its manifest, and says each stage was skipped.
    def absent(context):
        raise StageSkipped("nothing to do")

    _only(monkeypatch, {name: absent for name in run_module.STAGE_NAMES if name != "report"})
    directory = tmp_path / "results"
    assert main(["run", "--out", str(directory), "--quick", "--no-progress"]) == 0
    output = capsys.readouterr().out
    assert output.count("skipped") == 6 and "nothing to report yet" in output
    assert (directory / "manifest.json").exists() and not (directory / "report.pdf").exists()

    def failing(context):
        raise RuntimeError("IPOPT: restoration failed")

    _only(monkeypatch, {"identify": failing, **{n: absent for n in run_module.STAGE_NAMES[1:-1]}})
    assert main(["run", "--out", str(directory), "--quick", "--no-progress"]) == 1
    assert "1 stage(s) failed: identify" in capsys.readouterr().err


def test_run_refuses_a_file_as_its_folder(tmp_path):
    target = tmp_path / "results"
    target.write_text("not a folder")
    with pytest.raises(InputError, match="exists and is not a folder"):
        run_main_job(target, RunSettings(progress=False))
    with pytest.raises(ValueError, match="unknown stage"):
        RunSettings(stages=("identify", "polish"))


@pytest.fixture
def synthetic_full_vehicle(monkeypatch):
    """Stand in for efclab.tune.full_vehicle with the tune library's synthetic objective (known optimum)."""
    from efclab.tune.synthetic import SyntheticObjective

    module = types.ModuleType("efclab.tune.full_vehicle")
    calls = []

    def full_vehicle_objective(profiles, damper_file=None, seed=0, duration_s=20.0):
        calls.append({"profiles": profiles, "damper_file": damper_file, "seed": seed, "duration_s": duration_s})
        return SyntheticObjective(profiles=tuple(profiles), seed=seed)

    module.full_vehicle_objective = full_vehicle_objective
    monkeypatch.setitem(sys.modules, "efclab.tune.full_vehicle", module)
    monkeypatch.setattr(run_module.RunContext, "workers", property(lambda self: 1))
    return calls


def test_tune_and_export_stages_on_the_real_tune_library(tmp_path, synthetic_full_vehicle):
    from efclab.reports.sections.tune import load_tune

    directory = tmp_path / "results"
    settings = RunSettings(quick=False, seed=4, progress=False, stages=("tune", "export"))
    outcome = run_main_job(directory, settings)
    assert [(stage.name, stage.status) for stage in outcome.stages] == [("tune", "done"), ("export", "done")]
    assert synthetic_full_vehicle == [{"profiles": ("lm", "worn"), "damper_file": None, "seed": 4, "duration_s": 20.0}]
    result = json.loads((directory / "tune" / "tune.json").read_text())
    assert result["evaluations"] == run_module.FULL.tune_budget and result["recheck"]["seeds"] == [5, 6]
    assert (directory / "tune" / "efc.toml").exists()
    assert sorted(path.suffix for path in (directory / "tune" / "c").iterdir()) == [".c", ".c", ".h", ".h"]
    # What the tune section will draw: the search, its re-check, the 165-point grid and the config.
    data = load_tune(directory)
    assert len(data.content["search"]["log"]) == run_module.FULL.tune_budget
    assert len(data.content["grid"]["log"]) == 165 and data.content["grid"]["summary"] is not None
    assert data.content["config"]["strategy"]["name"] == "efc"
    best = result["best"]
    assert data.content["config"]["strategy"]["c_sky_Ns_per_m"] == pytest.approx(best["c_sky_Ns_per_m"])


def test_quick_run_on_the_real_sweep_library_feeds_the_report(tmp_path, monkeypatch):
    # End to end through the sweep library and the report, on a small budget (3 strategies x 3 frequencies).
    import dataclasses

    import pandas as pd

    monkeypatch.setattr(
        run_module,
        "QUICK",
        dataclasses.replace(QUICK, sweep_frequencies_Hz=(0.5, 1.0, 3.0), sweep_strategies=("soft", "sh", "efc")),
    )
    monkeypatch.setattr(run_module.RunContext, "workers", property(lambda self: 1))
    directory = tmp_path / "results"
    outcome = run_main_job(directory, RunSettings(quick=True, progress=False, stages=("sweep", "report")))
    assert [stage.status for stage in outcome.stages] == ["done", "done"], outcome.stages
    sweep = pd.read_csv(directory / "sweep" / "sweep.csv")
    assert list(sweep.columns) == ["strategy", "frequency_Hz", "transmissibility", "hc_max_J", "lambda_mean"]
    assert len(sweep) == 9 and sweep["lambda_mean"].notna().tolist() == [False] * 6 + [True] * 3
    manifest = json.loads((directory / "manifest.json").read_text())
    assert {Path(entry["file"]).name for entry in manifest["inputs"]} == {"half_vehicle.toml", "ideal_damper.toml"}
    texts = page_texts(outcome.report)
    assert "carbody acceleration transmissibility (paper Fig. 5a)" in texts[2]
    assert "0.5–3 Hz, 3 frequencies" in texts[2]


@pytest.mark.slow
def test_cli_quick_run_end_to_end(tmp_path):
    # The README's first command: every stage on the quick budgets.
    directory = tmp_path / "results"
    assert main(["run", "--out", str(directory), "--quick", "--no-progress"]) == 0
    manifest = json.loads((directory / "manifest.json").read_text())
    statuses = {stage["name"]: stage["status"] for stage in manifest["settings"]["stages"]}
    assert "failed" not in statuses.values()
    assert set(statuses.values()) == {"done"}, statuses
    texts = page_texts(directory / "report.pdf")
    for title in ("(paper Fig. 5a)", "(paper Table 2)", "(paper Fig. 12)", "(paper Fig. 13)", "Tuning: convergence"):
        assert any(title in text for text in texts), title


def test_compare_stage_writes_what_efclab_compare_writes(tmp_path, monkeypatch):
    # The stage is the compare verb's library (run_compare, write_compare) on the run's seed and quick settings; a
    # stand-in simulation whose front-floor acceleration is a 1 Hz sine of known amplitude per strategy shows the
    # saved spectra, histories and moving Sperling come from those runs, and the ramp and delay study run the
    # paper's strategies (Fig. 12: all but PDD, Fig. 13: the semi-active ones).
    import dataclasses

    import numpy as np
    import pandas as pd

    from efclab.reports.sections.compare import load_compare
    from efclab.simulate import compare, evaluation_settings, run_indices

    amplitude = {name: 0.1 + 0.02 * index for index, name in enumerate(evaluation_settings.STRATEGY_ORDER)}

    class FakeRun:
        def __init__(self, profile, speed, strategy, seed, settings):
            self.settings = settings
            self.evaluated_time_s = np.arange(0.0, settings.duration_s, 1e-3)
            self.signal = amplitude[strategy] * np.sin(2 * np.pi * 1.0 * self.evaluated_time_s)
            self.indices = run_indices.EvaluationIndices(
                profile, speed, strategy, seed, 2.0 + amplitude[strategy], 4.0, 5.0, 10.0
            )

        def evaluated(self, name):
            assert name == evaluation_settings.FRONT_FLOOR_ACCELERATION
            return self.signal

    monkeypatch.setattr(
        compare,
        "run_evaluation",
        lambda profile, speed, strategy, parameters, seed, damper, settings: FakeRun(
            profile, speed, strategy, seed, settings
        ),
    )
    studies = []

    def fake_ramp(names, ramp, damper, settings, seed):
        studies.append(("ramp", *names, seed))
        return pd.DataFrame(
            {
                "strategy": names[0],
                "speed_km_per_h": [10.0, 20.0],
                "acceleration_rms_m_per_s2": [0.1, 0.3],
                "yaw_envelope_rad_per_s2": [0.01, 0.02],
                "roll_envelope_rad_per_s2": [0.001, 0.002],
            }
        )

    def fake_delay(names, study, damper, settings, seed):
        studies.append(("delay", *names, seed))
        return pd.DataFrame(
            {
                "strategy": names[0],
                "speed_range_km_per_h": "30-50",
                "delay_ms": [0.0, 50.0],
                "acceleration_rms_m_per_s2": [0.2, 0.25],
            }
        )

    monkeypatch.setattr(compare, "speed_ramp", fake_ramp)
    monkeypatch.setattr(compare, "delay_study", fake_delay)
    monkeypatch.setattr(run_module, "QUICK", dataclasses.replace(QUICK, table_seeds=0))  # the seed tables: real runs
    monkeypatch.setattr(run_module.RunContext, "workers", property(lambda self: 1))
    directory = tmp_path / "results"
    outcome = run_main_job(directory, RunSettings(quick=True, seed=9, progress=False, stages=("compare",)))
    assert outcome.stages[0].status == "done", outcome.stages
    data = load_compare(directory)
    indices = data.content["indices"]
    assert len(indices) == 28 and set(indices["strategy"]) == set(evaluation_settings.STRATEGY_ORDER)
    spectra = data.content["spectra"]
    signals = compare.SignalSettings()
    assert spectra["frequency_Hz"].max() <= signals.spectrum_maximum_Hz
    for strategy, value in amplitude.items():
        rows = spectra[(spectra["profile"] == "lm") & (spectra["speed_km_per_h"] == 80.0)]
        rows = rows[rows["strategy"] == strategy]
        peak = rows.loc[rows["amplitude_m_per_s2"].idxmax()]
        assert peak["frequency_Hz"] == pytest.approx(1.0) and peak["amplitude_m_per_s2"] == pytest.approx(value)
    history = data.content["time_histories"]
    one = history[
        (history["profile"] == "worn") & (history["speed_km_per_h"] == 100.0) & (history["strategy"] == "efc")
    ]
    assert np.diff(one["time_s"]).mean() == pytest.approx(1 / signals.time_history_rate_Hz)
    moving = data.content["moving_sperling"]
    assert moving["sperling"].notna().all()
    assert moving["time_s"].min() == pytest.approx(signals.moving_window_s / 2)
    assert pd.read_json(directory / "manifest.json", typ="series")["seed"] == 9
    settings = compare.CompareSettings.quick(9)
    assert sorted(studies) == sorted(
        [("ramp", name, 9) for name in settings.ramp_strategies]
        + [("delay", name, 9) for name in settings.delay_strategies]
    )
    assert len(data.content["speed_ramp"]) == 2 * len(settings.ramp_strategies)
    assert len(data.content["delay"]) == 2 * len(settings.delay_strategies)


def test_cli_run_refuses_a_negative_seed_and_writes_nothing(tmp_path, capsys):
    directory = tmp_path / "results"
    assert main(["run", "--out", str(directory), "--seed", "-3", "--no-progress"]) == 2
    assert "--seed" in capsys.readouterr().err and not directory.exists()


def test_a_diverged_evaluation_fails_the_compare_stage_with_its_name(tmp_path, monkeypatch):
    import pickle

    from efclab.errors import EfclabError, SimulationDivergedError
    from efclab.simulate import compare

    def diverge(profile, speed, strategy, parameters, seed, damper, settings):
        raise SimulationDivergedError("carbody lateral displacement above 1 m", 3.25)

    monkeypatch.setattr(compare, "run_evaluation", diverge)
    monkeypatch.setattr(compare, "speed_ramp", lambda *arguments: None)  # not what this test is about
    monkeypatch.setattr(compare, "delay_study", lambda *arguments: None)
    settings = compare.CompareSettings.quick(1)
    with pytest.raises(EfclabError, match=r"worn 100 km/h add: .*diverged at t = 3\.250 s") as caught:
        compare._table_run("worn", 100.0, "add", 1, None, settings)
    # What a worker raises must come back through the process pool as it was.
    assert str(pickle.loads(pickle.dumps(caught.value))) == str(caught.value)
    monkeypatch.setattr(run_module.RunContext, "workers", property(lambda self: 1))
    outcome = run_main_job(tmp_path / "results", RunSettings(quick=True, progress=False, stages=("compare",)))
    assert outcome.stages[0].status == "failed" and "diverged at t = 3.250 s" in outcome.stages[0].detail
