"""Truth recovery: data simulated from known parameters with 1 % noise, fitted, checked on tests not used in the
fit; the lag's time to 90 % recovered from simulated step tests."""

from __future__ import annotations

import numpy as np
import pytest

from efclab.identify.lag_fit import LagFitSettings, fit_lag
from efclab.identify.multistart import fit_hysteresis, simulate_law
from efclab.identify.parameterisation import HysteresisFitSettings
from efclab.identify.scoring import fit_percent
from efclab.identify.synthetic_tests import PAPER_LAG, StepTestDesign, sine_tests, step_tests
from efclab.models.damper.mr_damper import CurrentLaw

# A law of the identified kind (alpha quadratic, c0 exp-quadratic, c1 exp-linear in current, z_y ~ 0.1 mm,
# shear-thinning c0 with v_s = 1/b = 40 mm/s).
TRUE_SATURATION_VELOCITY_M_PER_S = 0.04
TRUE_LAW = CurrentLaw(
    alpha_N_per_m=(1.5e6, 1.0e7, -2.7e6),
    gamma_per_m2=(1.4e8,),
    xi_per_m2=(-1.5e7,),
    c0_Ns_per_m=(7.6, 4.6, -2.3),
    c1_Ns_per_m=(9.0, 3.0),
    k1_N_per_m=(750.0,),
    c0_thinning_s_per_m=(float(np.log(1.0 / TRUE_SATURATION_VELOCITY_M_PER_S)),),
    exponential=("c0_Ns_per_m", "c1_Ns_per_m", "c0_thinning_s_per_m"),
)


@pytest.fixture(scope="module")
def recovered():
    rng = np.random.default_rng(11)
    fitted = [test for test, _ in sine_tests(TRUE_LAW, 0.01, 1.0, (0.0, 0.5, 1.0), 3.0, 1000.0, 0.01, rng)]
    settings = HysteresisFitSettings(starts=1, fit_duration_s=1.5, warm_up_s=0.5)
    return fit_hysteresis(fitted, settings, rng)


def test_the_fit_reproduces_its_own_noisy_data(recovered):
    # 1 % white noise caps the fit at ~99 %
    assert all(98.5 < figure.fit_percent < 99.2 for figure in recovered.tests)
    # the data-based start converges
    assert recovered.starts[0].success and recovered.best_start is recovered.starts[0]


@pytest.mark.parametrize(
    ("amplitude_m", "frequency_Hz", "current_A"), [(0.005, 3.0, 0.25), (0.005, 3.0, 0.75), (0.008, 2.0, 0.6)]
)
def test_held_out_tests_are_predicted_to_99_percent(recovered, amplitude_m, frequency_Hz, current_A):
    time_s = np.arange(0, 2.0, 1e-3)
    omega = 2 * np.pi * frequency_Hz
    x, v = amplitude_m * np.sin(omega * time_s), amplitude_m * omega * np.cos(omega * time_s)
    truth = simulate_law(TRUE_LAW, current_A, time_s, x, v, substeps=8)
    model = simulate_law(recovered.law, current_A, time_s, x, v)
    assert fit_percent(truth[500:], model[500:]) >= 99.0


def test_standard_errors_cover_the_truth(recovered):
    """The yield displacement is sharply determined: the truth lies within a few corrected standard errors."""
    true_yield = 1.0 / np.sqrt(TRUE_LAW.gamma_per_m2[0] + TRUE_LAW.xi_per_m2[0])
    entry = next(p for p in recovered.physical_parameters if p["name"] == "yield_displacement_m")
    assert entry["standard_error"] > 0
    assert abs(entry["value"] - true_yield) < 5 * entry["standard_error_autocorrelation_corrected"]
    assert abs(entry["value"] - true_yield) < 0.05 * true_yield


def test_shear_thinning_velocity_is_recovered(recovered):
    entry = next(p for p in recovered.physical_parameters if p["name"].startswith("c0_saturation_velocity"))
    assert abs(entry["value"] - TRUE_SATURATION_VELOCITY_M_PER_S) < 0.05 * TRUE_SATURATION_VELOCITY_M_PER_S
    assert recovered.law.value("c0_thinning_s_per_m", 0.5) == pytest.approx(1.0 / entry["value"], rel=1e-9)


def test_lag_t90_is_recovered_within_2_ms():
    rng = np.random.default_rng(5)
    tests = [test for test, _ in step_tests(TRUE_LAW, PAPER_LAG, StepTestDesign(), rng)]
    result = fit_lag(TRUE_LAW, tests, LagFitSettings(starts=2), rng)
    assert abs(result.lag.time_to_fraction_s(0.9) - PAPER_LAG.time_to_fraction_s(0.9)) < 2e-3
    assert abs(result.lag.delay_s - PAPER_LAG.delay_s) < 1e-3
    by_order = {c.order: c for c in result.candidates}
    # the paper's third order is nearly redundant (T_p2 ~ T_p3 ~ T_z): the second order fits as well
    assert result.chosen.order == "second"
    assert by_order["first"].worst_fit_percent < by_order["second"].worst_fit_percent
    assert by_order["paper"].worst_fit_percent - by_order["second"].worst_fit_percent < 0.1
