"""The multi-start driver of the hysteresis fit: starts drawn up front from one generator, one task per start on
any executor (serial, or processes from :mod:`efclab.parallel`), results read in submission order, failures
recorded, the best start scored and its standard errors computed.

Same tests, settings and seed give the same law, whatever the executor and the machine's load (starts stop on
IPOPT's iteration limit and tolerances, or are abandoned on a number of the problem, never on time; the wall time
is reported, not recorded in the law).
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import time
from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Any

import numpy as np

from efclab.errors import EfclabError, InputError
from efclab.identify.measurements import DamperTest
from efclab.identify.parameterisation import CURRENT_DEPENDENT, HysteresisFitSettings
from efclab.identify.problem import HysteresisProblem, StartResult
from efclab.identify.scoring import PreparedTest, TestFit, prepare_test, score_model
from efclab.identify.uncertainty import standard_errors
from efclab.models.damper.mr_damper import CurrentLag, CurrentLaw, MRDamperModel

LOGGER = logging.getLogger(__name__)


@dataclass(frozen=True)
class HysteresisFitResult:
    """The joint fit: the law, every start, per-test figures and the standard errors."""

    law: CurrentLaw
    settings: HysteresisFitSettings
    theta: np.ndarray
    parameter_names: tuple[str, ...]
    starts: tuple[StartResult, ...]
    tests: tuple[TestFit, ...]
    physical_parameters: tuple[dict[str, Any], ...]
    seconds: float  # wall time of the fit (reported, never part of the saved record: same inputs, same bytes)
    correlation_warnings: tuple[str, ...] = ()

    @property
    def best_start(self) -> StartResult:
        return min((s for s in self.starts if math.isfinite(s.objective)), key=lambda s: (not s.success, s.objective))

    def to_json(self) -> dict[str, Any]:
        return {
            "settings": self.settings.to_json(),
            "tests": [t.to_json() for t in self.tests],
            "parameters": list(self.physical_parameters),
            "correlation_warnings": list(self.correlation_warnings),
            "starts": [
                {
                    "start": s.start_index,
                    "objective": s.objective,
                    "status": s.status,
                    "iterations": s.iterations,
                    "success": s.success,
                }
                for s in self.starts
            ],
        }


def draw_starts(problem: HysteresisProblem, settings: HysteresisFitSettings, rng: np.random.Generator) -> np.ndarray:
    """All start points up front: the data-based guess, then log-perturbations of it (inside the monotone law)."""
    guess = problem.law_map.initial_guess(problem.tests)
    lower, upper = problem.law_map.bounds()
    starts = [guess]
    for _ in range(settings.starts - 1):
        perturbed = guess.copy()
        for k, name in enumerate(problem.law_map.names):
            if name == "shape_ratio":
                perturbed[k] = rng.uniform(-0.6, 1.5)
            elif name == "exponent_n":
                perturbed[k] = rng.uniform(1.2, 3.0)
            elif name.endswith("_scaled"):
                perturbed[k] = guess[k] * math.exp(rng.normal(0.0, 1.0))
            else:
                perturbed[k] = guess[k] + rng.normal(0.0, settings.start_spread)
        if settings.monotone:
            # node values of F_y, c0, c1 in increasing order of current: a start outside the monotone law spends
            # its iterations getting back
            for name in CURRENT_DEPENDENT:
                block = [k for k, n in enumerate(problem.law_map.names) if n.startswith(f"log_{name}@")]
                perturbed[block] = np.sort(perturbed[block])
        starts.append(np.clip(perturbed, lower, upper))
    return np.array(starts)


# Each worker process builds the NLP once for the tests and settings it is given (a start is one task).
_PROBLEMS: dict[str, HysteresisProblem] = {}


def _problem_key(prepared: Sequence[PreparedTest], settings: HysteresisFitSettings) -> str:
    digest = hashlib.sha256(json.dumps(settings.to_json(), sort_keys=True).encode())
    for p in prepared:
        for array in (p.test.time_s, p.test.force_N, p.displacement_m, p.velocity_m_per_s):
            digest.update(np.ascontiguousarray(array).tobytes())
        digest.update(f"{p.first_scored}/{p.moving_average_samples}/{p.current_A!r}".encode())
    return digest.hexdigest()


def _cached_problem(prepared: Sequence[PreparedTest], settings: HysteresisFitSettings) -> HysteresisProblem:
    key = _problem_key(prepared, settings)
    if key not in _PROBLEMS:
        _PROBLEMS.clear()
        _PROBLEMS[key] = HysteresisProblem(prepared, settings)
    return _PROBLEMS[key]


def solve_start(
    prepared: Sequence[PreparedTest], settings: HysteresisFitSettings, theta: np.ndarray, index: int
) -> StartResult:
    """One start (a task for any executor; the problem is built once per process)."""
    return _cached_problem(prepared, settings).solve(theta, index)


def fit_hysteresis(
    tests: Sequence[DamperTest],
    settings: HysteresisFitSettings | None = None,
    rng: np.random.Generator | None = None,
    validation_tests: Sequence[DamperTest] = (),
    executor: Executor | None = None,
    uncertainty: bool = True,
) -> HysteresisFitResult:
    """Fit the law jointly to sine tests (constant current each); score them and the validation tests.

    Parameters
    ----------
    executor : runs the starts (one task each); None: in this process, one after the other
    uncertainty : compute the standard errors (the cross-validation's fits do without them)

    Raises
    ------
    InputError : a test with a changing current, no tests, tests that are too short
    EfclabError : when no start converges
    """
    settings = settings or HysteresisFitSettings()
    rng = rng if rng is not None else np.random.default_rng(0)
    began = time.perf_counter()
    for test in tests:
        if not test.constant_current:
            raise InputError(f"{test.source or test.name}: the hysteresis fit needs constant-current (sine) tests")
    prepared = [prepare_test(test, settings.warm_up_s) for test in tests]
    problem = _cached_problem(prepared, settings)
    start_points = draw_starts(problem, settings, rng)
    if executor is None:
        results = [problem.solve(theta, k) for k, theta in enumerate(start_points)]
    else:
        futures = [executor.submit(solve_start, prepared, settings, theta, k) for k, theta in enumerate(start_points)]
        results = [future.result() for future in futures]
    finite = [r for r in results if math.isfinite(r.objective)]
    if not finite:
        raise EfclabError("identify: no start of the Bouc–Wen fit converged: " + "; ".join(r.status for r in results))
    # a converged start wins over one stopped by a limit, whatever their objectives
    best = min(finite, key=lambda r: (not r.success, r.objective))
    law = problem.law_map.law(best.theta)
    model = law_model(law)
    figures = [score_model(model, test, True, settings.warm_up_s) for test in tests]
    figures += [score_model(model, test, False, settings.warm_up_s) for test in validation_tests]
    physical, warnings = standard_errors(problem, best.theta, best.variables) if uncertainty else ([], [])
    return HysteresisFitResult(
        law=law,
        settings=settings,
        theta=best.theta,
        parameter_names=problem.law_map.names,
        starts=tuple(results),
        tests=tuple(figures),
        physical_parameters=tuple(physical),
        seconds=time.perf_counter() - began,
        correlation_warnings=tuple(warnings),
    )


def law_model(law: CurrentLaw) -> MRDamperModel:
    """The lab damper of a law at constant current (the lag, settled at the test's current, plays no part)."""
    return MRDamperModel(law=law, lag=CurrentLag((1e-3,)), force_scale=1.0)


def simulate_law(
    law: CurrentLaw,
    current_A: float,
    time_s: np.ndarray,
    displacement_m: np.ndarray,
    velocity_m_per_s: np.ndarray,
    substeps: int = 4,
) -> np.ndarray:
    """Force of the hysteresis model at a constant current on a motion, from rest (z = 0, y = x0), N."""
    from efclab.models.damper.mr_damper import simulate_force

    force, _ = simulate_force(
        law_model(law), time_s, displacement_m, velocity_m_per_s, np.full(np.size(time_s), current_A), substeps
    )
    return force
