"""The ideal variable damper: Maxwell element, command lag, demand realisation, passivity."""

import casadi
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from efclab.backend import CASADI, NUMPY
from efclab.errors import InputError
from efclab.fileio import data_file
from efclab.models.damper.base import Demand, Measurement
from efclab.models.damper.ideal_damper import IdealDamper
from efclab.models.parameters import read_parameter_file


@pytest.fixture(scope="module")
def damper():
    return IdealDamper.from_file()


def test_shipped_values_and_their_provenance(damper):
    assert damper.series_stiffness_N_per_m == 20e6
    assert damper.command_bandwidth_rad_per_s == pytest.approx(25 * np.pi)
    assert (damper.minimum_damping_Ns_per_m, damper.maximum_damping_Ns_per_m) == (15e3, 115e3)
    # Passive soft and hard at 0.3 and 0.7 of the range (the paper's 0.3 A and 0.7 A).
    assert damper.passive_command(0.3) == pytest.approx(45e3)
    assert damper.passive_command(0.7) == pytest.approx(85e3)
    sources = read_parameter_file(data_file("damper", "ideal_damper.toml")).sources["damper"]
    assert "paper" in sources["series_stiffness_N_per_m"]
    assert "assumption" in sources["minimum_damping_Ns_per_m"]
    assert "assumption" in sources["maximum_damping_Ns_per_m"]


def test_invalid_values_are_rejected(tmp_path):
    with pytest.raises(ValueError, match="maximum_damping"):
        IdealDamper(20e6, 78.5, 2e4, 1e4)
    with pytest.raises(ValueError, match="series_stiffness"):
        IdealDamper(0.0, 78.5, 1e4, 2e4)
    path = tmp_path / "damper.toml"
    path.write_text("[damper]\nseries_stiffness_N_per_m = 20e6\n")
    with pytest.raises(InputError, match="damper.toml"):
        IdealDamper.from_file(path)


def _integrate(damper, deflection_rate, command, duration_s, initial):
    def rhs(_, state):
        return np.asarray(damper.derivative(NUMPY, state, 0.0, deflection_rate(_), command(_)), dtype=float)

    return solve_ivp(rhs, (0.0, duration_s), initial, method="LSODA", rtol=1e-10, atol=1e-10, dense_output=True)


def test_maxwell_element_matches_its_complex_stiffness(damper):
    """At constant c, F/y = j w c k / (k + j w c): the steady-state force of a sinusoidal deflection."""
    damping = 45e3
    stiffness = damper.series_stiffness_N_per_m
    omega = 2 * np.pi * 30.0  # high enough that the spring's compliance matters (w c / k = 0.42)
    amplitude = 1e-3
    solution = _integrate(
        damper, lambda t: amplitude * omega * np.cos(omega * t), lambda t: damping, 0.5, [0.0, damping]
    )
    time = np.linspace(0.4, 0.5, 2001)
    force = solution.sol(time)[0]
    complex_stiffness = 1j * omega * damping * stiffness / (stiffness + 1j * omega * damping)
    expected = amplitude * np.abs(complex_stiffness) * np.sin(omega * time + np.angle(complex_stiffness))
    np.testing.assert_allclose(force, expected, atol=1e-6 * np.abs(complex_stiffness) * amplitude)


def test_command_lag_is_first_order_with_the_papers_bandwidth(damper):
    bandwidth = damper.command_bandwidth_rad_per_s
    solution = _integrate(damper, lambda t: 0.0, lambda t: 115e3, 0.2, [0.0, 15e3])
    time = np.linspace(0.0, 0.2, 51)
    expected = 115e3 - (115e3 - 15e3) * np.exp(-bandwidth * time)
    np.testing.assert_allclose(solution.sol(time)[1], expected, rtol=1e-7)


def test_level_and_force_demands(damper):
    measurement = Measurement(0.0, 0.1, 0.01, -0.2)
    assert damper.command_for(NUMPY, Demand.LEVEL, 0.5, measurement) == pytest.approx(65e3)
    assert damper.command_for(NUMPY, Demand.LEVEL, 1.7, measurement) == pytest.approx(115e3)  # clipped
    # Feasible: F_d * v < 0, c = -F_d / v.
    assert damper.command_for(NUMPY, Demand.FORCE, 10e3, measurement) == pytest.approx(50e3)
    assert damper.command_for(NUMPY, Demand.FORCE, 100e3, measurement) == pytest.approx(115e3)
    assert damper.command_for(NUMPY, Demand.FORCE, 1e3, measurement) == pytest.approx(15e3)
    # Infeasible (the damper would have to push): minimum damping; at zero rate no division warning.
    assert damper.command_for(NUMPY, Demand.FORCE, -10e3, measurement) == pytest.approx(15e3)
    still = Measurement(0.0, 0.1, 0.01, 0.0)
    assert damper.command_for(NUMPY, Demand.FORCE, 10e3, still) == pytest.approx(15e3)


def test_numpy_and_casadi_give_the_same_dynamics(damper):
    state = casadi.SX.sym("state", 2)
    rate, command = casadi.SX.sym("rate"), casadi.SX.sym("command")
    function = casadi.Function(
        "damper",
        [state, rate, command],
        [damper.derivative(CASADI, state, 0.0, rate, command), damper.force(CASADI, state, 0.0, rate, command)],
    )
    generator = np.random.default_rng(3)
    for _ in range(10):
        values = np.array([generator.normal() * 1e4, generator.uniform(15e3, 115e3)])
        v, c = generator.normal() * 0.1, generator.uniform(15e3, 115e3)
        derivative, force = (np.array(item, dtype=float).ravel() for item in function(values, v, c))
        np.testing.assert_allclose(derivative, damper.derivative(NUMPY, values, 0.0, v, c), rtol=1e-14)
        assert force[0] == values[0]


def test_the_damper_never_injects_energy_whatever_its_command(damper):
    """Random fast-switching commands and a random deflection: the energy the damper took in,
    W(t) = integral of F*dy_cf, never falls below the energy its spring holds, F^2/(2 k_m) (W(0) = 0, F(0) = 0)."""
    generator = np.random.default_rng(7)
    switch_times = np.sort(generator.uniform(0, 0.5, 100))
    levels = generator.uniform(15e3, 115e3, 101)
    frequencies = generator.uniform(0.5, 40, 5)
    phases = generator.uniform(0, 2 * np.pi, 5)

    def rate(t):
        return 0.05 * float(np.sin(2 * np.pi * frequencies * t + phases).sum())

    def rhs(t, state, command):
        derivative = damper.derivative(NUMPY, state[:2], 0.0, rate(t), command)
        return [*np.asarray(derivative, dtype=float), state[0] * rate(t)]  # third state: W(t)

    # The command holds between switches: integrate interval by interval (no discontinuity inside a solve).
    state, times, states = np.array([0.0, 15e3, 0.0]), [], []
    for start, stop, level in zip(np.r_[0.0, switch_times], np.r_[switch_times, 0.5], levels, strict=True):
        piece = solve_ivp(rhs, (start, stop), state, args=(level,), method="LSODA", rtol=1e-9, atol=1e-9)
        times.append(piece.t)
        states.append(piece.y)
        state = piece.y[:, -1]
    solution_t, solution_y = np.concatenate(times), np.hstack(states)
    force, work = solution_y[0], solution_y[2]
    stored = force**2 / (2 * damper.series_stiffness_N_per_m)
    assert np.min(work - stored) > -1e-6 * np.max(work)
    assert np.max(work) > 10.0  # it did take energy in
    # F*dy_cf itself dips below zero while the spring gives back what it stored: not a defect, a Maxwell element.
    assert np.any(force * np.array([rate(t) for t in solution_t]) < 0)
