"""Tests of the track inputs: spectra, synthesis, the measured-CSV reader, the sinusoid, the ramp, wheelset inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from efclab.errors import InputError
from efclab.models.track import (
    ConstantSpeed,
    FraSpectrum,
    GermanSpectrum,
    SinusoidalIrregularity,
    SpeedRamp,
    band_variance_m2,
    read_irregularity_csv,
    spectrum,
    synthesise_irregularity,
    synthesise_profile,
    vehicle_track_inputs,
)
from efclab.models.vehicle.full_vehicle import build_full_vehicle

WAVENUMBERS = np.geomspace(0.02, 6.0, 40)


@pytest.mark.parametrize(
    "track_spectrum, which",
    [(GermanSpectrum("low"), "alignment"), (GermanSpectrum("high"), "cross_level"), (FraSpectrum(5), "alignment")],
)
def test_sample_variance_equals_the_psd_integral_over_the_band(track_spectrum, which):
    psd = getattr(track_spectrum, f"{which}_psd")
    profile = synthesise_profile(psd, np.random.default_rng(5), length_m=8000.0, spacing_m=0.1)
    expected = band_variance_m2(psd, 1.0, 120.0)
    assert np.mean(profile) == pytest.approx(0.0, abs=1e-12)
    assert np.var(profile) == pytest.approx(expected, rel=0.01)


def test_synthesis_puts_the_right_power_in_each_sub_band():
    """The FFT of a realisation carries S(Omega) dOmega in every sub-band, not only in total."""
    track_spectrum = GermanSpectrum("low")
    spacing, length = 0.1, 6000.0
    profile = synthesise_profile(track_spectrum.alignment_psd, np.random.default_rng(9), length, spacing)
    coefficients = np.fft.rfft(profile)
    wavenumbers = 2 * math.pi * np.fft.rfftfreq(profile.size, spacing)
    power = 2 * np.abs(coefficients) ** 2 / profile.size**2  # per line, m^2 (one-sided)
    for low_wavelength, high_wavelength in ((1.0, 5.0), (5.0, 20.0), (20.0, 120.0)):
        band = (wavenumbers >= 2 * math.pi / high_wavelength) & (wavenumbers <= 2 * math.pi / low_wavelength)
        expected = band_variance_m2(track_spectrum.alignment_psd, low_wavelength, high_wavelength)
        assert power[band].sum() == pytest.approx(expected, rel=0.02)


def test_synthesis_is_reproducible_from_the_generator_only():
    psd = GermanSpectrum("low").alignment_psd
    first = synthesise_profile(psd, np.random.default_rng(1), 500.0)
    again = synthesise_profile(psd, np.random.default_rng(1), 500.0)
    other = synthesise_profile(psd, np.random.default_rng(2), 500.0)
    assert np.array_equal(first, again) and not np.allclose(first, other)
    with pytest.raises(TypeError, match="Generator"):
        synthesise_profile(psd, 1, 500.0)


def test_spectra_order_and_published_limits():
    low, high = GermanSpectrum("low"), GermanSpectrum("high")
    assert np.all(high.alignment_psd(WAVENUMBERS) > low.alignment_psd(WAVENUMBERS))
    # low-wavenumber plateau A/Omega_r^2 and high-wavenumber tail A Omega_c^2/Omega^4 of the German form
    assert low.alignment_psd(np.array(1e-6)) == pytest.approx(2.119e-7 / 0.0206**2, rel=1e-6)
    assert low.alignment_psd(np.array(500.0)) == pytest.approx(2.119e-7 * 0.8246**2 / 500.0**4, rel=1e-3)
    # cross-level height difference = 2 b * angle, b = 0.75 m
    assert np.allclose(low.cross_level_psd(WAVENUMBERS), 1.5**2 * low.cross_level_angle_psd(WAVENUMBERS))
    # FRA: class 6 is the best track, class 1 the worst, at every wavenumber
    for method in ("alignment_psd", "cross_level_psd", "vertical_psd"):
        values = [getattr(FraSpectrum(track_class), method)(WAVENUMBERS) for track_class in range(1, 7)]
        assert np.all(values[0] >= values[5]) and np.all(values[0] > values[5])
    assert spectrum("german_high") == high and spectrum("fra_3") == FraSpectrum(3)


@pytest.mark.parametrize("name", ["tbt3352", "chinese", "german_medium", "fra_9", "iso"])
def test_unknown_or_missing_spectra_are_refused(name):
    with pytest.raises(InputError):
        spectrum(name)


def test_sinusoid_values_and_slopes():
    sinusoid = SinusoidalIrregularity()
    distance = np.linspace(0.0, 30.0, 3001)
    alignment = sinusoid.alignment_m(distance)
    assert alignment.max() == pytest.approx(0.004, rel=1e-6)
    assert sinusoid.alignment_m(np.array([2.5, 12.5]))[0] == pytest.approx(0.004)
    assert np.allclose(sinusoid.alignment_slope(distance), np.gradient(alignment, distance), atol=2e-6)
    assert np.all(sinusoid.cross_level_m(distance) == 0.0)


def test_speed_ramp_reaches_140_kmh_and_the_paper_excitation_frequency():
    ramp = SpeedRamp()
    assert ramp.speed_m_per_s(np.array([0.0, 500.0, 1000.0, 1200.0])) == pytest.approx(
        [0.0, 70 / 3.6, 140 / 3.6, 140 / 3.6]
    )
    assert ramp.distance_m(np.array(1000.0)) == pytest.approx(0.5 * (140 / 3.6) * 1000.0)
    # the distance is the integral of the speed
    time = np.linspace(0.0, 1100.0, 110001)
    assert np.allclose(np.gradient(ramp.distance_m(time), time), ramp.speed_m_per_s(time), atol=1e-3)
    # 10 m wavelength: 3.89 Hz at the end of the ramp (paper section 5.3.2); count zero crossings near t = 1000 s
    vehicle = build_full_vehicle(profile="lm", speed_m_per_s=80 / 3.6)
    window = np.arange(995.0, 1000.0, 1e-3)
    inputs = vehicle_track_inputs(vehicle, SinusoidalIrregularity(), window, ramp)
    signal = inputs.values[:, 0]
    crossings = np.count_nonzero(np.diff(np.signbit(signal)))
    mean_speed = ramp.distance_m(np.array(1000.0)) - ramp.distance_m(np.array(995.0))
    assert crossings / 2 / 5.0 == pytest.approx(mean_speed / 5.0 / 10.0, abs=0.2)
    assert (140 / 3.6) / 10.0 == pytest.approx(3.89, abs=0.005)


def test_wheelset_inputs_are_delayed_copies_with_consistent_rates():
    vehicle = build_full_vehicle(profile="worn", speed_m_per_s=100 / 3.6)
    sinusoid = SinusoidalIrregularity(cross_level_amplitude_m=0.002)
    time = np.arange(0.0, 3.0, 1e-3)
    inputs = vehicle_track_inputs(vehicle, sinusoid, time)
    assert inputs.names == vehicle.track_input_names and inputs.values.shape == (time.size, 8)
    speed = vehicle.speed_m_per_s
    for column, delay in enumerate(vehicle.track_input_delays_s):
        amplitude = 0.004 if column < 4 else 0.002
        expected = amplitude * np.sin(2 * math.pi / 10.0 * speed * (time - delay))
        assert np.allclose(inputs.values[:, column], expected, atol=1e-12)
    # central differences inside the grid: relative error (w dt)^2/6 ~ 5e-5 of the 0.07 m/s rate amplitude
    central = np.gradient(inputs.values, time, axis=0)[1:-1]
    assert np.allclose(inputs.rates[1:-1], central, rtol=0, atol=1e-5)


def test_synthesised_track_under_a_moving_vehicle(tmp_path):
    vehicle = build_full_vehicle(profile="lm", speed_m_per_s=80 / 3.6)
    track = synthesise_irregularity(GermanSpectrum("low"), np.random.default_rng(4), length_m=600.0, start_m=-30.0)
    time = np.arange(0.0, 20.0, 1e-3)
    inputs = vehicle_track_inputs(vehicle, track, time)
    # wheelset 3 sees what wheelset 1 saw 15.7 m (0.71 s) earlier, to the accuracy of linear interpolation
    delay = vehicle.track_input_delays_s[2]
    later = time > delay + 0.1
    leader_then = np.interp(time[later] - delay, time, inputs.values[:, 0])
    assert np.allclose(inputs.values[later, 2], leader_then, rtol=0, atol=1e-6)
    assert np.std(inputs.values[:, 0]) > 1e-4
    with pytest.raises(InputError, match="track defined"):
        vehicle_track_inputs(vehicle, track, np.array([0.0, 40.0]))


def _write(path, text):
    path.write_text(text, encoding="utf-8")
    return path


def test_measured_csv_in_millimetres(tmp_path):
    rows = "\n".join(f"{0.25 * k},{math.sin(k / 5)},{-0.5 * math.cos(k / 7)}" for k in range(200))
    path = _write(tmp_path / "line.csv", "distance_m,alignment_mm,cross_level_mm\n" + rows + "\n")
    track = read_irregularity_csv(path)
    assert track.alignment_m(np.array([0.25]))[0] == pytest.approx(math.sin(1 / 5) * 1e-3)
    assert track.cross_level_m(np.array([0.0]))[0] == pytest.approx(-0.5e-3)
    assert track.end_m == pytest.approx(0.25 * 199)


@pytest.mark.parametrize(
    "text, pattern",
    [
        ("", r"empty"),
        ("distance_m,alignment_mm\n0,1\n", r"row 1: column cross_level_m or cross_level_mm missing"),
        (
            "distance_m,alignment_m,cross_level_m\n0,0,0\n1,nan,0\n2,0,0\n3,0,0\n",
            r"row 3, column alignment_m: nan is not a finite number",
        ),
        (
            "distance_m,alignment_m,cross_level_m\n0,0,0\n1,0,0\n1,0,0\n3,0,0\n",
            r"row 4, column distance_m: distance not",
        ),
        (
            "distance_m,alignment_m,cross_level_m\n0,0,0\n1,0,x\n2,0,0\n3,0,0\n",
            r"row 3, column cross_level_m: 'x' is not a number",
        ),
        (
            "distance_m,alignment_m,cross_level_m\n0,0,0\n1,2.5,0\n2,0,0\n3,0,0\n",
            r"row 3, column alignment_m: .*implaus",
        ),
        ("distance_m,alignment_m,cross_level_m\n0,0,0\n1,0\n", r"row 3, column cross_level_m: value missing"),
        ("distance_m,alignment_m,cross_level_m\n0,0,0\n1,0,0\n", r"at least 4 data rows"),
    ],
)
def test_measured_csv_errors_name_file_row_and_column(tmp_path, text, pattern):
    path = _write(tmp_path / "bad.csv", text)
    with pytest.raises(InputError, match=pattern) as error:
        read_irregularity_csv(path)
    assert "bad.csv" in str(error.value) and "\n" not in str(error.value)


def test_constant_speed_is_validated():
    with pytest.raises(InputError):
        ConstantSpeed(0.0)
