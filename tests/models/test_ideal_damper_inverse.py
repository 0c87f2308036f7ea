"""Realising a demand on an ideal variable damper: force -> damping, level -> damping."""

import numpy as np
import pytest

from efclab.backend import CASADI, NUMPY
from efclab.models.damper.base import Demand, Measurement
from efclab.models.damper.ideal_damper import damping_for_demand, damping_for_force, damping_for_level

MINIMUM_DAMPING_NS_PER_M = 1.0e4
MAXIMUM_DAMPING_NS_PER_M = 1.2e5


def damping(force_N, rate_m_per_s):
    return float(damping_for_force(NUMPY, force_N, rate_m_per_s, MINIMUM_DAMPING_NS_PER_M, MAXIMUM_DAMPING_NS_PER_M))


@pytest.mark.parametrize(
    ("force_N", "rate_m_per_s", "expected_Ns_per_m"),
    [
        (-3000.0, 0.1, 3.0e4),  # dissipative, inside the band: c = -F_d / v
        (3000.0, -0.1, 3.0e4),
        (-50000.0, 0.1, 1.2e5),  # would need 5e5: clipped to c_max
        (-500.0, 0.1, 1.0e4),  # would need 5e3: clipped to c_min
        (3000.0, 0.1, 1.0e4),  # F_d * v > 0 would inject power: c_min
        (3000.0, 0.0, 1.0e4),  # no rate: c_min, and no division by zero
        (0.0, 0.1, 1.0e4),
        (-3000.0, 1e-12, 1.2e5),  # tiny rate, dissipative: the ratio is huge, clipped
        (3000.0, -1e-15, 1.2e5),
    ],
)
def test_force_to_damping_hand_cases(force_N, rate_m_per_s, expected_Ns_per_m):
    assert damping(force_N, rate_m_per_s) == pytest.approx(expected_Ns_per_m, rel=1e-12)


def test_realised_force_equals_the_demand_when_feasible_and_the_damper_never_injects_power():
    rng = np.random.default_rng(1)
    for _ in range(500):
        force_N, rate_m_per_s = rng.normal(0.0, 5000.0), rng.normal(0.0, 0.1)
        coefficient = damping(force_N, rate_m_per_s)
        damper_force_N = coefficient * rate_m_per_s  # the carbody receives -damper_force_N
        assert damper_force_N * rate_m_per_s >= 0  # dissipation
        feasible = force_N * rate_m_per_s < 0 and (
            MINIMUM_DAMPING_NS_PER_M <= -force_N / rate_m_per_s <= MAXIMUM_DAMPING_NS_PER_M
        )
        if feasible:
            assert -damper_force_N == pytest.approx(force_N, rel=1e-12)


def test_level_to_damping():
    levels = np.array([-0.5, 0.0, 0.3, 0.7, 1.0, 2.0])
    expected = MINIMUM_DAMPING_NS_PER_M + np.clip(levels, 0, 1) * (MAXIMUM_DAMPING_NS_PER_M - MINIMUM_DAMPING_NS_PER_M)
    np.testing.assert_allclose(
        damping_for_level(NUMPY, levels, MINIMUM_DAMPING_NS_PER_M, MAXIMUM_DAMPING_NS_PER_M), expected
    )


def test_dispatch_on_the_demand():
    measurement = Measurement(0.0, 0.0, 0.0, -0.2)
    level = damping_for_demand(NUMPY, Demand.LEVEL, 0.5, measurement, 1e4, 1.2e5)
    force = damping_for_demand(NUMPY, Demand.FORCE, 8000.0, measurement, 1e4, 1.2e5)
    assert float(level) == pytest.approx(6.5e4) and float(force) == pytest.approx(4.0e4)


def test_casadi_gives_the_same_numbers_and_finite_derivatives_at_zero_rate():
    import casadi

    force, rate = casadi.SX.sym("force"), casadi.SX.sym("rate")
    coefficient = damping_for_force(CASADI, force, rate, MINIMUM_DAMPING_NS_PER_M, MAXIMUM_DAMPING_NS_PER_M)
    function = casadi.Function(
        "inverse", [force, rate], [coefficient, casadi.jacobian(coefficient, casadi.vertcat(force, rate))]
    )
    rng = np.random.default_rng(2)
    for force_N, rate_m_per_s in [(3000.0, 0.0), (-3000.0, 0.0), (0.0, 0.0), *rng.normal(0.0, [5000.0, 0.1], (200, 2))]:
        value, derivative = function(force_N, rate_m_per_s)
        assert float(value) == pytest.approx(damping(force_N, rate_m_per_s), rel=1e-14)
        assert np.all(np.isfinite(np.array(derivative)))
