"""The NSGA-II front search: it finds a known front, within budget, reproducibly, and saves what it found."""

import functools
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from efclab.tune.pareto import ParetoResult, ParetoSettings, hypervolume, non_dominated, pareto_front
from efclab.tune.synthetic import _TRADE_OFF_UNIT, SyntheticObjective

SMOOTH = SyntheticObjective(profiles=("lm",), ripple_amplitude=0.0, kink=0.0)


@functools.cache
def _true_front(objective: SyntheticObjective, samples: int = 1001) -> np.ndarray:
    """The known front of the smooth synthetic objective, densely sampled.

    Its W, J and D are quadratic bowls with one curvature matrix and centres u*, u* - t, u* + t (collinear), so a
    weighted sum of them is minimised at the weighted mean of the centres: the Pareto set is the segment
    u* + tau*t, tau in [-1, 1], and the front is its image (a curve, sampled here).
    """
    space = objective.space
    centre = space.to_unit(objective.optimum("lm"))
    points = [space.from_unit(centre + tau * _TRADE_OFF_UNIT) for tau in np.linspace(-1.0, 1.0, samples)]
    return np.array([[getattr(objective(point), name) for name in ("W_tos", "J_tos", "D_tos")] for point in points])


def test_non_dominated_and_hypervolume_on_hand_made_sets():
    values = np.array([[1.0, 3.0], [2.0, 2.0], [3.0, 1.0], [2.5, 2.5], [2.0, 2.0]])
    assert non_dominated(values).tolist() == [0, 1, 2]  # (2.5, 2.5) dominated, the duplicate counted once
    # staircase area up to (4, 4): 3*1 + 2*1 + 1*1
    assert hypervolume(values, [4.0, 4.0]) == pytest.approx(6.0)


@pytest.mark.parametrize("seed", [0, 1])
def test_the_known_front_is_found_within_two_percent_of_its_hypervolume(seed):
    true = _true_front(SMOOTH)
    ideal, nadir = true.min(axis=0), true.max(axis=0)

    def normalised(values):
        return (values - ideal) / (nadir - ideal)

    reference = [1.1, 1.1, 1.1]  # the true front's nadir + 10 % of its range
    true_volume = hypervolume(normalised(true), reference)
    # 800 evaluations: the 300 of the real searches reach 0.961-0.984 of the volume here (docs/tune.md).
    result = pareto_front(SMOOTH, ParetoSettings(budget=800, seed=seed, space=SMOOTH.space))
    found = hypervolume(normalised(result.front_values()), reference)
    assert found == pytest.approx(true_volume, rel=0.02)
    assert found <= true_volume * (1 + 1e-9)  # no set of evaluated points can beat the true front


def test_same_seed_same_log_whatever_the_executor_and_the_budget_is_hard():
    objective = SyntheticObjective(profiles=("lm", "worn"))
    settings = ParetoSettings(budget=47, population=10, seed=3, space=objective.space)
    serial = pareto_front(objective, settings)
    with ThreadPoolExecutor(max_workers=3) as pool:
        threaded = pareto_front(objective, settings, pool)
    assert serial.evaluations == 47 and serial.stop_reason == "budget"
    assert threaded.same_outcome(serial)
    other = pareto_front(objective, ParetoSettings(budget=47, population=10, seed=4, space=objective.space))
    assert not other.same_outcome(serial)
    assert all(objective.space.contains(record.point) for record in serial.log)


def test_failures_stay_off_the_front_and_the_search_goes_on():
    objective = SyntheticObjective(fail_above_c_sky_Ns_per_m=1.5e5)
    result = pareto_front(objective, ParetoSettings(budget=60, population=12, seed=0, space=objective.space))
    assert result.evaluations == 60 and result.log.failures()
    assert all(row["c_sky_Ns_per_m"] <= 1.5e5 for row in result.front())


def test_the_front_is_non_dominated_holds_the_L_tos_optimum_and_round_trips(tmp_path):
    objective = SyntheticObjective()
    result = pareto_front(objective, ParetoSettings(budget=60, population=12, seed=2, space=objective.space))
    front = result.front()
    values = np.array([[row[name] for name in ("W_tos", "J_tos", "D_tos")] for row in front])
    for record in result.log:  # no evaluation dominates a front member
        if record.ok:
            other = np.array([record.result.W_tos, record.result.J_tos, record.result.D_tos])
            assert not np.any(np.all(other <= values, axis=1) & np.any(other < values, axis=1))
    best = result.best_summary()
    assert best["L_tos"] == min(record.L_tos for record in result.log)
    assert any(row["L_tos"] == best["L_tos"] for row in front)
    for row in front:
        assert row["L_tos"] == pytest.approx(row["W_tos"] + 0.1 * row["J_tos"] + 0.1 * row["D_tos"])
    result.save(tmp_path / "pareto.json")
    loaded = ParetoResult.load(tmp_path / "pareto.json")
    assert loaded.same_outcome(result) and loaded.front() == front
    assert (tmp_path / "pareto_front.csv").read_text().splitlines()[0].startswith("c_sky_Ns_per_m,alpha,beta")


@pytest.mark.parametrize(("changes", "message"), [({"population": 2}, "population"), ({"budget": 5}, "budget")])
def test_invalid_settings_are_rejected(changes, message):
    with pytest.raises(ValueError, match=message):
        ParetoSettings(**changes)
