"""Sensing chain: additive noise, 2nd-order Butterworth low-pass, whole-step delay."""

import numpy as np
import pytest
import scipy.signal

from efclab.backend import NUMPY
from efclab.control.sensing import SIGNAL_NAMES, SensingChain, SensingSettings, butterworth_lowpass_coefficients
from efclab.models.damper.base import Measurement


@pytest.mark.parametrize(("cutoff_Hz", "sample_time_s"), [(30.0, 1e-3), (5.0, 1e-3), (30.0, 2.5e-4), (200.0, 1e-3)])
def test_butterworth_coefficients_are_the_prewarped_bilinear_closed_form(cutoff_Hz, sample_time_s):
    # Independent of scipy: with K = tan(pi f_c T), b = K^2 [1, 2, 1] / d, a = [1, 2 (K^2 - 1) / d,
    # (1 - sqrt(2) K + K^2) / d], d = 1 + sqrt(2) K + K^2.
    numerator, denominator = butterworth_lowpass_coefficients(cutoff_Hz, sample_time_s)
    warped = np.tan(np.pi * cutoff_Hz * sample_time_s)
    normaliser = 1.0 + np.sqrt(2.0) * warped + warped**2
    b0 = warped**2 / normaliser
    np.testing.assert_allclose(numerator, [b0, 2 * b0, b0], rtol=1e-12)
    expected = [1.0, 2 * (warped**2 - 1) / normaliser, (1 - np.sqrt(2.0) * warped + warped**2) / normaliser]
    np.testing.assert_allclose(denominator, expected, rtol=1e-12, atol=1e-15)


def test_butterworth_is_minus_three_decibels_at_the_cutoff_with_unit_dc_gain():
    numerator, denominator = butterworth_lowpass_coefficients(30.0, 1e-3)
    _, response = scipy.signal.freqz(numerator, denominator, worN=[0.0, 30.0], fs=1000.0)
    assert abs(response[0]) == pytest.approx(1.0, rel=1e-12)
    assert abs(response[1]) == pytest.approx(1 / np.sqrt(2), rel=1e-12)  # prewarping puts the corner exactly there


def random_signals(rng, count):
    scales = np.array([0.5, 0.05, 0.01, 0.05])
    offsets = np.array([0.02, -0.01, 0.004, 0.0])  # a constant part, to exercise the steady-state start
    return offsets + scales * rng.standard_normal((count, 4))


def run(chain, signals, noise=None):
    state = chain.initial_state()
    outputs = np.empty_like(signals)
    for index, row in enumerate(signals):
        state, measured = chain.step(NUMPY, state, Measurement(*row), None if noise is None else noise[index])
        outputs[index] = [float(getattr(measured, name)) for name in SIGNAL_NAMES]
    return outputs


def test_filter_alone_equals_scipy_lfilter_started_in_steady_state():
    signals = random_signals(np.random.default_rng(1), 500)
    chain = SensingChain(SensingSettings(cutoff_Hz=30.0))
    numerator, denominator = scipy.signal.butter(2, 30.0, fs=1000.0)
    initial = scipy.signal.lfilter_zi(numerator, denominator)
    for column in range(4):
        reference, _ = scipy.signal.lfilter(numerator, denominator, signals[:, column], zi=initial * signals[0, column])
        np.testing.assert_allclose(run(chain, signals)[:, column], reference, rtol=1e-10, atol=1e-14)


def test_filter_started_at_rest_equals_scipy_lfilter_from_zero():
    signals = random_signals(np.random.default_rng(2), 300)
    chain = SensingChain(SensingSettings(cutoff_Hz=30.0, start_in_steady_state=False))
    numerator, denominator = scipy.signal.butter(2, 30.0, fs=1000.0)
    np.testing.assert_allclose(
        run(chain, signals), scipy.signal.lfilter(numerator, denominator, signals, axis=0), rtol=1e-10, atol=1e-14
    )


def test_delay_shifts_by_whole_steps_and_starts_filled_with_the_first_input():
    signals = random_signals(np.random.default_rng(3), 200)
    chain = SensingChain(SensingSettings(cutoff_Hz=None, delay_s=0.005))
    assert chain.delay_steps == 5 and chain.state_size == 1 + 4 * 5
    outputs = run(chain, signals)
    np.testing.assert_array_equal(outputs[5:], signals[:-5])
    np.testing.assert_array_equal(outputs[:5], np.tile(signals[0], (5, 1)))


def test_filter_then_delay_is_the_delayed_filter():
    signals = random_signals(np.random.default_rng(4), 300)
    filtered = run(SensingChain(SensingSettings(cutoff_Hz=30.0)), signals)
    chained = run(SensingChain(SensingSettings(cutoff_Hz=30.0, delay_s=0.003)), signals)
    np.testing.assert_allclose(chained[3:], filtered[:-3], rtol=1e-12, atol=1e-15)


def test_noise_is_added_before_the_filter_and_is_exactly_the_given_input():
    rng = np.random.default_rng(5)
    signals = random_signals(rng, 200)
    settings = SensingSettings(
        carbody_acceleration_noise_std_m_per_s2=0.05,
        carbody_velocity_noise_std_m_per_s=0.002,
        deflection_noise_std_m=1e-4,
        deflection_rate_noise_std_m_per_s=0.003,
        cutoff_Hz=None,
    )
    chain = SensingChain(settings)
    noise = chain.noise_sequence(np.random.default_rng(6), len(signals))
    np.testing.assert_array_equal(run(chain, signals, noise), signals + noise)
    # Through the filter: the filter is linear, so chain(signal + noise) = filter(signal) + filter(noise).
    filtered_chain = SensingChain(SensingSettings(cutoff_Hz=30.0, start_in_steady_state=False))
    both = run(filtered_chain, signals, noise)
    np.testing.assert_allclose(both, run(filtered_chain, signals) + run(filtered_chain, noise), atol=1e-14)


def test_noise_sequence_has_the_set_standard_deviations_and_is_reproducible():
    settings = SensingSettings(carbody_acceleration_noise_std_m_per_s2=0.08, deflection_rate_noise_std_m_per_s=0.004)
    chain = SensingChain(settings)
    noise = chain.noise_sequence(np.random.default_rng(11), 40000)
    np.testing.assert_allclose(noise.std(axis=0)[[0, 3]], [0.08, 0.004], rtol=0.02)
    np.testing.assert_array_equal(noise[:, [1, 2]], 0.0)
    np.testing.assert_array_equal(noise, chain.noise_sequence(np.random.default_rng(11), 40000))
    assert chain.has_noise and not SensingChain().has_noise


def test_everything_off_is_the_identity_without_state():
    chain = SensingChain(SensingSettings(cutoff_Hz=None))
    assert chain.state_size == 0
    signals = random_signals(np.random.default_rng(7), 20)
    np.testing.assert_array_equal(run(chain, signals), signals)


@pytest.mark.parametrize(
    "settings",
    [
        {"delay_s": 0.0015},
        {"delay_s": -0.001},
        {"cutoff_Hz": 600.0},
        {"cutoff_Hz": 0.0},
        {"deflection_noise_std_m": -1.0},
        {"sample_time_s": 0.0},
        {"carbody_velocity_noise_std_m_per_s": float("nan")},
    ],
)
def test_invalid_settings_are_rejected(settings):
    with pytest.raises(ValueError):
        SensingSettings(**settings)
