"""Analytic checks of the RMS indices, transmissibility, H_c,max, lambda_mean and the energy-flow quantities."""

import math

import numpy as np
import pytest
from scipy import integrate

from efclab.errors import InputError
from efclab.metrics.indices import (
    carbody_kinetic_energy,
    carbody_power,
    energy_flow,
    hc_max,
    jerk_from_acceleration,
    lambda_mean,
    max_track_shift_force,
    rms,
    rms_deflection,
    rms_jerk,
    secondary_force,
    suspension_power,
    transmissibility,
)

STEP_S = 1e-3


def cycle_time(frequency_Hz, cycles=3):
    """Sample times covering whole cycles exactly (the end point left out)."""
    samples = cycles / frequency_Hz / STEP_S
    assert samples == pytest.approx(round(samples), abs=1e-9), "choose a frequency with whole samples per cycle"
    return np.arange(round(samples)) * STEP_S


def test_rms_of_a_sine_over_whole_cycles_is_amplitude_over_root_two():
    time = cycle_time(1.6)
    assert rms(0.004 * np.sin(2 * np.pi * 1.6 * time + 0.2)) == pytest.approx(0.004 / np.sqrt(2), rel=1e-12)


def test_rms_deflection_about_the_mean_removes_an_offset():
    time = cycle_time(2.0)
    deflection = 0.01 + 0.003 * np.sin(2 * np.pi * 2.0 * time)
    assert rms_deflection(deflection) == pytest.approx(np.sqrt(0.01**2 + 0.003**2 / 2), rel=1e-12)
    assert rms_deflection(deflection, about_mean=True) == pytest.approx(0.003 / np.sqrt(2), rel=1e-12)


def test_central_jerk_is_exact_for_a_quadratic_and_second_order_for_a_sine():
    time = np.arange(500) * STEP_S
    np.testing.assert_allclose(jerk_from_acceleration(3.0 * time**2 - time, STEP_S), 6.0 * time - 1.0, atol=1e-9)
    frequency, amplitude = 5.0, 0.6
    omega = 2 * np.pi * frequency
    time = cycle_time(frequency, cycles=4)
    acceleration = amplitude * np.sin(omega * time)
    jerk = jerk_from_acceleration(acceleration, STEP_S)
    truncation = (omega * STEP_S) ** 2 / 6  # leading relative error of central differences
    interior = slice(1, -1)
    np.testing.assert_allclose(
        jerk[interior], amplitude * omega * np.cos(omega * time[interior]), atol=1.01 * truncation * amplitude * omega
    )
    assert rms_jerk(acceleration, STEP_S) == pytest.approx(amplitude * omega / np.sqrt(2), rel=2 * truncation)


def test_backward_jerk_is_first_order_and_lags_half_a_step():
    frequency, amplitude = 5.0, 0.6
    omega = 2 * np.pi * frequency
    time = cycle_time(frequency)
    jerk = jerk_from_acceleration(amplitude * np.sin(omega * time), STEP_S, scheme="backward")
    # (a_i - a_{i-1}) / dt equals the derivative at t_i - dt/2 to second order.
    np.testing.assert_allclose(
        jerk[1:], amplitude * omega * np.cos(omega * (time[1:] - STEP_S / 2)), atol=1e-3 * amplitude * omega
    )


def test_rms_jerk_takes_a_given_jerk_and_refuses_ambiguous_input():
    jerk = np.array([3.0, -4.0, 3.0, -4.0])
    assert rms_jerk(jerk_m_per_s3=jerk) == pytest.approx(np.sqrt(12.5))
    with pytest.raises(InputError):
        rms_jerk(np.zeros(10), STEP_S, jerk_m_per_s3=jerk)
    with pytest.raises(InputError):
        rms_jerk()
    with pytest.raises(InputError, match="time step"):
        rms_jerk(np.zeros(10))
    with pytest.raises(InputError, match="scheme"):
        jerk_from_acceleration(np.zeros(10), STEP_S, scheme="forward")


@pytest.mark.parametrize("phase", [0.0, 0.7, np.pi / 2, 2.9])
def test_transmissibility_of_a_sine_pair_is_the_amplitude_ratio(phase):
    frequency = 1.25
    time = cycle_time(frequency, cycles=5)
    track = 0.004 * np.sin(2 * np.pi * frequency * time)
    acceleration = 0.09 * np.sin(2 * np.pi * frequency * time + phase)
    assert transmissibility(acceleration, track) == pytest.approx(0.09 / 0.004, rel=1e-12)
    with pytest.raises(InputError, match="shape"):
        transmissibility(acceleration[:-1], track)
    with pytest.raises(InputError, match="zero"):
        transmissibility(acceleration, np.zeros_like(track))


def test_hc_max_is_the_kinetic_energy_at_the_velocity_peak():
    time = cycle_time(0.5, cycles=1)
    velocity = -0.03 * np.cos(2 * np.pi * 0.5 * time)  # peaks (in magnitude) on the first sample
    assert hc_max(velocity, 20e3) == pytest.approx(0.5 * 20e3 * 0.03**2, rel=1e-12)
    with pytest.raises(InputError, match="mass"):
        hc_max(velocity, -1.0)


def test_lambda_mean_of_a_sinusoidal_velocity_matches_the_cycle_average():
    beta, amplitude, frequency = 20.0, 0.05, 0.5
    time = cycle_time(frequency, cycles=2)
    allocation = np.tanh((beta * amplitude * np.sin(2 * np.pi * frequency * time)) ** 4)
    cycle_average = integrate.quad(lambda angle: np.tanh((beta * amplitude * np.sin(angle)) ** 4), 0, 2 * np.pi)[0]
    assert lambda_mean(allocation) == pytest.approx(cycle_average / (2 * np.pi), rel=1e-9)
    with pytest.raises(InputError, match=r"\[0, 1\]"):
        lambda_mean(np.array([0.2, 1.2]))


def harmonic_trajectory(damping_Ns_per_m=2.0e4, frequency_Hz=1.25):
    """An exact steady-state motion of a carbody moved by the secondary suspension alone.

    y_c = Y sin(w t) and m_c a_c = -(k_s y_cf + c_s dy_cf/dt) give y_cf = Re(m_c w^2 Y / (k_s + i w c_s) e^{iwt}),
    in closed form, so velocity, acceleration and deflection rate are exact at every sample.
    """
    mass, stiffness, amplitude = 20e3, 3.8e5, 0.01
    omega = 2 * np.pi * frequency_Hz
    time = cycle_time(frequency_Hz, cycles=2)
    phasor = mass * omega**2 * amplitude / (stiffness + 1j * omega * damping_Ns_per_m) * np.exp(1j * omega * time)
    return {
        "mass": mass,
        "stiffness": stiffness,
        "damping": damping_Ns_per_m,
        "velocity": amplitude * omega * np.cos(omega * time),
        "acceleration": -amplitude * omega**2 * np.sin(omega * time),
        "deflection": np.imag(phasor),  # y_c = Im(Y e^{iwt}), so y_cf = Im(phasor)
        "deflection_rate": omega * np.real(phasor),
    }


def test_trajectory_is_a_solution_of_the_carbody_equation():
    motion = harmonic_trajectory()
    force = secondary_force(motion["deflection"], motion["deflection_rate"], motion["stiffness"], motion["damping"])
    np.testing.assert_allclose(motion["mass"] * motion["acceleration"], -force, atol=1e-9 * np.abs(force).max())


@pytest.mark.parametrize("damping", [0.0, 2.0e4, 1.5e5])
def test_carbody_power_is_the_rate_of_carbody_kinetic_energy(damping):
    motion = harmonic_trajectory(damping)
    flow = energy_flow(
        motion["velocity"],
        motion["deflection"],
        motion["deflection_rate"],
        motion["stiffness"],
        motion["mass"],
        damping_Ns_per_m=motion["damping"],
    )
    energy_rate = motion["mass"] * motion["velocity"] * motion["acceleration"]  # d/dt (m v^2 / 2), analytic
    scale = np.abs(energy_rate).max()
    np.testing.assert_allclose(flow.carbody_power_W, energy_rate, atol=1e-9 * scale)
    # and numerically from the sampled H_c, to the accuracy of central differences
    numerical_rate = np.gradient(flow.carbody_energy_J, STEP_S)[1:-1]
    np.testing.assert_allclose(numerical_rate, flow.carbody_power_W[1:-1], atol=1e-4 * scale)
    # Eq. 15: a_c * dy_cf/dt = -P_s / m_c
    np.testing.assert_allclose(
        motion["acceleration"] * motion["deflection_rate"],
        -flow.suspension_power_W / motion["mass"],
        atol=1e-9 * np.abs(flow.suspension_power_W).max() / motion["mass"],
    )


def test_damper_force_form_equals_damping_form_and_a_passive_damper_dissipates():
    motion = harmonic_trajectory(5.0e4)
    from_damping = secondary_force(motion["deflection"], motion["deflection_rate"], motion["stiffness"], 5.0e4)
    from_force = secondary_force(
        motion["deflection"],
        motion["deflection_rate"],
        motion["stiffness"],
        damper_force_N=5.0e4 * motion["deflection_rate"],
    )
    np.testing.assert_allclose(from_damping, from_force, rtol=1e-14)
    spring_only = secondary_force(motion["deflection"], motion["deflection_rate"], motion["stiffness"], 0.0)
    # Over whole cycles the spring's power into the suspension averages to zero; the damper's part is c*v^2 >= 0.
    assert np.mean(suspension_power(motion["deflection_rate"], spring_only)) == pytest.approx(0.0, abs=1e-6)
    assert np.mean(suspension_power(motion["deflection_rate"], from_damping)) > 0.0
    assert np.mean(carbody_power(motion["velocity"], from_damping)) == pytest.approx(0.0, abs=1e-6)
    with pytest.raises(InputError, match="exactly one"):
        secondary_force(motion["deflection"], motion["deflection_rate"], motion["stiffness"])


def test_kinetic_energy_is_half_m_v_squared():
    np.testing.assert_allclose(carbody_kinetic_energy(np.array([0.0, -0.1, 0.2]), 2e4), [0.0, 100.0, 400.0])


def test_max_track_shift_force_per_wheelset_and_with_a_two_metre_sliding_mean():
    speed, wavelength = 22.0, 2.2  # 10 Hz oscillation of the wheelset force
    time = np.arange(2000) * STEP_S
    oscillating = 3.0e3 * np.sin(2 * np.pi * speed / wavelength * time)
    forces = np.column_stack([1.0e4 + oscillating, -2.0e4 + 0.5 * oscillating])
    np.testing.assert_allclose(max_track_shift_force(forces), [1.3e4, 2.15e4], rtol=1e-6)
    # A sliding mean over exactly one wavelength removes the oscillation.
    smoothed = max_track_shift_force(forces, sliding_distance_m=wavelength, speed_m_per_s=speed, time_step_s=STEP_S)
    np.testing.assert_allclose(smoothed, [1.0e4, 2.0e4], rtol=1e-9)
    assert max_track_shift_force(forces[:, 0]) == pytest.approx(1.3e4, rel=1e-6)
    with pytest.raises(InputError, match="speed"):
        max_track_shift_force(forces, sliding_distance_m=2.0)


def test_change_against_soft_is_positive_when_the_index_falls_and_undefined_without_a_reference():
    from efclab.metrics.indices import change_against_reference_percent

    assert change_against_reference_percent(1.8, 2.0) == pytest.approx(10.0)  # 10 % lower: a 10 % improvement
    assert change_against_reference_percent(2.5, 2.0) == pytest.approx(-25.0)
    assert math.isnan(change_against_reference_percent(1.0, 0.0))
    assert math.isnan(change_against_reference_percent(float("nan"), 2.0))
    changes = change_against_reference_percent(np.array([1.0, 3.0, 2.0]), np.array([2.0, 2.0, 0.0]))
    np.testing.assert_allclose(changes[:2], [50.0, -50.0])
    assert np.isnan(changes[2])
