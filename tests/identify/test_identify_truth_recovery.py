"""Known-truth recovery, a family of Eq. 34 dampers (issue 10): each truth simulated on the shipped test plan
(10 mm 1 Hz and 5 mm 3 Hz, 0-1 A, 1 kHz) with white force noise of 1 % of the force's RMS, fitted with the member
of the model family whose current laws have the truth's form (every structural Eq. 34 term free: k0, k1,
f tanh(kf x), n, xi/gamma), then

- on the training tests: >= 99 % against the noise-free truth, and within 0.15 points of the noise's ceiling on
  the noisy data (1 % noise caps that fit near 99 %);
- on clean sines the fit never saw, at 0.5x and 2.5x the training stroke and 0.1-5 Hz: >= 97 %;
- the parameters the data determine (relative standard error below 10 %) within 4 standard errors of the truth.

A small case (three currents, shorter tests) and the whole family on the shipped plan run by default.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from efclab.identify.multistart import fit_hysteresis, simulate_law
from efclab.identify.parameterisation import HysteresisFitSettings, model_settings
from efclab.identify.scoring import fit_percent
from efclab.identify.synthetic_tests import sine_tests
from efclab.models.damper.mr_damper import CurrentLaw

YIELD_DISPLACEMENT_M = 1.0e-4
YIELD_FORCE_N = (130.0, 800.0, -150.0)  # F_y(i) = 130 + 800 i - 150 i^2 N: alpha quadratic in current
SHIPPED_CURRENTS_A = (0.0, 0.25, 0.5, 0.75, 1.0)
# Clean sines the fit never saw: 0.5x and 2.5x the 10 mm stroke, 0.1 to 5 Hz, currents between the tested ones.
UNSEEN_SINES = [
    (0.005, 0.1, 0.6),
    (0.005, 5.0, 0.1),
    (0.025, 0.1, 0.9),
    (0.025, 1.0, 0.35),
    (0.025, 5.0, 0.6),
    (0.005, 1.0, 0.9),
]


def truth_law(ratio: float, exponent: float, k0: float, f: float, laws: str, kf: float = 400.0) -> CurrentLaw:
    """An Eq. 34 law with z_y = 0.1 mm, xi/gamma = ratio, n = exponent, and c0, c1 linear ("polynomial") or
    exponential in current."""
    gamma = 1.0 / (YIELD_DISPLACEMENT_M**exponent * (1.0 + ratio))
    if laws == "polynomial":
        damping = {"c0_Ns_per_m": (2000.0, 15000.0), "c1_Ns_per_m": (8.0e3, 4.0e5), "exponential": ()}
    else:
        damping = {
            "c0_Ns_per_m": (7.6, 4.6, -2.3),
            "c1_Ns_per_m": (9.0, 5.9),
            "exponential": ("c0_Ns_per_m", "c1_Ns_per_m"),
        }
    return CurrentLaw(
        alpha_N_per_m=tuple(c / YIELD_DISPLACEMENT_M for c in YIELD_FORCE_N),
        gamma_per_m2=(gamma,),
        xi_per_m2=(ratio * gamma,),
        k0_N_per_m=(k0,),
        k1_N_per_m=(600.0,),
        f_N=(f,),
        kf_per_m=(kf,),
        n=exponent,
        **damping,
    )


# (name, truth, model of the family with the truth's law forms)
TRUTHS = {
    "gamma=xi, k0, f tanh": (truth_law(1.0, 2.0, 3000.0, 40.0, "polynomial"), "eq34-polynomial"),
    "xi/gamma=0.5": (truth_law(0.5, 2.0, 0.0, 0.0, "exponential"), "eq34"),
    "xi/gamma=1.5, k0": (truth_law(1.5, 2.0, 3000.0, 0.0, "exponential"), "eq34"),
    "n=1, f tanh": (truth_law(1.0, 1.0, 0.0, 40.0, "polynomial"), "eq34-polynomial"),
    "n=1, xi/gamma=0.5, k0, f tanh": (truth_law(0.5, 1.0, 3000.0, 40.0, "exponential"), "eq34"),
}


def recover(truth: CurrentLaw, model: str, currents, seconds: float, fit_duration_s: float, starts: int, seed: int):
    rng = np.random.default_rng(seed)
    training = []
    for amplitude, frequency in ((0.01, 1.0), (0.005, 3.0)):
        pairs = sine_tests(truth, amplitude, frequency, currents, seconds * frequency, 1000.0, 0.01, rng)
        for test, clean in pairs:
            test.metadata.update({"amplitude_m": f"{amplitude:g}", "frequency_Hz": f"{frequency:g}"})
            training.append((test, clean))
    settings = model_settings(model, HysteresisFitSettings(starts=starts, fit_duration_s=fit_duration_s))
    result = fit_hysteresis([t for t, _ in training], settings, rng)
    return result, training


def check_recovery(truth: CurrentLaw, result, training) -> None:
    law = result.law
    for (test, clean), figure in zip(training, result.tests, strict=True):
        first = int(round(figure.scored_from_s / test.sample_time_s))
        model = simulate_law(law, test.mean_current_A, test.time_s, test.displacement_m, test.velocity_m_per_s, 8)
        ceiling = fit_percent(test.force_N[first:], clean[first:])
        assert fit_percent(clean[first:], model[first:]) >= 99.0, test.name
        assert figure.fit_percent >= ceiling - 0.15, test.name
    for amplitude, frequency, current in UNSEEN_SINES:
        samples_per_cycle = 4000
        time_s = np.arange(2 * samples_per_cycle + 1) / (samples_per_cycle * frequency)
        omega = 2 * math.pi * frequency
        x, v = amplitude * np.sin(omega * time_s), amplitude * omega * np.cos(omega * time_s)
        expected = simulate_law(truth, current, time_s, x, v, substeps=8)
        predicted = simulate_law(law, current, time_s, x, v, substeps=8)
        fit = fit_percent(expected[samples_per_cycle:], predicted[samples_per_cycle:])
        assert fit >= 97.0, f"{amplitude * 1e3:g} mm {frequency:g} Hz {current:g} A: {fit:.2f} %"


def check_parameters(truth: CurrentLaw, result) -> None:
    """Determined parameters (relative s.e. < 10 %) within 4 standard errors of the truth."""
    exponent = truth.n
    gamma, xi = truth.gamma_per_m2[0], truth.xi_per_m2[0]
    expected = {
        "yield_displacement_m": (1.0 / (gamma + xi)) ** (1.0 / exponent),
        "shape_ratio_xi_over_gamma": xi / gamma,
        "exponent_n": exponent,
        "k1_N_per_m": truth.k1_N_per_m[0],
        "k0_N_per_m": truth.k0_N_per_m[0],
        "f_N": truth.f_N[0],
    }
    for current in (0.0, 0.5, 1.0):
        expected[f"yield_force_N(i={current:g} A)"] = sum(c * current**k for k, c in enumerate(YIELD_FORCE_N))
    checked = 0
    for entry in result.physical_parameters:
        if entry["name"] not in expected or entry["standard_error"] is None:
            continue
        truth_value, error = expected[entry["name"]], entry["standard_error"]
        if error > 0.1 * max(abs(entry["value"]), 1e-12):
            continue  # not determined by these data
        checked += 1
        assert abs(entry["value"] - truth_value) <= 4.0 * error, (entry["name"], entry["value"], truth_value, error)
    assert checked >= 3


def test_a_small_truth_is_recovered():
    """Default run: xi/gamma = 0.5, three currents, 2.5 s tests."""
    truth, model = TRUTHS["xi/gamma=0.5"]
    result, training = recover(truth, model, (0.0, 0.5, 1.0), 2.5, 1.5, 1, seed=3)
    check_recovery(truth, result, training)
    check_parameters(truth, result)


# 5-6 s a truth since the fit's derivatives come from the sensitivity chains (16-23 s CPU before): in the default run
@pytest.mark.parametrize("name", sorted(TRUTHS))
def test_every_truth_of_the_family_is_recovered_on_the_shipped_plan(name):
    truth, model = TRUTHS[name]
    result, training = recover(truth, model, SHIPPED_CURRENTS_A, 3.0, 2.0, 1, seed=11)
    check_recovery(truth, result, training)
    check_parameters(truth, result)
