"""The compiled closed loops of this process, one per (strategy, damper, settings) and shared by every speed and
profile of one vehicle structure.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from efclab.control.sensing import SensingChain
from efclab.models.damper.base import DamperModel
from efclab.models.vehicle.full_vehicle import FullVehicle
from efclab.simulate.conditions import (
    MINIMUM_SUBSTEPS,
    SUBSTEP_DEFLECTION_RATE_M_PER_S,
    condition_vehicle,
    seed_generators,
    stable_substeps,
)
from efclab.simulate.damper_choice import damper_key
from efclab.simulate.evaluation_settings import EvaluationSettings, check_strategy


@dataclass
class _CompiledCondition:
    loop: Any
    simulator: Any
    vehicle: FullVehicle


# Closed loops kept per process (each holds a compiled library): the evaluations of one run use at most 28.
_CACHE_SIZE = 48


@dataclass(frozen=True, eq=False)
class _Keyed:
    """A value that is not hashable (a damper, the settings) carried through ``functools.lru_cache`` by its key."""

    value: Any
    key: Any

    def __hash__(self) -> int:
        return hash(self.key)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _Keyed) and self.key == other.key


def strategy_for(name: str, settings: EvaluationSettings):
    """The strategy object of a name, discretised for the control step."""
    from efclab.control.strategies import make_strategy

    check_strategy(name)
    if name == "efc":
        return make_strategy(name, sample_time_s=settings.control_step_s)
    return make_strategy(name)


def condition_substeps(profile: str, speed_km_per_h: float, damper: DamperModel, settings: EvaluationSettings) -> int:
    """Integration substeps per control step of a condition: the settings' own, else the stable rule's at the
    evaluations' design deflection rate, at least :data:`MINIMUM_SUBSTEPS` (each run is then checked against its
    own peak)."""
    return settings.substeps or max(
        MINIMUM_SUBSTEPS,
        stable_substeps(
            profile,
            speed_km_per_h,
            damper,
            settings.control_step_s,
            SUBSTEP_DEFLECTION_RATE_M_PER_S,
            settings.integrator,
        ),
    )


def compiled_condition(
    profile: str, speed_km_per_h: float, strategy_name: str, damper: DamperModel, settings: EvaluationSettings
) -> _CompiledCondition:
    """The closed loop of a condition and its compiled simulator, built once per process.

    The loops of one strategy, damper and settings share one symbolic step and one compiled library across
    speeds and wheel profiles (the vehicle's matrices are inputs of the code): only the first is built.
    """
    substeps = condition_substeps(profile, speed_km_per_h, damper, settings)
    return _condition(
        profile,
        float(speed_km_per_h),
        strategy_name,
        _Keyed(damper, damper_key(damper)),
        substeps,
        _Keyed(settings, settings.structure_key()),
    )


# The condition whose vehicle the first loop of a structure is built with; every condition's loop is then that
# loop with its own vehicle (ClosedLoop.with_vehicle: the vehicle's matrices are inputs of the one compiled step).
_REFERENCE_CONDITION = ("lm", 80.0)


@functools.lru_cache(maxsize=_CACHE_SIZE)
def _structure_loop(strategy_name: str, damper: _Keyed, substeps: int, settings: _Keyed):
    """The closed loop of a structure (strategy, damper, substeps, settings) on the reference condition."""
    from efclab.simulate.closed_loop import ClosedLoop

    vehicle = condition_vehicle(*_REFERENCE_CONDITION)
    count = vehicle.damper_count
    return ClosedLoop(
        vehicle,
        [damper.value] * count,
        [strategy_for(strategy_name, settings.value) for _ in range(count)],
        [SensingChain(settings.value.sensing_settings()) for _ in range(count)],
        settings.value.simulation_settings(substeps),
    )


@functools.lru_cache(maxsize=_CACHE_SIZE)
def _condition(
    profile: str, speed_km_per_h: float, strategy_name: str, damper: _Keyed, substeps: int, settings: _Keyed
) -> _CompiledCondition:
    from efclab.simulate.closed_loop import CompiledSimulator

    vehicle = condition_vehicle(profile, speed_km_per_h)
    loop = _structure_loop(strategy_name, damper, substeps, settings).with_vehicle(vehicle)
    return _CompiledCondition(loop=loop, simulator=CompiledSimulator(loop), vehicle=vehicle)


def clear_cache() -> None:
    """Forget the compiled closed loops of this process (the disk cache of compiled code stays)."""
    _condition.cache_clear()
    _structure_loop.cache_clear()


def measurement_noise(loop, seed: int, steps: int, settings: EvaluationSettings) -> np.ndarray | None:
    """steps x dampers x 4 noise samples from the seed's noise generator, or None without noise."""
    if not settings.noise:
        return None
    _, noise_rng = seed_generators(seed)
    chain = SensingChain(settings.sensing_settings(include_noise=True))
    return np.stack([chain.noise_sequence(noise_rng, steps) for _ in range(loop.vehicle.damper_count)], axis=1)
