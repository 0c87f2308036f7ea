"""The one fit definition of efclab: which samples are scored, against what, and how (fit %, RMSE, velocity bands).

Used by the fit (its per-test figures), ``efclab validate``, the damper file and the report's files, so that all
of them print the same figure for the same damper and test:

- the model (lab scale, lag and delay included) is simulated **from rest over the whole test** on the test's
  motion (the motion recovered by deconvolution when the source smoothed it, see
  :mod:`efclab.identify.smoothing`), RK4 with 4 substeps per sample;
- the simulated force passes through the **source's moving average** when the test records one
  (``# moving_average_samples``), as the rig's recorded force did; the measured force is compared as recorded
  (never smoothed again);
- the **scored samples** are those after the test's warm-up: one period of a sine test (frequency from the
  ``# frequency_Hz`` metadata, else the displacement's spectral peak), the start-up stroke of a step test (until
  |v| first reaches 90 % of its largest value), or a fixed time when one is given (``--warm-up-s``); a test
  with fewer than 20 samples after its warm-up is refused;
- fit = 100 (1 - ||y - y_model|| / ||y - mean(y)||) and RMSE = sqrt(mean((y - y_model)^2)) over the scored
  samples, and the same per velocity band (|v| of the recorded velocity, :data:`VELOCITY_BANDS_M_PER_S`), the
  band's mean in the denominator; a band with fewer than 20 scored samples has no figure.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from efclab.errors import InputError
from efclab.identify.measurements import DamperTest
from efclab.identify.smoothing import moving_average, undo_moving_average

MOVING_AVERAGE_KEY = "moving_average_samples"
MINIMUM_SCORED_SAMPLES = 20
# |v| bands of the per-band figures, m/s: the low band is where a vehicle's damper spends most of its time.
VELOCITY_BANDS_M_PER_S = ((0.0, 0.02), (0.02, 0.1), (0.1, math.inf))
# A step test's start-up stroke ends when |v| first reaches this fraction of its largest value.
START_UP_FRACTION = 0.9
SIMULATION_SUBSTEPS = 4
FIT_DEFINITION = (
    "model simulated from rest over the whole test (RK4, 4 substeps per sample), through the source's moving "
    "average when the test records one; measured force as recorded; scored after the test's warm-up (one period "
    "of a sine, the start-up stroke of a step test); fit = 100 (1 - ||y - y_model|| / ||y - mean(y)||); bands by "
    "|v| of the recorded velocity, each with its own mean"
)


def fit_percent(measured: np.ndarray, model: np.ndarray) -> float:
    """fit = 100 (1 - ||y - y_model|| / ||y - mean(y)||), % (NaN when y is constant)."""
    measured = np.asarray(measured, dtype=float)
    spread = float(np.linalg.norm(measured - measured.mean()))
    return float(100.0 * (1.0 - np.linalg.norm(measured - np.asarray(model)) / spread)) if spread > 0 else math.nan


def rmse(measured: np.ndarray, model: np.ndarray) -> float:
    """Root-mean-square difference, in the unit of the data."""
    return float(np.sqrt(np.mean((np.asarray(measured, dtype=float) - np.asarray(model, dtype=float)) ** 2)))


def moving_average_samples(test: DamperTest) -> int:
    """The source's moving-average length recorded in the test's metadata (1: none)."""
    text = test.metadata.get(MOVING_AVERAGE_KEY, "1")
    try:
        samples = int(text)
    except ValueError:
        raise InputError(f"{test.source or test.name}: '# {MOVING_AVERAGE_KEY}: {text}' is not an integer") from None
    if samples < 1 or samples > test.sample_count // 4:
        raise InputError(f"{test.source or test.name}: '# {MOVING_AVERAGE_KEY}: {samples}' out of range")
    return samples


def series_of(test: DamperTest) -> str:
    """Group name of a test: "10 mm 1 Hz" from its metadata, "step tests" for a step test, else its name."""
    if not test.constant_current:
        return "step tests"
    amplitude = test.metadata.get("amplitude_m")
    frequency = test.metadata.get("frequency_Hz")
    if amplitude and frequency:
        try:
            return f"{float(amplitude) * 1e3:g} mm {float(frequency):g} Hz"
        except ValueError:
            pass
    return test.name


def sine_frequency_Hz(test: DamperTest) -> float:
    """The test's frequency: its ``# frequency_Hz`` metadata, else the spectral peak of its displacement, Hz."""
    text = test.metadata.get("frequency_Hz")
    if text is not None:
        try:
            value = float(text)
        except ValueError:
            raise InputError(f"{test.source or test.name}: '# frequency_Hz: {text}' is not a number") from None
        if math.isfinite(value) and value > 0:
            return value
        raise InputError(f"{test.source or test.name}: '# frequency_Hz: {text}' must be positive")
    # for X sin(wt): RMS(v) = w RMS(x - mean x), whatever the number of cycles (a spectral peak is only as fine as
    # 1/duration, 1 % for a test of 100 cycles but 100 % for one of one)
    displacement = test.displacement_m - np.mean(test.displacement_m)
    spread = float(np.sqrt(np.mean(displacement**2)))
    if spread == 0.0:
        raise InputError(f"{test.source or test.name}: the piston does not move (no sine period)")
    return float(np.sqrt(np.mean(test.velocity_m_per_s**2)) / (2.0 * math.pi * spread))


def warm_up(test: DamperTest, warm_up_s: float | None = None) -> tuple[float, str]:
    """(warm-up in s, what it is): one period of a sine test, the start-up stroke of a step test, or as given."""
    if warm_up_s is not None:
        return float(warm_up_s), f"{warm_up_s:g} s as given"
    if test.constant_current:
        frequency = sine_frequency_Hz(test)
        return 1.0 / frequency, f"one period of the {frequency:.3g} Hz sine"
    speed = np.abs(test.velocity_m_per_s)
    first = int(np.argmax(speed >= START_UP_FRACTION * speed.max()))
    return float(test.time_s[first] - test.time_s[0]), f"start-up stroke (|v| to {START_UP_FRACTION:.0%} of its peak)"


@dataclass(frozen=True, eq=False)
class PreparedTest:
    """A test as the model sees it: model input, the measurement model and the scored samples."""

    test: DamperTest
    displacement_m: np.ndarray  # model input (unsmoothed when the source smoothed)
    velocity_m_per_s: np.ndarray
    moving_average_samples: int
    first_scored: int  # index of the first scored sample
    warm_up_s: float
    warm_up: str  # what the warm-up is (one period of a sine, ...)

    @property
    def current_A(self) -> float:
        return self.test.mean_current_A


def prepare_test(test: DamperTest, warm_up_s: float | None = None) -> PreparedTest:
    """Recover the unsmoothed motion if the source smoothed it, and find the first scored sample.

    Raises
    ------
    InputError : fewer than 20 samples after the warm-up (the message names the test and its warm-up)
    """
    first, seconds, description = first_scored_sample(test, warm_up_s)
    samples = moving_average_samples(test)
    if samples > 1:
        displacement = undo_moving_average(test.displacement_m, samples)
        velocity = np.gradient(displacement, test.time_s)
    else:
        displacement, velocity = test.displacement_m, test.velocity_m_per_s
    return PreparedTest(test, displacement, velocity, samples, first, seconds, description)


def first_scored_sample(test: DamperTest, warm_up_s: float | None = None) -> tuple[int, float, str]:
    """(index of the first scored sample, warm-up in s, what it is); refuses a test shorter than its warm-up
    plus 20 samples (InputError naming the test and its warm-up)."""
    seconds, description = warm_up(test, warm_up_s)
    first = int(np.searchsorted(test.time_s - test.time_s[0], seconds - 1e-9))
    first = max(first, moving_average_samples(test) - 1)
    if test.sample_count - first < MINIMUM_SCORED_SAMPLES:
        raise InputError(
            f"{test.source or test.name}: {test.sample_count} samples, shorter than its warm-up ({description}, "
            f"{seconds:.3g} s) plus {MINIMUM_SCORED_SAMPLES} samples"
        )
    return first, seconds, description


def measurement_model(prepared: PreparedTest, force_N: np.ndarray) -> np.ndarray:
    """What the rig would have recorded for a simulated force: the source's moving average, if any."""
    return moving_average(force_N, prepared.moving_average_samples)


def model_measurement(model: Any, test: DamperTest, warm_up_s: float | None = None) -> tuple[PreparedTest, np.ndarray]:
    """(prepared test, the force the rig would have recorded for the lab-scale ``model``, N).

    ``model`` is an :class:`~efclab.models.damper.mr_damper.MRDamperModel`; simulated from rest (the lag settled
    at the first command), commanded current delayed and lagged as the model says.
    """
    from efclab.models.damper.mr_damper import simulate_force

    prepared = prepare_test(test, warm_up_s)
    force, _ = simulate_force(
        model.at_lab_scale(),
        test.time_s,
        prepared.displacement_m,
        prepared.velocity_m_per_s,
        test.current_A,
        substeps=SIMULATION_SUBSTEPS,
    )
    if not np.all(np.isfinite(force)):
        raise InputError(f"{test.source or test.name}: the model's simulation of this test is not finite")
    return prepared, measurement_model(prepared, force)


@dataclass(frozen=True)
class BandFit:
    """Fit figures of the scored samples whose |v| lies in [lower, upper) m/s (None: fewer than 20 samples)."""

    lower_m_per_s: float
    upper_m_per_s: float
    samples: int
    fit_percent: float | None
    rmse_N: float | None

    def to_json(self) -> dict[str, Any]:
        upper = None if math.isinf(self.upper_m_per_s) else self.upper_m_per_s
        return {
            "velocity_m_per_s": [self.lower_m_per_s, upper],
            "samples": self.samples,
            "fit_percent": self.fit_percent,
            "rmse_N": self.rmse_N,
        }


@dataclass(frozen=True)
class TestFit:
    """Fit figures of one test (:data:`FIT_DEFINITION`)."""

    name: str
    source: str
    current_A: float  # NaN for a step test
    used_in_fit: bool
    fit_percent: float
    rmse_N: float
    scored_from_s: float
    warm_up: str = ""
    bands: tuple[BandFit, ...] = ()

    def band(self, lower_m_per_s: float) -> BandFit:
        return next(b for b in self.bands if b.lower_m_per_s == lower_m_per_s)

    def to_json(self) -> dict[str, Any]:
        return {
            "file": self.source or self.name,
            "test": self.name,
            "current_A": None if math.isnan(self.current_A) else self.current_A,
            "used_in_fit": self.used_in_fit,
            "fit_percent": self.fit_percent,
            "rmse_N": self.rmse_N,
            "warm_up_s": self.scored_from_s,
            "warm_up": self.warm_up,
            "bands": [band.to_json() for band in self.bands],
        }


def band_figures(speed_m_per_s: np.ndarray, measured: np.ndarray, predicted: np.ndarray) -> tuple[BandFit, ...]:
    """Fit % and RMSE per band of :data:`VELOCITY_BANDS_M_PER_S` (scored samples given)."""
    bands = []
    for lower, upper in VELOCITY_BANDS_M_PER_S:
        inside = (speed_m_per_s >= lower) & (speed_m_per_s < upper)
        count = int(inside.sum())
        if count >= MINIMUM_SCORED_SAMPLES:
            fit = fit_percent(measured[inside], predicted[inside])
            error = rmse(measured[inside], predicted[inside])
            bands.append(BandFit(lower, upper, count, None if math.isnan(fit) else fit, error))
        else:
            bands.append(BandFit(lower, upper, count, None, None))
    return tuple(bands)


def score(prepared: PreparedTest, predicted: np.ndarray, used_in_fit: bool = False) -> TestFit:
    """The figures of one test from the rig-equivalent model force (:func:`model_measurement`)."""
    test = prepared.test
    scored = slice(prepared.first_scored, None)
    measured = test.force_N[scored]
    model = np.asarray(predicted)[scored]
    return TestFit(
        name=test.name,
        source=test.source,
        current_A=test.mean_current_A if test.constant_current else math.nan,
        used_in_fit=used_in_fit,
        fit_percent=fit_percent(measured, model),
        rmse_N=rmse(measured, model),
        scored_from_s=float(test.time_s[prepared.first_scored] - test.time_s[0]),
        warm_up=prepared.warm_up,
        bands=band_figures(np.abs(test.velocity_m_per_s[scored]), measured, model),
    )


def score_model(model: Any, test: DamperTest, used_in_fit: bool = False, warm_up_s: float | None = None) -> TestFit:
    """Simulate ``model`` on ``test`` and score it (the figure ``efclab validate`` prints)."""
    prepared, predicted = model_measurement(model, test, warm_up_s)
    return score(prepared, predicted, used_in_fit)


def validate_damper(model: Any, tests: Sequence[DamperTest], warm_up_s: float | None = None) -> list[TestFit]:
    """The figures of every test (``efclab validate``)."""
    return [score_model(model, test, False, warm_up_s) for test in tests]


def figures_json(figures: Sequence[TestFit]) -> dict[str, Any]:
    """``{"fit_definition", "tests": [{"file", "current_A", "fit_percent", "rmse_N", "warm_up_s", "bands"}]}``."""
    return {"fit_definition": FIT_DEFINITION, "tests": [figure.to_json() for figure in figures]}
