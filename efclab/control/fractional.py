"""The fractional operator D^alpha of EFC (paper Eqs. 26-28): Oustaloup approximation and its discrete cascade.

The Oustaloup filter approximates s^alpha over [omega_b, omega_h] rad/s by 2N + 1 zero/pole pairs (Eq. 27)

    s^alpha ~ omega_h^alpha * prod_{k=-N..N} (s + omega*_k) / (s + omega_k).

With the paper's band [0.01, 100] rad/s and N = 3 the poles spread over four decades; as one 7th-order
polynomial the coefficients cannot hold them (wrong or unstable even in float64), so the filter is kept and
discretised as a cascade of first-order sections, one zero and one pole each, each with one state.

Discretisation: Tustin (bilinear) per section, without prewarping. The fastest corner is below omega_h =
100 rad/s; at the 1 ms control step the bilinear map displaces a corner at omega by a factor
tan(omega*T/2)/(omega*T/2), which is at most 1 + 8.3e-4 there, far below the approximation error of the
Oustaloup filter itself. Plain Tustin keeps every section stable, maps the DC gain exactly (which the
steady-state start below relies on), and needs no choice of a prewarping frequency per section.

Start-up: the slowest pole has a time constant of 35-70 s (alpha from 0.6 down to -0.4). Started from a zero
state, a constant input (a sensor offset, a non-zero velocity at the first sample) produces a transient that
lasts the whole simulation. :class:`FractionalOperator` therefore starts, by default, in the steady state for
its first input, as if that input had been applied forever (the same idea as ``scipy.signal.lfilter_zi``).
For a signal that starts at rest the two starts coincide.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from efclab.backend import Operations


def oustaloup(alpha: float, wb: float, wh: float, order: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Oustaloup's recursive approximation of s^alpha over [wb, wh] (paper Eqs. 27-28).

    Parameters
    ----------
    alpha : fractional order, dimensionless; > 0 a differentiator, < 0 an integrator; |alpha| < 1
    wb, wh : lower and upper band edges, rad/s, 0 < wb < wh
    order : N; the filter has 2N + 1 zero/pole pairs

    Returns
    -------
    zeros : the 2N + 1 zeros -omega*_k, rad/s (negative reals, ascending magnitude)
    poles : the 2N + 1 poles -omega_k, rad/s (negative reals, ascending magnitude)
    gain : omega_h^alpha, so that the filter is gain * prod (s - zero) / (s - pole)
    """
    if isinstance(order, bool) or not isinstance(order, int | np.integer) or order < 0:
        raise ValueError(f"oustaloup: order must be a non-negative integer, got {order!r}")
    if not (math.isfinite(alpha) and -1.0 < alpha < 1.0):
        raise ValueError(f"oustaloup: alpha must be finite and in (-1, 1), got {alpha!r}")
    if not (math.isfinite(wb) and math.isfinite(wh) and 0.0 < wb < wh):
        raise ValueError(f"oustaloup: band must satisfy 0 < wb < wh (rad/s), got wb={wb!r}, wh={wh!r}")
    order = int(order)
    index = np.arange(-order, order + 1, dtype=float)
    ratio = wh / wb
    pair_count = 2 * order + 1
    zero_frequencies = wb * ratio ** ((index + order + 0.5 - 0.5 * alpha) / pair_count)
    pole_frequencies = wb * ratio ** ((index + order + 0.5 + 0.5 * alpha) / pair_count)
    return -zero_frequencies, -pole_frequencies, float(wh**alpha)


def continuous_frequency_response(
    zeros: np.ndarray, poles: np.ndarray, gain: float, frequency_rad_per_s: np.ndarray
) -> np.ndarray:
    """Complex response gain * prod (j*w - zero) / (j*w - pole) at the given frequencies (rad/s)."""
    s = 1j * np.asarray(frequency_rad_per_s, dtype=float)
    response = np.full(s.shape, complex(gain))
    for zero, pole in zip(zeros, poles, strict=True):
        response *= (s - zero) / (s - pole)
    return response


# --- first-order sections, written against Operations so that the coefficients may be CasADi symbols ----------


def cascade_step(
    operations: Operations,
    section_states: Sequence[Any],
    signal: Any,
    gain: Any,
    numerator_0: Sequence[Any],
    numerator_1: Sequence[Any],
    denominator_1: Sequence[Any],
) -> tuple[Any, Any]:
    """One step of a cascade of first-order sections in transposed direct form II.

    Section i: y = b0*x + s;  s_next = b1*x - a1*y  (transfer function (b0 + b1 q^-1) / (1 + a1 q^-1)).
    Returns (next section states as one vector, gain * output of the last section).
    """
    next_states = []
    for index, state in enumerate(section_states):
        output = numerator_0[index] * signal + state
        next_states.append(numerator_1[index] * signal - denominator_1[index] * output)
        signal = output
    return operations.vertcat(*next_states), gain * signal


def cascade_steady_state(
    operations: Operations,
    signal: Any,
    numerator_0: Sequence[Any],
    numerator_1: Sequence[Any],
    denominator_1: Sequence[Any],
) -> Any:
    """Section states of the cascade after a constant input ``signal`` has been applied forever."""
    states = []
    for b0, b1, a1 in zip(numerator_0, numerator_1, denominator_1, strict=True):
        output = signal * (b0 + b1) / (1.0 + a1)  # DC gain of the section (pole != 1, checked at construction)
        states.append(output - b0 * signal)
        signal = output
    return operations.vertcat(*states)


@dataclass(frozen=True)
class DiscreteCascade:
    """A gain times a cascade of discrete first-order sections (b0 + b1 q^-1) / (1 + a1 q^-1).

    Attributes
    ----------
    gain : overall gain applied to the output of the last section (units of the approximated operator)
    numerator_0, numerator_1, denominator_1 : b0, b1, a1 of each section, dimensionless
    sample_time_s : the step the coefficients are built for, s
    """

    gain: float
    numerator_0: tuple[float, ...]
    numerator_1: tuple[float, ...]
    denominator_1: tuple[float, ...]
    sample_time_s: float

    def __post_init__(self) -> None:
        count = len(self.numerator_0)
        if len(self.numerator_1) != count or len(self.denominator_1) != count:
            raise ValueError("DiscreteCascade: numerator_0, numerator_1 and denominator_1 need equal lengths")
        values = (self.gain, *self.numerator_0, *self.numerator_1, *self.denominator_1)
        if not all(math.isfinite(value) for value in values):
            raise ValueError("DiscreteCascade: coefficients must be finite")
        if any(abs(a1) >= 1.0 for a1 in self.denominator_1):
            raise ValueError("DiscreteCascade: every section pole (-a1) must lie strictly inside the unit circle")
        if not (math.isfinite(self.sample_time_s) and self.sample_time_s > 0):
            raise ValueError(f"DiscreteCascade.sample_time_s must be positive, got {self.sample_time_s!r}")

    @property
    def section_count(self) -> int:
        return len(self.numerator_0)

    def step(self, operations: Operations, section_states: Any, signal: Any) -> tuple[Any, Any]:
        """Advance one step; returns (next section states, output)."""
        states = [section_states[index] for index in range(self.section_count)]
        return cascade_step(
            operations, states, signal, self.gain, self.numerator_0, self.numerator_1, self.denominator_1
        )

    def steady_state(self, operations: Operations, signal: Any) -> Any:
        """Section states for a constant input ``signal`` applied forever."""
        return cascade_steady_state(operations, signal, self.numerator_0, self.numerator_1, self.denominator_1)

    def dc_gain(self) -> float:
        product = self.gain
        for b0, b1, a1 in zip(self.numerator_0, self.numerator_1, self.denominator_1, strict=True):
            product *= (b0 + b1) / (1.0 + a1)
        return float(product)

    def frequency_response(self, frequency_rad_per_s: np.ndarray) -> np.ndarray:
        """Complex response at the given frequencies (rad/s), evaluated on the unit circle q = exp(j*w*T)."""
        inverse_q = np.exp(-1j * np.asarray(frequency_rad_per_s, dtype=float) * self.sample_time_s)
        response = np.full(inverse_q.shape, complex(self.gain))
        for b0, b1, a1 in zip(self.numerator_0, self.numerator_1, self.denominator_1, strict=True):
            response *= (b0 + b1 * inverse_q) / (1.0 + a1 * inverse_q)
        return response

    def to_sos(self) -> np.ndarray:
        """The cascade as scipy second-order sections (one first-order section per row, gain in the first row)."""
        rows = np.zeros((self.section_count, 6))
        for index, (b0, b1, a1) in enumerate(zip(self.numerator_0, self.numerator_1, self.denominator_1, strict=True)):
            rows[index] = (b0, b1, 0.0, 1.0, a1, 0.0)
        if self.section_count:
            rows[0, :3] *= self.gain
        return rows

    def as_dict(self) -> dict[str, Any]:
        """Plain numbers for a config file: sample time, gain and one table per section."""
        return {
            "sample_time_s": self.sample_time_s,
            "gain": self.gain,
            "sections": [
                {"numerator_0": b0, "numerator_1": b1, "denominator_1": a1}
                for b0, b1, a1 in zip(self.numerator_0, self.numerator_1, self.denominator_1, strict=True)
            ],
        }


def tustin_cascade(zeros: np.ndarray, poles: np.ndarray, gain: float, sample_time_s: float) -> DiscreteCascade:
    """Discretise gain * prod (s - zero_i) / (s - pole_i) section by section with the bilinear map.

    s = K (1 - q^-1) / (1 + q^-1), K = 2 / T, turns (s - z) / (s - p) into
    [(K - z) - (K + z) q^-1] / [(K - p) - (K + p) q^-1]. Zeros and poles are real, rad/s; poles negative.
    """
    zeros = np.asarray(zeros, dtype=float)
    poles = np.asarray(poles, dtype=float)
    if zeros.shape != poles.shape or zeros.ndim != 1:
        raise ValueError("tustin_cascade: zeros and poles must be 1-D arrays of equal length (one pair per section)")
    if np.any(poles >= 0):
        raise ValueError("tustin_cascade: poles must be negative (stable, no integrator)")
    if not (math.isfinite(sample_time_s) and sample_time_s > 0):
        raise ValueError(f"tustin_cascade: sample_time_s must be positive, got {sample_time_s!r}")
    bilinear = 2.0 / sample_time_s
    denominator = bilinear - poles
    return DiscreteCascade(
        gain=float(gain),
        numerator_0=tuple(float(value) for value in (bilinear - zeros) / denominator),
        numerator_1=tuple(float(value) for value in -(bilinear + zeros) / denominator),
        denominator_1=tuple(float(value) for value in -(bilinear + poles) / denominator),
        sample_time_s=float(sample_time_s),
    )


def oustaloup_tustin_coefficients(
    alpha: Any, wb: float, wh: float, order: int, sample_time_s: float
) -> tuple[Any, list[Any], list[Any], list[Any]]:
    """Gain and section coefficients of the Tustin-discretised Oustaloup filter, with plain arithmetic only.

    The same numbers as ``tustin_cascade(*oustaloup(alpha, wb, wh, order), sample_time_s)``, but ``alpha`` may be a
    CasADi symbol: a compiled step then takes the fractional order as an input. The band, order and sample time
    fix the structure and stay numbers. Returns (gain, [b0], [b1], [a1]).
    """
    ratio = wh / wb
    pair_count = 2 * order + 1
    bilinear = 2.0 / sample_time_s
    numerator_0, numerator_1, denominator_1 = [], [], []
    for index in range(-order, order + 1):
        zero_frequency = wb * ratio ** ((index + order + 0.5 - 0.5 * alpha) / pair_count)
        pole_frequency = wb * ratio ** ((index + order + 0.5 + 0.5 * alpha) / pair_count)
        denominator = bilinear + pole_frequency
        numerator_0.append((bilinear + zero_frequency) / denominator)
        numerator_1.append(-(bilinear - zero_frequency) / denominator)
        denominator_1.append(-(bilinear - pole_frequency) / denominator)
    return wh**alpha, numerator_0, numerator_1, denominator_1


@dataclass(frozen=True)
class FractionalOperator:
    """D^alpha as an Oustaloup filter in discrete first-order sections, with an explicit state vector.

    Attributes
    ----------
    fractional_order : alpha, dimensionless, in (-1, 1)
    band_low_rad_per_s, band_high_rad_per_s : approximation band [omega_b, omega_h], rad/s (paper: 0.01, 100)
    approximation_order : N, giving 2N + 1 sections (paper: 3)
    sample_time_s : control step, s
    start_in_steady_state : start in the steady state for the first input (see the module notes) instead of at
        rest

    The state is [started, s_1, ..., s_(2N+1)]: ``started`` is 0 in :meth:`initial_state` and 1 after the first
    step, so the steady-state start happens inside the step (no Python branching on values).
    """

    fractional_order: float
    band_low_rad_per_s: float = 0.01
    band_high_rad_per_s: float = 100.0
    approximation_order: int = 3
    sample_time_s: float = 1e-3
    start_in_steady_state: bool = True

    def __post_init__(self) -> None:
        oustaloup(self.fractional_order, self.band_low_rad_per_s, self.band_high_rad_per_s, self.approximation_order)
        if not (isinstance(self.sample_time_s, int | float) and math.isfinite(self.sample_time_s)):
            raise ValueError(f"FractionalOperator.sample_time_s must be a number, got {self.sample_time_s!r}")
        if self.sample_time_s <= 0:
            raise ValueError(f"FractionalOperator.sample_time_s must be positive, got {self.sample_time_s!r}")
        nyquist_rad_per_s = math.pi / self.sample_time_s
        if self.band_high_rad_per_s >= nyquist_rad_per_s:
            raise ValueError(
                f"FractionalOperator: band_high_rad_per_s = {self.band_high_rad_per_s} must be below the Nyquist "
                f"frequency {nyquist_rad_per_s:.1f} rad/s of sample_time_s = {self.sample_time_s}"
            )

    def zeros_poles_gain(self) -> tuple[np.ndarray, np.ndarray, float]:
        """The continuous Oustaloup filter (Eqs. 27-28)."""
        return oustaloup(
            self.fractional_order, self.band_low_rad_per_s, self.band_high_rad_per_s, self.approximation_order
        )

    @functools.cached_property
    def cascade(self) -> DiscreteCascade:
        """The Tustin-discretised sections at ``sample_time_s``."""
        zeros, poles, gain = self.zeros_poles_gain()
        return tustin_cascade(zeros, poles, gain, self.sample_time_s)

    @property
    def section_count(self) -> int:
        return 2 * self.approximation_order + 1

    @property
    def state_size(self) -> int:
        return 1 + self.section_count

    def initial_state(self) -> np.ndarray:
        return np.zeros(self.state_size)

    def slowest_time_constant_s(self) -> float:
        """Time constant of the slowest pole, s (the length of a start-up transient from rest)."""
        _, poles, _ = self.zeros_poles_gain()
        return float(1.0 / np.min(np.abs(poles)))

    def step(self, operations: Operations, state: Any, signal: Any) -> tuple[Any, Any]:
        """Advance one step with this operator's own coefficients; returns (next state, D^alpha signal)."""
        cascade = self.cascade
        return self.step_with_coefficients(
            operations, state, signal, cascade.gain, cascade.numerator_0, cascade.numerator_1, cascade.denominator_1
        )

    def step_with_order(
        self, operations: Operations, state: Any, signal: Any, fractional_order: Any
    ) -> tuple[Any, Any]:
        """Advance one step with a given (possibly symbolic) fractional order and this operator's band and order."""
        gain, numerator_0, numerator_1, denominator_1 = oustaloup_tustin_coefficients(
            fractional_order,
            self.band_low_rad_per_s,
            self.band_high_rad_per_s,
            self.approximation_order,
            self.sample_time_s,
        )
        return self.step_with_coefficients(operations, state, signal, gain, numerator_0, numerator_1, denominator_1)

    def step_with_coefficients(
        self,
        operations: Operations,
        state: Any,
        signal: Any,
        gain: Any,
        numerator_0: Sequence[Any],
        numerator_1: Sequence[Any],
        denominator_1: Sequence[Any],
    ) -> tuple[Any, Any]:
        """Advance one step with given (possibly symbolic) section coefficients of this operator's structure."""
        section_states = [state[1 + index] for index in range(self.section_count)]
        if self.start_in_steady_state:
            steady = cascade_steady_state(operations, signal, numerator_0, numerator_1, denominator_1)
            started = state[0] > 0.5
            section_states = [
                operations.if_else(started, section_states[index], steady[index]) for index in range(self.section_count)
            ]
        next_sections, output = cascade_step(
            operations, section_states, signal, gain, numerator_0, numerator_1, denominator_1
        )
        return operations.vertcat(1.0, next_sections), output
