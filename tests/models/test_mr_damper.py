"""The MR damper model for the simulators: lag, hysteresis on both back-ends, inverse model, damper file."""

from __future__ import annotations

import json
import math

import casadi
import numpy as np
import pytest
from scipy import signal

from efclab.backend import CASADI, NUMPY
from efclab.errors import InputError
from efclab.models.damper import mr_damper
from efclab.models.damper.base import Demand, Measurement
from efclab.models.damper.mr_damper import (
    CurrentLag,
    MRDamperModel,
    default_damper_file,
    energy_per_cycle_J,
    load_damper_file,
    model_from_json,
    simulate_force,
)

PAPER_LAG = CurrentLag((0.003433745, 0.0097444, 0.0097903), 0.0079687, 0.002)


@pytest.fixture(scope="module")
def damper() -> MRDamperModel:
    return load_damper_file(default_damper_file())


@pytest.fixture(scope="module")
def document() -> dict:
    return json.loads(default_damper_file().read_text(encoding="utf-8"))


def _transfer_function(lag: CurrentLag):
    numerator = [lag.zero_time_constant_s, 1.0] if lag.zero_time_constant_s else [1.0]
    denominator = np.array([1.0])
    for time_constant in lag.pole_time_constants_s:
        denominator = np.polymul(denominator, [time_constant, 1.0])
    return numerator, denominator


def test_lag_step_response_matches_the_transfer_function_and_the_paper():
    time_s = np.linspace(0.0, 0.2, 4001)
    _, reference = signal.step(_transfer_function(PAPER_LAG), T=time_s)
    delayed = np.interp(time_s - PAPER_LAG.delay_s, time_s, reference, left=0.0)
    np.testing.assert_allclose(PAPER_LAG.step_response(time_s), delayed, atol=2e-3)
    assert PAPER_LAG.step_response(np.array([1.0]))[0] == pytest.approx(1.0, abs=1e-9)  # unit DC gain
    # paper §5.2: "reaches about 90 % of its steady state value within 35 ms"
    assert 0.030 < PAPER_LAG.time_to_fraction_s(0.9) < 0.035


def test_lag_states_in_the_damper_follow_g_of_s(damper):
    model = MRDamperModel(damper.law, PAPER_LAG, damper.inverse_table)
    time_s = np.arange(0.0, 0.1, 5e-4)
    command = np.where(time_s >= 0.01, 1.0, 0.0)
    _, states = simulate_force(model, time_s, 0 * time_s, 0 * time_s, command, substeps=4)
    effective = np.array([float(model.effective_current(NUMPY, s, c)) for s, c in zip(states, command, strict=True)])
    _, reference, _ = signal.lsim(_transfer_function(PAPER_LAG), command, time_s)
    shifted = np.interp(time_s - PAPER_LAG.delay_s, time_s, reference, left=0.0)
    assert np.max(np.abs(effective - shifted)) < 0.03  # the sampled step smears over one 0.5 ms sample


def test_numpy_and_casadi_back_ends_agree(damper):
    rng = np.random.default_rng(3)
    state_symbol = casadi.SX.sym("state", damper.state_size)
    inputs = casadi.SX.sym("inputs", 3)
    function = casadi.Function(
        "damper",
        [state_symbol, inputs],
        [
            damper.derivative(CASADI, state_symbol, inputs[0], inputs[1], inputs[2]),
            damper.force(CASADI, state_symbol, inputs[0], inputs[1], inputs[2]),
        ],
    )
    for _ in range(20):
        state = np.concatenate([rng.normal(0, 1e-4, 1), rng.normal(0, 5e-3, 1), rng.uniform(0, 1, damper.lag.order)])
        x, v, i = rng.normal(0, 5e-3), rng.normal(0, 0.1), rng.uniform(0, 1)
        derivative, force = function(state, [x, v, i])
        np.testing.assert_allclose(damper.derivative(NUMPY, state, x, v, i), np.asarray(derivative).ravel(), rtol=1e-10)
        assert damper.force(NUMPY, state, x, v, i) == pytest.approx(float(force), rel=1e-10)


def test_linear_states_are_the_lag_and_nothing_else(damper):
    """linear_states() (the exponential integrator's exact lag) is the derivative's lag part, s' = A s + b c, and
    those states' rates depend on nothing else."""
    first, matrix, gain = damper.linear_states()
    generator = np.random.default_rng(3)
    for _ in range(5):
        state = generator.normal(size=damper.state_size) * np.array([1e-4, 1e-3] + [0.5] * damper.lag.state_size)
        command = generator.uniform(0.0, 1.0)
        rate = damper.derivative(NUMPY, state, generator.normal() * 1e-3, generator.normal() * 0.1, command)
        np.testing.assert_allclose(rate[first:], matrix @ state[first:] + gain * command, rtol=1e-12, atol=1e-12)
    symbols = casadi.SX.sym("s", damper.state_size)
    lag_rate = damper.derivative(CASADI, symbols, casadi.SX.sym("x"), casadi.SX.sym("v"), 0.3)[first:]
    assert not casadi.depends_on(lag_rate, symbols[:first])


def test_z_dynamics_have_finite_derivatives_at_rest(damper):
    """|z|^(n-1) z would give NaN derivatives at z = 0; z|z| does not."""
    state = casadi.SX.sym("state", damper.state_size)
    jacobian = casadi.Function("j", [state], [casadi.jacobian(damper.derivative(CASADI, state, 0.0, 0.05, 0.5), state)])
    hessian = casadi.Function("h", [state], [casadi.hessian(damper.force(CASADI, state, 0.0, 0.05, 0.5), state)[0]])
    rest = damper.initial_state()
    assert np.all(np.isfinite(np.asarray(jacobian(rest)))) and np.all(np.isfinite(np.asarray(hessian(rest))))


def test_energy_per_cycle_is_positive_and_rises_with_current(damper):
    lab = damper.at_lab_scale()
    energies = [energy_per_cycle_J(lab, current, 0.01, 1.0) for current in np.linspace(0.0, 1.0, 6)]
    assert all(e > 0 for e in energies)
    assert all(b > a for a, b in zip(energies, energies[1:], strict=False))
    # the vehicle sees force_scale times the lab damper
    assert energy_per_cycle_J(damper, 0.5, 0.01, 1.0) == pytest.approx(5.0 * energy_per_cycle_J(lab, 0.5, 0.01, 1.0))


def test_equivalent_damping_orders_the_passive_settings(damper):
    values = [damper.equivalent_damping_Ns_per_m(i, 0.01, 1.0) for i in (0.0, 0.3, 0.7, 1.0)]
    assert values == sorted(values) and values[0] > 0
    omega = 2 * math.pi
    assert values[1] == pytest.approx(energy_per_cycle_J(damper, 0.3, 0.01, 1.0) / (math.pi * omega * 1e-4))


def test_passive_and_level_commands(damper):
    assert damper.command_name == "current_A"
    assert damper.passive_command(damper.soft_level) == pytest.approx(0.3)
    assert damper.passive_command(damper.hard_level) == pytest.approx(0.7)
    measurement = Measurement(0.0, 0.0, 0.0, 0.1)
    assert damper.command_for(NUMPY, Demand.LEVEL, 1.4, measurement) == pytest.approx(1.0)
    assert damper.command_delay_s == pytest.approx(damper.lag.delay_s)


def test_inverse_model_realises_a_feasible_force(damper):
    table = damper.inverse_table
    for speed in (0.03, 0.08):
        for target_current in (0.2, 0.55, 0.9):
            forces = [float(f) for f in table.force_at(NUMPY, speed)]
            lab_force = float(np.interp(target_current, table.current_A, forces))
            # damper force +lab_force*scale at deflection rate +speed; the carbody receives F_d = -F
            demand = -lab_force * damper.force_scale
            current = damper.command_for(NUMPY, Demand.FORCE, demand, Measurement(0.0, 0.0, 0.0, speed))
            assert float(current) == pytest.approx(target_current, abs=1e-9)


def test_inverse_model_zero_when_infeasible_saturated_and_ramped(damper):
    at = lambda demand, rate: float(damper.command_for(NUMPY, Demand.FORCE, demand, Measurement(0, 0, 0, rate)))  # noqa: E731
    assert at(+1000.0, 0.05) == 0.0  # F_d and dy_cf of the same sign: the damper cannot push
    assert at(-1e7, 0.05) == pytest.approx(1.0)  # beyond the hardest setting: saturated at 1 A
    assert at(-1.0, 0.05) == pytest.approx(0.0)  # below the softest: 0 A
    full = at(-1e7, 0.02)
    assert at(-1e7, 0.01) == pytest.approx(0.5 * full)  # g_v ramps linearly over 0..0.02 m/s
    assert at(-1e7, -0.01) == 0.0  # negative rate, negative F_d: infeasible


def test_inverse_model_is_the_same_on_casadi(damper):
    demand, rate = casadi.SX.sym("demand"), casadi.SX.sym("rate")
    command = damper.command_for(CASADI, Demand.FORCE, demand, Measurement(0.0, 0.0, 0.0, rate))
    function = casadi.Function("inverse", [demand, rate], [command])
    for value, speed in ((-3000.0, 0.04), (-9000.0, -0.07), (2000.0, 0.05), (-500.0, 0.005)):
        expected = damper.command_for(NUMPY, Demand.FORCE, value, Measurement(0.0, 0.0, 0.0, speed))
        assert float(function(value, speed)) == pytest.approx(float(expected), abs=1e-12)


def test_shipped_file_has_what_the_simulators_need(damper, document):
    assert document["format"] == "efclab-mr-damper"
    assert damper.force_scale == 5.0
    assert damper.fastest_rate_per_s * 0.25e-3 < 2.785  # a 0.25 ms RK4 substep is stable
    assert document["physics"]["energy_rising_with_current"] and document["physics"]["energy_positive"]
    assert all(row["same_orientation"] for row in document["physics"]["loop_orientation"])


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.pop("model"), "lacks 'model'"),
        (lambda d: d.update(format="other"), "'format' is 'other'"),
        (lambda d: d["model"]["hysteresis"]["current_law"]["c0_Ns_per_m"].update(coefficients=["x"]), "c0_Ns_per_m"),
        (lambda d: d["model"]["lag"].update(pole_time_constants_s=[-0.01]), "positive"),
        (lambda d: d["model"]["inverse_table"]["force_N"].reverse(), "increase with current"),
    ],
)
def test_schema_errors_are_input_errors(document, change, message):
    broken = json.loads(json.dumps(document))
    change(broken)
    with pytest.raises(InputError, match=message):
        model_from_json(broken, "broken.json")


def test_unreadable_damper_files(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_damper_file(tmp_path / "absent.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json", encoding="utf-8")
    with pytest.raises(InputError, match="not valid JSON"):
        load_damper_file(bad)


def _law_with(**changes):
    """The shipped law with some Eq. 34 terms changed (e.g. xi/gamma, n)."""
    import dataclasses

    return dataclasses.replace(load_damper_file(default_damper_file()).law, **changes)


def test_the_general_exponent_at_two_agrees_with_the_exact_form():
    """n = 2 is simulated as z|z|; the smoothed |z|^(n-1) z form at n -> 2 gives the same force."""
    time_s = np.arange(2001) * 1e-3
    x, v = 0.01 * np.sin(2 * np.pi * time_s), 0.01 * 2 * np.pi * np.cos(2 * np.pi * time_s)
    current = np.full(time_s.size, 0.5)
    exact_law = _law_with(n=2.0)
    exact, _ = simulate_force(MRDamperModel(law=exact_law, lag=PAPER_LAG, force_scale=1.0), time_s, x, v, current)
    law = _law_with(n=2.0 + 1e-9)
    general, _ = simulate_force(MRDamperModel(law=law, lag=PAPER_LAG, force_scale=1.0), time_s, x, v, current)
    np.testing.assert_allclose(general, exact, atol=1e-6 * np.max(np.abs(exact)))


@pytest.mark.parametrize("exponent", [1.0, 1.0 + 3.7e-8, 1.5, 3.0, 4.0])
def test_the_exponent_without_pow_is_the_power_law(exponent):
    """A number n is simulated by products (n = 1..4) or exp/log, not pow: the rate is Eq. 34's
    -gamma |u| |z|_e^(n-1) z - xi u |z|_e^n + u written with ** (NumPy), on both back-ends, at z of both signs."""
    parameters = _law_with(n=exponent).at(NUMPY, 0.4)
    z = np.array([-8e-5, -1e-6, 0.0, 3e-7, 6e-5])
    y, x, v = 1e-3, 2e-3, np.array([0.05, -0.02, 0.1, -0.3, 0.2])
    rate = mr_damper.internal_rate(NUMPY, z, y, x, v, parameters)
    u = v - rate
    magnitude = np.sqrt(z * z + mr_damper.EXPONENT_SMOOTHING_M**2)
    expected = (
        -parameters.gamma_per_m2 * np.abs(u) * magnitude ** (exponent - 1.0) * z
        - parameters.xi_per_m2 * u * magnitude**exponent
        + u
    )
    numpy_rate, _ = mr_damper.hysteresis_rates(NUMPY, z, y, x, v, parameters)
    np.testing.assert_allclose(numpy_rate, expected, rtol=1e-13, atol=0.0)
    symbols = casadi.SX.sym("z"), casadi.SX.sym("v")
    function = casadi.Function(
        "rate", list(symbols), [mr_damper.hysteresis_rates(CASADI, symbols[0], y, x, symbols[1], parameters)[0]]
    )
    np.testing.assert_allclose(np.asarray(function(z, v)).ravel(), expected, rtol=1e-13, atol=0.0)


@pytest.mark.parametrize("exponent", [1.0, 1.5, 3.0])
def test_any_exponent_has_finite_derivatives_at_rest(exponent):
    damper = MRDamperModel(law=_law_with(n=exponent), lag=PAPER_LAG)
    state = casadi.SX.sym("state", damper.state_size)
    jacobian = casadi.Function("j", [state], [casadi.jacobian(damper.derivative(CASADI, state, 0.0, 0.05, 0.5), state)])
    assert np.all(np.isfinite(np.asarray(jacobian(damper.initial_state()))))


@pytest.mark.parametrize(("ratio", "exponent"), [(1.0, 2.0), (1.5, 2.0), (2.5, 1.0), (-0.5, 1.5)])
def test_z_stays_within_the_yield_displacement_for_xi_over_gamma_above_minus_one(ratio, exponent):
    """|z| <= z_y = (A/(gamma + xi))^(1/n) is invariant for gamma > 0, gamma + xi > 0, xi/gamma >= 1 included."""
    gamma = 1.0 / (1e-4**exponent * (1.0 + ratio))
    law = _law_with(gamma_per_m2=(gamma,), xi_per_m2=(ratio * gamma,), n=exponent)
    time_s = np.arange(4001) * 5e-4
    x, v = 0.01 * np.sin(2 * np.pi * time_s), 0.01 * 2 * np.pi * np.cos(2 * np.pi * time_s)
    _, states = simulate_force(MRDamperModel(law=law, lag=PAPER_LAG), time_s, x, v, np.full(time_s.size, 1.0), 8)
    assert np.max(np.abs(states[:, 0])) <= 1e-4 * (1 + 1e-6)
    assert np.max(np.abs(states[:, 0])) > 0.99e-4  # it does reach the yield displacement


def test_laws_outside_the_physical_range_are_refused():
    with pytest.raises(ValueError, match="xi must exceed -gamma"):
        _law_with(xi_per_m2=(-2e8,), gamma_per_m2=(1e8,))
    with pytest.raises(ValueError, match="CurrentLaw.n"):
        _law_with(n=0.5)


def test_a_damper_file_with_another_exponent_reads_back(document):
    changed = json.loads(json.dumps(document))
    changed["model"]["hysteresis"]["n"] = 1.5
    assert model_from_json(changed, "n15.json").law.n == 1.5
    changed["model"]["hysteresis"]["n"] = 7
    with pytest.raises(InputError, match="model.hysteresis.n"):
        model_from_json(changed, "n7.json")
