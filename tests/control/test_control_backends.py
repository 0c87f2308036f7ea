"""NUMPY and CASADI back-ends give the same numbers for every strategy and for the sensing chain.

Each law is built once into a casadi.Function from SX symbols (as the compiled simulator does) and stepped
side by side with the plain NumPy evaluation on random inputs, states carried along by each back-end.
"""

import casadi
import numpy as np
import pytest

from efclab.backend import CASADI, NUMPY
from efclab.control import STRATEGY_NAMES, make_strategy
from efclab.control.sensing import SIGNAL_NAMES, SensingChain, SensingSettings
from efclab.models.damper.base import Measurement
from efclab.models.damper.ideal_damper import damping_for_demand

STEP_COUNT = 300


def random_rows(rng, count):
    # Deliberately include exact zeros and sign changes, where on-off laws switch.
    rows = rng.normal(0.0, [0.5, 0.05, 0.01, 0.05], (count, 4))
    rows[rng.random((count, 4)) < 0.05] = 0.0
    return rows


def symbolic_measurement():
    signals = casadi.SX.sym("signals", 4)
    return signals, Measurement(*(signals[index] for index in range(4)))


def as_vector(value):
    return np.array(casadi.DM(value)).ravel() if isinstance(value, casadi.DM) else np.atleast_1d(np.asarray(value))


@pytest.mark.parametrize("name", STRATEGY_NAMES)
@pytest.mark.parametrize("symbolic_parameters", [False, True])
def test_strategy_back_ends_agree(name, symbolic_parameters):
    strategy = make_strategy(name)
    state = casadi.SX.sym("state", strategy.state_size)
    signals, measurement = symbolic_measurement()
    names = list(strategy.tunable_parameters())
    parameters = casadi.SX.sym("parameters", len(names))
    # As the compiled simulator does: every tunable setting an input of the function, or all built in.
    symbolic = (
        strategy.with_parameters({n: parameters[i] for i, n in enumerate(names)}) if symbolic_parameters else strategy
    )
    output = symbolic.step(CASADI, state, measurement)
    # The ideal-damper realisation goes into the same function, as the simulator will use it.
    damping = damping_for_demand(CASADI, strategy.demand, output.value, measurement, 1.0e4, 1.2e5)
    next_state = output.state if strategy.state_size else casadi.SX(0, 1)
    function = casadi.Function(
        "strategy", [state, signals, parameters], [next_state, output.value, output.allocation, damping]
    )
    parameter_values = list(strategy.tunable_parameters().values())
    numeric_state = strategy.initial_state()
    symbolic_state = strategy.initial_state()
    for row in random_rows(np.random.default_rng(sum(map(ord, name))), STEP_COUNT):
        numeric = strategy.step(NUMPY, numeric_state, Measurement(*row))
        numeric_damping = damping_for_demand(NUMPY, strategy.demand, numeric.value, Measurement(*row), 1.0e4, 1.2e5)
        symbolic_state, value, allocation, symbolic_damping = function(symbolic_state, row, parameter_values)
        numeric_state = numeric.state
        np.testing.assert_allclose(as_vector(symbolic_state), as_vector(numeric_state), rtol=1e-12, atol=1e-15)
        assert float(value) == pytest.approx(float(numeric.value), rel=1e-12, abs=1e-12)
        assert float(allocation) == pytest.approx(float(numeric.allocation), rel=1e-12, abs=1e-15)
        assert float(symbolic_damping) == pytest.approx(float(numeric_damping), rel=1e-12)


@pytest.mark.parametrize(
    "settings",
    [
        SensingSettings(),
        SensingSettings(
            carbody_acceleration_noise_std_m_per_s2=0.05,
            carbody_velocity_noise_std_m_per_s=0.002,
            deflection_noise_std_m=1e-4,
            deflection_rate_noise_std_m_per_s=0.003,
            cutoff_Hz=30.0,
            delay_s=0.004,
        ),
        SensingSettings(cutoff_Hz=None, delay_s=0.002, start_in_steady_state=False),
    ],
)
def test_sensing_chain_back_ends_agree(settings):
    chain = SensingChain(settings)
    state = casadi.SX.sym("state", chain.state_size)
    signals, measurement = symbolic_measurement()
    noise = casadi.SX.sym("noise", 4)
    next_state, measured = chain.step(CASADI, state, measurement, noise)
    function = casadi.Function(
        "sensing", [state, signals, noise], [next_state, casadi.vertcat(*(getattr(measured, n) for n in SIGNAL_NAMES))]
    )
    rng = np.random.default_rng(12)
    rows = random_rows(rng, STEP_COUNT) + 0.01
    noise_rows = chain.noise_sequence(rng, STEP_COUNT)
    numeric_state = symbolic_state = chain.initial_state()
    for row, noise_row in zip(rows, noise_rows, strict=True):
        numeric_state, numeric = chain.step(NUMPY, numeric_state, Measurement(*row), noise_row)
        symbolic_state, symbolic = function(symbolic_state, row, noise_row)
        np.testing.assert_allclose(as_vector(symbolic_state), as_vector(numeric_state), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(
            as_vector(symbolic), [float(getattr(numeric, n)) for n in SIGNAL_NAMES], rtol=1e-12, atol=1e-15
        )
