"""The full-vehicle L_tos objective: Eq. 39 on the simulated indices, soft computed once, seeds, determinism.

The default run uses one condition and a short window (the compiled closed loops are cached on disk); the
real-objective claims of the issue (optimiser vs. the paper's grid) are behind the slow marker.
"""

import dataclasses
import pickle

import pytest

from efclab.errors import InputError
from efclab.parallel import SerialExecutor, process_pool
from efclab.simulate.full_vehicle_runs import evaluate_indices
from efclab.tune.full_vehicle import TUNING_INTEGRATOR, FullVehicleObjective, full_vehicle_objective
from efclab.tune.grid import GridSettings, run_grid
from efclab.tune.optimise import OptimiserSettings, optimise
from efclab.tune.space import ParameterPoint

POINT = ParameterPoint(1.1e5, 0.2, 20.0)


@pytest.fixture(scope="module")
def one_condition():
    objective = full_vehicle_objective(profiles=("worn",), speeds_km_per_h=(80.0,), duration_s=5.0, seed=3)
    return objective.prepare(SerialExecutor())


def test_l_tos_is_eq_39_of_the_simulated_indices(one_condition):
    result = one_condition(POINT)
    settings = one_condition.settings
    assert settings.integrator == TUNING_INTEGRATOR == "exponential"
    parameters = {"c_sky": 1.1e5, "alpha": 0.2, "beta": 20.0}
    efc = evaluate_indices("worn", 80.0, "efc", parameters, seed=3, duration_s=5.0, settings=settings)
    soft = evaluate_indices("worn", 80.0, "soft", seed=3, duration_s=5.0, settings=settings)
    W = efc.sperling / soft.sperling
    J = efc.jerk_rms_m_per_s3 / soft.jerk_rms_m_per_s3
    D = efc.deflection_rms_mm / soft.deflection_rms_mm
    assert result.W_tos == pytest.approx(W, rel=1e-12)
    assert result.J_tos == pytest.approx(J, rel=1e-12)
    assert result.D_tos == pytest.approx(D, rel=1e-12)
    assert result.L_tos == pytest.approx(W + 0.1 * J + 0.1 * D, rel=1e-12)
    condition = result.profile("worn").conditions[0]
    assert condition.seed == 3 and condition.soft.rms_deflection_m == pytest.approx(soft.deflection_rms_mm * 1e-3)


def test_the_objective_s_integrator_gives_the_rk4_loop_s_l_tos(one_condition):
    """The objective runs EFC and soft on the exponential loop (TUNING_INTEGRATOR): within 5e-5 of the RK4 loop's
    L_tos and its three ratios (over the paper's grid: L 7.8e-7, J 1.0e-5 at worst; module comment)."""
    from efclab.simulate.evaluation_settings import EvaluationSettings

    rk4 = dataclasses.replace(one_condition, settings=EvaluationSettings(integrator="rk4"), soft_reference=())
    exact, fast = rk4(POINT), one_condition(POINT)
    for name in ("L_tos", "W_tos", "J_tos", "D_tos"):
        assert getattr(fast, name) == pytest.approx(getattr(exact, name), rel=5e-5), name
    assert fast.L_tos != exact.L_tos  # two integrators, not one


def test_soft_reference_is_computed_once_and_travels_with_the_objective(one_condition):
    assert len(one_condition.soft_reference) == 1
    lazy = FullVehicleObjective(profiles=("worn",), speeds_km_per_h=(80.0,), duration_s=5.0, seed=3)
    assert lazy(POINT) == one_condition(POINT)  # same numbers, with or without prepare
    copy = pickle.loads(pickle.dumps(one_condition))
    assert copy.soft_reference == one_condition.soft_reference and copy(POINT) == one_condition(POINT)


def test_another_seed_is_another_track(one_condition):
    other = one_condition.with_seed(4)
    assert other.soft_reference == () and other.seed == 4
    assert other(POINT).L_tos != one_condition(POINT).L_tos


def test_bad_configuration_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="unknown wheel profile"):
        full_vehicle_objective(profiles=("new",))
    with pytest.raises(InputError, match="damper file not found"):
        full_vehicle_objective(damper_file=tmp_path / "missing.json")


@pytest.mark.slow
def test_real_objective_same_result_on_one_and_two_workers():
    objective = full_vehicle_objective(profiles=("worn",), speeds_km_per_h=(80.0,), duration_s=5.0, seed=3)
    settings = OptimiserSettings(budget=6, seed=1)
    serial = optimise(objective.prepare(SerialExecutor()), settings)
    with process_pool(2) as pool:
        parallel = optimise(objective.prepare(pool), settings, pool)
    assert parallel.same_outcome(serial)


@pytest.mark.slow
@pytest.mark.parametrize("profile", ["lm", "worn"])
def test_optimiser_beats_the_paper_grid_and_nears_the_fine_grid_on_the_real_objective(profile):
    objective = full_vehicle_objective(profiles=(profile,))
    with process_pool(2) as pool:
        objective = objective.prepare(pool)
        tuned = optimise(objective, OptimiserSettings(budget=100, seed=0), pool).best_summary()["L_tos"]
        grid = run_grid(objective, GridSettings.paper(), pool).best()["L_tos"]
        fine = run_grid(objective, GridSettings.paper(refinement=2), pool).best()["L_tos"]
    assert tuned <= grid
    assert tuned <= 1.005 * fine
