"""The compiled closed loops of this process, one per (strategy, damper, settings) and shared by every speed and
profile of one vehicle structure.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any

import numpy as np

from efclab.control.sensing import SensingChain
from efclab.models.damper.base import DamperModel
from efclab.models.vehicle.full_vehicle import FullVehicle
from efclab.simulate.conditions import (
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


_CACHE: dict[tuple, _CompiledCondition] = {}


_TEMPLATES: dict[tuple, Any] = {}  # one built loop per structure (strategy, damper, substeps, settings)


_CACHE_LOCK = threading.Lock()


_CACHE_SIZE = 48


def strategy_for(name: str, settings: EvaluationSettings):
    """The strategy object of a name, discretised for the control step."""
    from efclab.control.strategies import make_strategy

    check_strategy(name)
    if name == "efc":
        return make_strategy(name, sample_time_s=settings.control_step_s)
    return make_strategy(name)


def compiled_condition(
    profile: str, speed_km_per_h: float, strategy_name: str, damper: DamperModel, settings: EvaluationSettings
) -> _CompiledCondition:
    """The closed loop of a condition and its compiled simulator, built once per process.

    The loops of one strategy, damper and settings share one symbolic step and one compiled library across
    speeds and wheel profiles (the vehicle's matrices are inputs of the code): only the first is built.
    """
    from efclab.simulate.closed_loop import ClosedLoop, CompiledSimulator

    vehicle = condition_vehicle(profile, float(speed_km_per_h))
    substeps = settings.substeps or stable_substeps(
        profile,
        speed_km_per_h,
        damper,
        settings.control_step_s,
        SUBSTEP_DEFLECTION_RATE_M_PER_S,
        settings.integrator,
    )
    structure = (strategy_name, damper_key(damper), substeps, settings.structure_key())
    key = (profile, float(speed_km_per_h), *structure)
    with _CACHE_LOCK:
        cached = _CACHE.get(key)
        template = _TEMPLATES.get(structure)
    if cached is not None:
        return cached
    if template is not None:
        loop = template.with_vehicle(vehicle)
    else:
        count = vehicle.damper_count
        sensing = settings.sensing_settings()
        loop = ClosedLoop(
            vehicle,
            [damper] * count,
            [strategy_for(strategy_name, settings) for _ in range(count)],
            [SensingChain(sensing) for _ in range(count)],
            settings.simulation_settings(substeps),
        )
    entry = _CompiledCondition(loop=loop, simulator=CompiledSimulator(loop), vehicle=vehicle)
    with _CACHE_LOCK:
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = entry
        if len(_TEMPLATES) >= _CACHE_SIZE:
            _TEMPLATES.pop(next(iter(_TEMPLATES)))
        _TEMPLATES.setdefault(structure, loop)
    return entry


def clear_cache() -> None:
    """Forget the compiled closed loops of this process (the disk cache of compiled code stays)."""
    with _CACHE_LOCK:
        _CACHE.clear()
        _TEMPLATES.clear()


def measurement_noise(loop, seed: int, steps: int, settings: EvaluationSettings) -> np.ndarray | None:
    """steps x dampers x 4 noise samples from the seed's noise generator, or None without noise."""
    if not settings.noise:
        return None
    _, noise_rng = seed_generators(seed)
    chain = SensingChain(settings.sensing_settings(include_noise=True))
    return np.stack([chain.noise_sequence(noise_rng, steps) for _ in range(loop.vehicle.damper_count)], axis=1)
