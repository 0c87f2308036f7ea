"""The sensing chain between the vehicle and a controller, for the four measured signals (paper §6, HIL set-up).

Per signal, in this order, each part optional:

1. additive noise: the noise sample is an *input* of the step (precomputed by the caller from a
   ``numpy.random.Generator`` with :meth:`SensingChain.noise_sequence`), so a compiled step stays deterministic;
2. a 2nd-order Butterworth low-pass (paper: 30 Hz), bilinear with prewarping at the control rate, one biquad in
   transposed direct form II (two states per signal);
3. an extra delay of D whole control steps, a shift register of D states per signal.

Start-up: like the fractional operator, the chain starts by default in the steady state for its first input (the
filter as if that input had been applied forever, the delay line filled with it), so a non-zero deflection at
t = 0 does not appear as a step. The state then carries a ``started`` flag first.

State layout: [started, (filter s1, s2) x 4 signals, (delay newest ... oldest) x 4 signals]; parts that are off
take no states, and a chain with no filter and no delay has no state at all.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from efclab.backend import Operations
from efclab.models.damper.base import Measurement

SIGNAL_NAMES: tuple[str, ...] = ("carbody_acceleration", "carbody_velocity", "deflection", "deflection_rate")


# Cached: every settings object validates its filter through it, once per evaluation of a tuning (6 % of its CPU).
@functools.lru_cache(maxsize=64)
def butterworth_lowpass_coefficients(cutoff_Hz: float, sample_time_s: float) -> tuple[np.ndarray, np.ndarray]:
    """2nd-order Butterworth low-pass by the bilinear map with the cutoff prewarped (``scipy.signal.butter``).

    Returns
    -------
    numerator : b0, b1, b2
    denominator : 1, a1, a2
    """
    from scipy.signal import butter

    if not (math.isfinite(sample_time_s) and sample_time_s > 0):
        raise ValueError(f"butterworth_lowpass_coefficients: sample_time_s must be positive, got {sample_time_s!r}")
    nyquist_Hz = 0.5 / sample_time_s
    if not (math.isfinite(cutoff_Hz) and 0 < cutoff_Hz < nyquist_Hz):
        raise ValueError(f"cutoff_Hz must be in (0, {nyquist_Hz:g}) Hz at sample_time_s = {sample_time_s}")
    numerator, denominator = butter(2, cutoff_Hz, btype="low", fs=1.0 / sample_time_s)
    coefficients = np.asarray(numerator, dtype=float), np.asarray(denominator, dtype=float)
    for array in coefficients:
        array.setflags(write=False)  # shared by every caller
    return coefficients


def _nonnegative(owner: object, name: str) -> None:
    value = getattr(owner, name)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
        raise ValueError(f"{type(owner).__name__}.{name} must be a finite number >= 0, got {value!r}")


@dataclass(frozen=True)
class SensingSettings:
    """Settings of the sensing chain (SI units).

    Attributes
    ----------
    carbody_acceleration_noise_std_m_per_s2, carbody_velocity_noise_std_m_per_s, deflection_noise_std_m,
    deflection_rate_noise_std_m_per_s : standard deviation of the white additive noise on each signal, one
        sample per control step (0: no noise on that signal)
    cutoff_Hz : Butterworth cut-off, Hz; None for no filter (paper: 30)
    delay_s : extra delay, s; a whole number of control steps (0: none)
    sample_time_s : control step, s (paper: 1 ms)
    start_in_steady_state : start filter and delay in the steady state for the first input
    """

    carbody_acceleration_noise_std_m_per_s2: float = 0.0
    carbody_velocity_noise_std_m_per_s: float = 0.0
    deflection_noise_std_m: float = 0.0
    deflection_rate_noise_std_m_per_s: float = 0.0
    cutoff_Hz: float | None = 30.0
    delay_s: float = 0.0
    sample_time_s: float = 1e-3
    start_in_steady_state: bool = True

    def __post_init__(self) -> None:
        for name in (*self._noise_field_names(), "delay_s"):
            _nonnegative(self, name)
        if isinstance(self.sample_time_s, bool) or not isinstance(self.sample_time_s, int | float):
            raise ValueError(f"SensingSettings.sample_time_s must be a number, got {self.sample_time_s!r}")
        if not (math.isfinite(self.sample_time_s) and self.sample_time_s > 0):
            raise ValueError(f"SensingSettings.sample_time_s must be positive, got {self.sample_time_s!r}")
        if self.cutoff_Hz is not None:
            butterworth_lowpass_coefficients(self.cutoff_Hz, self.sample_time_s)
        steps = self.delay_s / self.sample_time_s
        if abs(steps - round(steps)) > 1e-6:
            raise ValueError(
                f"SensingSettings.delay_s = {self.delay_s} s is not a whole number of control steps of "
                f"{self.sample_time_s} s"
            )

    @staticmethod
    def _noise_field_names() -> tuple[str, ...]:
        return (
            "carbody_acceleration_noise_std_m_per_s2",
            "carbody_velocity_noise_std_m_per_s",
            "deflection_noise_std_m",
            "deflection_rate_noise_std_m_per_s",
        )

    @property
    def noise_std(self) -> np.ndarray:
        """Noise standard deviations in the order of SIGNAL_NAMES (SI units)."""
        return np.array([getattr(self, name) for name in self._noise_field_names()], dtype=float)

    @property
    def delay_steps(self) -> int:
        return int(round(self.delay_s / self.sample_time_s))


class SensingChain:
    """Noise, Butterworth low-pass and delay for the four measured signals, stepped with :class:`Operations`."""

    def __init__(self, settings: SensingSettings | None = None):
        self.settings = settings if settings is not None else SensingSettings()
        if self.settings.cutoff_Hz is None:
            self.numerator = self.denominator = None
        else:
            self.numerator, self.denominator = butterworth_lowpass_coefficients(
                self.settings.cutoff_Hz, self.settings.sample_time_s
            )

    @property
    def has_noise(self) -> bool:
        return bool(np.any(self.settings.noise_std > 0))

    @property
    def has_filter(self) -> bool:
        return self.numerator is not None

    @property
    def delay_steps(self) -> int:
        return self.settings.delay_steps

    @property
    def _flag_size(self) -> int:
        return 1 if (self.has_filter or self.delay_steps > 0) else 0

    @property
    def state_size(self) -> int:
        signal_count = len(SIGNAL_NAMES)
        return self._flag_size + signal_count * (2 * int(self.has_filter) + self.delay_steps)

    def initial_state(self) -> np.ndarray:
        return np.zeros(self.state_size)

    def noise_sequence(self, generator: np.random.Generator, step_count: int) -> np.ndarray:
        """White Gaussian noise, one row per control step, one column per signal (SIGNAL_NAMES order), SI units."""
        if not isinstance(generator, np.random.Generator):
            raise TypeError("noise_sequence needs a numpy.random.Generator")
        return generator.standard_normal((int(step_count), len(SIGNAL_NAMES))) * self.settings.noise_std

    def step(
        self, operations: Operations, state: Any, measurement: Measurement, noise: Any = None
    ) -> tuple[Any, Measurement]:
        """Advance one control step.

        Parameters
        ----------
        operations : NUMPY or CASADI
        state : the chain's state vector (size ``state_size``)
        measurement : the true signals at this step
        noise : this step's noise samples in SIGNAL_NAMES order (a row of :meth:`noise_sequence`), or None for
            no noise

        Returns
        -------
        (next state, what the controller measures)
        """
        signals = [getattr(measurement, name) for name in SIGNAL_NAMES]
        if noise is not None:
            signals = [signal + noise[index] for index, signal in enumerate(signals)]
        signal_count = len(SIGNAL_NAMES)
        started = state[0] > 0.5 if (self._flag_size and self.settings.start_in_steady_state) else None
        offset = self._flag_size
        next_parts: list[Any] = [1.0] if self._flag_size else []

        if self.has_filter:
            b0, b1, b2 = (float(value) for value in self.numerator)
            _, a1, a2 = (float(value) for value in self.denominator)
            filtered = []
            filter_states = []
            for index, signal in enumerate(signals):
                first, second = state[offset + 2 * index], state[offset + 2 * index + 1]
                if started is not None:
                    # Unit DC gain: the steady output for a constant input is that input.
                    first = operations.if_else(started, first, signal - b0 * signal)
                    second = operations.if_else(started, second, b2 * signal - a2 * signal)
                output = b0 * signal + first
                filter_states += [b1 * signal - a1 * output + second, b2 * signal - a2 * output]
                filtered.append(output)
            signals = filtered
            next_parts += filter_states
            offset += 2 * signal_count

        delay = self.delay_steps
        if delay > 0:
            delayed = []
            delay_states = []
            for index, signal in enumerate(signals):
                register = [state[offset + delay * index + position] for position in range(delay)]
                if started is not None:
                    register = [operations.if_else(started, value, signal) for value in register]
                delayed.append(register[-1])  # the value from `delay` steps ago
                delay_states += [signal, *register[:-1]]
            signals = delayed
            next_parts += delay_states

        next_state = operations.vertcat(*next_parts) if next_parts else state
        return next_state, Measurement(*signals)
