"""The verbs end to end: identify on small synthetic tests, validate on the shipped data, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from efclab.cli import main
from efclab.fileio import data_directory
from efclab.identify.measurements import write_test_csv
from efclab.identify.scoring import validate_damper
from efclab.identify.synthetic_tests import PAPER_LAG, StepTestDesign, sine_tests, step_tests
from efclab.models.damper.mr_damper import default_damper_file, load_damper_file

SINE = data_directory() / "mr-damper-sine"
STEP = data_directory() / "mr-damper-step"


def test_shipped_damper_meets_the_fit_targets_on_the_shipped_tests():
    """The shipped damper is fitted on both sine series (issue 10): >= 90 % on every shipped sine test, RMSE under
    8 % of the test's peak force (measured: 2.6-7.2 %). Session 3's >= 95 % held for a fit of the 10 mm 1 Hz
    series alone; how well the model predicts a series it was not fitted on is the cross-validation table."""
    from efclab.identify.measurements import read_test_csv

    damper = load_damper_file(default_damper_file())
    tests = [read_test_csv(p) for p in sorted(SINE.glob("*mm*Hz*.csv"))]
    figures = validate_damper(damper, tests)
    assert len(figures) == 10 and all(f.fit_percent >= 90.0 for f in figures)
    assert all(f.rmse_N < 0.08 * np.max(np.abs(t.force_N)) for f, t in zip(figures, tests, strict=True))


def test_validate_prints_json_that_agrees_with_the_damper_file(capsys):
    files = [str(SINE / "5mm3Hz0x5A.csv"), str(STEP / "step_up_0A_to_1A.csv")]
    assert main(["validate", str(default_damper_file()), *files, "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    recorded = json.loads(default_damper_file().read_text(encoding="utf-8"))["validation"]
    by_name = {row["test"]: row for row in recorded}
    assert [row["file"] for row in printed["tests"]] == files
    assert printed["tests"][0]["current_A"] == 0.5 and printed["tests"][1]["current_A"] is None
    for row, name in zip(printed["tests"], ("5mm3Hz0x5A", "step_up_0A_to_1A"), strict=True):
        assert row["fit_percent"] == pytest.approx(by_name[name]["fit_percent"], abs=1e-6)
        assert row["rmse_N"] == pytest.approx(by_name[name]["rmse_N"], rel=1e-6)


def _sine_rows(samples: int, rate_Hz: float = 1000.0, frequency_Hz: float = 1.0) -> list[list[float]]:
    time_s = np.arange(samples) / rate_Hz
    x = 0.01 * np.sin(2 * np.pi * frequency_Hz * time_s)
    return [[t, d, 300.0 * np.cos(2 * np.pi * frequency_Hz * t), 0.5] for t, d in zip(time_s, x, strict=True)]


def _write_rows(path, rows) -> str:
    lines = ["time_s,displacement_m,force_N,current_A"] + [",".join(f"{v:.9g}" for v in row) for row in rows]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return str(path)


@pytest.mark.parametrize(
    ("row", "column", "value", "message"),
    [
        (7, 2, "nan", "row 9, column force_N: nan is not a finite number"),
        (5, 0, "0.001", "row 7, column time_s"),
        (3, 3, "1.5", "row 5, column current_A: current 1.5 A outside"),
    ],
)
def test_identify_rejects_bad_input_with_exit_2_and_writes_nothing(tmp_path, capsys, row, column, value, message):
    rows = [[f"{v:.9g}" for v in r] for r in _sine_rows(3000)]
    rows[row][column] = value
    bad = tmp_path / "bad.csv"
    bad.write_text(
        "\n".join(["time_s,displacement_m,force_N,current_A"] + [",".join(r) for r in rows]) + "\n", encoding="utf-8"
    )
    output = tmp_path / "damper.json"
    assert main(["identify", str(bad), "--out", str(output)]) == 2
    printed = capsys.readouterr().err.strip()
    assert "\n" not in printed and f"{bad}: {message}" in printed
    assert not output.exists()


def test_validate_refuses_a_test_shorter_than_its_warm_up(tmp_path, capsys):
    """The warm-up follows the test: one period of its sine. A 1 s test at 4 Hz is scored after 0.25 s; a test
    of less than one period plus 20 samples is refused in one line."""
    damper = str(default_damper_file())
    short = _write_rows(tmp_path / "short.csv", _sine_rows(1010))  # 1 Hz: one period is 1000 samples
    assert main(["validate", damper, short]) == 2
    printed = capsys.readouterr().err.strip()
    assert "\n" not in printed and "1010 samples, shorter than its warm-up (one period of the 1.01 Hz sine" in printed
    fast = _write_rows(tmp_path / "fast.csv", _sine_rows(1000, frequency_Hz=4.0))
    assert main(["validate", damper, fast, "--json"]) == 0
    row = json.loads(capsys.readouterr().out)["tests"][0]
    assert row["warm_up_s"] == pytest.approx(0.25, abs=2e-3) and "one period of the 4 Hz sine" in row["warm_up"]


def test_validate_rejects_a_broken_damper_file(tmp_path, capsys):
    broken = tmp_path / "damper.json"
    broken.write_text(json.dumps({"format": "efclab-mr-damper", "format_version": 1}), encoding="utf-8")
    assert main(["validate", str(broken), str(SINE / "5mm3Hz0A.csv")]) == 2
    assert "lacks 'model'" in capsys.readouterr().err


def test_identify_end_to_end_on_synthetic_tests(tmp_path, capsys):
    truth = load_damper_file(default_damper_file()).law
    rng = np.random.default_rng(7)
    paths = []
    for test, _ in sine_tests(truth, 0.01, 1.0, (0.0, 0.5, 1.0), 2.5, 1000.0, 0.01, rng):
        paths.append(str(write_test_csv(test, tmp_path / f"{test.name}.csv")))
    held_out = [
        str(write_test_csv(t, tmp_path / f"{t.name}.csv"))
        for t, _ in sine_tests(truth, 0.005, 3.0, (0.75,), 5.0, 1000.0, 0.01, rng)
    ]
    steps = [
        str(write_test_csv(t, tmp_path / f"{t.name}.csv"))
        for t, _ in step_tests(truth, PAPER_LAG, StepTestDesign(), rng)
    ]
    output = tmp_path / "damper.json"
    arguments = ["identify", *paths, "--validate", *held_out, "--step", *steps, "--out", str(output)]
    arguments += ["--model", "narrow-thinning", "--starts", "1", "--fit-duration-s", "1.0", "--workers", "1"]
    assert main([*arguments, "--plots", str(tmp_path / "plots")]) == 0
    printed = capsys.readouterr().out
    assert "lag: second order" in printed and str(output) in printed and "wall time" in printed
    # same inputs and seed, same bytes, whether the starts run here or in worker processes
    again = tmp_path / "again.json"
    arguments[arguments.index(str(output))] = str(again)
    arguments[arguments.index("--workers") + 1] = "2"
    assert main(arguments) == 0
    assert again.read_bytes() == output.read_bytes()
    # the hysteresis taken from that file, only the lag fitted: the same model
    reused = tmp_path / "reused.json"
    reuse = ["identify", *paths, "--validate", *held_out, "--step", *steps, "--out", str(reused)]
    assert main([*reuse, "--hysteresis-from", str(output), "--workers", "1"]) == 0
    recorded = json.loads(reused.read_text(encoding="utf-8"))
    assert recorded["model"] == json.loads(output.read_text(encoding="utf-8"))["model"]
    assert recorded["model_selection"]["hysteresis_from"] == "damper.json"
    damper = load_damper_file(output)
    document = json.loads(output.read_text(encoding="utf-8"))
    held = next(row for row in document["validation"] if row["test"] == "5mm3Hz0x75A")
    assert not held["used_in_fit"] and held["fit_percent"] > 98.0  # 1 % noise caps it near 99 %
    assert abs(damper.lag.t90_s - PAPER_LAG.t90_s) < 2e-3
    assert {item["file"] for item in document["manifest"]["inputs"]} == {*paths, *held_out, *steps}
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == [
        "inverse.png",
        "lag.png",
        "loops.png",
        "steps.png",
    ]
