"""The paper's parameter grid as a study (§5.3.3, Figs. 14-15), and the robustness studies around an optimum.

The grid: c_sky 2e4..3e5 N*s/m in steps of 2e4 (15 values) x alpha -0.4..0.6 in steps of 0.1 (11 values), beta
fixed at 20 s/m: 165 points, evaluated as one batch through the same executor and log as a search. From it:
the surfaces of W_tos, J_tos, D_tos and L_tos per profile, the best point of each index, the variation of L_tos
within +-4e4 N*s/m and +-0.1 of its optimum (the paper: below 3 %), and the degradation when one profile's
optimum is used on the other profile (the paper: below 3 %).

Definitions (all relative to the minimum, so 0.03 means 3 %):

- robustness: max over the grid points with |c_sky - c*| <= 4e4 and |alpha - alpha*| <= 0.1 of L/L* - 1;
- cross-profile degradation of q under p's optimum: L_q(x*_p) / L_q(x*_q) - 1.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Mapping
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from efclab.errors import InputError
from efclab.fileio import package_versions, read_json_file, write_json_atomic
from efclab.parallel import SerialExecutor
from efclab.tune.evaluation import EvaluationLog, EvaluationRecord, Evaluator
from efclab.tune.objective import INDEX_NAMES, Objective
from efclab.tune.space import ParameterPoint

_GRID_DECIMALS = 9  # grid values are rounded so that 0.1 steps print and compare as 0.3, not 0.30000000000000004


def _steps(lower: float, upper: float, step: float) -> tuple[float, ...]:
    count = int(round((upper - lower) / step)) + 1
    return tuple(round(lower + index * step, _GRID_DECIMALS) for index in range(count))


@dataclass(frozen=True)
class GridSettings:
    """A (c_sky x alpha) grid at fixed beta.

    Attributes
    ----------
    c_sky_values_Ns_per_m : increasing c_sky values, N*s/m
    alpha_values : increasing fractional orders
    beta : the fixed weighting coefficient, s/m
    """

    c_sky_values_Ns_per_m: tuple[float, ...]
    alpha_values: tuple[float, ...]
    beta: float = 20.0

    def __post_init__(self) -> None:
        for name in ("c_sky_values_Ns_per_m", "alpha_values"):
            values = tuple(float(value) for value in getattr(self, name))
            if not values or not all(math.isfinite(value) for value in values):
                raise ValueError(f"GridSettings.{name} must be finite numbers")
            if any(b <= a for a, b in zip(values, values[1:], strict=False)):
                raise ValueError(f"GridSettings.{name} must be strictly increasing")
            object.__setattr__(self, name, values)
        if self.c_sky_values_Ns_per_m[0] <= 0:
            raise ValueError("GridSettings.c_sky_values_Ns_per_m must be positive")
        if not (math.isfinite(self.beta) and self.beta >= 0):
            raise ValueError("GridSettings.beta must be finite and non-negative")

    @classmethod
    def paper(cls, refinement: int = 1, beta: float = 20.0) -> GridSettings:
        """The paper's 15 x 11 grid; ``refinement = 2`` halves both steps (29 x 21, "twice as fine")."""
        if refinement < 1:
            raise ValueError("GridSettings.paper: refinement must be >= 1")
        return cls(
            c_sky_values_Ns_per_m=_steps(2.0e4, 3.0e5, 2.0e4 / refinement),
            alpha_values=_steps(-0.4, 0.6, 0.1 / refinement),
            beta=beta,
        )

    @property
    def shape(self) -> tuple[int, int]:
        return (len(self.c_sky_values_Ns_per_m), len(self.alpha_values))

    def points(self) -> list[ParameterPoint]:
        """Grid points, c_sky-major (all alpha values of the first c_sky, then the next c_sky, ...)."""
        return [
            ParameterPoint(c_sky, alpha, self.beta)
            for c_sky in self.c_sky_values_Ns_per_m
            for alpha in self.alpha_values
        ]

    def as_dict(self) -> dict[str, Any]:
        return {
            "c_sky_values_Ns_per_m": list(self.c_sky_values_Ns_per_m),
            "alpha_values": list(self.alpha_values),
            "beta": self.beta,
        }


def _index_value(record: EvaluationRecord, index: str, profile: str | None) -> float:
    if not record.ok or record.result is None:
        return math.inf
    indices = record.result.indices if profile is None else record.result.profile(profile).indices
    return indices.as_dict()[index]


@dataclass(frozen=True)
class GridResult:
    """The evaluated grid: surfaces, best points and robustness; saves itself as CSV (the log) plus JSON."""

    settings: GridSettings
    objective: dict[str, Any]
    log: EvaluationLog
    wall_time_s: float

    @property
    def profiles(self) -> tuple[str, ...]:
        return self.log.profiles

    def _check(self, index: str, profile: str | None) -> None:
        if index not in INDEX_NAMES:
            raise ValueError(f"unknown index {index!r}; choose one of {', '.join(INDEX_NAMES)}")
        if profile is not None and profile not in self.profiles:
            raise ValueError(f"profile {profile!r} not in this grid (profiles: {', '.join(self.profiles)})")

    def surface(self, index: str = "L_tos", profile: str | None = None) -> np.ndarray:
        """Values of ``index`` as an array [c_sky, alpha] (+inf where the evaluation failed).

        ``profile`` None means the combined objective (the mean over profiles when there are several).
        """
        self._check(index, profile)
        values = np.array([_index_value(record, index, profile) for record in self.log], dtype=float)
        return values.reshape(self.settings.shape)

    def best(self, index: str = "L_tos", profile: str | None = None) -> dict[str, Any]:
        """The grid point minimising ``index``, with all four indices there (of ``profile``, or combined)."""
        surface = self.surface(index, profile)
        if not np.isfinite(surface).any():
            raise ValueError("no grid point evaluated successfully")
        row, column = np.unravel_index(int(np.argmin(surface)), surface.shape)
        record = self.log.records[row * self.settings.shape[1] + column]
        values = {name: _index_value(record, name, profile) for name in INDEX_NAMES}
        return {**record.point.as_dict(), **values}

    def best_points(self, profile: str | None = None) -> dict[str, dict[str, float]]:
        """For each index, the grid point minimising it: {index: {"c_sky_Ns_per_m", "alpha", index}}."""
        points = {}
        for index in INDEX_NAMES:
            best = self.best(index, profile)
            points[index] = {"c_sky_Ns_per_m": best["c_sky_Ns_per_m"], "alpha": best["alpha"], index: best[index]}
        return points

    def robustness(
        self,
        profile: str | None = None,
        c_sky_half_width_Ns_per_m: float = 4.0e4,
        alpha_half_width: float = 0.1,
    ) -> dict[str, Any]:
        """Largest relative increase of L_tos over the grid points within the window around its grid optimum."""
        surface = self.surface("L_tos", profile)
        best = self.best("L_tos", profile)
        c_sky = np.array(self.settings.c_sky_values_Ns_per_m)
        alpha = np.array(self.settings.alpha_values)
        tolerance = 1e-9  # grid values are rounded; do not lose the window's edge to rounding
        rows = np.abs(c_sky - best["c_sky_Ns_per_m"]) <= c_sky_half_width_Ns_per_m * (1 + tolerance)
        columns = np.abs(alpha - best["alpha"]) <= alpha_half_width + tolerance
        window = surface[np.ix_(rows, columns)]
        return {
            "centre": {"c_sky_Ns_per_m": best["c_sky_Ns_per_m"], "alpha": best["alpha"], "beta": best["beta"]},
            "L_tos_min": best["L_tos"],
            "L_tos_max_in_window": float(window.max()),
            "relative_variation": float(window.max() / best["L_tos"] - 1.0),
            "c_sky_half_width_Ns_per_m": c_sky_half_width_Ns_per_m,
            "alpha_half_width": alpha_half_width,
            "points_in_window": int(window.size),
        }

    def cross_profile_degradation(self) -> dict[str, dict[str, float]]:
        """{p: {q: L_q(x*_p)/L_q(x*_q) - 1}} over the grid, for every pair of distinct profiles."""
        if len(self.profiles) < 2:
            return {}
        optimum_index = {}
        for profile in self.profiles:
            surface = self.surface("L_tos", profile)
            optimum_index[profile] = int(np.argmin(surface))
        degradation: dict[str, dict[str, float]] = {}
        for used in self.profiles:
            degradation[used] = {}
            for other in self.profiles:
                if other == used:
                    continue
                surface = self.surface("L_tos", other).ravel()
                degradation[used][other] = float(surface[optimum_index[used]] / surface[optimum_index[other]] - 1.0)
        return degradation

    def summary(self) -> dict[str, Any]:
        """The JSON the ``grid`` verb prints: the combined best, and per profile its best points and robustness."""
        profiles = {
            profile: {
                "best": self.best("L_tos", profile),
                "best_points": self.best_points(profile),
                "robustness": self.robustness(profile),
            }
            for profile in self.profiles
        }
        return {
            "best": self.best("L_tos"),
            "best_points": self.best_points(),
            "robustness": self.robustness(),
            "profiles": profiles,
            "cross_profile_degradation": self.cross_profile_degradation(),
            "evaluations": len(self.log),
            "failed_evaluations": len(self.log.failures()),
            "grid": self.settings.as_dict(),
        }

    def save(self, csv_path: str | os.PathLike[str], json_path: str | os.PathLike[str] | None = None) -> None:
        """Write the grid CSV (one row per point: the evaluation log) and its JSON summary (default: .json)."""
        csv_path = Path(csv_path)
        json_path = Path(json_path) if json_path is not None else csv_path.with_suffix(".json")
        self.log.write_csv(csv_path)
        payload = {
            **self.summary(),
            "objective": self.objective,
            "wall_time_s": self.wall_time_s,
            "log_file": os.path.relpath(csv_path, json_path.parent),
            "versions": package_versions(),
        }
        write_json_atomic(json_path, payload)

    @classmethod
    def load(cls, json_path: str | os.PathLike[str]) -> GridResult:
        json_path = Path(json_path)
        payload = read_json_file(json_path, "grid result")
        grid = payload["grid"]
        settings = GridSettings(tuple(grid["c_sky_values_Ns_per_m"]), tuple(grid["alpha_values"]), grid["beta"])
        log = EvaluationLog.read_csv(json_path.parent / payload["log_file"])
        if len(log) != settings.shape[0] * settings.shape[1]:
            raise InputError(f"{json_path}: the log has {len(log)} rows for a {settings.shape} grid")
        return cls(settings=settings, objective=payload["objective"], log=log, wall_time_s=payload["wall_time_s"])


def run_grid(
    objective: Objective,
    settings: GridSettings | None = None,
    executor: Executor | None = None,
    progress: Callable[[int], None] | None = None,
) -> GridResult:
    """Evaluate ``objective`` on every grid point (one batch) and return the study."""
    settings = settings or GridSettings.paper()
    started = time.perf_counter()
    evaluator = Evaluator(objective, executor or SerialExecutor(), progress)
    evaluator.evaluate(settings.points())
    return GridResult(settings, objective.describe(), evaluator.log, time.perf_counter() - started)


def robustness_study(
    objective: Objective,
    centre: ParameterPoint,
    executor: Executor | None = None,
    c_sky_half_width_Ns_per_m: float = 4.0e4,
    alpha_half_width: float = 0.1,
    points_per_axis: int = 5,
) -> dict[str, Any]:
    """Variation of L_tos on a small grid around any ``centre`` (e.g. a tuned optimum), beta held at the centre's.

    Returns the centre's L_tos, the largest and smallest L_tos in the window and the largest relative increase
    (a negative smallest-relative value means some neighbour beats the centre).
    """
    if points_per_axis < 2:
        raise ValueError("robustness_study needs at least 2 points per axis")
    offsets = np.linspace(-1.0, 1.0, points_per_axis)
    c_sky_values = centre.c_sky_Ns_per_m + offsets * c_sky_half_width_Ns_per_m
    if c_sky_values[0] <= 0:
        raise ValueError("robustness_study: the c_sky window reaches non-positive gains")
    settings = GridSettings(tuple(c_sky_values), tuple(centre.alpha + offsets * alpha_half_width), centre.beta)
    evaluator = Evaluator(objective, executor or SerialExecutor())
    records = evaluator.evaluate([centre, *settings.points()])
    centre_value = records[0].L_tos
    surface = np.array([record.L_tos for record in records[1:]])
    return {
        "centre": centre.as_dict(),
        "L_tos_centre": centre_value,
        "L_tos_max_in_window": float(surface.max()),
        "L_tos_min_in_window": float(surface.min()),
        "relative_variation": float(surface.max() / centre_value - 1.0),
        "relative_minimum": float(surface.min() / centre_value - 1.0),
        "c_sky_half_width_Ns_per_m": c_sky_half_width_Ns_per_m,
        "alpha_half_width": alpha_half_width,
        "points_in_window": int(surface.size),
    }


def cross_profile_study(
    objective: Objective, optima: Mapping[str, ParameterPoint], executor: Executor | None = None
) -> dict[str, dict[str, float]]:
    """{p: {q: L_q(x*_p)/L_q(x*_q) - 1}} for an objective reporting every profile in ``optima``.

    ``objective`` must report all the profiles (e.g. the "both" objective); each optimum is evaluated once.
    """
    missing = [name for name in optima if name not in objective.profiles]
    if missing:
        raise ValueError(f"cross_profile_study: the objective does not report profile(s) {missing}")
    names = list(optima)
    evaluator = Evaluator(objective, executor or SerialExecutor())
    records = dict(zip(names, evaluator.evaluate([optima[name] for name in names]), strict=True))
    degradation: dict[str, dict[str, float]] = {}
    for used in names:
        degradation[used] = {}
        for other in names:
            if other != used:
                on_other = _index_value(records[used], "L_tos", other)
                own = _index_value(records[other], "L_tos", other)
                degradation[used][other] = on_other / own - 1.0
    return degradation
