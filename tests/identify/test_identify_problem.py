"""The hysteresis NLP's constraint Jacobian, assembled by hand from the sensitivity chains, against CasADi's own
derivative of the same constraints (an independent computation), at a point away from the optimum."""

from __future__ import annotations


import casadi
import numpy as np
import pytest

from efclab.identify.parameterisation import HysteresisFitSettings
from efclab.identify.problem import HysteresisProblem
from efclab.identify.scoring import prepare_test
from efclab.identify.synthetic_tests import sine_tests
from tests.identify.test_identify_fit import TRUE_LAW


@pytest.mark.parametrize("free_exponent", [False, True])
def test_the_assembled_jacobian_is_the_derivative_of_the_constraints(free_exponent):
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
    w[problem.residual_offset :] += 0.1 * rng.standard_normal(problem.residual_count)
    w[problem.law_map.size : problem.residual_offset] += 1e-3 * rng.standard_normal(
        problem.residual_offset - problem.law_map.size
    )  # the nodes off their continuous trajectory, so that the continuity constraints are not zero
    solver = problem.solver
    assembled_g, assembled = solver.get_function("nlp_jac_g")(w, [])
    nlp = solver.get_function("nlp_g")
    x = casadi.MX.sym("x", w.size)
    g = nlp(x, casadi.MX(0, 1))
    reference = casadi.Function("reference", [x], [g, casadi.jacobian(g, x)])
    reference_g, reference_jacobian = reference(w)
    np.testing.assert_allclose(np.asarray(assembled_g), np.asarray(reference_g), rtol=1e-10, atol=1e-12)
    assembled, reference_jacobian = np.asarray(casadi.densify(assembled)), np.asarray(casadi.densify(reference_jacobian))
    scale = np.max(np.abs(reference_jacobian), axis=0, keepdims=True) + 1e-300
    assert np.max(np.abs(assembled - reference_jacobian) / scale) < 1e-9
    # every structural nonzero of the true Jacobian is in the assembled pattern
    assert not np.any((assembled == 0) & (np.abs(reference_jacobian) > 1e-12 * scale))
