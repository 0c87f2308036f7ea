"""The multi-start search on objectives with a known optimum: it finds it, within budget, reproducibly."""

import math

import numpy as np
import pytest

from efclab.parallel import SerialExecutor, process_pool
from efclab.tune.grid import GridSettings, run_grid
from efclab.tune.optimise import (
    METHODS,
    OptimiserSettings,
    TuningResult,
    draw_start_tasks,
    optimise,
    recheck_on_fresh_seeds,
)
from efclab.tune.space import SearchSpace
from efclab.tune.synthetic import SyntheticObjective

# The synthetic objective is shaped on the paper's box; search it there.
PAPER = SearchSpace.paper()


@pytest.mark.parametrize("profile", ["lm", "worn"])
def test_default_search_beats_the_paper_grid_and_nears_the_optimum(profile):
    objective = SyntheticObjective(profiles=(profile,))
    optimum_value = objective.profile_value(profile, objective.optimum(profile))
    grid_best = run_grid(objective).best()["L_tos"]
    fine_grid_best = run_grid(objective, GridSettings.paper(refinement=2)).best()["L_tos"]
    result = optimise(objective, OptimiserSettings(space=PAPER, budget=100, seed=1))
    best = result.best_summary()["L_tos"]
    assert result.evaluations == 100
    assert best <= grid_best
    assert best <= 1.005 * fine_grid_best
    assert best - optimum_value < 0.01  # the ripple's local minima are 0.004 deep


def test_smooth_bowl_is_solved_to_the_known_point():
    objective = SyntheticObjective(ripple_amplitude=0.0, kink=0.0)
    result = optimise(objective, OptimiserSettings(space=PAPER, budget=100, seed=0))
    unit_error = objective.space.to_unit(result.best_point) - objective.space.to_unit(objective.optimum("lm"))
    assert np.max(np.abs(unit_error)) < 0.02


@pytest.mark.parametrize("method", METHODS)
def test_every_method_respects_the_budget_and_reports_consistently(method):
    objective = SyntheticObjective()
    result = optimise(objective, OptimiserSettings(space=PAPER, method=method, budget=37, seed=4))
    assert result.evaluations == 37 and result.stop_reason == "budget"
    assert sum(start.evaluations for start in result.starts) == 37
    values = result.log.values()
    assert result.best_record.L_tos == values.min()
    assert np.all(np.diff(result.best_so_far()) <= 0)
    for start in result.starts:
        own = [record.L_tos for record in result.log if record.start == start.index]
        assert start.best_value == min(own)
        assert start.stop_reason in ("budget", "tolerance")
    assert all(objective.space.contains(record.point) for record in result.log)


def test_same_seed_same_result_other_seed_other_starts():
    objective = SyntheticObjective()
    settings = OptimiserSettings(space=PAPER, budget=40, seed=11, starts=3)
    first, second = optimise(objective, settings), optimise(objective, settings)
    assert first.same_outcome(second)
    other = optimise(objective, OptimiserSettings(space=PAPER, budget=40, seed=12, starts=3))
    assert [s.start_point for s in other.starts] != [s.start_point for s in first.starts]


def test_start_points_are_drawn_up_front_inside_the_cube_and_distinct():
    tasks = draw_start_tasks(OptimiserSettings(space=PAPER, starts=5, seed=3))
    assert tasks == draw_start_tasks(OptimiserSettings(space=PAPER, starts=5, seed=3))
    units = np.array([task.unit_start for task in tasks])
    assert units.shape == (5, 3) and np.all((units >= 0) & (units <= 1))
    assert len({task.seed for task in tasks}) == 5 and len({tuple(u) for u in units}) == 5


def test_the_global_numpy_generator_is_left_alone():
    state = np.random.get_state()[1].copy()  # noqa: NPY002 - the legacy global state is what must stay untouched
    for method in METHODS:
        optimise(SyntheticObjective(), OptimiserSettings(space=PAPER, method=method, budget=20, seed=2))
    assert np.array_equal(np.random.get_state()[1], state)  # noqa: NPY002


def test_failed_evaluations_are_infinite_and_the_search_goes_on():
    objective = SyntheticObjective(fail_above_c_sky_Ns_per_m=1.4e5)
    result = optimise(objective, OptimiserSettings(space=PAPER, budget=60, seed=0, starts=4))
    failures = result.log.failures()
    assert failures and all(math.isinf(record.L_tos) for record in failures)
    assert result.evaluations == 60
    assert result.best_point.c_sky_Ns_per_m <= 1.4e5
    assert result.best_summary()["L_tos"] - objective.profile_value("lm", objective.optimum("lm")) < 0.02


def test_a_search_that_converges_before_the_budget_says_so():
    objective = SyntheticObjective(ripple_amplitude=0.0, kink=0.0)
    result = optimise(
        objective, OptimiserSettings(space=PAPER, budget=10_000, seed=0, max_restarts=0, f_tolerance=1e-4)
    )
    assert result.stop_reason == "converged" and result.evaluations < 10_000
    assert all(start.stop_reason == "tolerance" for start in result.starts)


def test_the_result_saves_and_loads_back(tmp_path):
    objective = SyntheticObjective(fail_above_c_sky_Ns_per_m=2e5)
    result = optimise(objective, OptimiserSettings(space=PAPER, budget=30, seed=5, starts=3))
    result.save(tmp_path / "run.json")
    assert (tmp_path / "run.evaluations.csv").exists()
    loaded = TuningResult.load(tmp_path / "run.json")
    assert loaded.same_outcome(result)
    assert loaded.summary() == result.summary()


def test_one_or_two_worker_processes_give_the_same_result():
    objective = SyntheticObjective(profiles=("lm", "worn"), fail_above_c_sky_Ns_per_m=2.5e5)
    settings = OptimiserSettings(space=PAPER, budget=24, seed=8, starts=3)
    serial = optimise(objective, settings, SerialExecutor())
    with process_pool(2) as pool:
        parallel = optimise(objective, settings, pool)
    assert parallel.same_outcome(serial)


@pytest.mark.parametrize(
    ("changes", "message"),
    [({"budget": 0}, "budget"), ({"method": "simplex"}, "unknown"), ({"method": "direct", "starts": 3}, "DIRECT")],
)
def test_invalid_settings_are_rejected(changes, message):
    with pytest.raises(ValueError, match=message):
        OptimiserSettings(**changes)


def test_winners_are_rechecked_on_fresh_seeds_and_the_recheck_is_saved(tmp_path):
    objective = SyntheticObjective()
    result = optimise(objective, OptimiserSettings(space=PAPER, budget=30, seed=6, starts=2))
    checked = recheck_on_fresh_seeds(objective, result, [11, 12])
    assert checked.evaluations == result.evaluations  # outside the search's budget and log
    entries = checked.recheck["starts"]
    assert [entry["index"] for entry in entries] == [0, 1]
    for entry, start in zip(entries, result.starts, strict=True):
        expected = [objective.with_seed(seed)(start.best_point).L_tos for seed in (11, 12)]
        assert entry["L_tos_fresh"] == expected and entry["L_tos_search"] == start.best_value
        assert entry["L_tos_fresh"][0] != entry["L_tos_search"]  # another seed is another objective
    checked.save(tmp_path / "run.json")
    assert TuningResult.load(tmp_path / "run.json").recheck == checked.recheck


def test_with_beta_fixed_the_search_stays_on_the_paper_plane_and_beats_its_grid():
    objective = SyntheticObjective()
    space = SearchSpace(beta_bounds=(20.0, 20.0), c_sky_bounds_Ns_per_m=(2e4, 3e5), alpha_bounds=(-0.4, 0.6))
    assert space.free == ("c_sky_Ns_per_m", "alpha")  # the optimiser searches a plane, not a cube
    result = optimise(objective, OptimiserSettings(budget=100, seed=0, space=space))
    assert {record.point.beta for record in result.log} == {20.0}
    assert result.best_summary()["L_tos"] <= run_grid(objective).best()["L_tos"]
