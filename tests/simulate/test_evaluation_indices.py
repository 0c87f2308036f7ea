"""Full-vehicle evaluation: compiled vs reference, passive runs against the linear frequency-domain model, the
damper's passivity, parameter inputs, the track and its calibration."""

import dataclasses
import math

import numpy as np
import pytest

from efclab.control.strategies import make_strategy
from efclab.errors import InputError
from efclab.models.damper.ideal_damper import IdealDamper
from efclab.models.track import ConstantSpeed, FadedIrregularity, SinusoidalIrregularity, spectrum, track_input_series
from efclab.models.vehicle.modal import track_acceleration_psd
from efclab.simulate import (
    conditions,
    damper_choice,
    evaluation_settings,
    full_vehicle_runs,
    loop_cache,
    track_calibration,
)
from efclab.simulate.reference import simulate_reference

# The linear-model checks need the ideal damper (a Maxwell element), whatever the evaluations' default is.
DAMPER = IdealDamper.from_file()


def _relative_difference(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(b)), 1e-300))


def test_compiled_loop_matches_reference_on_the_full_vehicle():
    """EFC on both bogies, noise and the 30 Hz filter: the compiled step and the NumPy reference agree to rounding
    on a random-track run (0.4 s, the irregularity already faded in)."""
    settings = evaluation_settings.EvaluationSettings(noise=True, duration_s=5.0, lead_in_s=2.0, fade_in_s=0.0)
    compiled = loop_cache.compiled_condition("worn", 100.0, "efc", DAMPER, settings)
    track = conditions.condition_track_inputs(compiled.vehicle, 4, settings)
    steps = 400
    values = track.values[: steps + 1]
    noise = loop_cache.measurement_noise(compiled.loop, 4, steps, settings)
    parameters = {"c_sky_Ns_per_m": 7e4, "fractional_order": 0.35, "beta_s_per_m": 45.0}
    fast = compiled.simulator.simulate(values, noise=noise, parameters=parameters)
    slow = simulate_reference(compiled.loop, values, noise=noise, parameters=parameters)
    for name in (
        evaluation_settings.FRONT_FLOOR_ACCELERATION,
        "damper_1_force_N",
        "damper_2_force_N",
        "controller_2_allocation",
    ):
        assert _relative_difference(fast[name], slow[name]) < 1e-8, name
    assert np.max(np.abs(fast["damper_1_force_N"])) > 100.0  # the run did something


def _steady_amplitude(signal: np.ndarray, time_s: np.ndarray, frequency_Hz: float) -> complex:
    """Complex amplitude of the frequency component by least squares over the samples."""
    basis = np.column_stack([np.cos(2 * np.pi * frequency_Hz * time_s), np.sin(2 * np.pi * frequency_Hz * time_s)])
    (cosine, sine), *_ = np.linalg.lstsq(basis, signal, rcond=None)
    return complex(cosine, -sine)


def _maxwell_receptance(vehicle, frequency_Hz: float, damping_Ns_per_m: float) -> np.ndarray:
    """Receptance from the track inputs to q with a Maxwell damper (dashpot c in series with the ideal damper's
    spring k_m) per bogie: impedance i w c k_m / (k_m + i w c) in place of i w c."""
    omega = 2 * np.pi * frequency_Hz
    spring = DAMPER.series_stiffness_N_per_m
    impedance = 1j * omega * damping_Ns_per_m * spring / (spring + 1j * omega * damping_Ns_per_m)
    rows = vehicle.damper_deflection
    dynamic = vehicle.stiffness - omega**2 * vehicle.mass + 1j * omega * vehicle.damping + impedance * (rows.T @ rows)
    return np.linalg.solve(dynamic, vehicle.track_stiffness + 1j * omega * vehicle.track_damping)


def _input_kinds(vehicle) -> np.ndarray:
    return np.array([name.startswith("cross_level") for name in vehicle.track_input_names])


@pytest.mark.parametrize(("strategy", "damping_Ns_per_m"), [("soft", 45e3), ("hard", 85e3)])
def test_passive_response_to_a_sinusoid_matches_the_frequency_response(strategy, damping_Ns_per_m):
    """Soft and hard on the full vehicle under an alignment and cross-level sinusoid: the steady front-floor
    acceleration equals -w^2 times the linear model's receptance with the ideal damper as a Maxwell element of
    that damping (measured agreement 1e-5; with a plain dashpot it would be 1-8 % off at 0.9-5 Hz: the 20 MN/m
    series spring acts as a stiffness w^2 c^2 / k_m)."""
    speed = 80.0 / 3.6
    # 30 s lead-in: the lower sway (0.5 Hz, damping ratio 0.09, decay time 3.5 s) must die out to 1e-4
    settings = evaluation_settings.EvaluationSettings(duration_s=6.0, lead_in_s=30.0)
    compiled = loop_cache.compiled_condition("lm", 80.0, strategy, DAMPER, settings)
    vehicle = compiled.vehicle
    row = vehicle.outputs["front_floor_lateral_m"].ravel()
    delays = np.asarray(vehicle.track_input_delays_s)
    for frequency in (0.9, 2.5, 5.0):
        sinusoid = SinusoidalIrregularity(speed / frequency, 0.004, 0.002)
        irregularity = FadedIrregularity(sinusoid, 0.0, 2.0 * speed)
        time = np.arange(round(settings.total_s / 1e-3) + 1) * 1e-3
        track = track_input_series(
            vehicle.track_input_names,
            conditions.wheelset_distances_m(vehicle),
            irregularity,
            ConstantSpeed(speed),
            time,
        )
        result = compiled.simulator.simulate(track.values)
        window = result.window(settings.lead_in_s, settings.total_s)
        simulated = _steady_amplitude(
            result[evaluation_settings.FRONT_FLOOR_ACCELERATION][window], result.time_s[window], frequency
        )
        omega = 2 * np.pi * frequency
        # y_r = A sin(w (t - tau)): complex amplitude -i A e^{-i w tau} (convention of _steady_amplitude)
        inputs = np.where(_input_kinds(vehicle), 0.002, 0.004) * np.exp(-1j * omega * delays) * (-1j)
        predicted = -(omega**2) * (row @ _maxwell_receptance(vehicle, frequency, damping_Ns_per_m) @ inputs)
        assert abs(simulated / predicted - 1.0) < 1e-3, (frequency, simulated, predicted)


class _ScaledSpectrum:
    def __init__(self, base, factor):
        self.base, self.factor = base, factor

    def alignment_psd(self, wavenumber):
        return self.factor**2 * self.base.alignment_psd(wavenumber)

    def cross_level_psd(self, wavenumber):
        return self.factor**2 * self.base.cross_level_psd(wavenumber)


BANDS_HZ = ((0.5, 1.5), (1.5, 3.0), (3.0, 6.0), (6.0, 10.0))


def test_soft_on_the_random_track_matches_the_linear_model():
    """Soft on the calibrated random track, 100 s: (1) the track input under the leading wheelset carries the
    scaled spectrum's power in each band; (2) the front-floor acceleration's power in each band equals that of
    the linear model's response to the same input (line by line, -w^2 row H(f) X(f), Maxwell damper); measured
    within 1.5 % (the window is not periodic: leakage and the memory of the input before it). A comparison with
    the expected PSD alone scatters by +-15 % per band: the bogie spacing puts notches 1.4 Hz apart into the
    response, so one realisation's fine structure matters."""
    settings = evaluation_settings.EvaluationSettings(duration_s=100.0)
    run = full_vehicle_runs.run_evaluation("lm", 80.0, "soft", seed=1, damper=DAMPER, settings=settings)
    vehicle = run.vehicle
    speed = vehicle.speed_m_per_s
    track = settings.track_settings
    scaled = _ScaledSpectrum(spectrum(track.spectrum_name), track.amplitude_factor)
    window = run.window
    inputs = np.fft.rfft(run.track.values[:-1][window], axis=0)
    frequencies = np.fft.rfftfreq(int(np.count_nonzero(window)), settings.control_step_s)
    line_power = 2 * np.abs(inputs[:, 0]) ** 2 / np.count_nonzero(window) ** 2  # mean square per line
    for low, high in BANDS_HZ:
        band = (frequencies >= low) & (frequencies < high)
        grid = np.linspace(low, high, 2001)
        expected = np.sum(scaled.alignment_psd(2 * np.pi * grid / speed) * 2 * np.pi / speed) * (grid[1] - grid[0])
        assert abs(math.sqrt(np.sum(line_power[band]) / expected) - 1.0) < 0.08, (low, high)
    simulated = np.fft.rfft(run.evaluated(evaluation_settings.FRONT_FLOOR_ACCELERATION))
    row = vehicle.outputs["front_floor_lateral_m"].ravel()
    predicted = np.zeros_like(simulated)
    lines = np.nonzero((frequencies >= 0.5) & (frequencies < 10.0))[0]
    for line in lines:
        frequency = frequencies[line]
        predicted[line] = -((2 * np.pi * frequency) ** 2) * (
            row @ _maxwell_receptance(vehicle, frequency, 45e3) @ inputs[line]
        )
    for low, high in BANDS_HZ:
        band = (frequencies >= low) & (frequencies < high)
        ratio = math.sqrt(np.sum(np.abs(simulated[band]) ** 2) / np.sum(np.abs(predicted[band]) ** 2))
        assert abs(ratio - 1.0) < 0.03, (low, high, ratio)
    # the shared frequency-domain helper (plain dashpot) agrees with the Maxwell model where the spring is stiff
    probe = np.array([0.6, 0.8])
    dashpot = track_acceleration_psd(vehicle, row, scaled, probe, 45e3)
    delays = np.asarray(vehicle.track_input_delays_s)
    kinds = _input_kinds(vehicle)
    for frequency, value in zip(probe, dashpot, strict=True):
        omega = 2 * np.pi * frequency
        gains = (row @ _maxwell_receptance(vehicle, frequency, 45e3)) * np.exp(-1j * omega * delays)
        wavenumber = np.array(omega / speed)
        maxwell = (
            omega**4
            * (2 * np.pi / speed)
            * (
                abs(np.sum(gains[~kinds])) ** 2 * scaled.alignment_psd(wavenumber)
                + abs(np.sum(gains[kinds])) ** 2 * scaled.cross_level_psd(wavenumber)
            )
        )
        assert value == pytest.approx(float(maxwell), rel=0.03)


def test_the_damper_never_injects_power():
    """Semi-active EFC: the power into the Maxwell dashpot, F*dy_cf/dt - d/dt(F^2/2k_m) = F^2/c, is never negative
    (to the differencing error), and the damper takes energy out over the run."""
    settings = evaluation_settings.EvaluationSettings(duration_s=5.0, lead_in_s=2.0)
    run = full_vehicle_runs.run_evaluation("lm", 80.0, "efc", {"beta": 60.0}, seed=2, damper=DAMPER, settings=settings)
    dt = settings.control_step_s
    for j in (1, 2):
        force = run.result[f"damper_{j}_force_N"]
        rate = run.result[f"damper_{j}_deflection_rate_m_per_s"]
        stored = force**2 / (2 * DAMPER.series_stiffness_N_per_m)
        dashpot = (force * rate)[1:-1] - (stored[2:] - stored[:-2]) / (2 * dt)
        peak = np.max(np.abs(force * rate))
        assert peak > 1.0
        assert np.min(dashpot) > -2e-3 * peak
        assert np.sum(force * rate) * dt > 0


def test_parameter_inputs_equal_a_strategy_built_with_those_values():
    """One compiled EFC step serves every (c_sky, alpha, beta): with the tuner's names as inputs it gives what the
    NumPy reference gives for an EFC made with those values."""
    settings = evaluation_settings.EvaluationSettings(duration_s=5.0, lead_in_s=1.0, fade_in_s=0.0)
    compiled = loop_cache.compiled_condition("lm", 80.0, "efc", DAMPER, settings)
    track = conditions.condition_track_inputs(compiled.vehicle, 5, settings).values[:301]
    values = {"c_sky": 6e4, "alpha": -0.3, "beta": 35.0}
    fast = compiled.simulator.simulate(track, parameters=evaluation_settings.canonical_parameters(values))
    built = make_strategy("efc", c_sky_Ns_per_m=6e4, fractional_order=-0.3, beta_s_per_m=35.0)
    from efclab.simulate.closed_loop import ClosedLoop

    reference_loop = ClosedLoop(
        compiled.loop.vehicle, compiled.loop.dampers, [built, built], compiled.loop.sensing, compiled.loop.settings
    )
    slow = simulate_reference(reference_loop, track)
    for name in ("controller_1_desired_force_N", "controller_1_allocation", "damper_1_force_N"):
        assert _relative_difference(fast[name], slow[name]) < 1e-8, name
    default = compiled.simulator.simulate(track)  # beta 20 instead of 35: lambda ~ beta^4 while small
    assert _relative_difference(default["controller_1_allocation"], fast["controller_1_allocation"]) > 0.5


def test_same_seed_same_track_and_a_smooth_start():
    """Every strategy of a seed runs on the same track; the vehicle starts at rest on straight track."""
    settings = evaluation_settings.EvaluationSettings(duration_s=5.0)
    vehicle = conditions.condition_vehicle("worn", 80.0)
    first = conditions.condition_track_inputs(vehicle, 7, settings)
    again = conditions.condition_track_inputs(vehicle, 7, settings)
    other = conditions.condition_track_inputs(vehicle, 8, settings)
    np.testing.assert_array_equal(first.values, again.values)
    assert not np.allclose(first.values, other.values)
    assert np.all(first.values[0] == 0.0) and np.all(first.rates[0] == 0.0)
    # the rates are the time derivative of the values (faded irregularity, spline): central differences agree
    central = (first.values[2:] - first.values[:-2]) / 2e-3
    assert _relative_difference(central, first.rates[1:-1]) < 2e-3
    noisy = dataclasses.replace(settings, noise=True)
    assert conditions.seed_generators(7)[0].random() == conditions.seed_generators(7)[0].random()
    assert np.array_equal(conditions.condition_track_inputs(vehicle, 7, noisy).values, first.values)


def test_indices_of_a_run():
    """The indices are what their definitions say, computed from the run's own signals."""
    settings = evaluation_settings.EvaluationSettings(duration_s=5.0, lead_in_s=5.0)
    run = full_vehicle_runs.run_evaluation("lm", 80.0, "soft", seed=3, damper=DAMPER, settings=settings)
    window = run.window
    assert np.count_nonzero(window) == 5000
    deflections = [run.result.states[window, : run.vehicle.size] @ row for row in run.vehicle.damper_deflection]
    expected = 1e3 * math.sqrt(np.mean([np.mean(d**2) for d in deflections]))
    assert run.indices.deflection_rms_mm == pytest.approx(expected, rel=1e-12)
    # jerk: never larger than the unfiltered one, and close to it (the carbody content is far below 30 Hz)
    raw = [np.gradient(run.result[f"carbody_mount_{j}_acceleration_m_per_s2"], 1e-3)[window] for j in (1, 2)]
    unfiltered = math.sqrt(np.mean([np.mean(j**2) for j in raw]))
    assert 0.7 * unfiltered < run.indices.jerk_rms_m_per_s3 <= unfiltered
    assert 5.0 < run.indices.track_shift_force_max_kN < 50.0
    assert 1.5 < run.indices.sperling < 3.0


def test_conditions_are_checked():
    with pytest.raises(InputError, match=r"critical speed for the worn profile \(157\.5 km/h\)"):
        conditions.check_condition("worn", 160.0)
    with pytest.raises(InputError, match="positive"):
        conditions.check_condition("lm", 0.0)
    with pytest.raises(InputError, match="unknown wheel profile"):
        conditions.check_condition("new", 80.0)
    with pytest.raises(InputError, match="unknown strategy"):
        full_vehicle_runs.evaluate_indices("lm", 80.0, "lqr")
    with pytest.raises(InputError, match="parameter"):
        evaluation_settings.canonical_parameters({"alpha": 0.2, "fractional_order": 0.3})


def test_shipped_calibration_reproduces_its_statement():
    """The default damper is the identified MR damper; the shipped track file was calibrated on that very file
    (its sha256) and gives soft on the LM wheel at 80 km/h the paper's 2.29 as the mean over seeds 0-7, every
    seed within 2.15-2.45 (the paper's range is 2.2-2.4 for its one run)."""
    import tomllib

    from efclab.fileio import data_file, sha256_of_file
    from efclab.models.damper.mr_damper import MRDamperModel

    damper = damper_choice.default_damper()
    assert damper_choice.DEFAULT_DAMPER == "mr" and isinstance(damper, MRDamperModel)
    meta = tomllib.loads(data_file(*evaluation_settings.TRACK_FILE).read_text(encoding="utf-8"))["meta"]
    assert meta["damper_file"] == "damper/mr_damper.json", "the track was not calibrated on the default damper"
    assert meta["damper_sha256"] == sha256_of_file(damper_choice.default_damper_file()), (
        "the damper file changed since the track was calibrated: rerun the refresh of docs/evaluation.md"
    )
    values = [
        full_vehicle_runs.evaluate_indices("lm", 80.0, "soft", seed=seed, damper=damper).sperling for seed in range(8)
    ]
    assert np.mean(values) == pytest.approx(track_calibration.PAPER_SOFT_LM_80_SPERLING, rel=2e-3)
    assert 2.15 < min(values) and max(values) < 2.45


def test_calibration_recovers_a_known_factor():
    """Start from half the shipped factor: one update recovers it (W ~ a^0.3 for a linear suspension: soft on the
    ideal damper)."""
    settings = evaluation_settings.EvaluationSettings(duration_s=10.0, lead_in_s=10.0)
    shipped = settings.track_settings
    start = dataclasses.replace(settings, track=dataclasses.replace(shipped, amplitude_factor=0.5))
    target = full_vehicle_runs.evaluate_indices(
        "lm", 80.0, "soft", seed=0, duration_s=10.0, damper=DAMPER, settings=settings
    )
    calibration = track_calibration.calibrate_track(target.sperling, (0,), damper=DAMPER, settings=start)
    assert calibration.track.amplitude_factor == pytest.approx(shipped.amplitude_factor, rel=1e-6)
    assert calibration.iterations == 1
    text = track_calibration.track_file_text(calibration, settings)
    assert "calibrated" in text and f"{calibration.track.amplitude_factor!r}" in text
