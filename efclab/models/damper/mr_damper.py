"""The identified MR damper: modified Bouc–Wen hysteresis (paper Eq. 34), current lag G(s) (Eq. 35), inverse model
(Eqs. 36–38), read from the JSON damper file that ``efclab identify`` writes.

Hysteresis (x = x_m the piston displacement = the secondary deflection y_cf, y = x_c1 the internal displacement)::

    (c0e + c1) dy/dt = alpha z + k0 (x - y) + c0e dx/dt,    c0e = c0 / sqrt(1 + (b dx/dt)^2)
    dz/dt = -gamma |u| z|z| - xi u z^2 + A u,      u = dx/dt - dy/dt
    F = c1 dy/dt + k1 x + f tanh(kf x)

c0e is a shear-thinning extension of Eq. 34 (b = ``c0_thinning_s_per_m`` = 1/v_s; b = 0 is the paper's linear
c0): the post-yield viscous force c0e dx/dt saturates towards c0 v_s at high piston velocity, as the 5 mm 3 Hz
rig tests show (docs/identify.md §3). It depends on the input dx/dt only, so it adds no state or stiffness.

with n = 2 written as z|z| (no |z|^(n-1) at z = 0, whose derivative is NaN in automatic differentiation); any
other exponent n in [1, 4] (``CurrentLaw.n``) as -gamma |u| |z|_e^(n-1) z - xi u |z|_e^n with
|z|_e = sqrt(z^2 + (1 nm)^2), smooth and AD-safe; and
A = 1 fixed (A is redundant with alpha, gamma and xi: rescaling z leaves F unchanged; with A = 1, z is a
displacement in m and alpha a stiffness in N/m). The paper's inertia term m_b d2x/dt2 is left out: the
simulators do not pass an acceleration, and at the tested accelerations (below 2 m/s^2) any plausible moving
mass adds less than 1 % of the force. alpha, c0, c1 (and any other parameter) are polynomials in the
*effective* current i_e, the output of the lag G(s) acting on the commanded current (clipped to 0–1 A)::

    G(s) = (1 + T_z s) / prod_k (1 + T_pk s) * exp(-tau s)

realised as a cascade of first-order sections (the zero on the last one); the pure delay tau is
:attr:`MRDamperModel.command_delay_s`, which the simulator buffers. State: (z in m, y in m, lag states in A).

The force of :meth:`MRDamperModel.force` is multiplied by ``force_scale`` (paper: 5), the equivalent
force-scaling factor from the lab damper to the vehicle's secondary damper; the inverse model scales its
table by the same factor.

Stiffness: the z equation relaxes at about 2|u|/z_y (z_y the yield displacement, 0.09 mm for the shipped damper),
i.e. ~7e3 1/s at 0.3 m/s: RK4 is stable up to 0.4 ms there, and 0.25 ms substeps reproduce a 25 us reference to
0.01 %. :attr:`MRDamperModel.fastest_rate_per_s` gives the figure for the simulators' RK4 step choice.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from efclab.backend import CASADI, NUMPY, Operations, rk4_steps
from efclab.errors import EfclabError, InputError
from efclab.fileio import data_file, read_json_file
from efclab.models.damper.base import DamperModel, Demand, Measurement

DAMPER_FILE_FORMAT = "efclab-mr-damper"
DAMPER_FILE_VERSION = 1
DEFAULT_DAMPER_FILE = ("damper", "mr_damper.json")
MAXIMUM_CURRENT_A = 1.0
# Largest |velocity| of the damper the simulators are expected to see; the stiffness figure is taken there.
DESIGN_VELOCITY_M_PER_S = 0.3

HYSTERESIS_PARAMETERS = (
    ("alpha_N_per_m", "N/m"),
    ("gamma_per_m2", "1/m^2"),
    ("xi_per_m2", "1/m^2"),
    ("c0_Ns_per_m", "N*s/m"),
    ("c1_Ns_per_m", "N*s/m"),
    ("k0_N_per_m", "N/m"),
    ("k1_N_per_m", "N/m"),
    ("f_N", "N"),
    ("kf_per_m", "1/m"),
    ("c0_thinning_s_per_m", "s/m"),
)
# Parameters a damper file may leave out (older files): their default makes the model what it was without them.
OPTIONAL_PARAMETER_DEFAULTS = {"c0_thinning_s_per_m": 0.0}
A_FIXED = 1.0


@dataclass(frozen=True)
class HysteresisParameters:
    """Eq. 34's parameters at one current (numbers or CasADi symbols); A = 1 is fixed, n = 2 unless given.

    ``c0_thinning_s_per_m`` (b = 1/v_s) makes the post-yield viscous term shear-thinning: c0 is replaced by
    c0 / sqrt(1 + (b dx/dt)^2), so c0 dx/dt saturates at c0 v_s at high piston velocity (b = 0: Eq. 34 as is).
    """

    alpha_N_per_m: Any
    gamma_per_m2: Any
    xi_per_m2: Any
    c0_Ns_per_m: Any
    c1_Ns_per_m: Any
    k0_N_per_m: Any
    k1_N_per_m: Any
    f_N: Any = 0.0
    kf_per_m: Any = 1.0
    c0_thinning_s_per_m: Any = 0.0
    n: Any = 2.0


# |z| smoothed as sqrt(z^2 + eps^2) for an exponent n other than 2 (AD-safe at z = 0); 1 nm is 1e-5 of the
# smallest yield displacement the fit allows (30 um).
EXPONENT_SMOOTHING_M = 1.0e-9
EXPONENT_RANGE = (1.0, 4.0)


def effective_c0(operations: Operations, v: Any, p: HysteresisParameters) -> Any:
    """c0 / sqrt(1 + (b v)^2), N*s/m: the shear-thinning post-yield damping at piston velocity v (b = 1/v_s).

    A function of the input v only (no state), smooth at v = 0 and AD-safe; c0_eff v rises monotonically
    with |v| towards c0 v_s.
    """
    return p.c0_Ns_per_m / operations.sqrt(1.0 + (p.c0_thinning_s_per_m * v) ** 2)


def internal_rate(operations: Operations, z: Any, y: Any, x: Any, v: Any, p: HysteresisParameters) -> Any:
    """dy/dt = (alpha z + k0 (x - y) + c0_eff v) / (c0_eff + c1), m/s (c0_eff: :func:`effective_c0`)."""
    c0 = effective_c0(operations, v, p)
    return (p.alpha_N_per_m * z + p.k0_N_per_m * (x - y) + c0 * v) / (c0 + p.c1_Ns_per_m)


def hysteresis_rates(operations: Operations, z: Any, y: Any, x: Any, v: Any, p: HysteresisParameters) -> tuple:
    """(dz/dt, dy/dt) of Eq. 34 with A = 1: for n = 2 (a Python number) z|z| instead of |z|^(n-1) z (exact and
    AD-safe at z = 0); for any other n (or a symbolic one) |z| smoothed by :data:`EXPONENT_SMOOTHING_M`."""
    y_rate = internal_rate(operations, z, y, x, v, p)
    u = v - y_rate
    if isinstance(p.n, int | float) and p.n == 2:
        z_rate = -p.gamma_per_m2 * operations.fabs(u) * z * operations.fabs(z) - p.xi_per_m2 * u * z * z + A_FIXED * u
    else:
        squared = z * z + EXPONENT_SMOOTHING_M**2
        magnitude = operations.sqrt(squared)
        power = _smoothed_power(operations, squared, magnitude, p.n - 1.0)
        z_rate = -p.gamma_per_m2 * operations.fabs(u) * power * z - p.xi_per_m2 * u * power * magnitude + A_FIXED * u
    return z_rate, y_rate


def _smoothed_power(operations: Operations, squared: Any, magnitude: Any, exponent: Any) -> Any:
    """|z|_e^e from |z|_e^2 = ``squared`` and |z|_e = ``magnitude``: for a number e in 0..3 (n = 1..4) by products, for
    any other number exp(e log|z|_e), else (a symbol) by pow. The same value as pow (within rounding; measured
    identical on the shipped damper): in the compiled loop pow was 26 % of the time, its 18 calls per step
    slower than exp and log together."""
    if not isinstance(exponent, int | float):
        return magnitude**exponent
    if exponent == 0:
        return 1.0
    if exponent == 1:
        return magnitude
    if exponent == 2:
        return squared
    if exponent == 3:
        return squared * magnitude
    log, exp = (np.log, np.exp) if operations.name == "numpy" else (_casadi_log, _casadi_exp)
    return exp(exponent * log(magnitude))


def hysteresis_force(operations: Operations, z: Any, y: Any, x: Any, v: Any, p: HysteresisParameters) -> Any:
    """F = c1 dy/dt + k1 x + f tanh(kf x), N (lab scale)."""
    y_rate = internal_rate(operations, z, y, x, v, p)
    return p.c1_Ns_per_m * y_rate + p.k1_N_per_m * x + p.f_N * operations.tanh(p.kf_per_m * x)


def _casadi_exp(x: Any) -> Any:
    import casadi

    return casadi.exp(x)


def _casadi_log(x: Any) -> Any:
    import casadi

    return casadi.log(x)


def _polynomial(coefficients: Sequence[float], current: Any) -> Any:
    value = 0.0 * current + coefficients[-1]
    for coefficient in reversed(coefficients[:-1]):
        value = value * current + coefficient
    return value


@dataclass(frozen=True)
class CurrentLaw:
    """Each hysteresis parameter as a polynomial in current, p(i) = sum_k c_k i^k (coefficients in SI units),
    or, for the parameters named in ``exponential``, as the exponential of one: p(i) = exp(sum_k c_k i^k).

    A tuple of one coefficient is a constant. The current is clipped to 0–1 A before evaluation. ``n`` is Eq. 34's
    exponent (a constant in [1, 4]; 2 is simulated exactly as z|z|).
    """

    alpha_N_per_m: tuple[float, ...]
    gamma_per_m2: tuple[float, ...]
    xi_per_m2: tuple[float, ...]
    c0_Ns_per_m: tuple[float, ...]
    c1_Ns_per_m: tuple[float, ...]
    k0_N_per_m: tuple[float, ...] = (0.0,)
    k1_N_per_m: tuple[float, ...] = (0.0,)
    f_N: tuple[float, ...] = (0.0,)
    kf_per_m: tuple[float, ...] = (1.0,)
    c0_thinning_s_per_m: tuple[float, ...] = (0.0,)
    exponential: tuple[str, ...] = ()
    n: float = 2.0

    def __post_init__(self) -> None:
        if not (isinstance(self.n, int | float) and EXPONENT_RANGE[0] <= self.n <= EXPONENT_RANGE[1]):
            raise ValueError(f"CurrentLaw.n must be a number in {EXPONENT_RANGE[0]:g}..{EXPONENT_RANGE[1]:g}")
        names = {name for name, _ in HYSTERESIS_PARAMETERS}
        if not isinstance(self.exponential, tuple) or not set(self.exponential) <= names:
            raise ValueError(f"CurrentLaw.exponential must name parameters among {', '.join(sorted(names))}")
        for name, _ in HYSTERESIS_PARAMETERS:
            coefficients = getattr(self, name)
            if not isinstance(coefficients, tuple) or not coefficients:
                raise ValueError(f"CurrentLaw.{name} must be a non-empty tuple of coefficients")
            if not all(isinstance(c, int | float) and math.isfinite(c) for c in coefficients):
                raise ValueError(f"CurrentLaw.{name} has a coefficient that is not a finite number")
        currents = np.linspace(0.0, MAXIMUM_CURRENT_A, 21)
        with np.errstate(over="ignore"):
            values = {name: self.value(name, currents) for name in names}
        if not all(np.all(np.isfinite(v)) for v in values.values()):
            raise ValueError("CurrentLaw: a parameter is not finite over 0–1 A")
        for name in ("alpha_N_per_m", "gamma_per_m2", "c0_Ns_per_m", "c1_Ns_per_m"):
            if np.any(values[name] <= 0.0):
                raise ValueError(f"CurrentLaw.{name} must be positive over 0–1 A")
        for name in ("k0_N_per_m", "k1_N_per_m", "f_N", "c0_thinning_s_per_m"):
            if np.any(values[name] < 0.0):
                raise ValueError(f"CurrentLaw.{name} must be non-negative over 0–1 A")
        # |z| <= z_y = (A/(gamma + xi))^(1/n) is invariant when gamma > 0 and gamma + xi > 0 (at z = -z_y, u > 0:
        # dz/dt = 2 A gamma u/(gamma + xi) > 0), so xi/gamma may take any value above -1, 1 and above included.
        if np.any(values["xi_per_m2"] <= -values["gamma_per_m2"]):
            raise ValueError("CurrentLaw: xi must exceed -gamma (else z grows without bound)")

    def value(self, name: str, current_A: Any, exp: Any = np.exp) -> Any:
        """One parameter at a current (no clipping); ``exp`` is the exponential of the number type."""
        polynomial = _polynomial(getattr(self, name), current_A)
        return exp(polynomial) if name in self.exponential else polynomial

    def at(self, operations: Operations, current_A: Any) -> HysteresisParameters:
        """The parameters at a current (numbers or symbols), clipped to 0–1 A."""
        current = operations.clip(current_A, 0.0, MAXIMUM_CURRENT_A)
        exp = np.exp if operations.name == "numpy" else _casadi_exp
        values = {name: self.value(name, current, exp) for name, _ in HYSTERESIS_PARAMETERS}
        return HysteresisParameters(**values, n=float(self.n))

    def to_json(self) -> dict[str, Any]:
        return {
            name: {
                "coefficients": list(getattr(self, name)),
                "unit": unit,
                "form": "exp(sum_k c_k * (i/A)^k)" if name in self.exponential else "sum_k c_k * (i/A)^k",
            }
            for name, unit in HYSTERESIS_PARAMETERS
        }


def lag_rates(states: Sequence[Any], command: Any, pole_time_constants_s: Sequence[Any]) -> list[Any]:
    """Rates of the first-order cascade: section k follows section k-1 (the first follows the command)."""
    rates = []
    section_input = command
    for state, time_constant in zip(states, pole_time_constants_s, strict=True):
        rates.append((section_input - state) / time_constant)
        section_input = state
    return rates


def lag_output(
    states: Sequence[Any], command: Any, pole_time_constants_s: Sequence[Any], zero_time_constant_s: Any
) -> Any:
    """Output of the cascade with the zero (1 + T_z s) on the last section: w + T_z dw/dt."""
    last_input = states[-2] if len(states) > 1 else command
    ratio = zero_time_constant_s / pole_time_constants_s[-1]
    return (1.0 - ratio) * states[-1] + ratio * last_input


@dataclass(frozen=True)
class CurrentLag:
    """G(s) = (1 + T_z s)/prod_k (1 + T_pk s) * exp(-tau s) as a cascade of first-order sections.

    Attributes
    ----------
    pole_time_constants_s : T_p1, T_p2, ... (one to three), s
    zero_time_constant_s : T_z, s (0: no zero); sits on the last section
    delay_s : tau, s (buffered by the simulator, see :attr:`MRDamperModel.command_delay_s`)
    """

    pole_time_constants_s: tuple[float, ...]
    zero_time_constant_s: float = 0.0
    delay_s: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.pole_time_constants_s, tuple) or not 1 <= len(self.pole_time_constants_s) <= 3:
            raise ValueError("CurrentLag.pole_time_constants_s must be a tuple of one to three time constants")
        if not all(isinstance(t, int | float) and math.isfinite(t) and t > 0 for t in self.pole_time_constants_s):
            raise ValueError("CurrentLag.pole_time_constants_s must be finite and positive")
        for name in ("zero_time_constant_s", "delay_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ValueError(f"CurrentLag.{name} must be a finite number >= 0")

    @property
    def order(self) -> int:
        return len(self.pole_time_constants_s)

    @property
    def state_size(self) -> int:
        return self.order

    def derivative(self, operations: Operations, states: Sequence[Any], command: Any) -> list[Any]:
        """d/dt of each section's state: (input - state)/T_p."""
        return lag_rates(states, command, self.pole_time_constants_s)

    def output(self, operations: Operations, states: Sequence[Any], command: Any) -> Any:
        """The effective current: the last state plus the zero's feed-through, A."""
        return lag_output(states, command, self.pole_time_constants_s, self.zero_time_constant_s)

    def step_response(self, time_s: np.ndarray) -> np.ndarray:
        """Unit-step response of G(s), delay included (step applied at t = 0), exact for the cascade.

        From rest the states follow w(t) = 1 - exp(A t) 1 (every state settles at 1: unit DC gain); on a
        uniform grid exp(A t_k) is a power of one matrix exponential.
        """
        import scipy.linalg

        time_s = np.asarray(time_s, dtype=float)
        order = self.order
        matrix = np.zeros((order, order))
        for k, time_constant in enumerate(self.pole_time_constants_s):
            matrix[k, k] = -1.0 / time_constant
            if k > 0:
                matrix[k, k - 1] = 1.0 / time_constant
        shifted = np.clip(time_s - self.delay_s, 0.0, None)
        grid_step = 5.0e-5
        grid = np.arange(int(np.ceil(shifted.max() / grid_step)) + 2) * grid_step
        # exp(A t_k) 1 at every grid time: the block starts by jumps of exp(A 64 h), then the 64 steps of
        # exp(A h) within all blocks at once
        block = 64
        starts = grid[::block]
        decay = np.empty((grid.size, order))
        transition = scipy.linalg.expm(matrix * grid_step)
        jump = scipy.linalg.expm(matrix * grid_step * block)
        current = np.empty((starts.size, order))
        current[0] = 1.0
        for k in range(1, starts.size):
            current[k] = jump @ current[k - 1]
        for offset in range(block):
            rows = np.arange(starts.size) * block + offset
            keep = rows < grid.size
            decay[rows[keep]] = current[keep]
            current = current @ transition.T
        states = 1.0 - decay
        output = lag_output(
            [states[:, k] for k in range(order)],
            np.ones(grid.size),
            self.pole_time_constants_s,
            self.zero_time_constant_s,
        )
        output[0] = 0.0 if self.zero_time_constant_s == 0 or order > 1 else output[0]
        response = np.interp(shifted, grid, output)
        return np.where(time_s >= self.delay_s, response, 0.0)

    def time_to_fraction_s(self, fraction: float = 0.9, horizon_s: float = 0.3) -> float:
        """Time for the step response (delay included) to first reach ``fraction`` of its final value, s."""
        time_s = np.linspace(0.0, horizon_s, 5001)
        response = self.step_response(time_s)
        above = np.flatnonzero(response >= fraction)
        if not above.size:
            return math.inf
        k = above[0]
        if k == 0:
            return 0.0
        # linear interpolation between the two samples around the crossing
        return float(np.interp(fraction, response[k - 1 : k + 1], time_s[k - 1 : k + 1]))

    @functools.cached_property
    def t90_s(self) -> float:
        """Time for the step response (delay included) to reach 90 %, s."""
        return self.time_to_fraction_s(0.9)

    def to_json(self) -> dict[str, Any]:
        return {
            "pole_time_constants_s": list(self.pole_time_constants_s),
            "zero_time_constant_s": self.zero_time_constant_s,
            "delay_s": self.delay_s,
            "order": self.order,
            "t90_s": self.t90_s,
        }


def _clipped_ramps(operations: Operations, x: Any, knots: Sequence[float], values: Sequence[float]) -> Any:
    """Piecewise-linear interpolation through (knots, values) as a sum of clipped ramps; linear extrapolation
    beyond the last knot, constant below the first. Closed form, so it compiles into CasADi C code."""
    result = 0.0 * x + values[0]
    for k in range(len(knots) - 1):
        slope = (values[k + 1] - values[k]) / (knots[k + 1] - knots[k])
        upper = knots[k + 1] if k < len(knots) - 2 else math.inf
        if math.isinf(upper):
            result = result + slope * (operations.fmax(x, knots[k]) - knots[k])
        else:
            result = result + slope * (operations.clip(x, knots[k], upper) - knots[k])
    return result


@dataclass(frozen=True)
class InverseTable:
    """Force–velocity–current table of the inverse model (paper Eqs. 36–38), lab scale.

    Attributes
    ----------
    velocity_m_per_s : |v| grid, increasing from 0, m/s
    current_A : current grid, increasing from 0 to 1 A
    force_N : force_N[j][k] = |F| at current j and velocity k, N, increasing with current at every velocity
    construction : how the table was obtained from the identified model
    """

    velocity_m_per_s: tuple[float, ...]
    current_A: tuple[float, ...]
    force_N: tuple[tuple[float, ...], ...]
    construction: str = ""

    def __post_init__(self) -> None:
        velocity = np.asarray(self.velocity_m_per_s, dtype=float)
        current = np.asarray(self.current_A, dtype=float)
        force = np.asarray(self.force_N, dtype=float)
        if velocity.ndim != 1 or velocity.size < 2 or np.any(np.diff(velocity) <= 0) or velocity[0] < 0:
            raise ValueError("InverseTable.velocity_m_per_s must increase from >= 0 with at least two points")
        if current.ndim != 1 or current.size < 2 or np.any(np.diff(current) <= 0):
            raise ValueError("InverseTable.current_A must increase with at least two points")
        if current[0] != 0.0 or current[-1] != MAXIMUM_CURRENT_A:
            raise ValueError("InverseTable.current_A must span 0 to 1 A")
        if force.shape != (current.size, velocity.size) or not np.all(np.isfinite(force)):
            raise ValueError("InverseTable.force_N must be finite, one row per current and one column per velocity")
        if np.any(np.diff(force, axis=0) <= 0):
            raise ValueError("InverseTable.force_N must increase with current at every velocity (else no inverse)")

    def force_at(self, operations: Operations, speed_m_per_s: Any) -> list[Any]:
        """Eq. 36: the interpolated |F| at |v| for every current level of the table, N."""
        return [_clipped_ramps(operations, speed_m_per_s, self.velocity_m_per_s, row) for row in self.force_N]

    def current_for(self, operations: Operations, speed_m_per_s: Any, force_magnitude_N: Any) -> Any:
        """Eq. 37 with saturation to the table's current range: the current whose force at |v| is |F|, A.

        Written as sum_j (i_{j+1} - i_j) * clip((|F| - F_j)/(F_{j+1} - F_j), 0, 1), which is Eq. 37 inside each
        band of current and saturates at 0 A and 1 A outside the feasible force range.
        """
        forces = self.force_at(operations, speed_m_per_s)
        current = 0.0 * force_magnitude_N + self.current_A[0]
        for j in range(len(self.current_A) - 1):
            band = operations.fmax(forces[j + 1] - forces[j], 1e-9)
            fraction = operations.clip((force_magnitude_N - forces[j]) / band, 0.0, 1.0)
            current = current + (self.current_A[j + 1] - self.current_A[j]) * fraction
        return current

    def to_json(self) -> dict[str, Any]:
        return {
            "velocity_m_per_s": list(self.velocity_m_per_s),
            "current_A": list(self.current_A),
            "force_N": [list(row) for row in self.force_N],
            "construction": self.construction,
        }


@dataclass(frozen=True)
class MRDamperModel(DamperModel):
    """The identified MR damper for the simulators (see the module docstring for the equations).

    Attributes
    ----------
    law : hysteresis parameters as polynomials in the effective current
    lag : current-to-force lag G(s), its delay buffered by the simulator
    inverse_table : the inverse model's table (lab scale); None only for a model used in identification
    force_scale : equivalent force-scaling factor lab damper -> vehicle (paper: 5), on the force and the table
    velocity_gain_ramp_m_per_s : g_v of Eq. 38 rises linearly from 0 to 1 over |v| in 0..this, m/s
    soft_level, hard_level : the passive settings as levels of 1 A (paper: 0.3 A and 0.7 A)
    """

    command_name: ClassVar[str] = "current_A"

    law: CurrentLaw
    lag: CurrentLag
    inverse_table: InverseTable | None = None
    force_scale: float = 5.0
    velocity_gain_ramp_m_per_s: float = 0.02
    soft_level: float = 0.3
    hard_level: float = 0.7

    def __post_init__(self) -> None:
        for name in ("force_scale", "velocity_gain_ramp_m_per_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"MRDamperModel.{name} must be a finite positive number, got {value!r}")
        for name in ("soft_level", "hard_level"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and 0.0 <= value <= 1.0):
                raise ValueError(f"MRDamperModel.{name} must be in [0, 1], got {value!r}")

    # -- DamperModel -------------------------------------------------------------------------------------------

    @property
    def state_size(self) -> int:
        return 2 + self.lag.state_size

    def initial_state(self, deflection_m: float = 0.0, current_A: float = 0.0) -> np.ndarray:
        """At rest: z = 0, the internal displacement at the deflection, the lag settled at ``current_A``."""
        return np.concatenate([[0.0, deflection_m], np.full(self.lag.state_size, float(current_A))])

    @property
    def command_delay_s(self) -> float:
        return self.lag.delay_s

    def linear_states(self) -> tuple[int, np.ndarray, np.ndarray]:
        """(2, A, b): the lag's states, state[2:], follow s' = A s + b i_cmd on their own (A in 1/s, b in 1/s):
        the exponential integrator advances them exactly (:func:`efclab.simulate.closed_loop`)."""
        order = self.lag.order
        matrix, gain = np.zeros((order, order)), np.zeros(order)
        for k, time_constant in enumerate(self.lag.pole_time_constants_s):
            matrix[k, k] = -1.0 / time_constant
            if k > 0:
                matrix[k, k - 1] = 1.0 / time_constant
        gain[0] = 1.0 / self.lag.pole_time_constants_s[0]
        return 2, matrix, gain

    def effective_current(self, operations: Operations, state: Any, command: Any) -> Any:
        """The lag's output, clipped to 0–1 A: the current the hysteresis parameters follow, A."""
        lag_states = [state[2 + k] for k in range(self.lag.state_size)]
        return operations.clip(self.lag.output(operations, lag_states, command), 0.0, MAXIMUM_CURRENT_A)

    def derivative(self, operations: Operations, state: Any, deflection: Any, deflection_rate: Any, command: Any):
        parameters = self.law.at(operations, self.effective_current(operations, state, command))
        z_rate, y_rate = hysteresis_rates(operations, state[0], state[1], deflection, deflection_rate, parameters)
        lag_states = [state[2 + k] for k in range(self.lag.state_size)]
        return operations.vertcat(z_rate, y_rate, *self.lag.derivative(operations, lag_states, command))

    def force(self, operations: Operations, state: Any, deflection: Any, deflection_rate: Any, command: Any) -> Any:
        """Damper force F (N, vehicle scale = force_scale x the lab damper's); the carbody receives -F."""
        parameters = self.law.at(operations, self.effective_current(operations, state, command))
        lab_force = hysteresis_force(operations, state[0], state[1], deflection, deflection_rate, parameters)
        return self.force_scale * lab_force

    def passive_command(self, level: float) -> float:
        """level x 1 A, clipped to 0–1 A (soft 0.3 A, hard 0.7 A)."""
        return float(min(max(level, 0.0), 1.0)) * MAXIMUM_CURRENT_A

    def command_for(self, operations: Operations, demand: Demand, value: Any, measurement: Measurement) -> Any:
        """LEVEL: value x 1 A. FORCE: the inverse model (Eqs. 36–38) for the desired force F_d on the carbody.

        The damper must produce F = -F_d, possible only when -F_d has the sign of the deflection rate (it
        dissipates); otherwise 0 A. The table is looked up at |v| and |F_d|/force_scale, the result saturated
        to 0–1 A and multiplied by g_v = min(|v|/0.02 m/s, 1).
        """
        if demand is Demand.LEVEL:
            return operations.clip(value, 0.0, 1.0) * MAXIMUM_CURRENT_A
        if self.inverse_table is None:
            raise EfclabError("MRDamperModel: no inverse table, so no force demand can be realised")
        rate = measurement.deflection_rate
        speed = operations.fabs(rate)
        lab_force = operations.fabs(value) / self.force_scale
        current = self.inverse_table.current_for(operations, speed, lab_force)
        gain = operations.clip(speed / self.velocity_gain_ramp_m_per_s, 0.0, 1.0)
        feasible = value * rate < 0.0
        return operations.if_else(feasible, gain * operations.clip(current, 0.0, MAXIMUM_CURRENT_A), 0.0 * current)

    # -- helpers -----------------------------------------------------------------------------------------------

    def at_lab_scale(self) -> MRDamperModel:
        """The same damper with force_scale = 1: the lab damper's own force, for validation against rig tests."""
        return dataclasses.replace(self, force_scale=1.0)

    @property
    def fastest_rate_per_s(self) -> float:
        """Largest |eigenvalue| of the damper's dynamics met on a sine of 0.3 m/s velocity amplitude, 1/s.

        The simulators choose their RK4 substep from it (stable for |lambda| h < 2.78). It is the z equation
        (about 2|u|/z_y) at the highest current, or the lag's 1/T_p, whichever is faster. Kept per process by the
        damper's value, not on the object: every task sent to a worker unpickles a fresh copy of the damper, and
        the sweep (0.2 s) took 27 % of a full compare's CPU when each copy made it again.
        """
        try:
            hash(self)
        except TypeError:  # a model with an unhashable field: computed, not kept
            return _fastest_rate.__wrapped__(self)
        return _fastest_rate(self)

    def equivalent_damping_Ns_per_m(self, current_A: float, amplitude_m: float, frequency_Hz: float) -> float:
        """Energy dissipated per cycle of a sine / (pi omega X^2), N*s/m, at vehicle scale (x force_scale)."""
        return equivalent_damping_Ns_per_m(self, current_A, amplitude_m, frequency_Hz)

    def to_json(self) -> dict[str, Any]:
        return {
            "hysteresis": {
                "equation": (
                    "paper Eq. 34, A = 1 fixed, m_b = 0; parameters polynomial in current (or exp of one); "
                    "c0 shear-thinning: c0 / sqrt(1 + (c0_thinning * dx/dt)^2)"
                ),
                "A": A_FIXED,
                "n": self.law.n,
                "current_law": self.law.to_json(),
            },
            "lag": self.lag.to_json(),
            "force_scale": self.force_scale,
            "command": {
                "velocity_gain_ramp_m_per_s": self.velocity_gain_ramp_m_per_s,
                "soft_level": self.soft_level,
                "hard_level": self.hard_level,
                "maximum_current_A": MAXIMUM_CURRENT_A,
            },
            "inverse_table": None if self.inverse_table is None else self.inverse_table.to_json(),
        }


# ----------------------------------------------------------------------------------------------------------------
# Simulation (CasADi, built once per model, sample time and substeps)


def rk4_over_sample(rate: Any, state: Any, sample_time_s: float, substeps: int) -> Any:
    """The state one sample later: ``substeps`` classical RK4 steps (:func:`efclab.backend.rk4_steps`);
    ``rate(state, fraction)`` is the derivative at the fraction 0..1 of the sample (inputs are interpolated within
    the sample by the caller)."""
    return rk4_steps(lambda fraction, s: rate(s, fraction), state, sample_time_s, substeps)


@functools.lru_cache(maxsize=64)
def _sample_step(model: MRDamperModel, sample_time_s: float, substeps: int):
    """casadi.Function (state, [x0, x1, v0, v1, i0, i1]) -> (state at the next sample, force there).

    RK4 with ``substeps`` steps per sample; displacement, velocity and (already delayed) command interpolated
    linearly within the sample.
    """
    import casadi

    state = casadi.SX.sym("state", model.state_size)
    inputs = casadi.SX.sym("inputs", 6)
    x0, x1, v0, v1, i0, i1 = (inputs[k] for k in range(6))

    def at(fraction):
        return x0 + (x1 - x0) * fraction, v0 + (v1 - v0) * fraction, i0 + (i1 - i0) * fraction

    def rate(s, fraction):
        x, v, i = at(fraction)
        return model.derivative(CASADI, s, x, v, i)

    s = rk4_over_sample(rate, state, sample_time_s, substeps)
    force = model.force(CASADI, s, x1, v1, i1)
    return casadi.Function("mr_damper_sample", [state, inputs], [s, force])


@functools.lru_cache(maxsize=64)
def _trajectory(model: MRDamperModel, sample_time_s: float, substeps: int, samples: int):
    return _sample_step(model, sample_time_s, substeps).mapaccum(samples)


def delayed_command(time_s: np.ndarray, current_A: np.ndarray, delay_s: float) -> np.ndarray:
    """The command seen ``delay_s`` later, linearly interpolated between samples (held before the start)."""
    return np.interp(np.asarray(time_s) - delay_s, time_s, current_A)


def simulate_force(
    model: MRDamperModel,
    time_s: np.ndarray,
    displacement_m: np.ndarray,
    velocity_m_per_s: np.ndarray,
    current_A: np.ndarray,
    substeps: int = 4,
    initial_state: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Simulate the damper on a measured (uniformly sampled) motion and commanded current, delay included.

    Returns (force at every sample in N at the model's force_scale, states at every sample). The initial state
    is rest at the first displacement with the lag settled at the first command, unless given.
    """
    time_s = np.asarray(time_s, dtype=float)
    samples = time_s.size
    sample_time = float(np.median(np.diff(time_s)))
    command = delayed_command(time_s, np.asarray(current_A, dtype=float), model.command_delay_s)
    x = np.asarray(displacement_m, dtype=float)
    v = np.asarray(velocity_m_per_s, dtype=float)
    inputs = np.vstack([x[:-1], x[1:], v[:-1], v[1:], command[:-1], command[1:]])
    start = model.initial_state(x[0], command[0]) if initial_state is None else np.asarray(initial_state, float)
    trajectory = _trajectory(model, sample_time, int(substeps), samples - 1)
    states, forces = trajectory(start, inputs)
    first_force = model.force(NUMPY, start, x[0], v[0], command[0])
    force = np.concatenate([[float(first_force)], np.asarray(forces).ravel()])
    return force, np.column_stack([start, np.asarray(states)]).T


def sine_motion(amplitude_m: float, frequency_Hz: float, cycles: float, samples_per_cycle: int = 2000):
    """(time, displacement, velocity) of X sin(omega t)."""
    omega = 2.0 * math.pi * frequency_Hz
    time_s = np.arange(int(round(cycles * samples_per_cycle)) + 1) / (samples_per_cycle * frequency_Hz)
    return time_s, amplitude_m * np.sin(omega * time_s), amplitude_m * omega * np.cos(omega * time_s)


def energy_per_cycle_J(model: MRDamperModel, current_A: float, amplitude_m: float, frequency_Hz: float) -> float:
    """Energy the damper dissipates over one steady cycle of a sine, J (at the model's force_scale)."""
    samples_per_cycle = 2000
    time_s, x, v = sine_motion(amplitude_m, frequency_Hz, 3.0, samples_per_cycle)
    force, _ = simulate_force(model, time_s, x, v, np.full(time_s.size, float(current_A)))
    last = slice(2 * samples_per_cycle, 3 * samples_per_cycle + 1)
    power = force[last] * v[last]
    return float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(time_s[last])))


def equivalent_damping_Ns_per_m(
    model: MRDamperModel, current_A: float, amplitude_m: float, frequency_Hz: float
) -> float:
    """Energy per cycle / (pi omega X^2), N*s/m, of a sine X sin(omega t) at constant current (x force_scale).

    This is the linear damper that dissipates as much per cycle; the half-vehicle's ideal damper takes its
    c_min / c_max / soft / hard from it at 0, 1, 0.3 and 0.7 A.
    """
    if not (amplitude_m > 0 and frequency_Hz > 0):
        raise InputError("equivalent damping: amplitude and frequency must be positive")
    if not 0.0 <= current_A <= MAXIMUM_CURRENT_A:
        raise InputError(f"equivalent damping: current {current_A:g} A outside 0–1 A")
    omega = 2.0 * math.pi * frequency_Hz
    return energy_per_cycle_J(model, current_A, amplitude_m, frequency_Hz) / (math.pi * omega * amplitude_m**2)


@functools.lru_cache(maxsize=16)
def _fastest_rate(model: MRDamperModel) -> float:
    """:attr:`MRDamperModel.fastest_rate_per_s`, once per process and damper value."""
    rates = [1.0 / t for t in model.lag.pole_time_constants_s]
    for current in (0.0, MAXIMUM_CURRENT_A):
        rates.append(largest_rate_on_sine(model, current, DESIGN_VELOCITY_M_PER_S))
    return float(max(rates))


def largest_rate_on_sine(model: MRDamperModel, current_A: float, velocity_amplitude_m_per_s: float) -> float:
    """Largest |eigenvalue| of the state Jacobian along one steady sine cycle (10 mm amplitude), 1/s."""
    import casadi

    amplitude_m = 0.01
    frequency_Hz = velocity_amplitude_m_per_s / (2.0 * math.pi * amplitude_m)
    time_s, x, v = sine_motion(amplitude_m, frequency_Hz, 2.0, 400)
    _, states = simulate_force(model, time_s, x, v, np.full(time_s.size, current_A), substeps=8)
    state = casadi.SX.sym("state", model.state_size)
    displacement, velocity, command = casadi.SX.sym("x"), casadi.SX.sym("v"), casadi.SX.sym("i")
    jacobian = casadi.Function(
        "jacobian",
        [state, displacement, velocity, command],
        [casadi.jacobian(model.derivative(CASADI, state, displacement, velocity, command), state)],
    )
    largest = 0.0
    for k in range(400, time_s.size):
        matrix = np.asarray(jacobian(states[k], x[k], v[k], current_A))
        largest = max(largest, float(np.max(np.abs(np.linalg.eigvals(matrix)))))
    return largest


# ----------------------------------------------------------------------------------------------------------------
# The damper file


def _require(mapping: Any, key: str, where: str, path: Path) -> Any:
    if not isinstance(mapping, Mapping) or key not in mapping:
        raise InputError(f"{path}: damper file lacks '{where}{key}'")
    return mapping[key]


def _numbers(value: Any, where: str, path: Path) -> tuple[float, ...]:
    if isinstance(value, int | float) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, list) or not value:
        raise InputError(f"{path}: damper file '{where}' must be a number or a non-empty list of numbers")
    numbers = []
    for item in value:
        if isinstance(item, bool) or not isinstance(item, int | float) or not math.isfinite(item):
            raise InputError(f"{path}: damper file '{where}' holds {item!r}, not a finite number")
        numbers.append(float(item))
    return tuple(numbers)


def model_from_json(document: Mapping[str, Any], path: str | os.PathLike[str] = "<damper>") -> MRDamperModel:
    """Build the model from a parsed damper file; every schema problem is an InputError naming the key."""
    path = Path(path)
    if not isinstance(document, Mapping):
        raise InputError(f"{path}: damper file must hold a JSON object")
    file_format = document.get("format")
    if file_format != DAMPER_FILE_FORMAT:
        raise InputError(f"{path}: 'format' is {file_format!r}, expected {DAMPER_FILE_FORMAT!r}")
    version = document.get("format_version")
    if version != DAMPER_FILE_VERSION:
        raise InputError(f"{path}: 'format_version' is {version!r}, this efclab reads {DAMPER_FILE_VERSION}")
    model = _require(document, "model", "", path)
    hysteresis = _require(model, "hysteresis", "model.", path)
    law_json = _require(hysteresis, "current_law", "model.hysteresis.", path)
    if _require(hysteresis, "A", "model.hysteresis.", path) != A_FIXED:
        raise InputError(f"{path}: model.hysteresis must have A = 1 (the only form efclab simulates)")
    exponent = _require(hysteresis, "n", "model.hysteresis.", path)
    if (
        isinstance(exponent, bool)
        or not isinstance(exponent, int | float)
        or not (EXPONENT_RANGE[0] <= exponent <= EXPONENT_RANGE[1])
    ):
        raise InputError(f"{path}: model.hysteresis.n is {exponent!r}, expected a number in 1..4")
    coefficients: dict[str, Any] = {}
    exponential = []
    for name, _unit in HYSTERESIS_PARAMETERS:
        if name in OPTIONAL_PARAMETER_DEFAULTS and isinstance(law_json, Mapping) and name not in law_json:
            coefficients[name] = (OPTIONAL_PARAMETER_DEFAULTS[name],)
            continue
        entry = _require(law_json, name, "model.hysteresis.current_law.", path)
        where = f"model.hysteresis.current_law.{name}."
        coefficients[name] = _numbers(_require(entry, "coefficients", where, path), where + "coefficients", path)
        form = entry.get("form", "sum_k c_k * (i/A)^k")
        if form.startswith("exp("):
            exponential.append(name)
        elif form != "sum_k c_k * (i/A)^k":
            raise InputError(f"{path}: damper file '{where}form' is {form!r}, not a known form")
    coefficients["exponential"] = tuple(exponential)
    coefficients["n"] = float(exponent)
    lag_json = _require(model, "lag", "model.", path)
    command_json = _require(model, "command", "model.", path)
    table_json = _require(model, "inverse_table", "model.", path)
    try:
        law = CurrentLaw(**coefficients)
        lag = CurrentLag(
            pole_time_constants_s=_numbers(
                _require(lag_json, "pole_time_constants_s", "model.lag.", path), "model.lag.pole_time_constants_s", path
            ),
            zero_time_constant_s=_numbers(
                lag_json.get("zero_time_constant_s", 0.0), "model.lag.zero_time_constant_s", path
            )[0],
            delay_s=_numbers(_require(lag_json, "delay_s", "model.lag.", path), "model.lag.delay_s", path)[0],
        )
        force_rows = _require(table_json, "force_N", "model.inverse_table.", path)
        if not isinstance(force_rows, list):
            raise InputError(f"{path}: damper file 'model.inverse_table.force_N' must be a list of rows")
        table = InverseTable(
            velocity_m_per_s=_numbers(
                _require(table_json, "velocity_m_per_s", "model.inverse_table.", path),
                "model.inverse_table.velocity_m_per_s",
                path,
            ),
            current_A=_numbers(
                _require(table_json, "current_A", "model.inverse_table.", path), "model.inverse_table.current_A", path
            ),
            force_N=tuple(_numbers(row, f"model.inverse_table.force_N[{k}]", path) for k, row in enumerate(force_rows)),
            construction=str(table_json.get("construction", "")),
        )
        return MRDamperModel(
            law=law,
            lag=lag,
            inverse_table=table,
            force_scale=_numbers(_require(model, "force_scale", "model.", path), "model.force_scale", path)[0],
            velocity_gain_ramp_m_per_s=_numbers(
                _require(command_json, "velocity_gain_ramp_m_per_s", "model.command.", path),
                "model.command.velocity_gain_ramp_m_per_s",
                path,
            )[0],
            soft_level=_numbers(command_json.get("soft_level", 0.3), "model.command.soft_level", path)[0],
            hard_level=_numbers(command_json.get("hard_level", 0.7), "model.command.hard_level", path)[0],
        )
    except ValueError as error:
        raise InputError(f"{path}: {error}") from None


def load_damper_file(path: str | os.PathLike[str]) -> MRDamperModel:
    """Read and validate a damper JSON file written by ``efclab identify``.

    Raises
    ------
    InputError
        Missing file, invalid JSON, or a schema problem (one line naming the file and the key).
    """
    path = Path(path)
    return model_from_json(read_json_file(path, "damper file"), path)


def default_damper_file() -> Path:
    """The shipped identified damper, ``data/damper/mr_damper.json`` (identified from the shipped tests)."""
    return data_file(*DEFAULT_DAMPER_FILE)
