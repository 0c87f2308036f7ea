"""The L_tos objective on the full-vehicle model (paper §5.3.3, Eq. 39): EFC against soft, per profile and speed.

One evaluation at a parameter point (c_sky, alpha, beta) simulates EFC on both bogies for every condition
(profile x speed, the paper: {lm, worn} x {80, 100} km/h) on the random track of the objective's seed, through
:func:`efclab.simulate.full_vehicle_runs.evaluate_indices` (compiled closed loop, MR or ideal dampers, sensing chain,
the paper's indices over the evaluation window), and divides its Sperling index, RMS jerk and RMS deflection by
the soft suspension's on the same track. The soft reference does not depend on the EFC parameters: it is
computed once per (profile, speed, seed) — by :meth:`FullVehicleObjective.prepare`, in parallel on the
executor, and carried inside the objective to the workers — or, without ``prepare``, once per process.

The seed is fixed for a whole search (common random numbers), so the objective is a deterministic function of
the point; :meth:`FullVehicleObjective.with_seed` gives the objective on another track, for re-checking winners.
A diverged simulation raises :class:`~efclab.errors.SimulationDivergedError`, which the search records as
L_tos = +inf; a bad configuration (profile, speed above the critical speed, damper file) is an InputError.
"""

from __future__ import annotations

import dataclasses
import threading
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from efclab.errors import InputError
from efclab.tune.objective import (
    PAPER_SPEEDS_KM_PER_H,
    PROFILES,
    ConditionResult,
    ObjectiveResult,
    RideIndices,
)
from efclab.tune.space import ParameterPoint

# The objective's integrator: it simulates EFC and soft only, continuous laws, for which the exponential loop is the
# RK4 loop's within 7.8e-7 in L_tos over the paper's 165-point grid (W 1.5e-7, J 1.0e-5, D 4.3e-7; all 165 points
# ranked the same; seed 20240601, the shipped damper) and 1.4x faster. compare and the tables stay on RK4: the
# on-off laws' indices move by up to 2.7e-3 with it (docs/evaluation.md).
TUNING_INTEGRATOR = "exponential"

_DAMPERS: dict[str | None, Any] = {}
_SOFT: dict[tuple, RideIndices] = {}
_LOCK = threading.Lock()  # a Dask worker may run several evaluations in threads of one process


def _damper(damper_file: str | None) -> Any:
    """The damper model of a file (None: the evaluation's default damper), loaded once per process."""
    from efclab.simulate.damper_choice import load_damper

    with _LOCK:
        if damper_file not in _DAMPERS:
            _DAMPERS[damper_file] = load_damper(damper_file)
        return _DAMPERS[damper_file]


def _ride_indices(
    profile: str,
    speed_km_per_h: float,
    strategy: str,
    parameters: dict[str, float] | None,
    seed: int,
    duration_s: float,
    damper_file: str | None,
    settings: Any,
) -> RideIndices:
    """Sperling, RMS jerk and RMS deflection of one simulated condition (module-level: picklable); a diverged run
    raises its SimulationDivergedError."""
    (outcome,) = _ride_indices_many(
        profile, speed_km_per_h, strategy, [parameters], seed, duration_s, damper_file, settings
    )
    if isinstance(outcome, Exception):
        raise outcome
    return outcome


def _ride_indices_many(
    profile: str,
    speed_km_per_h: float,
    strategy: str,
    parameter_sets: list[dict[str, float] | None],
    seed: int,
    duration_s: float,
    damper_file: str | None,
    settings: Any,
) -> list[RideIndices | Exception]:
    """:func:`_ride_indices` of several parameter sets, their runs sharing the SIMD lanes; a diverged run is its
    SimulationDivergedError."""
    from efclab.simulate.full_vehicle_runs import evaluate_indices_many

    outcomes = evaluate_indices_many(
        profile,
        speed_km_per_h,
        strategy,
        parameter_sets,
        seed=seed,
        duration_s=duration_s,
        damper=_damper(damper_file),
        settings=settings,
    )
    return [
        outcome
        if isinstance(outcome, Exception)
        else RideIndices(outcome.sperling, outcome.jerk_rms_m_per_s3, outcome.deflection_rms_m)
        for outcome in outcomes
    ]


@dataclass(frozen=True)
class FullVehicleObjective:
    """L_tos of EFC on the full-vehicle model (Eq. 39), relative to soft; a picklable callable of the point.

    Attributes
    ----------
    profiles : wheel profiles, "lm" and/or "worn" (several: W/J/D/L_tos are the mean over profiles)
    speeds_km_per_h : running speeds, km/h (the paper: 80 and 100)
    seed : irregularity seed of every condition (the same track for EFC and soft)
    duration_s : evaluated time of each simulation, s (after the evaluation's lead-in)
    damper_file : damper file (.json MR, .toml ideal), or None for the evaluation's default damper
    settings : :class:`efclab.simulate.evaluation_settings.EvaluationSettings` (None: its defaults with
        :data:`TUNING_INTEGRATOR`)
    soft_reference : (profile, speed, soft indices) per condition, filled by :meth:`prepare`
    """

    profiles: tuple[str, ...] = PROFILES
    speeds_km_per_h: tuple[float, ...] = PAPER_SPEEDS_KM_PER_H
    seed: int = 0
    duration_s: float = 20.0
    damper_file: str | None = None
    settings: Any = None
    soft_reference: tuple[tuple[str, float, RideIndices], ...] = ()

    def __post_init__(self) -> None:
        if self.settings is None:
            from efclab.simulate.evaluation_settings import EvaluationSettings

            object.__setattr__(self, "settings", EvaluationSettings(integrator=TUNING_INTEGRATOR))
        object.__setattr__(self, "profiles", tuple(self.profiles))
        object.__setattr__(self, "speeds_km_per_h", tuple(float(speed) for speed in self.speeds_km_per_h))
        if not self.profiles or len(set(self.profiles)) != len(self.profiles):
            raise InputError(f"the objective needs distinct wheel profiles, got {self.profiles}")
        unknown = [profile for profile in self.profiles if profile not in PROFILES]
        if unknown:
            raise InputError(f"unknown wheel profile(s) {', '.join(unknown)} (choose from {', '.join(PROFILES)})")
        if not self.speeds_km_per_h or any(speed <= 0 for speed in self.speeds_km_per_h):
            raise InputError(f"the objective needs positive speeds, got {self.speeds_km_per_h}")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise InputError(f"the irregularity seed must be a non-negative integer, got {self.seed!r}")
        if not self.duration_s > 0:
            raise InputError(f"the evaluated duration must be positive, got {self.duration_s}")
        if self.damper_file is not None:
            object.__setattr__(self, "damper_file", str(self.damper_file))

    @property
    def conditions(self) -> tuple[tuple[str, float], ...]:
        return tuple((profile, speed) for profile in self.profiles for speed in self.speeds_km_per_h)

    def _soft_key(self, profile: str, speed_km_per_h: float) -> tuple:
        return (profile, speed_km_per_h, self.seed, self.duration_s, self.damper_file, self.settings)

    def _soft(self, profile: str, speed_km_per_h: float) -> RideIndices:
        for name, speed, indices in self.soft_reference:
            if name == profile and speed == speed_km_per_h:
                return indices
        key = self._soft_key(profile, speed_km_per_h)
        with _LOCK:
            cached = _SOFT.get(key)
        if cached is None:
            cached = _ride_indices(
                profile, speed_km_per_h, "soft", None, self.seed, self.duration_s, self.damper_file, self.settings
            )
            with _LOCK:
                _SOFT[key] = cached
        return cached

    def prepare(self, executor: Executor) -> FullVehicleObjective:
        """The objective with its soft references computed (one simulation per condition, on ``executor``)."""
        missing = [
            (profile, speed)
            for profile, speed in self.conditions
            if not any(name == profile and value == speed for name, value, _ in self.soft_reference)
        ]
        futures = [
            executor.submit(
                _ride_indices, profile, speed, "soft", None, self.seed, self.duration_s, self.damper_file, self.settings
            )
            for profile, speed in missing
        ]
        computed = [
            (profile, speed, future.result()) for (profile, speed), future in zip(missing, futures, strict=True)
        ]
        return dataclasses.replace(self, soft_reference=self.soft_reference + tuple(computed))

    def __call__(self, point: ParameterPoint) -> ObjectiveResult:
        (result,) = self.evaluate_many([point])
        if isinstance(result, Exception):
            raise result
        return result

    @property
    def points_per_task(self) -> int:
        """Points :meth:`evaluate_many` takes at once: the SIMD lanes of the exponential loop (the RK4 loop's runs
        would go one by one: 1, so that the executor's workers share them)."""
        from efclab.codegen.lanes import LANES

        return LANES if self.settings.integrator == "exponential" else 1

    def evaluate_many(self, points: list[ParameterPoint]) -> list[ObjectiveResult | Exception]:
        """The objective at several points, each condition's runs in one call of the lanes' loop; a point whose
        run diverged in some condition is that SimulationDivergedError."""
        parameter_sets = [point.strategy_parameters() for point in points]
        per_condition = []
        for profile, speed in self.conditions:
            outcomes = _ride_indices_many(
                profile, speed, "efc", parameter_sets, self.seed, self.duration_s, self.damper_file, self.settings
            )
            per_condition.append((profile, speed, outcomes))
        results: list[ObjectiveResult | Exception] = []
        for index in range(len(points)):
            conditions = []
            failure = None
            for profile, speed, outcomes in per_condition:
                outcome = outcomes[index]
                if isinstance(outcome, Exception):
                    failure = outcome
                    break
                conditions.append(ConditionResult(profile, speed, self.seed, outcome, self._soft(profile, speed)))
            results.append(failure if failure is not None else ObjectiveResult.from_conditions(conditions))
        return results

    def with_seed(self, seed: int) -> FullVehicleObjective:
        """The same objective on the track of another seed (its soft references recomputed)."""
        return dataclasses.replace(self, seed=seed, soft_reference=())

    def evaluation_settings(self) -> Any:
        return dataclasses.replace(self.settings, duration_s=self.duration_s)

    @property
    def sensing_settings(self) -> Any:
        """The controllers' sensing chain (filter, delay) of the evaluations, for the exported config."""
        return self.evaluation_settings().sensing_settings(include_noise=False)

    def damper_command(self) -> Any:
        """How the exported controller turns F_d into a command for this objective's damper."""
        from efclab.export.config import IdealDamperCommand, MRInverseCommand
        from efclab.models.damper.ideal_damper import IdealDamper

        damper = _damper(self.damper_file)
        if isinstance(damper, IdealDamper):
            return IdealDamperCommand(damper.minimum_damping_Ns_per_m, damper.maximum_damping_Ns_per_m)
        if type(damper).__name__ == "MRDamperModel":
            return MRInverseCommand.of(damper)
        raise InputError(f"exporting a controller for a {type(damper).__name__} is not supported")

    def describe(self) -> dict[str, Any]:
        from efclab.fileio import sha256_of_file
        from efclab.simulate.damper_choice import describe_damper

        description: dict[str, Any] = {
            "objective": "full-vehicle L_tos (Eq. 39), EFC relative to soft",
            "profiles": list(self.profiles),
            "speeds_km_per_h": list(self.speeds_km_per_h),
            "seed": self.seed,
            "duration_s": self.duration_s,
            "damper_file": self.damper_file,
            "damper": describe_damper(_damper(self.damper_file)),
            "evaluation_settings": self.evaluation_settings().as_dict(),
            "soft_reference": [
                {"profile": profile, "speed_km_per_h": speed, **indices.as_dict()}
                for profile, speed, indices in self.soft_reference
            ],
        }
        if self.damper_file is not None and Path(self.damper_file).is_file():
            description["damper_sha256"] = sha256_of_file(self.damper_file)
        return description


def full_vehicle_objective(
    profiles: tuple[str, ...] = PROFILES,
    damper_file: str | Path | None = None,
    seed: int = 0,
    duration_s: float = 20.0,
    speeds_km_per_h: tuple[float, ...] = PAPER_SPEEDS_KM_PER_H,
    settings: Any = None,
) -> FullVehicleObjective:
    """The full-vehicle L_tos objective; checks the damper file and the conditions up front (InputError)."""
    from efclab.simulate.conditions import check_condition

    objective = FullVehicleObjective(
        profiles=tuple(profiles),
        speeds_km_per_h=tuple(speeds_km_per_h),
        seed=seed,
        duration_s=duration_s,
        damper_file=None if damper_file is None else str(damper_file),
        settings=settings,
    )
    for profile, speed in objective.conditions:
        check_condition(profile, speed)
    _damper(objective.damper_file)
    return objective
