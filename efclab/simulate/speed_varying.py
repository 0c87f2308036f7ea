"""The speed-varying closed loop (speed ramp, delay study): one compiled step, run piecewise along a speed profile."""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from efclab.control.base import Strategy
from efclab.control.sensing import SensingChain
from efclab.control.strategies import NoControl
from efclab.control.variable_delay import VariableDelaySensing
from efclab.errors import InputError, SimulationDivergedError
from efclab.models.damper.base import DamperModel
from efclab.models.track import SpeedProfile, TrackIrregularity, track_input_series
from efclab.models.vehicle.full_vehicle import FullVehicle
from efclab.models.vehicle.speed_varying import speed_varying_vehicle
from efclab.simulate.conditions import (
    MINIMUM_SUBSTEPS,
    SUBSTEP_DEFLECTION_RATE_M_PER_S,
    condition_vehicle,
    read_only,
    seed_generators,
    stable_substeps,
    wheelset_distances_m,
)
from efclab.simulate.damper_choice import damper_key
from efclab.simulate.evaluation_settings import EvaluationSettings, check_strategy
from efclab.simulate.loop_cache import strategy_for

logger = logging.getLogger(__name__)


@dataclass
class _SpeedVaryingLoop:
    loop: Any
    simulator: Any
    vehicle: FullVehicle
    creep_slices: list[Any]
    # (profile, strategy name, damper, minimum speed in km/h, delay-line length): what the step rule and a rerun
    # with more substeps need (simulate_speed_profile)
    rule: tuple[str, str, DamperModel, float, int | None] | None = None


_SPEED_VARYING_CACHE: dict[tuple, _SpeedVaryingLoop] = {}


def speed_varying_loop(
    profile: str,
    strategy_name: str,
    damper: DamperModel,
    settings: EvaluationSettings,
    minimum_speed_km_per_h: float,
    maximum_delay_steps: int | None = None,
) -> _SpeedVaryingLoop:
    """The compiled closed loop for speed-varying runs on a profile (cached per process).

    ``minimum_speed_km_per_h``: the lowest speed the runs reach; the creep damping stiffens the equations as the
    speed falls (fastest eigenvalue about 1.8e4/v 1/s), so the RK4 substeps follow from it and from the damper at
    the evaluation's deflection rate (:func:`efclab.simulate.conditions.stable_substeps`; 3 at 10 km/h with the
    MR damper); :func:`simulate_speed_profile` checks each run against its peak deflection rate and reruns it with
    more substeps if needed. ``maximum_delay_steps``: None for no delay line, else the length of the
    :class:`VariableDelaySensing` line.

    The integrator is RK4 whatever ``settings.integrator`` says: here the creep damping, the stiff part that the
    exponential integrator takes exactly, varies with the speed and sits among the "dampers" (explicitly coupled
    there, it would be unstable at low speed).
    """
    from efclab.simulate.closed_loop import ClosedLoop, CompiledSimulator, SimulationSettings

    check_strategy(strategy_name)
    substeps = settings.substeps or max(
        MINIMUM_SUBSTEPS,
        stable_substeps(
            profile, minimum_speed_km_per_h, damper, settings.control_step_s, SUBSTEP_DEFLECTION_RATE_M_PER_S
        ),
    )
    key = (profile, strategy_name, damper_key(damper), settings.structure_key(), maximum_delay_steps, substeps)
    cached = _SPEED_VARYING_CACHE.get(key)
    if cached is not None:
        return cached
    # The matrices are built at a reference speed; only the creep damping depends on v, and it moves out.
    vehicle = condition_vehicle(profile, 80.0)
    plain, creep = speed_varying_vehicle(vehicle)
    count = vehicle.damper_count
    strategies: list[Strategy] = [strategy_for(strategy_name, settings) for _ in range(count)]
    sensing: list[Any] = [SensingChain(settings.sensing_settings()) for _ in range(count)]
    if maximum_delay_steps is not None:
        sensing = [VariableDelaySensing(chain, maximum_delay_steps) for chain in sensing]
    loop = ClosedLoop(
        plain,
        [damper] * count + list(creep),
        strategies + [NoControl() for _ in creep],
        sensing + [None] * len(creep),
        SimulationSettings(control_step_s=settings.control_step_s, substeps=substeps),
    )
    rule = (profile, strategy_name, damper, float(minimum_speed_km_per_h), maximum_delay_steps)
    entry = _SpeedVaryingLoop(loop, CompiledSimulator(loop), vehicle, loop.slices["damper"][count:], rule)
    if len(_SPEED_VARYING_CACHE) >= 16:
        _SPEED_VARYING_CACHE.pop(next(iter(_SPEED_VARYING_CACHE)))
    _SPEED_VARYING_CACHE[key] = entry
    return entry


def set_delay(entry: _SpeedVaryingLoop, state: np.ndarray, delay_steps: int) -> np.ndarray:
    """A copy of a closed-loop state with every :class:`VariableDelaySensing` tap set to ``delay_steps``."""
    state = np.array(state, dtype=float)
    lines = 0
    for chain, piece in zip(entry.loop.sensing, entry.loop.slices["sensing"], strict=True):
        if isinstance(chain, VariableDelaySensing):
            if not 0 <= delay_steps <= chain.maximum_delay_steps:
                raise InputError(f"delay of {delay_steps} steps outside the line's 0..{chain.maximum_delay_steps}")
            state[piece.start + chain.tap_index] = delay_steps
            lines += 1
    if delay_steps and not lines:
        raise InputError("this closed loop has no variable delay line")
    return state


def set_speed(entry: _SpeedVaryingLoop, state: np.ndarray, speed_m_per_s: float, acceleration_m_per_s2: float):
    """A copy of a closed-loop state with every creep element's speed and acceleration set."""
    state = np.array(state, dtype=float)
    for piece in entry.creep_slices:
        state[piece.start] = speed_m_per_s
        state[piece.start + 1] = acceleration_m_per_s2
    return state


def simulate_speed_profile(
    entry: _SpeedVaryingLoop,
    irregularity: TrackIrregularity,
    speed_profile: SpeedProfile,
    duration_s: float,
    outputs: Sequence[str],
    settings: EvaluationSettings,
    breaks_s: Sequence[float] = (),
    parameters: Mapping[str, float] | None = None,
    seed: int = 0,
    piece_s: float = 20.0,
    delay_steps: int = 0,
) -> dict[str, np.ndarray]:
    """Run a speed profile in pieces (memory stays small), keeping only ``outputs`` (and ``time_s``).

    The creep elements' acceleration is set at the start of each piece from the profile, so the profile must be
    linear in time within each piece: ``breaks_s`` lists the times where its slope changes. ``delay_steps`` sets
    the tap of a :class:`VariableDelaySensing` line.

    The step rule is checked afterwards, as an evaluation's (``full_vehicle_runs``): a run whose peak deflection
    rate needs more RK4 substeps than the loop has (x1.25 margin), or that diverged, is rerun with the substeps it
    needs (a diverged run: those of the damper's design velocity, at least twice as many); a run that still
    diverges raises :class:`SimulationDivergedError`. Not with ``settings.substeps`` fixed.
    """
    arguments = (irregularity, speed_profile, duration_s, outputs, settings, breaks_s, parameters, seed, piece_s)
    checked = entry.rule is not None and not settings.substeps
    try:
        values, peak = _run_pieces(entry, *arguments, delay_steps)
    except SimulationDivergedError:
        if not checked:
            raise
        values, peak = None, math.inf
    if not checked:
        return values
    profile, strategy_name, damper, minimum_speed, maximum_delay_steps = entry.rule
    substeps, dt = entry.loop.settings.substeps, settings.control_step_s
    if values is None:
        needed = max(2 * substeps, stable_substeps(profile, minimum_speed, damper, dt))
        reason = "the run diverged"
    else:
        needed = stable_substeps(profile, minimum_speed, damper, dt, 1.25 * peak)
        if needed <= substeps:
            return values
        reason = f"its peak deflection rate {peak:.3f} m/s exceeds what {substeps} substeps keep stable"
    logger.info("%s speed profile on %s: %s; rerun with %d substeps", strategy_name, profile, reason, needed)
    finer = speed_varying_loop(
        profile,
        strategy_name,
        damper,
        dataclasses.replace(settings, substeps=needed),
        minimum_speed,
        maximum_delay_steps,
    )
    return _run_pieces(finer, *arguments, delay_steps)[0]


@functools.lru_cache(maxsize=4)
def _shared_track(
    names: tuple[str, ...],
    distances: tuple[float, ...],
    irregularity: TrackIrregularity,
    speed_profile: SpeedProfile,
    steps: int,
    dt: float,
):
    """The track inputs of a speed profile, computed once per process and shared (read-only) by every run on it:
    the delay study's 11 delays and every strategy ride the same sinusoid at the same speeds (its synthesis was
    12 % of a full compare)."""
    return read_only(track_input_series(names, distances, irregularity, speed_profile, np.arange(steps + 1) * dt))


def _run_pieces(
    entry: _SpeedVaryingLoop,
    irregularity: TrackIrregularity,
    speed_profile: SpeedProfile,
    duration_s: float,
    outputs: Sequence[str],
    settings: EvaluationSettings,
    breaks_s: Sequence[float],
    parameters: Mapping[str, float] | None,
    seed: int,
    piece_s: float,
    delay_steps: int,
) -> tuple[dict[str, np.ndarray], float]:
    """The pieces of :func:`simulate_speed_profile`: the kept outputs and the peak |deflection rate| of the
    controllable dampers, m/s."""
    dt = settings.control_step_s
    total_steps = round(duration_s / dt)
    if total_steps < 1:
        raise InputError(f"duration {duration_s} s is shorter than one control step")
    time_s = np.arange(total_steps + 1) * dt
    names = tuple(entry.vehicle.track_input_names)
    distances = tuple(float(d) for d in wheelset_distances_m(entry.vehicle))
    try:
        track = _shared_track(names, distances, irregularity, speed_profile, total_steps, dt)
    except TypeError:  # an irregularity that is not hashable (a sampled one): not shared
        track = track_input_series(names, distances, irregularity, speed_profile, time_s)
    boundaries = sorted({0, total_steps, *(round(b / dt) for b in breaks_s if 0 < b < duration_s)})
    piece_steps = max(1, round(piece_s / dt))
    cuts = []
    for first, last in zip(boundaries[:-1], boundaries[1:], strict=True):
        cuts += list(range(first, last, piece_steps))
    cuts.append(total_steps)
    noise_rng = seed_generators(seed)[1] if settings.noise else None
    chain = SensingChain(settings.sensing_settings(include_noise=True)) if settings.noise else None
    count = entry.vehicle.damper_count
    creep_count = len(entry.creep_slices)
    kept: dict[str, list[np.ndarray]] = {name: [] for name in outputs}
    state = set_delay(entry, entry.loop.initial_state(), delay_steps)
    rates = [f"damper_{j + 1}_deflection_rate_m_per_s" for j in range(count)]
    peak = 0.0
    for first, last in zip(cuts[:-1], cuts[1:], strict=True):
        t0, t1 = first * dt, last * dt
        speed = float(speed_profile.speed_m_per_s(np.array([t0]))[0])
        middle = float(speed_profile.speed_m_per_s(np.array([0.5 * (t0 + t1)]))[0])
        acceleration = 2.0 * (middle - speed) / (t1 - t0)
        state = set_speed(entry, state, speed, acceleration)
        noise = None
        if chain is not None:
            samples = [chain.noise_sequence(noise_rng, last - first) for _ in range(count)]
            samples += [np.zeros((last - first, 4))] * creep_count
            noise = np.stack(samples, axis=1)
        result = entry.simulator.simulate(
            track.values[first : last + 1], noise=noise, parameters=parameters, initial_state=state, keep_states=False
        )
        for name in outputs:
            kept[name].append(result[name])
        peak = max([peak, *(float(np.max(np.abs(result[name]))) for name in rates)])
        state = result.final_state
    values = {name: np.concatenate(parts) for name, parts in kept.items()}
    values["time_s"] = time_s[:-1]
    values["speed_m_per_s"] = speed_profile.speed_m_per_s(time_s[:-1])
    return values, peak
