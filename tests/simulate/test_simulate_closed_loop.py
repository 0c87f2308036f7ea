"""The compiled closed-loop simulator against its NumPy reference, known truths and physical invariants."""

import dataclasses
import logging

import casadi
import numpy as np
import pytest

from efclab.codegen import ImplausibleStateError, generated_code
from efclab.control.sensing import SensingChain, SensingSettings
from efclab.control.strategies import make_strategy
from efclab.errors import InputError, SimulationDivergedError
from efclab.metrics import energy_flow
from efclab.models.damper.ideal_damper import IdealDamper
from efclab.models.vehicle.base import LinearVehicle
from efclab.models.vehicle.half_vehicle import half_vehicle
from efclab.simulate import (
    ClosedLoop,
    CompiledSimulator,
    CompilerSettings,
    SimulationResult,
    SimulationSettings,
    compile_stepper,
    control_grid,
    delayed_track_inputs,
    simulate_reference,
    sinusoidal_input,
)

DAMPER = IdealDamper.from_file()
VEHICLE = half_vehicle()


def _track(vehicle, frequency_Hz, duration_s, amplitude_m=0.004):
    return delayed_track_inputs(vehicle, sinusoidal_input(amplitude_m, frequency_Hz), control_grid(duration_s, 1e-3))


def _relative_difference(a: np.ndarray, b: np.ndarray) -> float:
    scale = np.maximum(np.max(np.abs(a), axis=0), 1e-300)
    return float(np.max(np.abs(a - b) / scale))


def _noisy_chain():
    return SensingChain(
        SensingSettings(
            carbody_acceleration_noise_std_m_per_s2=0.02,
            carbody_velocity_noise_std_m_per_s=1e-3,
            deflection_noise_std_m=1e-4,
            deflection_rate_noise_std_m_per_s=1e-3,
            delay_s=0.002,
        )
    )


@pytest.mark.parametrize("name", ["hard", "shadd", "efc"])
def test_compiled_and_reference_simulators_agree(name):
    """Same closed loop, two implementations: with noise, the 30 Hz filter, a sensing delay and a chunk
    length that does not divide the run (padding), they agree to rounding."""
    chain = _noisy_chain()
    noise = chain.noise_sequence(np.random.default_rng(5), 800)[:, None, :]
    loop = ClosedLoop(
        VEHICLE, [DAMPER], [make_strategy(name)], sensing=[chain], settings=SimulationSettings(chunk_steps=300)
    )
    track = _track(VEHICLE, 1.2, 0.8)
    compiled = CompiledSimulator(loop).simulate(track, noise=noise)
    reference = simulate_reference(loop, track, noise=noise)
    assert compiled.states.shape == reference.states.shape == (800, loop.state_size)
    assert _relative_difference(compiled.states, reference.states) < 1e-10
    np.testing.assert_allclose(compiled.final_state, reference.final_state, rtol=1e-10, atol=1e-14)
    for output, values in compiled.outputs.items():
        assert _relative_difference(values, reference.outputs[output]) < 1e-10, output
    command = compiled["damper_1_command_damping_Ns_per_m"]
    if name == "hard":
        np.testing.assert_allclose(command, 85e3, rtol=1e-15)
    else:
        assert np.ptp(command) > 1e3  # the controller did act


def test_rk4_agrees_with_adaptive_integration():
    """The compiled RK4 (4 x 0.25 ms) against SciPy's DOP853 at tight tolerances, commands held per step."""
    loop = ClosedLoop(VEHICLE, [DAMPER], [make_strategy("sh")])
    track = _track(VEHICLE, 2.0, 0.5)
    compiled = CompiledSimulator(loop).simulate(track)
    adaptive = simulate_reference(loop, track, integrator="solve_ivp")
    assert _relative_difference(compiled.states[:, :10], adaptive.states[:, :10]) < 1e-6  # measured 1.1e-7


class _DelayedDamper(IdealDamper):
    """An ideal damper with a pure command delay (as the MR damper's current driver has)."""

    @property
    def command_delay_s(self) -> float:
        return 0.002


def _two_half_vehicles() -> LinearVehicle:
    """Two independent half-vehicles in one model: a generic two-damper system whose answer is known."""
    single = VEHICLE

    def block(matrix):
        rows, columns = matrix.shape
        result = np.zeros((2 * rows, 2 * columns))
        result[:rows, :columns] = matrix
        result[rows:, columns:] = matrix
        return result

    return LinearVehicle(
        coordinate_names=tuple(
            f"{name[:-2]}_{side}_m" for side in ("front", "rear") for name in single.coordinate_names
        ),
        mass=block(single.mass),
        damping=block(single.damping),
        stiffness=block(single.stiffness),
        track_input_names=("w1_m", "w2_m", "w3_m", "w4_m"),
        track_input_delays_s=(*single.track_input_delays_s, *single.track_input_delays_s),
        track_stiffness=block(single.track_stiffness),
        track_damping=block(single.track_damping),
        damper_deflection=block(single.damper_deflection),
        carbody_mount=block(single.carbody_mount),
        speed_m_per_s=single.speed_m_per_s,
        outputs={"front_floor_lateral_m": np.r_[1.0, 0, 0, 0, 0, 0, 0, 0]},
    )


def test_two_dampers_each_with_its_own_controller_and_delay():
    vehicle = _two_half_vehicles()
    delayed = _DelayedDamper(**dataclasses.asdict(DAMPER))
    loop = ClosedLoop(vehicle, [DAMPER, delayed], [make_strategy("sh"), make_strategy("efc")])
    assert loop.delay_steps == (0, 2)
    single_track = _track(VEHICLE, 0.9, 1.5)
    track = np.hstack([single_track, 0.5 * single_track])
    result = CompiledSimulator(loop).simulate(track)
    # The front half is the single half-vehicle under SH: same numbers.
    alone = CompiledSimulator(ClosedLoop(VEHICLE, [DAMPER], [make_strategy("sh")])).simulate(single_track)
    assert _relative_difference(result.states[:, [0, 1, 2, 3]], alone.states[:, :4]) < 1e-12
    np.testing.assert_allclose(result["front_floor_lateral_m"], alone["carbody_lateral_m"], rtol=0, atol=1e-15)
    # The rear damper applies the command computed two steps earlier.
    command = result["damper_2_command_damping_Ns_per_m"]
    applied = result["damper_2_applied_damping_Ns_per_m"]
    np.testing.assert_array_equal(applied[2:], command[:-2])
    assert np.all(applied[:2] == DAMPER.minimum_damping_Ns_per_m)
    reference = simulate_reference(loop, track[:601])
    assert _relative_difference(result.states[:600], reference.states) < 1e-10


def test_tunable_parameters_are_inputs_of_one_compiled_step():
    """A loop built with EFC at beta = 20, run at beta = 40 and alpha = 0.3, equals a loop built with those values,
    and both load the same compiled library (the parameters are not in the code)."""
    base = ClosedLoop(VEHICLE, [DAMPER], [make_strategy("efc")])
    other = ClosedLoop(VEHICLE, [DAMPER], [make_strategy("efc", beta_s_per_m=40.0, fractional_order=0.3)])
    assert base.parameter_names == other.parameter_names
    assert "controller_1.beta_s_per_m" in base.parameter_names
    track = _track(VEHICLE, 0.6, 3.0)
    values = {"beta_s_per_m": 40.0, "fractional_order": 0.3}
    changed = CompiledSimulator(base).simulate(track, parameters=values)
    built = CompiledSimulator(other).simulate(track)
    assert _relative_difference(changed.states, built.states) < 1e-12
    assert base.stepper().name == other.stepper().name and base.stepper().name.startswith("efclab_")
    unchanged = CompiledSimulator(base).simulate(track)
    assert _relative_difference(changed.states, unchanged.states) > 1e-3  # beta matters
    with pytest.raises(InputError, match="no_such_parameter"):
        CompiledSimulator(base).simulate(track, parameters={"no_such_parameter": 1.0})


def test_divergence_is_reported_with_its_time():
    """An unstable vehicle (negative carbody damping) diverges; the reported time is where the state left the
    plausible range: a run stopped just before it completes, one just after it raises."""
    unstable = dataclasses.replace(VEHICLE, damping=VEHICLE.damping + np.diag([-2e5, 0, 0, 0]))
    simulator = CompiledSimulator(ClosedLoop(unstable, [DAMPER], [make_strategy("soft")]))
    track = _track(unstable, 1.0, 30.0)
    with pytest.raises(SimulationDivergedError) as caught:
        simulator.simulate(track)
    time_s = caught.value.time_s
    assert 1.0 < time_s < 30.0
    steps = round(time_s / 1e-3)
    before = simulator.simulate(track[:steps])
    assert np.max(np.abs(before.states[:, :8])) <= 10.0
    with pytest.raises(SimulationDivergedError):
        simulator.simulate(track[: steps + 2])


def test_bad_inputs_are_input_errors():
    loop = ClosedLoop(VEHICLE, [DAMPER], [make_strategy("soft")])
    simulator = CompiledSimulator(loop)
    track = _track(VEHICLE, 1.0, 0.1)
    broken = track.copy()
    broken[10, 1] = np.nan
    with pytest.raises(InputError, match="NaN"):
        simulator.simulate(broken)
    with pytest.raises(InputError, match="track inputs"):
        simulator.simulate(track[:, :1])
    with pytest.raises(InputError, match="noise"):
        simulator.simulate(track, noise=np.zeros((5, 1, 4)))
    with pytest.raises(InputError, match="damper"):
        ClosedLoop(VEHICLE, [DAMPER, DAMPER], [make_strategy("soft")])
    with pytest.raises(InputError, match="discretised"):
        ClosedLoop(VEHICLE, [DAMPER], [make_strategy("efc", sample_time_s=2e-3)])


def test_result_saves_and_loads_itself(tmp_path):
    loop = ClosedLoop(VEHICLE, [DAMPER], [make_strategy("efc")])
    result = CompiledSimulator(loop).simulate(_track(VEHICLE, 1.0, 0.2))
    result.save(tmp_path / "run.npz")
    loaded = SimulationResult.load(tmp_path / "run.npz")
    np.testing.assert_array_equal(loaded.states, result.states)
    assert loaded.state_names == result.state_names
    assert loaded.outputs.keys() == result.outputs.keys()
    np.testing.assert_array_equal(loaded["controller_1_allocation"], result["controller_1_allocation"])
    assert loaded.metadata["parameters"]["controller_1.beta_s_per_m"] == 20.0
    frame = result.to_pandas()
    assert frame.index.name == "time_s" and len(frame) == 200
    for column in (
        "carbody_mount_1_acceleration_m_per_s2",
        "damper_1_deflection_m",
        "damper_1_force_N",
        "damper_1_command_damping_Ns_per_m",
        "controller_1_allocation",
        "controller_1_desired_force_N",
        "carbody_lateral_m",
        "carbody_lateral_velocity_m_per_s",
    ):
        assert column in frame.columns
    result.save(tmp_path / "run.csv")
    assert (tmp_path / "run.csv").read_text().startswith("time_s,")
    with pytest.raises(InputError):
        result.save(tmp_path / "run.txt")


def test_compiled_code_is_cached_and_the_virtual_machine_is_the_fallback(tmp_path, monkeypatch, caplog):
    monkeypatch.setenv("EFCLAB_CACHE", str(tmp_path / "cache"))
    x, u, q = casadi.SX.sym("x", 2), casadi.SX.sym("u", 1), casadi.SX.sym("q", 1)
    step = casadi.Function("small", [x, u, q], [x + q * u, casadi.sin(x) * x[0]])
    compiled = compile_stepper(step)
    libraries = list((tmp_path / "cache").glob("*.so"))
    assert len(libraries) == 1 and compiled.name.startswith("efclab_")
    stamp = libraries[0].stat().st_mtime_ns
    again = compile_stepper(step)
    assert again.name == compiled.name and libraries[0].stat().st_mtime_ns == stamp
    start, inputs, constants = np.array([0.3, -1.2]), np.array([[1.0], [2.0], [-0.5]]), np.array([0.1])
    states, outputs = compiled.run(start, inputs, constants)
    expected = start + 0.1 * np.cumsum(inputs[:, 0])[:, None]  # x_k = x_0 + q * (u_0 + ... + u_k)
    np.testing.assert_allclose(states, expected, rtol=1e-15)
    previous = np.vstack([start, expected[:-1]])
    np.testing.assert_allclose(outputs, np.sin(previous) * previous[:, :1], rtol=1e-15)
    with caplog.at_level(logging.WARNING, logger="efclab.codegen"):
        fallback = compile_stepper(step, CompilerSettings(command="no-such-c-compiler"))
    assert fallback.name == "virtual-machine" and "virtual machine" in caplog.text
    np.testing.assert_allclose(fallback.run(start, inputs, constants)[0], states, rtol=1e-15)
    assert compile_stepper(step, CompilerSettings(enabled=False)).name == "virtual-machine"


def test_compiled_min_max_and_abs_are_libm_s_and_keep_a_nan_of_y(tmp_path, monkeypatch):
    """The generated helpers are inlined comparisons (codegen): the numbers of fmin/fmax/fabs/clip, a NaN in x lost
    as with libm (clip of NaN saturates), a NaN in y kept."""
    monkeypatch.setenv("EFCLAB_CACHE", str(tmp_path / "cache"))
    x, u, q = casadi.SX.sym("x", 1), casadi.SX.sym("u", 2), casadi.SX.sym("q", 1)
    a, b = u[0], u[1]
    outputs = casadi.vertcat(
        casadi.fmax(a, b), casadi.fmin(a, b), casadi.fabs(a), casadi.fmin(casadi.fmax(a, -1.0), 1.0)
    )
    compiled = compile_stepper(casadi.Function("helpers", [x, u, q], [x, outputs]))
    pairs = np.array([[0.5, -2.0], [-3.0, 0.25], [-0.0, 0.0], [np.inf, 1.0], [7.0, 7.0]])
    _, result = compiled.run(np.zeros(1), pairs, np.zeros(1))
    expected = np.column_stack([np.fmax(*pairs.T), np.fmin(*pairs.T), np.abs(pairs[:, 0]), np.clip(pairs[:, 0], -1, 1)])
    np.testing.assert_array_equal(np.abs(result), np.abs(expected))  # the sign of fmax(-0, 0) is unspecified
    _, with_nan = compiled.run(np.zeros(1), np.array([[np.nan, 2.0], [2.0, np.nan]]), np.zeros(1))
    assert with_nan[0, 0] == 2.0 and with_nan[0, 1] == 2.0 and with_nan[0, 3] == -1.0  # NaN in x: as libm
    assert np.isnan(with_nan[1, 0]) and np.isnan(with_nan[1, 1])  # NaN in y: propagated


@pytest.mark.parametrize("enabled", [True, False])
def test_a_stepper_stops_at_the_first_implausible_state(enabled):
    """x doubles each step; the bound (first entry within 100) stops it at x = 128, compiled or on the virtual
    machine; a NaN in an unbounded entry stops it too; no bound, no check."""
    x, u, q = casadi.SX.sym("x", 2), casadi.SX.sym("u", 1), casadi.SX.sym("q", 1)
    stepper = compile_stepper(
        casadi.Function("doubling", [x, u, q], [casadi.vertcat(2 * x[0], x[1] + u), x[0]]),
        CompilerSettings(enabled=enabled),
    )
    inputs = np.zeros((10, 1))
    with pytest.raises(ImplausibleStateError) as caught:
        stepper.run(np.array([1.0, 0.0]), inputs, np.zeros(1), bound=(1, 100.0))
    assert caught.value.row == 6  # the state after step 6 is 2^7 = 128
    states, _ = stepper.run(np.array([1.0, 0.0]), inputs, np.zeros(1))
    assert states[-1, 0] == 1024.0
    inputs[3] = np.nan
    with pytest.raises(ImplausibleStateError) as caught:
        stepper.run(np.array([1e-3, 0.0]), inputs, np.zeros(1), bound=(1, 100.0))
    assert caught.value.row == 3
    with pytest.raises(ImplausibleStateError) as caught:  # the last row is checked too
        stepper.run(np.array([1.0, 0.0]), np.zeros((7, 1)), np.zeros(1), bound=(1, 100.0))
    assert caught.value.row == 6


def test_energy_flow_identities_along_trajectories():
    """dH_c/dt = P_c and a_c * dy_cf/dt = -P_s / m_c (paper Eqs. 12, 15), with the derivatives taken numerically
    from the recorded velocity and the forces from the recorded deflection and damper force."""
    m_c = 20e3
    for name in ("sh", "efc"):
        result = CompiledSimulator(ClosedLoop(VEHICLE, [DAMPER], [make_strategy(name)])).simulate(
            _track(VEHICLE, 0.8, 4.0)
        )
        velocity = result["carbody_mount_1_velocity_m_per_s"]
        flow = energy_flow(
            velocity,
            result["damper_1_deflection_m"],
            result["damper_1_deflection_rate_m_per_s"],
            stiffness_N_per_m=3.8e5,
            carbody_mass_kg=m_c,
            damper_force_N=result["damper_1_force_N"],
        )
        energy_rate = np.gradient(flow.carbody_energy_J, 1e-3)
        inner = slice(5, -5)
        scale = np.max(np.abs(flow.carbody_power_W))
        # Central differences; where SH switches, the jerk jumps and the error is first order (measured 1.2e-3).
        assert np.max(np.abs(energy_rate - flow.carbody_power_W)[inner]) < 5e-3 * scale
        acceleration = np.gradient(velocity, 1e-3)
        left = acceleration * result["damper_1_deflection_rate_m_per_s"]
        right = -flow.suspension_power_W / m_c
        assert np.max(np.abs(left - right)[inner]) < 5e-3 * np.max(np.abs(right))
        # The model's own acceleration output satisfies the carbody equation to rounding.
        model = result["carbody_mount_1_acceleration_m_per_s2"] * result["damper_1_deflection_rate_m_per_s"]
        np.testing.assert_allclose(model, right, rtol=0, atol=1e-12 * np.max(np.abs(right)))


@pytest.mark.parametrize("name", ["sh", "add", "pdd", "shadd", "efc"])
def test_semi_active_damper_never_injects_energy(name):
    """Along closed-loop trajectories the damper's dashpot only dissipates: the energy it took from the system,
    W(t) = integral of F*dy_cf minus what its Maxwell spring holds, never decreases; the commanded and the actual
    damping stay in [c_min, c_max]."""
    result = CompiledSimulator(ClosedLoop(VEHICLE, [DAMPER], [make_strategy(name)])).simulate(_track(VEHICLE, 1.5, 4.0))
    force = result["damper_1_force_N"]
    rate = result["damper_1_deflection_rate_m_per_s"]
    power = force * rate
    work = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * 1e-3)])
    dissipated = work - force**2 / (2 * DAMPER.series_stiffness_N_per_m)
    increments = np.diff(dissipated)
    assert np.min(increments) > -1e-5 * np.max(np.abs(increments))  # trapezoid error only
    assert dissipated[-1] > 0
    damping = result["damper_1_state_1"]
    command = result["damper_1_command_damping_Ns_per_m"]
    for values in (damping, command):
        assert np.min(values) >= DAMPER.minimum_damping_Ns_per_m - 1e-6
        assert np.max(values) <= DAMPER.maximum_damping_Ns_per_m + 1e-6


def test_simulate_many_on_threads_equals_one_at_a_time():
    """CasADi's thread map over several simulations (different betas and starts) gives each one's own numbers."""
    simulator = CompiledSimulator(
        ClosedLoop(VEHICLE, [DAMPER], [make_strategy("efc")], settings=SimulationSettings(chunk_steps=250))
    )
    tracks = [_track(VEHICLE, frequency, 0.6) for frequency in (0.5, 1.0, 3.0)]
    parameters = [{"beta_s_per_m": 20.0}, {"beta_s_per_m": 60.0}, None]
    start = simulator.loop.initial_state()
    start[0] = 1e-3
    starts = [None, start, None]
    many = simulator.simulate_many(tracks, parameters, starts, threads=2)
    for track, values, initial, result in zip(tracks, parameters, starts, many, strict=True):
        alone = simulator.simulate(track, parameters=values, initial_state=initial)
        np.testing.assert_array_equal(result.states, alone.states)
        np.testing.assert_array_equal(result["controller_1_allocation"], alone["controller_1_allocation"])
    with pytest.raises(InputError, match="equal length"):
        simulator.simulate_many([tracks[0], tracks[1][:300]])


def test_structurally_zero_output_row_keeps_the_result_layout():
    """An output that is identically zero (here a displacement row of zeros) made the compiled step's output
    sparse, which scrambled mapaccum's result layout; the compiled and reference results must still agree."""
    vehicle = dataclasses.replace(VEHICLE, outputs={**VEHICLE.outputs, "nothing_m": np.zeros(VEHICLE.size)})
    loop = ClosedLoop(vehicle, [DAMPER], [make_strategy("sh")], settings=SimulationSettings(chunk_steps=200))
    track = _track(vehicle, 0.9, 0.4)
    compiled = CompiledSimulator(loop).simulate(track)
    reference = simulate_reference(loop, track)
    assert _relative_difference(compiled.states, reference.states) < 1e-10
    for output, values in compiled.outputs.items():
        assert _relative_difference(values, reference.outputs[output]) < 1e-10, output


def test_one_library_serves_every_speed_and_equals_the_reference_there():
    """The vehicle's matrices are inputs of the compiled code: the half vehicle at another speed and with a
    stiffer secondary spring loads the same library, and each run equals the NumPy reference of its own vehicle."""
    other = dataclasses.replace(VEHICLE, stiffness=VEHICLE.stiffness * 1.3, speed_m_per_s=2 * VEHICLE.speed_m_per_s)
    loops = [ClosedLoop(vehicle, [DAMPER], [make_strategy("sh")]) for vehicle in (VEHICLE, other)]
    assert loops[0].stepper().name == loops[1].stepper().name
    shared = loops[0].with_vehicle(other)  # built from the first loop: the same step, not rebuilt
    assert shared.stepper() is loops[0].stepper() and shared.step_functions() is loops[0].step_functions()
    np.testing.assert_array_equal(shared.vehicle_values(), loops[1].vehicle_values())
    extra = dataclasses.replace(other, outputs={**other.outputs, "extra_m": np.ones(other.size)})
    assert loops[0].with_vehicle(extra).step_functions() is not loops[0].step_functions()  # other rows: rebuilt
    assert not np.allclose(loops[0].vehicle_values(), loops[1].vehicle_values())
    results = []
    for loop in loops:
        track = _track(loop.vehicle, 1.1, 0.6)
        compiled = CompiledSimulator(loop).simulate(track)
        assert _relative_difference(compiled.states, simulate_reference(loop, track).states) < 1e-10
        results.append(compiled.states)
    assert _relative_difference(results[0], results[1]) > 1e-2  # the two vehicles do differ


def test_compiled_loop_equals_the_virtual_machine():
    """The C loop around the step and CasADi's virtual machine running the same step give the same numbers,
    also over a chunk that does not divide the run."""
    settings = SimulationSettings(chunk_steps=170)
    virtual = dataclasses.replace(settings, compiler=CompilerSettings(enabled=False))
    loops = [ClosedLoop(VEHICLE, [DAMPER], [make_strategy("efc")], settings=s) for s in (settings, virtual)]
    assert loops[1].stepper().name == "virtual-machine"
    track = _track(VEHICLE, 0.9, 0.5)
    compiled, interpreted = (CompiledSimulator(loop).simulate(track) for loop in loops)
    assert _relative_difference(compiled.states, interpreted.states) < 1e-12
    with pytest.raises(ValueError, match="constants"):
        loops[0].stepper().run(loops[0].initial_state(), np.zeros((3, loops[0].input_size)), np.zeros(2))


def test_a_loop_from_the_disk_cache_is_the_loop_built(tmp_path, monkeypatch):
    """The symbolic step read back from the cache of built functions gives the same code and the same run; a
    changed damper or strategy gives another key (it is built, not read)."""
    monkeypatch.setenv("EFCLAB_CACHE", str(tmp_path / "cache"))

    def loop(damper=DAMPER, strategy=None):
        strategy = strategy or make_strategy("efc", sample_time_s=1e-3)
        return ClosedLoop(VEHICLE, [damper], [strategy], [_noisy_chain()])

    built = loop()
    step, constants = built.step_functions()
    assert len(list((tmp_path / "cache" / "functions").iterdir())) == 1
    read = loop()
    assert read._structure_fingerprint() == built._structure_fingerprint()
    read_step, read_constants = read.step_functions()
    assert read_step is not step and generated_code(read_step) == generated_code(step)
    assert generated_code(read_constants) == generated_code(constants)
    track = _track(VEHICLE, 1.5, 1.0)
    first, second = CompiledSimulator(built).simulate(track), CompiledSimulator(read).simulate(track)
    np.testing.assert_array_equal(first.states, second.states)
    stiffer = dataclasses.replace(DAMPER, series_stiffness_N_per_m=DAMPER.series_stiffness_N_per_m * (1 + 1e-12))
    assert loop(stiffer)._structure_fingerprint() != built._structure_fingerprint()
    assert loop(strategy=make_strategy("sh"))._structure_fingerprint() != built._structure_fingerprint()


def test_a_run_that_keeps_its_outputs_only_is_the_same_run():
    """keep_states=False (the speed-varying runs): the same outputs and final state, chunk after chunk, and a
    state asked for by name is refused rather than returned empty."""
    settings = SimulationSettings(chunk_steps=7)  # several chunks and a short last one
    loop = ClosedLoop(VEHICLE, [DAMPER], [make_strategy("efc", sample_time_s=1e-3)], [_noisy_chain()], settings)
    simulator = CompiledSimulator(loop)
    track = _track(VEHICLE, 1.5, 0.1)
    full, outputs_only = simulator.simulate(track), simulator.simulate(track, keep_states=False)
    for name in loop.output_names:
        np.testing.assert_array_equal(outputs_only[name], full[name])
    np.testing.assert_array_equal(outputs_only.final_state, full.final_state)
    assert outputs_only.states.shape == (0, loop.state_size)
    with pytest.raises(KeyError, match="outputs only"):
        outputs_only[loop.state_names[0]]
