"""The exponential integrator of the closed loop: exact discretisation, agreement with RK4, energy, divergence."""

import dataclasses

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from efclab.codegen import CompilerSettings
from efclab.control.strategies import make_strategy
from efclab.errors import SimulationDivergedError
from efclab.models.damper.ideal_damper import IdealDamper
from efclab.models.track import FadedIrregularity, HeldRamp
from efclab.models.vehicle.half_vehicle import half_vehicle
from efclab.simulate import (
    ClosedLoop,
    CompiledSimulator,
    SimulationSettings,
    conditions,
    control_grid,
    delayed_track_inputs,
    evaluation_settings,
    full_vehicle_runs,
    loop_cache,
    speed_varying,
)
from efclab.simulate.exponential import discretise, first_order_hold, quadratic_hold, state_space
from efclab.simulate.inputs import sinusoidal_input

DAMPER = IdealDamper.from_file()
VEHICLE = half_vehicle()
EXPONENTIAL = SimulationSettings(integrator="exponential", substeps=2)


def _track(vehicle, frequency_Hz, duration_s, amplitude_m=0.004):
    return delayed_track_inputs(vehicle, sinusoidal_input(amplitude_m, frequency_Hz), control_grid(duration_s, 1e-3))


def _relative_difference(a: np.ndarray, b: np.ndarray) -> float:
    scale = np.maximum(np.max(np.abs(a), axis=0), 1e-300)
    return float(np.max(np.abs(a - b) / scale))


def _solve(a, b, x0, inputs, step_s):
    """x(h) of x' = A x + B u(t) by an adaptive solver, u(t) given as a function."""
    solution = scipy.integrate.solve_ivp(
        lambda t, x: a @ x + b @ inputs(t), (0.0, step_s), x0, method="DOP853", rtol=1e-12, atol=1e-15
    )
    return solution.y[:, -1]


def test_first_order_hold_is_exact_for_a_linear_input():
    """Phi x0 + G0 u0 + G1 u1 equals the adaptive solution of x' = A x + B u with u linear over the step."""
    rng = np.random.default_rng(3)
    a = rng.normal(size=(5, 5)) - 3 * np.eye(5)
    b = rng.normal(size=(5, 2))
    x0, u0, u1 = rng.normal(size=5), rng.normal(size=2), rng.normal(size=2)
    h = 0.05
    transition, start, end = first_order_hold(a, b, h)
    expected = _solve(a, b, x0, lambda t: u0 + (u1 - u0) * t / h, h)
    np.testing.assert_allclose(transition @ x0 + start @ u0 + end @ u1, expected, rtol=0, atol=1e-11)


def test_quadratic_hold_is_exact_for_a_quadratic_input():
    rng = np.random.default_rng(4)
    a = rng.normal(size=(4, 4)) - 2 * np.eye(4)
    b = rng.normal(size=(4, 1))
    x0, values = rng.normal(size=4), rng.normal(size=3)  # u at 0, h/2, h
    h = 0.1
    transition, start, middle, end = quadratic_hold(a, b, h)
    coefficients = np.polyfit([0.0, h / 2, h], values, 2)
    expected = _solve(a, b, x0, lambda t: [np.polyval(coefficients, t)], h)
    got = transition @ x0 + start[:, 0] * values[0] + middle[:, 0] * values[1] + end[:, 0] * values[2]
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-11)


def test_vehicle_discretisation_against_the_adaptive_solution():
    """The half vehicle over one step: track linear (its rate the constant slope), each damper force piecewise
    quadratic through its values at the ends and middles of the substeps, against the adaptive solution."""
    a, track_stiffness, track_damping, force_input = state_space(VEHICLE)
    h, substeps = 1e-3, 3
    exact = discretise(VEHICLE, h, substeps)
    rng = np.random.default_rng(7)
    x0 = rng.normal(size=a.shape[0]) * 1e-3
    w0, w1 = rng.normal(size=2) * 1e-3, rng.normal(size=2) * 1e-3
    points = rng.normal(size=2 * substeps + 1) * 1e3  # N at t = 0, h/6, 2h/6, ..., h
    times = np.linspace(0.0, h, 2 * substeps + 1)

    def inputs(t):
        w = w0 + (w1 - w0) * t / h
        k = min(int(t / (h / substeps)), substeps - 1)
        coefficients = np.polyfit(times[2 * k : 2 * k + 3], points[2 * k : 2 * k + 3], 2)
        return np.concatenate([w, (w1 - w0) / h, [np.polyval(coefficients, t)]])

    b = np.hstack([track_stiffness, track_damping, force_input])
    expected = _solve(a, b, x0, inputs, h)
    got = exact.transition @ x0 + exact.track_gain @ np.concatenate([w0, w1]) + exact.force_gain @ points
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-10 * np.max(np.abs(expected)))


@pytest.mark.parametrize("name", ["soft", "sh", "efc"])
def test_exponential_agrees_with_rk4_on_short_runs(name):
    """The half vehicle with the ideal damper (its Maxwell element and lag are the damper's states): the
    exponential loop with 2 damper substeps against RK4 with 8 substeps (converged), 1 s of a 1.2 Hz sine."""
    track = _track(VEHICLE, 1.2, 1.0)
    fine = CompiledSimulator(
        ClosedLoop(VEHICLE, [DAMPER], [make_strategy(name)], settings=SimulationSettings(substeps=8))
    ).simulate(track)
    exponential = CompiledSimulator(
        ClosedLoop(VEHICLE, [DAMPER], [make_strategy(name)], settings=EXPONENTIAL)
    ).simulate(track)
    assert exponential.metadata["integrator"] == "exponential"
    assert exponential.state_names == fine.state_names and exponential.outputs.keys() == fine.outputs.keys()
    vehicle = slice(0, 2 * VEHICLE.size)
    # On-off skyhook switches where v_c * v_cf changes sign: an instant the step can move by one sample.
    tolerance = 1e-2 if name == "sh" else 1e-4
    assert _relative_difference(exponential.states[:, vehicle], fine.states[:, vehicle]) < tolerance
    force = "damper_1_force_N"
    assert np.max(np.abs(exponential[force] - fine[force])) < tolerance * np.max(np.abs(fine[force]))


def test_a_correction_pass_moves_the_result_towards_rk4():
    """The damper force feeds back within the step by prediction; a second damper pass on the corrected
    deflection rate changes the result by less than the predictor's own error against converged RK4."""
    track = _track(VEHICLE, 1.7, 0.5)
    fine = CompiledSimulator(
        ClosedLoop(VEHICLE, [DAMPER], [make_strategy("soft")], settings=SimulationSettings(substeps=16))
    ).simulate(track)
    errors = []
    for corrections in (1, 2):
        settings = dataclasses.replace(EXPONENTIAL, corrections=corrections)
        result = CompiledSimulator(ClosedLoop(VEHICLE, [DAMPER], [make_strategy("soft")], settings=settings))
        errors.append(_relative_difference(result.simulate(track).states[:, :8], fine.states[:, :8]))
    assert errors[1] <= errors[0] < 1e-4


def test_energy_balance_of_a_passive_run():
    """Kinetic + potential energy of the vehicle changes by the work of the track, the creep damping and the
    damper (trapezoid on the 1 ms samples), with the exponential integrator."""
    vehicle = VEHICLE
    n = vehicle.size
    track = _track(vehicle, 1.3, 3.0)
    result = CompiledSimulator(ClosedLoop(vehicle, [DAMPER], [make_strategy("soft")], settings=EXPONENTIAL)).simulate(
        track
    )
    q, dq = result.states[:, :n], result.states[:, n : 2 * n]
    stiffness = 0.5 * (vehicle.stiffness + vehicle.stiffness.T)
    energy = 0.5 * np.einsum("ti,ij,tj->t", dq, vehicle.mass, dq) + 0.5 * np.einsum("ti,ij,tj->t", q, stiffness, q)
    steps = q.shape[0]
    w = track[:steps]
    rate = np.gradient(track, 1e-3, axis=0)[:steps]
    force = result["damper_1_force_N"]
    generalised = (
        w @ vehicle.track_stiffness.T
        + rate @ vehicle.track_damping.T
        - dq @ vehicle.damping.T
        - q @ (vehicle.stiffness - stiffness).T
        - force[:, None] * vehicle.damper_deflection[0][None, :]
    )
    power = np.einsum("ti,ti->t", dq, generalised)
    work = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * 1e-3)])
    change = energy - energy[0]
    dissipated = np.cumsum(np.abs(power)) * 1e-3
    assert np.max(np.abs(change - work)) < 2e-3 * dissipated[-1]
    assert dissipated[-1] > 0


def test_compiled_linear_loop_equals_the_virtual_machine():
    """The C loop (dense free response and force gain in C) and CasADi's virtual machine running the same
    step function give the same numbers, over chunks that do not divide the run."""
    settings = dataclasses.replace(EXPONENTIAL, chunk_steps=170)
    virtual = dataclasses.replace(settings, compiler=CompilerSettings(enabled=False))
    loops = [ClosedLoop(VEHICLE, [DAMPER], [make_strategy("efc")], settings=s) for s in (settings, virtual)]
    assert loops[1].stepper().name == "virtual-machine" and loops[0].stepper().name != "virtual-machine"
    track = _track(VEHICLE, 0.9, 0.5)
    compiled, interpreted = (CompiledSimulator(loop).simulate(track) for loop in loops)
    assert _relative_difference(compiled.states, interpreted.states) < 1e-12


def test_one_exponential_library_serves_every_speed():
    """Another speed changes Phi and the gains (numbers of the run), not the compiled code."""
    loop = ClosedLoop(VEHICLE, [DAMPER], [make_strategy("soft")], settings=EXPONENTIAL)
    loop.stepper()
    faster = dataclasses.replace(VEHICLE, damping=VEHICLE.damping * 0.8, speed_m_per_s=VEHICLE.speed_m_per_s * 1.25)
    other = loop.with_vehicle(faster)
    assert other.stepper() is loop.stepper()
    own = ClosedLoop(faster, [DAMPER], [make_strategy("soft")], settings=EXPONENTIAL)
    track = _track(VEHICLE, 1.0, 0.3)
    shared, built = (CompiledSimulator(candidate).simulate(track) for candidate in (other, own))
    np.testing.assert_array_equal(shared.states, built.states)


def test_too_few_damper_substeps_diverge_and_say_so():
    """A damper substep beyond RK4's stability for the Maxwell element (k_m / c_min * h > 2.8) blows up; the
    run raises SimulationDivergedError instead of returning numbers. The same step with enough substeps runs."""
    stiff = dataclasses.replace(DAMPER, series_stiffness_N_per_m=DAMPER.series_stiffness_N_per_m * 40)
    rate = stiff.series_stiffness_N_per_m / stiff.minimum_damping_Ns_per_m
    assert rate * 1e-3 > 2.8  # one substep of 1 ms is outside RK4's stability region
    track = _track(VEHICLE, 1.0, 2.0)
    unstable = SimulationSettings(integrator="exponential", substeps=1)
    with pytest.raises(SimulationDivergedError) as caught:
        CompiledSimulator(ClosedLoop(VEHICLE, [stiff], [make_strategy("soft")], settings=unstable)).simulate(track)
    assert 0.0 < caught.value.time_s <= 2.0
    enough = SimulationSettings(integrator="exponential", substeps=int(np.ceil(rate * 1e-3 / 2.5)))
    result = CompiledSimulator(ClosedLoop(VEHICLE, [stiff], [make_strategy("soft")], settings=enough)).simulate(track)
    assert np.all(np.isfinite(result.states))


def _mr_damper():
    from efclab.models.damper.mr_damper import default_damper_file, load_damper_file

    return load_damper_file(default_damper_file())


def test_full_vehicle_with_the_mr_damper_agrees_with_rk4():
    """21-DOF vehicle, identified MR damper (Bouc-Wen z, lag, inverse model), EFC on both bogies, 30 Hz sensing:
    the exponential loop (2 damper substeps) against the evaluation's RK4 loop (2 substeps, within 2e-5 of 12;
    the library the evaluations compile anyway) over 1.5 s of the random track."""
    settings = evaluation_settings.EvaluationSettings(duration_s=5.0, lead_in_s=0.0, fade_in_s=0.0)
    damper = _mr_damper()
    results = []
    for integrator, substeps in (("rk4", 2), ("exponential", 2)):
        run_settings = dataclasses.replace(settings, integrator=integrator, substeps=substeps)
        compiled = loop_cache.compiled_condition("lm", 80.0, "efc", damper, run_settings)
        track = conditions.condition_track_inputs(compiled.vehicle, 0, run_settings).values[:1501]
        results.append(compiled.simulator.simulate(track))
    fine, exponential = results
    for name in (evaluation_settings.FRONT_FLOOR_ACCELERATION, "damper_1_force_N", "damper_2_deflection_m"):
        assert np.max(np.abs(exponential[name] - fine[name])) < 1e-4 * np.max(np.abs(fine[name])), name


def test_the_exponential_loop_advances_the_current_lag_exactly():
    """The MR damper's lag states (MRDamperModel.linear_states) follow s(t + h) = e^{Ah} s(t) + (integral) b i
    from step to step, i the applied (delayed, held) command, to rounding (1e-16): exact, not RK4 (5e-7 off here)."""
    damper = _mr_damper()
    loop = ClosedLoop(VEHICLE, [damper], [make_strategy("sh")], settings=EXPONENTIAL)
    result = CompiledSimulator(loop).simulate(_track(VEHICLE, 1.2, 0.6))
    first, matrix, gain = damper.linear_states()
    order = matrix.shape[0]
    columns = [loop.state_names.index(f"damper_1_state_{first + k}") for k in range(order)]
    lag = np.vstack([result.states[:, columns], result.final_state[columns]])
    applied = result["damper_1_applied_current_A"]
    assert np.ptp(applied) > 0.5  # SH switched the current: the lag has transients to follow
    block = np.zeros((order + 1, order + 1))
    block[:order, :order], block[:order, order] = matrix, gain
    propagator = scipy.linalg.expm(block * loop.settings.control_step_s)
    predicted = lag[:-1] @ propagator[:order, :order].T + applied[:, None] * propagator[:order, order]
    assert np.max(np.abs(predicted - lag[1:])) < 1e-13 * np.max(np.abs(lag))


def test_an_exponential_evaluation_faster_than_its_substeps_is_rerun(monkeypatch):
    """The evaluation's check of each run against its peak deflection rate holds for the exponential loop, whose
    rule counts the damper only: substeps chosen for 0.01 m/s are too few for a PDD run near 0.1 m/s."""
    damper = _mr_damper()
    settings = evaluation_settings.EvaluationSettings(
        duration_s=5.0, lead_in_s=1.0, fade_in_s=0.5, integrator="exponential"
    )
    monkeypatch.setattr(loop_cache, "SUBSTEP_DEFLECTION_RATE_M_PER_S", 0.01)
    monkeypatch.setattr(loop_cache, "MINIMUM_SUBSTEPS", 1)
    # A tighter stability product than RK4's, so the choice depends on the rate whatever the damper file's stiffness.
    monkeypatch.setattr(conditions, "STABLE_RATE_STEP_PRODUCT", 0.5)
    run = full_vehicle_runs.run_evaluation("lm", 100.0, "pdd", seed=1, damper=damper, settings=settings)
    peak = conditions.peak_deflection_rate_m_per_s(run.result)
    needed = conditions.stable_substeps("lm", 100.0, damper, 1e-3, 1.25 * peak, "exponential")
    assert conditions.stable_substeps("lm", 100.0, damper, 1e-3, 0.01, "exponential") == 1 < needed
    assert run.result.metadata["substeps"] == needed and run.result.metadata["integrator"] == "exponential"


def test_a_speed_profile_run_is_rerun_when_its_peak_needs_more_substeps(monkeypatch):
    """The speed-varying loops check each run against its peak deflection rate: a rule that asks for two
    substeps at the run's peak makes the one-substep run be repeated, and the result is the two-substep run's."""
    choices = []

    def rule(profile, speed_km_per_h, damper, step_s, deflection_rate_m_per_s=None, integrator="rk4"):
        choices.append(deflection_rate_m_per_s)
        return 1 if len(choices) == 1 else 2

    monkeypatch.setattr(speed_varying, "stable_substeps", rule)
    monkeypatch.setattr(speed_varying, "MINIMUM_SUBSTEPS", 1)
    settings = evaluation_settings.EvaluationSettings()
    speed = 80.0 / 3.6
    irregularity = FadedIrregularity(conditions.random_track(settings.track_settings, 3, 80.0), 0.0, speed * 0.5)
    profile = HeldRamp(speed, speed, 0.5, 0.5)
    entry = speed_varying.speed_varying_loop("lm", "soft", DAMPER, settings, 80.0)
    assert entry.loop.settings.substeps == 1
    names = (evaluation_settings.FRONT_FLOOR_ACCELERATION,)
    checked = speed_varying.simulate_speed_profile(entry, irregularity, profile, 1.0, names, settings)
    assert choices[1] > 0  # the second call asked for the run's own peak
    fixed = speed_varying.speed_varying_loop("lm", "soft", DAMPER, dataclasses.replace(settings, substeps=2), 80.0)
    direct = speed_varying.simulate_speed_profile(fixed, irregularity, profile, 1.0, names, settings)
    np.testing.assert_array_equal(checked[names[0]], direct[names[0]])
