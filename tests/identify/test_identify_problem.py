"""The hysteresis NLP's derivatives, assembled by hand from the sensitivity chains (gradient, constraint Jacobian,
Gauss-Newton Hessian), against CasADi's own derivatives of the same objective, constraints and residuals (an
independent computation), at a point away from the optimum."""

from __future__ import annotations

import casadi
import numpy as np
import pytest

from efclab.identify.parameterisation import HysteresisFitSettings
from efclab.identify.problem import NODE_DAMPING, THETA_DAMPING, HysteresisProblem
from efclab.identify.scoring import prepare_test
from efclab.identify.synthetic_tests import sine_tests
from tests.identify.test_identify_fit import TRUE_LAW


def dense(value) -> np.ndarray:
    return np.asarray(casadi.densify(value), dtype=float)


@pytest.mark.parametrize("free_exponent", [False, True])
def test_the_assembled_derivatives_are_those_of_the_nlp(free_exponent):
    rng = np.random.default_rng(5)
    tests = [test for test, _ in sine_tests(TRUE_LAW, 0.01, 2.0, (0.0, 1.0), 1.5, 1000.0, 0.01, rng)]
    settings = HysteresisFitSettings(
        starts=1, warm_up_s=0.25, fit_duration_s=0.5, shooting_interval=50, fit_exponent=free_exponent
    )
    problem = HysteresisProblem([prepare_test(t, settings.warm_up_s) for t in tests], settings)
    theta = problem.law_map.initial_guess(problem.tests)
    theta = theta + 0.05 * rng.standard_normal(theta.size)  # not at the optimum: the residuals are not small
    lower, upper = problem.law_map.bounds()
    w = problem.initial_variables(np.clip(theta, lower + 1e-3, upper - 1e-3))
    # the nodes off their continuous trajectory, so that the continuity constraints are not zero
    w[problem.law_map.size :] += 1e-3 * rng.standard_normal(w.size - problem.law_map.size)
    solver = problem.solver
    empty = casadi.DM(0, 1)
    x = casadi.MX.sym("x", w.size)
    objective = solver.get_function("nlp_f")(x, empty)
    constraints = solver.get_function("nlp_g")(x, empty)
    residuals = problem._nlp["residuals"](x)
    reference = casadi.Function(
        "reference",
        [x],
        [casadi.gradient(objective, x), constraints, casadi.jacobian(constraints, x), casadi.jacobian(residuals, x)],
    )
    gradient, constraint_values, constraint_jacobian, residual_jacobian = (dense(v) for v in reference(w))

    _, assembled_gradient = solver.get_function("nlp_grad_f")(w, empty)
    assembled_g, assembled_jacobian = solver.get_function("nlp_jac_g")(w, empty)
    weight = 0.7
    assembled_hessian = solver.get_function("nlp_hess_l")(w, empty, weight, np.zeros(constraint_values.size))
    np.testing.assert_allclose(dense(assembled_gradient), gradient, rtol=1e-9, atol=1e-9 * np.max(np.abs(gradient)))
    np.testing.assert_allclose(dense(assembled_g), constraint_values, rtol=1e-10, atol=1e-12)
    scale = np.max(np.abs(constraint_jacobian), axis=0, keepdims=True) + 1e-300
    assert np.max(np.abs(dense(assembled_jacobian) - constraint_jacobian) / scale) < 1e-9
    damping = np.zeros(w.size)
    damping[: problem.law_map.size] = THETA_DAMPING
    for block in problem.blocks:
        damping[block.node_offset + 1 : block.node_offset + 2 * (block.intervals + 1) : 2] = NODE_DAMPING
    gauss_newton = np.triu(2.0 * weight * (residual_jacobian.T @ residual_jacobian + np.diag(damping)))
    hessian = dense(assembled_hessian)
    assert np.max(np.abs(hessian - gauss_newton)) < 1e-9 * np.max(np.abs(gauss_newton))


def test_parameters_left_next_to_a_bound_are_put_on_it():
    """IPOPT's interior point ends a bound-active parameter ~mu/z off its bound (the shipped fit: n = 1 + 3.7e-8):
    it is put on the bound (n = 1 exactly, f = 0 exactly), the rest untouched, the objective re-evaluated; kf,
    which then acts on no force, gets no standard error instead of a meaningless one."""
    from efclab.identify.uncertainty import standard_errors

    rng = np.random.default_rng(6)
    tests = [test for test, _ in sine_tests(TRUE_LAW, 0.01, 2.0, (0.0, 1.0), 1.5, 1000.0, 0.01, rng)]
    settings = HysteresisFitSettings(starts=1, warm_up_s=0.25, fit_duration_s=0.5, shooting_interval=50)
    problem = HysteresisProblem([prepare_test(t, settings.warm_up_s) for t in tests], settings)
    law_map = problem.law_map
    lower, upper = law_map.bounds()
    theta = np.clip(law_map.initial_guess(problem.tests), lower + 1e-3, upper - 1e-3)
    exponent, friction = law_map.index["exponent_n"], law_map.index["f_scaled"]
    theta[exponent] = lower[exponent] + 1e-8 * (upper[exponent] - lower[exponent])
    theta[friction] = lower[friction] + 2e-7 * (upper[friction] - lower[friction])
    w = problem.initial_variables(theta)
    objective = float(casadi.sumsqr(problem._nlp["residuals"](w)))

    snapped, snapped_w, snapped_objective = problem._on_bounds(theta, w, objective)

    assert snapped[exponent] == lower[exponent] == 1.0 and snapped[friction] == 0.0
    others = np.ones(theta.size, dtype=bool)
    others[[exponent, friction]] = False
    np.testing.assert_array_equal(snapped[others], theta[others])
    np.testing.assert_array_equal(snapped_w[theta.size :], w[theta.size :])
    assert snapped_objective == float(casadi.sumsqr(problem._nlp["residuals"](snapped_w)))
    assert snapped_objective <= objective * (1.0 + 1e-6)
    law = law_map.law(snapped)
    assert law.n == 1.0 and law.f_N == (0.0,)
    entries = {entry["name"]: entry for entry in standard_errors(problem, snapped, snapped_w)[0]}
    assert entries["kf_per_m"]["standard_error"] is None and "acts on no" in entries["kf_per_m"]["note"]
    assert entries["exponent_n"]["standard_error"] is None  # at its bound
    assert entries["k1_N_per_m"]["standard_error"] is not None  # interior: determined

    # an interior point is left alone (1e-3 of the range from every bound)
    interior = np.clip(theta, lower + 1e-3 * (upper - lower), upper - 1e-3 * (upper - lower))
    w = problem.initial_variables(interior)
    unchanged, _, _ = problem._on_bounds(interior, w, 1.0)
    np.testing.assert_array_equal(unchanged, interior)


def test_a_start_that_has_not_reached_the_data_based_start_is_abandoned():
    """HysteresisFitSettings.abandon_after_iterations: a drawn start whose objective after that many iterations is
    still above the data-based start point's is stopped there (and loses to any start that ran to the end); a
    start that is below it runs on, and the data-based start itself is never abandoned."""
    import dataclasses

    from efclab.identify.problem import ABANDONED_STATUS

    rng = np.random.default_rng(7)
    tests = [test for test, _ in sine_tests(TRUE_LAW, 0.01, 2.0, (0.0, 1.0), 1.5, 1000.0, 0.01, rng)]
    settings = HysteresisFitSettings(
        starts=2, warm_up_s=0.25, fit_duration_s=0.5, shooting_interval=50, abandon_after_iterations=3
    )
    prepared = [prepare_test(t, settings.warm_up_s) for t in tests]
    problem = HysteresisProblem(prepared, settings)
    law_map = problem.law_map
    lower, upper = law_map.bounds()
    guess = law_map.initial_guess(problem.tests)
    far = lower + 0.98 * (upper - lower)  # every parameter near its upper bound: a poor start
    w_far = problem.initial_variables(np.clip(far, lower + 1e-6, upper - 1e-6))
    assert float(casadi.sumsqr(problem._nlp["residuals"](w_far))) > problem.guess_objective

    abandoned = problem.solve(far, 1)
    assert abandoned.status == ABANDONED_STATUS and not abandoned.success
    assert abandoned.iterations == 3 and abandoned.objective > problem.guess_objective

    from_guess = problem.solve(guess, 1)  # drawn, but below the bar after 3 iterations: runs on
    assert from_guess.status != ABANDONED_STATUS and from_guess.iterations > 3
    assert from_guess.objective < problem.guess_objective

    exempt = problem.solve(far, 0)  # the data-based start's index: never abandoned
    assert exempt.status != ABANDONED_STATUS and exempt.iterations > 3

    unwatched = HysteresisProblem(prepared, dataclasses.replace(settings, abandon_after_iterations=None))
    assert unwatched._nlp["watch"] is None and unwatched.solve(far, 1).iterations > 3
