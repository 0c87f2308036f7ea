"""Oustaloup approximation of s^alpha and its discrete cascade of first-order sections."""

import numpy as np
import pytest
import scipy.signal

from efclab.backend import CASADI, NUMPY
from efclab.control import oustaloup
from efclab.control.fractional import (
    FractionalOperator,
    continuous_frequency_response,
    oustaloup_tustin_coefficients,
    tustin_cascade,
)

PAPER_BAND = (0.01, 100.0)
INNER_TWO_DECADES_RAD_PER_S = np.logspace(-1, 1, 201)


def phase_error_deg(alpha, band, order, frequency_rad_per_s):
    zeros, poles, gain = oustaloup(alpha, *band, order)
    response = continuous_frequency_response(zeros, poles, gain, frequency_rad_per_s)
    return np.degrees(np.angle(response)) - 90.0 * alpha


def test_zeros_poles_gain_have_the_documented_form():
    zeros, poles, gain = oustaloup(0.2, 0.01, 100.0, 3)
    assert zeros.shape == poles.shape == (7,)
    assert np.all(zeros < 0) and np.all(poles < 0)
    assert gain == pytest.approx(100.0**0.2, rel=1e-15)
    # Recursive spacing: consecutive poles (and zeros) one (wh/wb)^(1/(2N+1)) apart, each zero below its pole
    # by (wh/wb)^(alpha/(2N+1)) for a differentiator.
    step = (100.0 / 0.01) ** (1 / 7)
    np.testing.assert_allclose(poles[1:] / poles[:-1], step, rtol=1e-12)
    np.testing.assert_allclose(poles / zeros, step**0.2, rtol=1e-12)
    # The band is filled symmetrically in log frequency: the geometric means of the corners is sqrt(wb*wh).
    assert np.exp(np.mean(np.log(np.concatenate([-zeros, -poles])))) == pytest.approx(1.0, rel=1e-12)


def test_order_zero_gives_one_pair_and_alpha_zero_gives_identity():
    zeros, poles, gain = oustaloup(0.5, 0.1, 10.0, 0)
    assert zeros.shape == (1,)
    zeros, poles, gain = oustaloup(0.0, 0.01, 100.0, 3)
    np.testing.assert_array_equal(zeros, poles)
    assert gain == 1.0


def test_integrator_is_the_mirror_of_the_differentiator():
    zeros, poles, gain = oustaloup(0.3, 0.01, 100.0, 3)
    mirror_zeros, mirror_poles, mirror_gain = oustaloup(-0.3, 0.01, 100.0, 3)
    np.testing.assert_allclose(mirror_zeros, poles, rtol=1e-14)
    np.testing.assert_allclose(mirror_poles, zeros, rtol=1e-14)
    assert mirror_gain * gain == pytest.approx(1.0)


@pytest.mark.parametrize("alpha", [-0.4, -0.2, 0.2, 0.6])
def test_dc_and_high_frequency_gain_are_the_band_edges_to_the_power_alpha(alpha):
    zeros, poles, gain = oustaloup(alpha, *PAPER_BAND, 3)
    low, high = continuous_frequency_response(zeros, poles, gain, np.array([0.0, 1e9]))
    assert abs(low) == pytest.approx(PAPER_BAND[0] ** alpha, rel=1e-12)
    assert abs(high) == pytest.approx(PAPER_BAND[1] ** alpha, rel=1e-6)


@pytest.mark.parametrize("alpha", [-0.25, -0.1, 0.1, 0.2, 0.25])
def test_phase_within_one_and_a_half_degrees_over_the_inner_two_decades(alpha):
    # With the paper's band and N = 3 the deviation at the edges of [0.1, 10] rad/s is the roll-off of the finite
    # band (about 5.5 deg per unit alpha), so 1.5 deg holds for |alpha| <= 0.27 only; see the next tests.
    error = phase_error_deg(alpha, PAPER_BAND, 3, INNER_TWO_DECADES_RAD_PER_S)
    assert np.max(np.abs(error)) < 1.5


@pytest.mark.parametrize("alpha", [-0.4, -0.3, 0.3, 0.4, 0.5, 0.6])
def test_phase_within_one_and_a_half_degrees_over_the_central_decade_for_the_whole_tuning_range(alpha):
    central_decade = np.logspace(-0.5, 0.5, 101)
    assert np.max(np.abs(phase_error_deg(alpha, PAPER_BAND, 3, central_decade))) < 1.5


@pytest.mark.parametrize("alpha", [-0.4, -0.2, 0.2, 0.4, 0.6])
def test_phase_within_one_and_a_half_degrees_over_two_decades_once_they_are_inner_to_a_wider_band(alpha):
    # Two decades margin on either side and the same density of pairs (11 over 6 decades vs 7 over 4).
    error = phase_error_deg(alpha, (1e-3, 1e3), 5, INNER_TWO_DECADES_RAD_PER_S)
    assert np.max(np.abs(error)) < 1.5


@pytest.mark.parametrize("alpha", [-0.4, -0.2, 0.2, 0.4, 0.6])
def test_magnitude_follows_omega_to_the_alpha_over_the_inner_two_decades(alpha):
    zeros, poles, gain = oustaloup(alpha, *PAPER_BAND, 3)
    response = continuous_frequency_response(zeros, poles, gain, INNER_TWO_DECADES_RAD_PER_S)
    np.testing.assert_allclose(np.abs(response), INNER_TWO_DECADES_RAD_PER_S**alpha, rtol=0.01)


def test_continuous_response_matches_scipy():
    zeros, poles, gain = oustaloup(0.4, *PAPER_BAND, 3)
    _, reference = scipy.signal.freqs_zpk(zeros, poles, gain, worN=INNER_TWO_DECADES_RAD_PER_S)
    ours = continuous_frequency_response(zeros, poles, gain, INNER_TWO_DECADES_RAD_PER_S)
    np.testing.assert_allclose(ours, reference, rtol=1e-12)


@pytest.mark.parametrize("alpha", [-0.4, 0.2, 0.6])
def test_tustin_sections_match_scipy_bilinear_zpk(alpha):
    zeros, poles, gain = oustaloup(alpha, *PAPER_BAND, 3)
    cascade = tustin_cascade(zeros, poles, gain, 1e-3)
    discrete_zeros, discrete_poles, discrete_gain = scipy.signal.bilinear_zpk(zeros, poles, gain, fs=1000.0)
    b0 = np.array(cascade.numerator_0)
    np.testing.assert_allclose(-np.array(cascade.numerator_1) / b0, discrete_zeros, rtol=1e-13)
    np.testing.assert_allclose(-np.array(cascade.denominator_1), discrete_poles, rtol=1e-13)
    assert cascade.gain * np.prod(b0) == pytest.approx(discrete_gain, rel=1e-12)


@pytest.mark.parametrize("alpha", [-0.4, 0.2, 0.6])
def test_discrete_cascade_matches_the_continuous_filter_over_the_inner_two_decades(alpha):
    operator = FractionalOperator(alpha)
    zeros, poles, gain = operator.zeros_poles_gain()
    continuous = continuous_frequency_response(zeros, poles, gain, INNER_TWO_DECADES_RAD_PER_S)
    discrete = operator.cascade.frequency_response(INNER_TWO_DECADES_RAD_PER_S)
    np.testing.assert_allclose(discrete, continuous, rtol=1e-4)
    # ... and our evaluation of the sections agrees with scipy's on the same coefficients.
    _, reference = scipy.signal.sosfreqz(
        operator.cascade.to_sos(), worN=INNER_TWO_DECADES_RAD_PER_S, fs=2 * np.pi * 1e3
    )
    np.testing.assert_allclose(discrete, reference, rtol=1e-10)
    assert operator.cascade.dc_gain() == pytest.approx(PAPER_BAND[0] ** alpha, rel=1e-9)


def run(operator, signal, operations=NUMPY):
    state = operator.initial_state()
    outputs = np.empty(len(signal))
    for index, value in enumerate(signal):
        state, output = operator.step(operations, state, value)
        outputs[index] = float(output)
    return outputs


@pytest.mark.parametrize("alpha", [-0.4, 0.2, 0.6])
def test_time_response_to_a_sine_matches_scipy_lsim_of_the_continuous_filter(alpha):
    sample_time_s = 1e-3
    time_s = np.arange(0.0, 12.0, sample_time_s)
    signal = 0.05 * np.sin(2.0 * time_s) + 0.02 * np.sin(9.0 * time_s)  # m/s, inside the inner two decades
    # From rest, like lsim: the transient of the slow poles is part of what is compared.
    operator = FractionalOperator(alpha, sample_time_s=sample_time_s, start_in_steady_state=False)
    ours = run(operator, signal)
    _, reference, _ = scipy.signal.lsim(scipy.signal.ZerosPolesGain(*operator.zeros_poles_gain()), signal, time_s)
    assert np.max(np.abs(ours - reference)) < 1e-4 * np.max(np.abs(reference))


def test_constant_input_starts_in_steady_state_and_without_it_drifts_for_tens_of_seconds():
    alpha, offset_m_per_s = 0.2, 0.01
    operator = FractionalOperator(alpha)
    steady_output = offset_m_per_s * PAPER_BAND[0] ** alpha  # DC gain of the Oustaloup filter is wb^alpha
    outputs = run(operator, np.full(2000, offset_m_per_s))
    np.testing.assert_allclose(outputs, steady_output, rtol=1e-9)
    assert 40.0 < operator.slowest_time_constant_s() < 50.0
    from_rest = run(FractionalOperator(alpha, start_in_steady_state=False), np.full(2000, offset_m_per_s))
    assert abs(from_rest[-1] - steady_output) > 0.5 * steady_output  # still far from steady after 2 s


def test_steady_state_start_equals_scipy_sosfilt_with_scaled_initial_conditions():
    rng = np.random.default_rng(7)
    signal = 0.02 + 0.01 * rng.standard_normal(3000)
    operator = FractionalOperator(0.4)
    sos = operator.cascade.to_sos()
    reference, _ = scipy.signal.sosfilt(sos, signal, zi=scipy.signal.sosfilt_zi(sos) * signal[0])
    np.testing.assert_allclose(run(operator, signal), reference, rtol=1e-9, atol=1e-12)


def test_casadi_step_gives_the_numpy_numbers():
    import casadi

    operator = FractionalOperator(-0.3)
    state = casadi.SX.sym("state", operator.state_size)
    signal = casadi.SX.sym("signal")
    next_state, output = operator.step(CASADI, state, signal)
    function = casadi.Function("fractional_step", [state, signal], [next_state, output])
    rng = np.random.default_rng(3)
    numeric_state = operator.initial_state()
    symbolic_state = operator.initial_state()
    for value in 0.05 * rng.standard_normal(200):
        numeric_state, numeric_output = operator.step(NUMPY, numeric_state, value)
        symbolic_state, symbolic_output = function(symbolic_state, value)
        np.testing.assert_allclose(np.array(symbolic_state).ravel(), numeric_state, rtol=1e-13, atol=1e-16)
        assert float(symbolic_output) == pytest.approx(float(numeric_output), rel=1e-13, abs=1e-16)


@pytest.mark.parametrize(
    ("alpha", "band", "order"),
    [
        (1.0, PAPER_BAND, 3),
        (0.2, (100.0, 0.01), 3),
        (0.2, (0.0, 100.0), 3),
        (0.2, PAPER_BAND, -1),
        (0.2, PAPER_BAND, 2.5),
    ],
)
def test_invalid_arguments_are_rejected(alpha, band, order):
    with pytest.raises(ValueError):
        oustaloup(alpha, *band, order)


def test_band_above_nyquist_is_rejected():
    with pytest.raises(ValueError, match="Nyquist"):
        FractionalOperator(0.2, band_high_rad_per_s=5000.0, sample_time_s=1e-3)


def test_coefficients_export_as_plain_numbers():
    exported = FractionalOperator(0.2).cascade.as_dict()
    assert exported["sample_time_s"] == 1e-3
    assert len(exported["sections"]) == 7
    assert all(isinstance(value, float) for section in exported["sections"] for value in section.values())


@pytest.mark.parametrize("alpha", [-0.4, 0.0, 0.2, 0.6])
def test_arithmetic_coefficients_equal_the_numpy_discretisation(alpha):
    cascade = FractionalOperator(alpha).cascade
    gain, numerator_0, numerator_1, denominator_1 = oustaloup_tustin_coefficients(alpha, *PAPER_BAND, 3, 1e-3)
    assert gain == pytest.approx(cascade.gain, rel=1e-15)
    np.testing.assert_allclose(numerator_0, cascade.numerator_0, rtol=1e-15)
    np.testing.assert_allclose(numerator_1, cascade.numerator_1, rtol=1e-15)
    np.testing.assert_allclose(denominator_1, cascade.denominator_1, rtol=1e-15)
