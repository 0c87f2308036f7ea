"""Batches come back in submission order, failures are +inf and logged, the CSV reads back bit for bit."""

import logging
import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import pytest

from efclab.errors import InputError, SimulationDivergedError
from efclab.parallel import SerialExecutor
from efclab.tune.evaluation import EvaluationLog, Evaluator
from efclab.tune.objective import ObjectiveResult, ProfileResult, TosIndices
from efclab.tune.space import ParameterPoint
from efclab.tune.synthetic import SyntheticObjective


@dataclass(frozen=True)
class SlowFirstObjective:
    """Earlier points take longer, so a pool finishes them last; alpha < 0 diverges; alpha > 0.5 gives NaN."""

    profiles: tuple[str, ...] = ("lm",)

    def __call__(self, point):
        time.sleep(0.02 * max(0.0, 1.0 - point.beta / 10.0))
        if point.alpha < 0:
            raise SimulationDivergedError("carbody lateral displacement above 1 m", 3.25)
        value = math.nan if point.alpha > 0.5 else point.c_sky_Ns_per_m / 1e5
        indices = TosIndices(value, 1.0, 1.0, value + 0.2)
        return ObjectiveResult(value + 0.2, value, 1.0, 1.0, (ProfileResult("lm", indices),))

    def describe(self):
        return {"objective": "slow-first"}


def test_results_are_in_submission_order_whatever_finishes_first():
    points = [ParameterPoint(1e5 + index, 0.1, float(index)) for index in range(8)]
    with ThreadPoolExecutor(max_workers=4) as pool:
        evaluator = Evaluator(SlowFirstObjective(), pool)
        records = evaluator.evaluate(points, starts=list(range(8)))
    assert [record.point for record in records] == points
    assert [record.evaluation for record in records] == list(range(8))
    assert [record.start for record in records] == list(range(8))


def test_failures_count_as_infinity_with_a_log_line_and_do_not_stop(caplog):
    points = [ParameterPoint(1e5, 0.1, 20.0), ParameterPoint(1e5, -0.1, 20.0), ParameterPoint(2e5, 0.6, 20.0)]
    evaluator = Evaluator(SlowFirstObjective(), SerialExecutor())
    with caplog.at_level(logging.WARNING, logger="efclab.tune.evaluation"):
        records = evaluator.evaluate(points)
    assert [record.status for record in records] == ["ok", "failed", "non-finite"]
    assert [record.L_tos for record in records] == [pytest.approx(1.2), math.inf, math.inf]
    assert "diverged at t = 3.250 s" in records[1].message
    assert len(caplog.records) == 2 and "evaluation 1" in caplog.records[0].getMessage()
    assert evaluator.log.best().evaluation == 0
    assert np.array_equal(evaluator.log.best_so_far(), [1.2, 1.2, 1.2])


def test_an_unexpected_exception_is_a_defect_and_propagates():
    def broken(point):
        raise ZeroDivisionError("bug")

    class Broken:
        profiles = ("lm",)
        __call__ = staticmethod(broken)

    with pytest.raises(ZeroDivisionError):
        Evaluator(Broken(), SerialExecutor()).evaluate([ParameterPoint(1e5, 0.1, 20.0)])


def test_log_csv_round_trip_is_exact(tmp_path):
    objective = SyntheticObjective(profiles=("lm", "worn"), fail_above_c_sky_Ns_per_m=2e5)
    evaluator = Evaluator(objective, SerialExecutor())
    generator = np.random.default_rng(5)
    points = [objective.space.from_unit(generator.random(3)) for _ in range(20)]
    evaluator.evaluate(points[:12], starts=[0] * 12)
    evaluator.evaluate(points[12:], starts=[1] * 8)
    assert evaluator.log.failures(), "the test needs a failed evaluation in the log"
    path = tmp_path / "log.csv"
    evaluator.log.write_csv(path)
    loaded = EvaluationLog.read_csv(path)
    assert loaded.profiles == ("lm", "worn")
    assert loaded.same_outcome(evaluator.log)
    assert [r.wall_time_s for r in loaded] == [r.wall_time_s for r in evaluator.log]
    header = path.read_text().splitlines()[0].split(",")
    assert header[:8] == ["evaluation", "batch", "start", "c_sky_Ns_per_m", "alpha", "beta", "k_sc_N_per_m", "status"]
    assert "L_tos_worn" in header


def test_reading_a_foreign_csv_names_the_file_and_row(tmp_path):
    path = tmp_path / "other.csv"
    path.write_text("time_s,force_N\n0,1\n")
    with pytest.raises(InputError, match=r"other.csv: row 1"):
        EvaluationLog.read_csv(path)
