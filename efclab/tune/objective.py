"""The L_tos objective of the paper's Eq. 39, as pure functions of per-condition ride indices, and its protocol.

For one wheel profile, at each running speed i (the paper: 80 and 100 km/h) three ratios compare EFC with the
soft passive suspension: W^i = Sperling(EFC)/Sperling(soft), J^i = RMS jerk ratio, D^i = RMS secondary
deflection ratio. Then (Eq. 39)

    W_tos = sum_i W^i,   J_tos = sum_i J^i,   D_tos = sum_i D^i,   L_tos = W_tos + 0.1*J_tos + 0.1*D_tos.

The soft suspension itself scores L_tos = 2.4 with two speeds. For several profiles together ("both": new and
worn LM wheel) each of W_tos, J_tos, D_tos and L_tos is the **mean over the profiles** of the per-profile value,
so the combined objective keeps the scale of one profile (soft = 2.4) and has the same minimiser as their sum.

An :class:`Objective` is a picklable callable from a :class:`~efclab.tune.space.ParameterPoint` to an
:class:`ObjectiveResult`; it raises :class:`EvaluationFailedError` (or the simulator's
:class:`~efclab.errors.SimulationDivergedError`) when a simulation fails, which the evaluation machinery turns
into L_tos = +inf and a log line. It keeps its track-irregularity seeds fixed (common random numbers), so it is a
deterministic function of the point.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

from efclab.errors import EfclabError
from efclab.tune.space import ParameterPoint

JERK_WEIGHT = 0.1
DEFLECTION_WEIGHT = 0.1
PAPER_SPEEDS_KM_PER_H = (80.0, 100.0)
PROFILES = ("lm", "worn")
INDEX_NAMES = ("L_tos", "W_tos", "J_tos", "D_tos")


class EvaluationFailedError(EfclabError):
    """An objective evaluation that could not produce numbers (failed or non-finite simulation).

    The evaluation machinery records it as L_tos = +inf with its message; it never stops a search.
    """


@dataclass(frozen=True)
class RideIndices:
    """The three ride indices of one simulated condition.

    Attributes
    ----------
    sperling : lateral Sperling index of the carbody, dimensionless (> 0)
    rms_jerk_m_per_s3 : RMS lateral carbody jerk at the damper mounting point, m/s^3 (> 0)
    rms_deflection_m : RMS secondary lateral deflection, m (> 0)
    """

    sperling: float
    rms_jerk_m_per_s3: float
    rms_deflection_m: float

    def __post_init__(self) -> None:
        for name in ("sperling", "rms_jerk_m_per_s3", "rms_deflection_m"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise EvaluationFailedError(f"ride index {name} must be finite and positive, got {value!r}")
            object.__setattr__(self, name, float(value))

    def as_dict(self) -> dict[str, float]:
        return {
            "sperling": self.sperling,
            "rms_jerk_m_per_s3": self.rms_jerk_m_per_s3,
            "rms_deflection_m": self.rms_deflection_m,
        }


@dataclass(frozen=True)
class TosIndices:
    """W_tos, J_tos, D_tos and L_tos (dimensionless ratios to the soft suspension, Eq. 39)."""

    W_tos: float
    J_tos: float
    D_tos: float
    L_tos: float

    @classmethod
    def from_ratios(cls, W_tos: float, J_tos: float, D_tos: float) -> TosIndices:
        return cls(W_tos, J_tos, D_tos, W_tos + JERK_WEIGHT * J_tos + DEFLECTION_WEIGHT * D_tos)

    def as_dict(self) -> dict[str, float]:
        return {"L_tos": self.L_tos, "W_tos": self.W_tos, "J_tos": self.J_tos, "D_tos": self.D_tos}


@dataclass(frozen=True)
class ConditionResult:
    """EFC and soft ride indices at one (profile, speed, irregularity seed)."""

    profile: str
    speed_km_per_h: float
    seed: int
    efc: RideIndices
    soft: RideIndices

    @property
    def ratios(self) -> tuple[float, float, float]:
        """(W^i, J^i, D^i): EFC over soft for Sperling, RMS jerk and RMS deflection."""
        return (
            self.efc.sperling / self.soft.sperling,
            self.efc.rms_jerk_m_per_s3 / self.soft.rms_jerk_m_per_s3,
            self.efc.rms_deflection_m / self.soft.rms_deflection_m,
        )

    def as_dict(self) -> dict[str, Any]:
        return {
            "profile": self.profile,
            "speed_km_per_h": self.speed_km_per_h,
            "seed": self.seed,
            "efc": self.efc.as_dict(),
            "soft": self.soft.as_dict(),
        }


def profile_indices(conditions: Sequence[ConditionResult]) -> TosIndices:
    """Eq. 39 for one profile: sum over its speeds of the EFC-to-soft ratios, then L_tos."""
    if not conditions:
        raise ValueError("profile_indices needs at least one condition")
    W_tos = sum(condition.ratios[0] for condition in conditions)
    J_tos = sum(condition.ratios[1] for condition in conditions)
    D_tos = sum(condition.ratios[2] for condition in conditions)
    return TosIndices.from_ratios(W_tos, J_tos, D_tos)


def combine_profiles(per_profile: Sequence[TosIndices]) -> TosIndices:
    """Several profiles together: the mean over profiles of each index (same minimiser as the sum)."""
    if not per_profile:
        raise ValueError("combine_profiles needs at least one profile")
    count = len(per_profile)
    return TosIndices(
        W_tos=sum(indices.W_tos for indices in per_profile) / count,
        J_tos=sum(indices.J_tos for indices in per_profile) / count,
        D_tos=sum(indices.D_tos for indices in per_profile) / count,
        L_tos=sum(indices.L_tos for indices in per_profile) / count,
    )


@dataclass(frozen=True)
class ProfileResult:
    """One wheel profile's indices and the conditions they come from (conditions may be empty for test objectives)."""

    profile: str
    indices: TosIndices
    conditions: tuple[ConditionResult, ...] = ()


@dataclass(frozen=True)
class ObjectiveResult:
    """One evaluation: the combined indices (L_tos, W_tos, J_tos, D_tos) and the per-profile details."""

    L_tos: float
    W_tos: float
    J_tos: float
    D_tos: float
    profiles: tuple[ProfileResult, ...]

    @classmethod
    def from_profiles(cls, profiles: Sequence[ProfileResult]) -> ObjectiveResult:
        combined = combine_profiles([profile.indices for profile in profiles])
        return cls(combined.L_tos, combined.W_tos, combined.J_tos, combined.D_tos, tuple(profiles))

    @classmethod
    def from_conditions(cls, conditions: Sequence[ConditionResult]) -> ObjectiveResult:
        """Group conditions by profile (in order of first appearance), apply Eq. 39 to each, and combine."""
        names = list(dict.fromkeys(condition.profile for condition in conditions))
        profiles = []
        for name in names:
            members = tuple(condition for condition in conditions if condition.profile == name)
            profiles.append(ProfileResult(name, profile_indices(members), members))
        return cls.from_profiles(profiles)

    @property
    def indices(self) -> TosIndices:
        return TosIndices(self.W_tos, self.J_tos, self.D_tos, self.L_tos)

    def profile(self, name: str) -> ProfileResult:
        for profile in self.profiles:
            if profile.profile == name:
                return profile
        raise KeyError(name)

    def is_finite(self) -> bool:
        return all(math.isfinite(value) for value in (self.L_tos, self.W_tos, self.J_tos, self.D_tos))

    def as_dict(self) -> dict[str, Any]:
        return {
            **self.indices.as_dict(),
            "profiles": {
                profile.profile: {
                    **profile.indices.as_dict(),
                    "conditions": [condition.as_dict() for condition in profile.conditions],
                }
                for profile in self.profiles
            },
        }


@runtime_checkable
class Objective(Protocol):
    """A deterministic, picklable objective of the EFC parameters.

    Attributes
    ----------
    profiles : names of the wheel profiles the result reports (``ObjectiveResult.profiles`` in that order)
    """

    profiles: tuple[str, ...]

    def __call__(self, point: ParameterPoint) -> ObjectiveResult:
        """Evaluate at ``point``; raise :class:`EvaluationFailedError` when the simulation fails."""
        ...

    def describe(self) -> dict[str, Any]:
        """Settings and seeds that define the objective (for result files and provenance)."""
        ...


# Optional, beyond the protocol: ``prepare(executor) -> Objective`` (a one-off set-up, see :func:`prepared`),
# ``with_seed(seed) -> Objective`` (the same objective on other irregularity seeds, for re-checking winners) and
# ``evaluate_many(points) -> list[ObjectiveResult | EvaluationFailedError | SimulationDivergedError]`` with
# ``points_per_task`` (several points in one worker task, e.g. sharing SIMD lanes: a point's result may depend on
# whether it is alone in its task, never on the executor; see :func:`efclab.tune.evaluation.points_per_task`).


def prepared(objective: Objective, executor: Any) -> Objective:
    """The objective after its one-off set-up, if it has one (``prepare(executor)``, e.g. the soft references).

    The set-up runs on ``executor``, so a cluster does it in parallel; objectives without one come back as they are.
    """
    prepare = getattr(objective, "prepare", None)
    return prepare(executor) if callable(prepare) else objective


def per_profile_values(result: ObjectiveResult) -> Mapping[str, TosIndices]:
    return {profile.profile: profile.indices for profile in result.profiles}
