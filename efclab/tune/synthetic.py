"""Synthetic objectives with a known optimum, shaped like L_tos, for testing and benchmarking the tuning machinery.

Each profile's W_tos, J_tos and D_tos are quadratic bowls in the normalised coordinates u of the search space
(same curvature matrix A, broad along beta, c_sky and alpha coupled), with the paper's trade-off built in: J_tos
prefers a smaller c_sky and D_tos a larger one than W_tos. Their centres are placed so that
L_tos = W_tos + 0.1*J_tos + 0.1*D_tos has its minimum exactly at the profile's chosen optimum u*. On top of W_tos
come two terms that vanish at u* and are positive elsewhere, so u* stays the global minimum:

- a deterministic ripple  a * sum_k (1 - cos(2*pi*f*(u_k - u*_k)))  (local minima, like the residual
  irregularity noise that common random numbers leave in a simulated objective);
- a kink  b * sum_k |u_k - u*_k|  (non-smooth at the optimum).

``seed`` plays the irregularity seed of a simulated objective: seed 0 has the ripple in phase with the optimum
(the exact minimum is known); another seed shifts the ripple's phases (drawn from ``default_rng(seed)``), moving
its local minima as another track realisation would, while the bowls stay. ``with_seed`` gives that objective.

The ride indices are reported through :class:`~efclab.tune.objective.ConditionResult` objects at 80 and 100 km/h
(soft values from the paper's Table 2, worn LM), so the Eq. 39 combination code is exercised too.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from efclab.tune.objective import (
    DEFLECTION_WEIGHT,
    JERK_WEIGHT,
    PAPER_SPEEDS_KM_PER_H,
    ConditionResult,
    EvaluationFailedError,
    ObjectiveResult,
    RideIndices,
)
from efclab.tune.space import ParameterPoint, SearchSpace

# Off the paper's grid on purpose (beta != 20, c_sky not a multiple of 2e4) so that the grid cannot hit it.
DEFAULT_OPTIMA = {
    "lm": ParameterPoint(c_sky_Ns_per_m=1.13e5, alpha=0.23, beta=17.0),
    "worn": ParameterPoint(c_sky_Ns_per_m=0.97e5, alpha=0.18, beta=24.0),
}
# Soft-suspension indices (Sperling, RMS jerk m/s^3, RMS deflection m) at 80 and 100 km/h, paper Table 2.
_SOFT_INDICES = {80.0: (2.33, 3.41, 5.78e-3), 100.0: (2.42, 4.13, 6.32e-3)}
# Curvature of the bowls in unit coordinates: c_sky and alpha coupled, beta broad.
_CURVATURE = np.array([[1.0, 0.45, 0.0], [0.45, 1.6, 0.0], [0.0, 0.0, 0.12]])
_TRADE_OFF_UNIT = np.array([0.3, 0.05, 0.0])  # J_tos centre at u* - this, D_tos centre at u* + this
_BOWL_SCALE = 0.8
_W_TOS_AT_OPTIMUM = 1.80
_J_TOS_AT_CENTRE = 2.2
_D_TOS_AT_CENTRE = 1.5


@dataclass(frozen=True)
class SyntheticObjective:
    """An L_tos-like objective with a known minimiser per profile (see the module docstring).

    Attributes
    ----------
    profiles : profile names, each with its optimum from ``optima`` or :data:`DEFAULT_OPTIMA`
    optima : optional optima, one per profile (overrides the defaults)
    ripple_amplitude : a, the ripple's amplitude on W_tos (0 for a smooth bowl)
    ripple_cycles : f, ripple periods per unit of normalised coordinate
    kink : b, slope of the non-smooth term on W_tos
    fail_above_c_sky_Ns_per_m : raise :class:`EvaluationFailedError` above this gain (emulates divergence)
    cost_s : CPU time to burn per evaluation, s (emulates a simulation, for executor benchmarks)
    seed : the "irregularity" seed: 0 keeps the ripple in phase with the optimum, others shift it
    space : the search space whose normalised coordinates shape the bowls (default: the paper's box, beta linear)
    """

    profiles: tuple[str, ...] = ("lm",)
    optima: tuple[ParameterPoint, ...] | None = None
    ripple_amplitude: float = 0.004
    ripple_cycles: float = 6.0
    kink: float = 0.01
    fail_above_c_sky_Ns_per_m: float | None = None
    cost_s: float = 0.0
    seed: int = 0
    space: SearchSpace = field(default_factory=SearchSpace.paper)

    def __post_init__(self) -> None:
        object.__setattr__(self, "profiles", tuple(self.profiles))
        if not self.profiles:
            raise ValueError("SyntheticObjective.profiles must not be empty")
        if self.optima is None:
            unknown = [name for name in self.profiles if name not in DEFAULT_OPTIMA]
            if unknown:
                raise ValueError(f"SyntheticObjective: no default optimum for profile(s) {unknown}; pass optima")
        elif len(self.optima) != len(self.profiles):
            raise ValueError("SyntheticObjective.optima needs one point per profile")
        for name in ("ripple_amplitude", "ripple_cycles", "kink", "cost_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"SyntheticObjective.{name} must be finite and non-negative, got {value!r}")

    def with_seed(self, seed: int) -> SyntheticObjective:
        """The same objective on another "irregularity" seed."""
        return dataclasses.replace(self, seed=seed)

    def optimum(self, profile: str) -> ParameterPoint:
        """The exact minimiser of ``profile``'s L_tos (for seed 0; the bowls' minimum for other seeds)."""
        if self.optima is not None:
            return self.optima[self.profiles.index(profile)]
        return DEFAULT_OPTIMA[profile]

    def profile_value(self, profile: str, point: ParameterPoint) -> float:
        """L_tos of one profile at ``point`` (no failure region, no cost): the quantity whose minimum is known."""
        return self._profile_conditions(profile, point)[1]

    def _profile_conditions(self, profile: str, point: ParameterPoint) -> tuple[tuple[ConditionResult, ...], float]:
        unit = self.space.to_unit(point)
        offset = unit - self.space.to_unit(self.optimum(profile))
        # W centre at u*, J and D centres at u* -/+ the trade-off: the weighted mean of the centres is u*.
        bowl_w = _BOWL_SCALE * float(offset @ _CURVATURE @ offset)
        offset_j = offset + _TRADE_OFF_UNIT
        offset_d = offset - _TRADE_OFF_UNIT
        phases = np.zeros(3) if self.seed == 0 else np.random.default_rng(self.seed).uniform(0, 2 * math.pi, 3)
        ripple = 1.0 - np.cos(2.0 * math.pi * self.ripple_cycles * offset + phases)
        rugged = self.ripple_amplitude * float(np.sum(ripple))
        rugged += self.kink * float(np.sum(np.abs(offset)))
        W_tos = _W_TOS_AT_OPTIMUM + bowl_w + rugged
        J_tos = _J_TOS_AT_CENTRE + _BOWL_SCALE * float(offset_j @ _CURVATURE @ offset_j)
        D_tos = _D_TOS_AT_CENTRE + _BOWL_SCALE * float(offset_d @ _CURVATURE @ offset_d)
        # Spread each sum evenly over the two speeds: ratio = total/2 at each speed.
        conditions = []
        for speed in PAPER_SPEEDS_KM_PER_H:
            sperling, jerk, deflection = _SOFT_INDICES[speed]
            share = 1.0 / len(PAPER_SPEEDS_KM_PER_H)
            conditions.append(
                ConditionResult(
                    profile=profile,
                    speed_km_per_h=speed,
                    seed=self.seed,
                    efc=RideIndices(sperling * W_tos * share, jerk * J_tos * share, deflection * D_tos * share),
                    soft=RideIndices(sperling, jerk, deflection),
                )
            )
        return tuple(conditions), W_tos + JERK_WEIGHT * J_tos + DEFLECTION_WEIGHT * D_tos

    def __call__(self, point: ParameterPoint) -> ObjectiveResult:
        if self.cost_s > 0:
            _burn_cpu(self.cost_s)
        if self.fail_above_c_sky_Ns_per_m is not None and point.c_sky_Ns_per_m > self.fail_above_c_sky_Ns_per_m:
            raise EvaluationFailedError(f"synthetic divergence: c_sky = {point.c_sky_Ns_per_m:.6g} N*s/m too high")
        conditions: list[ConditionResult] = []
        for profile in self.profiles:
            conditions.extend(self._profile_conditions(profile, point)[0])
        return ObjectiveResult.from_conditions(conditions)

    def describe(self) -> dict[str, Any]:
        return {
            "objective": "synthetic",
            "profiles": list(self.profiles),
            "optima": {name: self.optimum(name).as_dict() for name in self.profiles},
            "ripple_amplitude": self.ripple_amplitude,
            "ripple_cycles": self.ripple_cycles,
            "kink": self.kink,
            "fail_above_c_sky_Ns_per_m": self.fail_above_c_sky_Ns_per_m,
            "seed": self.seed,
        }


def _burn_cpu(duration_s: float) -> None:
    """Burn CPU time (not wall time, not sleep): the cost occupies a core as a simulation would, and takes
    longer when the core is shared."""
    end = time.process_time() + duration_s
    accumulator = 0.0
    while time.process_time() < end:
        for index in range(1000):
            accumulator += math.sqrt(index)
