"""Fit of the current-to-force lag G(s) (paper Eq. 35) to current-step tests, delay included, orders compared.

The hysteresis law stays as identified from the sine tests; the lag's output is the effective current that the
law follows. Each candidate is fitted by output error on the force of every step test (simulated on the test's
motion from rest, the commanded current delayed by tau and passed through the lag), with SciPy's bounded
least squares on exact CasADi Jacobians, from several starts:

- ``first``:  exp(-tau s) / (1 + T1 s)
- ``second``: exp(-tau s) / ((1 + T1 s)(1 + T2 s))
- ``paper``:  exp(-tau s) (1 + Tz s) / ((1 + T1 s)(1 + T2 s)(1 + T3 s))   (Eq. 35)

The chosen order is the lowest whose worst-test fit % is within ``order_tolerance_percent`` of the best
candidate's: the paper's form is nearly redundant (T_p2 ~ T_p3 ~ T_z) and a lower order fits as well.

The delay enters through the delayed command: a sampled command, linearly interpolated between samples, is
i(t - tau) = i_0 + sum_c (Delta i_c) clip((t - tau - t_c)/T_s, 0, 1) over the samples c where it changes,
which is differentiable in tau and exact for the interpolated command.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from efclab.backend import CASADI
from efclab.errors import EfclabError, InputError
from efclab.identify.measurements import DamperTest
from efclab.identify.scoring import fit_percent, rmse
from efclab.models.damper.mr_damper import (
    CurrentLag,
    CurrentLaw,
    hysteresis_force,
    hysteresis_rates,
    lag_output,
    lag_rates,
    rk4_over_sample,
)

LOGGER = logging.getLogger(__name__)

ORDERS = ("first", "second", "paper")
MAXIMUM_COMMAND_CHANGES = 50


@dataclass(frozen=True)
class LagFitSettings:
    """Settings of the lag fit.

    Attributes
    ----------
    orders : candidate forms, from the simplest
    starts : starts per candidate (drawn up front from the generator)
    substeps : RK4 steps per sample
    order_tolerance_percent : a lower order is chosen when its worst-test fit is within this of the best
    delay_bounds_s : bounds of tau, s
    time_constant_bounds_s : bounds of every time constant, s
    warm_up_s : seconds at the start of each step test that are simulated but not scored
    """

    orders: tuple[str, ...] = ORDERS
    starts: int = 3
    substeps: int = 2
    order_tolerance_percent: float = 0.1
    delay_bounds_s: tuple[float, float] = (0.0, 0.02)
    time_constant_bounds_s: tuple[float, float] = (2.0e-4, 0.2)
    warm_up_s: float = 0.0

    def __post_init__(self) -> None:
        unknown = sorted(set(self.orders) - set(ORDERS))
        if unknown or not self.orders:
            raise ValueError(f"LagFitSettings.orders must be a non-empty subset of {ORDERS}")
        if not isinstance(self.starts, int) or self.starts < 1:
            raise ValueError("LagFitSettings.starts must be a positive integer")
        if not isinstance(self.substeps, int) or self.substeps < 1:
            raise ValueError("LagFitSettings.substeps must be a positive integer")
        low, high = self.delay_bounds_s
        if not 0.0 <= low < high:
            raise ValueError("LagFitSettings.delay_bounds_s must be 0 <= lower < upper")
        low, high = self.time_constant_bounds_s
        if not 0.0 < low < high:
            raise ValueError("LagFitSettings.time_constant_bounds_s must be 0 < lower < upper")
        if not self.order_tolerance_percent >= 0:
            raise ValueError("LagFitSettings.order_tolerance_percent must be >= 0")
        if not self.warm_up_s >= 0:
            raise ValueError("LagFitSettings.warm_up_s must be >= 0")

    def to_json(self) -> dict[str, Any]:
        return {
            "orders": list(self.orders),
            "starts": self.starts,
            "substeps": self.substeps,
            "order_tolerance_percent": self.order_tolerance_percent,
            "delay_bounds_s": list(self.delay_bounds_s),
            "time_constant_bounds_s": list(self.time_constant_bounds_s),
            "warm_up_s": self.warm_up_s,
        }


def _pole_count(order: str) -> int:
    return {"first": 1, "second": 2, "paper": 3}[order]


def _has_zero(order: str) -> bool:
    return order == "paper"


def parameter_names(order: str) -> tuple[str, ...]:
    names = tuple(f"T_p{k + 1}_s" for k in range(_pole_count(order)))
    return names + (("T_z_s",) if _has_zero(order) else ()) + ("tau_s",)


def lag_from_vector(order: str, values: np.ndarray) -> CurrentLag:
    """CurrentLag from (T_p..., [T_z], tau); the poles sorted (the cascade is the same in any order)."""
    poles = int(_pole_count(order))
    time_constants = sorted(float(v) for v in values[:poles])
    zero = float(values[poles]) if _has_zero(order) else 0.0
    return CurrentLag(tuple(time_constants), zero, float(values[-1]))


@dataclass(frozen=True)
class CandidateFit:
    """One lag form fitted to all step tests."""

    order: str
    lag: CurrentLag
    fit_percent: tuple[float, ...]  # per step test
    rmse_N: tuple[float, ...]
    cost: float
    seconds: float  # wall time (reported, not saved: same inputs, same bytes)
    starts: int

    @property
    def worst_fit_percent(self) -> float:
        return float(min(self.fit_percent))

    def to_json(self) -> dict[str, Any]:
        return {
            "order": self.order,
            "lag": self.lag.to_json(),
            "fit_percent": list(self.fit_percent),
            "rmse_N": list(self.rmse_N),
            "worst_fit_percent": self.worst_fit_percent,
            "cost": self.cost,
            "starts": self.starts,
        }


@dataclass(frozen=True)
class LagFitResult:
    """All candidates, the chosen one and why."""

    candidates: tuple[CandidateFit, ...]
    chosen: CandidateFit
    reason: str
    tests: tuple[str, ...]
    settings: LagFitSettings

    @property
    def lag(self) -> CurrentLag:
        return self.chosen.lag

    def to_json(self) -> dict[str, Any]:
        return {
            "tests": list(self.tests),
            "chosen_order": self.chosen.order,
            "reason": self.reason,
            "t90_s": self.chosen.lag.time_to_fraction_s(0.9),
            "candidates": [c.to_json() for c in self.candidates],
            "settings": self.settings.to_json(),
        }


def _delayed_command_expression(test: DamperTest, delay: Any) -> Any:
    """i(t - tau) at every sample as a CasADi expression of tau (see the module docstring)."""
    import casadi

    current = test.current_A
    changes = np.flatnonzero(np.diff(current) != 0.0) + 1
    if changes.size > MAXIMUM_COMMAND_CHANGES:
        raise InputError(
            f"{test.source or test.name}: the current changes at {changes.size} samples; the lag fit takes step "
            f"tests (at most {MAXIMUM_COMMAND_CHANGES} changes)"
        )
    sample_time = test.sample_time_s
    time_s = casadi.DM(test.time_s)
    command = casadi.DM.zeros(test.sample_count) + float(current[0])
    for c in changes:
        ramp = casadi.fmin(casadi.fmax((time_s - delay - float(test.time_s[c - 1])) / sample_time, 0.0), 1.0)
        command = command + float(current[c] - current[c - 1]) * ramp
    return command


def _step_function(law: CurrentLaw, poles: int, has_zero: bool, sample_time_s: float, substeps: int):
    """casadi.Function (state, [x0, x1, v0, v1, i0, i1], lag parameters) -> (next state, force)."""
    import casadi

    size = 2 + poles
    state = casadi.SX.sym("state", size)
    inputs = casadi.SX.sym("inputs", 6)
    lag_parameters = casadi.SX.sym("lag", poles + 1)
    time_constants = [lag_parameters[k] for k in range(poles)]
    zero = lag_parameters[poles] if has_zero else 0.0
    x0, x1, v0, v1, i0, i1 = (inputs[k] for k in range(6))

    def rate_and_force(s, fraction):
        x, v, i = x0 + (x1 - x0) * fraction, v0 + (v1 - v0) * fraction, i0 + (i1 - i0) * fraction
        lag_states = [s[2 + k] for k in range(poles)]
        effective = CASADI.clip(lag_output(lag_states, i, time_constants, zero), 0.0, 1.0)
        p = law.at(CASADI, effective)
        z_rate, y_rate = hysteresis_rates(CASADI, s[0], s[1], x, v, p)
        rates = casadi.vertcat(z_rate, y_rate, *lag_rates(lag_states, i, time_constants))
        return rates, hysteresis_force(CASADI, s[0], s[1], x, v, p)

    s = rk4_over_sample(lambda s, fraction: rate_and_force(s, fraction)[0], state, sample_time_s, substeps)
    _, force = rate_and_force(s, 1.0)
    return casadi.Function("lag_step", [state, inputs, lag_parameters], [s, force])


class _CandidateProblem:
    """Residuals of one lag form over all step tests, with their Jacobian, as numeric functions of log-params."""

    def __init__(self, law: CurrentLaw, order: str, tests: Sequence[DamperTest], settings: LagFitSettings):
        import casadi

        self.order = order
        poles = _pole_count(order)
        self.parameter_count = poles + (1 if _has_zero(order) else 0) + 1
        q = casadi.MX.sym("q", self.parameter_count)
        # time constants as exp(q) (s), the delay as q * 1e-3 (ms -> s)
        time_constants = [casadi.exp(q[k]) for k in range(poles)]
        zero = [casadi.exp(q[poles])] if _has_zero(order) else []
        delay = q[-1] * 1e-3
        lag_vector = casadi.vertcat(*time_constants, *zero)
        if not zero:
            lag_vector = casadi.vertcat(lag_vector, 0.0)
        residuals = []
        self.slices = []
        self.measured = []
        row = 0
        for test in tests:
            step = _step_function(law, poles, _has_zero(order), test.sample_time_s, settings.substeps)
            command = _delayed_command_expression(test, delay)
            x, v = test.displacement_m, test.velocity_m_per_s
            motion = casadi.DM(np.vstack([x[:-1], x[1:], v[:-1], v[1:]]))
            inputs = casadi.vertcat(motion, casadi.reshape(command[:-1], 1, -1), casadi.reshape(command[1:], 1, -1))
            initial = casadi.vertcat(0.0, float(x[0]), casadi.repmat(command[0], poles, 1))
            chain = step.mapaccum(test.sample_count - 1)
            _, forces = chain(initial, inputs, casadi.repmat(lag_vector, 1, test.sample_count - 1))
            first = int(np.searchsorted(test.time_s - test.time_s[0], settings.warm_up_s))
            first = max(first, 1)
            simulated = casadi.reshape(forces, -1, 1)[first - 1 :]
            measured = test.force_N[first:]
            weight = 1.0 / float(np.linalg.norm(measured - measured.mean()))
            residuals.append(weight * (simulated - measured))
            self.slices.append(slice(row, row + measured.size))
            self.measured.append((measured, weight))
            row += measured.size
        residual = casadi.vertcat(*residuals)
        self.function = casadi.Function("lag_residual", [q], [residual])
        self.jacobian = casadi.Function("lag_jacobian", [q], [casadi.jacobian(residual, q)])
        low, high = settings.time_constant_bounds_s
        lower = [math.log(low)] * (self.parameter_count - 1) + [settings.delay_bounds_s[0] * 1e3]
        upper = [math.log(high)] * (self.parameter_count - 1) + [settings.delay_bounds_s[1] * 1e3]
        self.bounds = (np.array(lower), np.array(upper))

    def residuals(self, q: np.ndarray) -> np.ndarray:
        return np.asarray(self.function(q), dtype=float).ravel()

    def jacobian_matrix(self, q: np.ndarray) -> np.ndarray:
        return np.asarray(self.jacobian(q), dtype=float)

    def to_values(self, q: np.ndarray) -> np.ndarray:
        values = np.exp(q[:-1])
        return np.concatenate([values, [q[-1] * 1e-3]])


def _starts(order: str, count: int, rng: np.random.Generator, settings: LagFitSettings) -> list[np.ndarray]:
    """Start points: time constants log-uniform in 1–30 ms, delay uniform in 0–5 ms (the first: a fixed guess)."""
    poles = _pole_count(order)
    guess_poles = [0.004, 0.012, 0.01][:poles]
    first = [math.log(t) for t in guess_poles] + ([math.log(0.008)] if _has_zero(order) else []) + [1.0]
    starts = [np.array(first)]
    for _ in range(count - 1):
        constants = list(rng.uniform(math.log(1e-3), math.log(3e-2), poles))
        zero = [rng.uniform(math.log(1e-3), math.log(3e-2))] if _has_zero(order) else []
        delay = [rng.uniform(0.0, 5.0)]
        starts.append(np.array(constants + zero + delay))
    lower, upper = (np.log(settings.time_constant_bounds_s[0]), np.log(settings.time_constant_bounds_s[1]))
    delay_low, delay_high = (b * 1e3 for b in settings.delay_bounds_s)
    clipped = []
    for start in starts:
        start = start.copy()
        start[:-1] = np.clip(start[:-1], lower + 1e-6, upper - 1e-6)
        start[-1] = min(max(start[-1], delay_low + 1e-6), delay_high - 1e-6)
        clipped.append(start)
    return clipped


def fit_candidate(
    law: CurrentLaw, order: str, tests: Sequence[DamperTest], settings: LagFitSettings, rng: np.random.Generator
) -> CandidateFit:
    from scipy.optimize import least_squares

    began = time.perf_counter()
    problem = _CandidateProblem(law, order, tests, settings)
    best = None
    for start in _starts(order, settings.starts, rng, settings):
        try:
            result = least_squares(
                problem.residuals,
                start,
                jac=problem.jacobian_matrix,
                bounds=problem.bounds,
                x_scale="jac",
                xtol=1e-10,
                ftol=1e-12,
                gtol=1e-10,
                max_nfev=200,
            )
        except (RuntimeError, ValueError) as error:  # a failed start is recorded, not fatal
            LOGGER.info("lag %s start failed: %s", order, error)
            continue
        if best is None or result.cost < best.cost:
            best = result
    if best is None:
        raise EfclabError(f"identify: no start of the {order}-order lag fit converged")
    residual = problem.residuals(best.x)
    fits, errors = [], []
    for part, (measured, weight) in zip(problem.slices, problem.measured, strict=True):
        model = measured + residual[part] / weight
        fits.append(fit_percent(measured, model))
        errors.append(rmse(measured, model))
    return CandidateFit(
        order=order,
        lag=lag_from_vector(order, problem.to_values(best.x)),
        fit_percent=tuple(fits),
        rmse_N=tuple(errors),
        cost=float(best.cost),
        seconds=time.perf_counter() - began,
        starts=settings.starts,
    )


def fit_lag(
    law: CurrentLaw,
    tests: Sequence[DamperTest],
    settings: LagFitSettings | None = None,
    rng: np.random.Generator | None = None,
) -> LagFitResult:
    """Fit every candidate lag form to the step tests and choose the simplest that fits as well as the best.

    Raises
    ------
    InputError : no step tests, or a test whose current never changes
    """
    settings = settings or LagFitSettings()
    rng = rng if rng is not None else np.random.default_rng(0)
    if not tests:
        raise InputError("identify: no current-step tests for the lag fit")
    for test in tests:
        if test.constant_current:
            raise InputError(f"{test.source or test.name}: a step test needs a changing current_A")
    candidates = [fit_candidate(law, order, tests, settings, rng) for order in settings.orders]
    best_fit = max(c.worst_fit_percent for c in candidates)
    chosen = next(c for c in candidates if c.worst_fit_percent >= best_fit - settings.order_tolerance_percent)
    summary = ", ".join(f"{c.order} {c.worst_fit_percent:.2f} %" for c in candidates)
    reason = (
        f"lowest order whose worst step-test fit is within {settings.order_tolerance_percent:g} points of the best "
        f"({summary})"
    )
    return LagFitResult(tuple(candidates), chosen, reason, tuple(t.name for t in tests), settings)
