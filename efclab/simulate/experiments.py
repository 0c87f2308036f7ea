"""Full-vehicle experiments beyond the index table: speed ramp (Fig. 12), delay study (Fig. 13), the per-condition
signals of Figs. 18-19 (moving-window Sperling, spectra, time histories), and the ``efclab compare`` bundle.

Speed-varying runs. The full-vehicle matrices depend on the speed only through the creep damping, which is
diagonal in the wheelset coordinates and proportional to 1/v (C_creep = diag(2 f22, 2 f11 b^2)/v). For a run whose
speed changes, :func:`speed_varying_loop` moves that damping out of C into eight :class:`CreepDamping` elements
(one per wheelset lateral and yaw coordinate) whose state carries the speed and its rate (dv/dt = a, da/dt = 0):
the closed loop is then exactly the constant-speed one at every instant, one compiled step serves every speed
profile (the speed is part of the initial state), and a test checks it against the constant-speed model.

Speed ramp (paper section 5.3.2): the 10 m / 4 mm alignment sinusoid, the speed rising at the paper's rate
(0 -> 140 km/h over 1000 s). Linear creep damping grows without bound as v -> 0 (and with it the stiffness of the
equations), so the run starts at ``start_speed_km_per_h`` (10 km/h: 0.28 Hz excitation, below every carbody mode),
holds it for a lead-in, then ramps at the paper's rate to 140 km/h. Output every 1 s: the RMS front-floor lateral
acceleration over a 10 s window and the envelopes of the carbody yaw and roll angular accelerations (the largest
|value| within one excitation period around the window centre). The model has no carbody pitch (a lateral
model), so there is no pitch envelope.

Delay study (Fig. 13): the same sinusoid, 100 s speed sweeps 30 -> 50 and 80 -> 100 km/h after a lead-in at the
start speed, an extra control delay of 0-100 ms, RMS front-floor lateral acceleration over the sweep. The delay is
a tapped delay line on the four measured signals after the sensing chain (:class:`VariableDelaySensing`), so
the strategy and the damper's force-to-command conversion both see the delayed signals, as with the sensing
chain's own delay; its tap is a constant entry of the state, set per run, so one compiled step per strategy
serves every delay, and it equals the sensing chain's fixed delay (tested).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from efclab.backend import Operations
from efclab.control.base import Strategy, StrategyOutput
from efclab.control.sensing import SensingChain
from efclab.errors import InputError
from efclab.models.damper.base import DamperModel, Demand, Measurement
from efclab.models.track import SinusoidalIrregularity, SpeedProfile, TrackIrregularity, track_input_series
from efclab.models.vehicle.base import LinearVehicle
from efclab.models.vehicle.full_vehicle import FullVehicle
from efclab.simulate.evaluation import (
    FRONT_FLOOR_ACCELERATION,
    STRATEGY_ORDER,
    EvaluationRun,
    EvaluationSettings,
    FadedIrregularity,
    IndexTable,
    check_condition,
    check_strategy,
    condition_vehicle,
    damper_key,
    load_damper,
    run_evaluation,
    seed_generators,
    stable_substeps,
    strategy_for,
    wheelset_distances_m,
)

logger = logging.getLogger(__name__)

YAW_ACCELERATION = "carbody_yaw_acceleration_rad_per_s2"
ROLL_ACCELERATION = "carbody_roll_acceleration_rad_per_s2"


# --------------------------------------------------------------------------------------------------------------
# Speed-varying closed loop


@dataclass(frozen=True)
class CreepDamping(DamperModel):
    """The speed-dependent creep damping of one wheelset coordinate as a damper element: F = c_ref v_ref / v * rate.

    State: (v, a), the running speed in m/s and its rate in m/s^2, integrated with the vehicle (dv/dt = a). The
    "deflection" is the wheelset's lateral displacement (force in N) or yaw angle (moment in N*m). It takes no
    command.

    Attributes
    ----------
    reference_coefficient : creep damping at the reference speed, N*s/m or N*m*s/rad
    reference_speed_m_per_s : the speed it was computed for, m/s
    """

    command_name: ClassVar[str] = "unused"

    reference_coefficient: float
    reference_speed_m_per_s: float

    @property
    def state_size(self) -> int:
        return 2

    def initial_state(self) -> np.ndarray:
        return np.array([self.reference_speed_m_per_s, 0.0])

    def derivative(self, operations: Operations, state: Any, deflection: Any, deflection_rate: Any, command: Any):
        return operations.vertcat(state[1], 0.0 * state[1])

    def force(self, operations: Operations, state: Any, deflection: Any, deflection_rate: Any, command: Any) -> Any:
        return self.reference_coefficient * self.reference_speed_m_per_s / state[0] * deflection_rate

    def command_for(self, operations: Operations, demand: Demand, value: Any, measurement: Measurement) -> Any:
        return 0.0 * value

    def passive_command(self, level: float) -> float:
        return 0.0


class NoControl(Strategy):
    """The placeholder controller of a :class:`CreepDamping` element (it takes no command)."""

    name: ClassVar[str] = "none"
    demand: ClassVar[Demand] = Demand.LEVEL

    def step(self, operations: Operations, state: Any, measurement: Measurement) -> StrategyOutput:
        return StrategyOutput(state=state, value=0.0 * measurement.deflection)


def speed_varying_vehicle(vehicle: FullVehicle) -> tuple[LinearVehicle, list[CreepDamping]]:
    """The vehicle without its creep damping, and the creep damping as one element per wheelset coordinate.

    Rows 1..d of the returned vehicle's dampers are the vehicle's controllable dampers; the creep elements follow
    (their "mount" outputs are their own coordinate).
    """
    creep = np.asarray(vehicle.damping_creep, dtype=float)
    off_diagonal = creep - np.diag(np.diag(creep))
    if np.any(off_diagonal != 0.0):
        raise ValueError("speed_varying_vehicle: the creep damping is expected to be diagonal")
    indices = [int(i) for i in np.nonzero(np.diag(creep))[0]]
    rows = np.zeros((len(indices), vehicle.size))
    for row, index in enumerate(indices):
        rows[row, index] = 1.0
    elements = [CreepDamping(float(creep[i, i]), float(vehicle.speed_m_per_s)) for i in indices]
    plain = LinearVehicle(
        coordinate_names=vehicle.coordinate_names,
        mass=vehicle.mass,
        damping=np.asarray(vehicle.damping_dissipative, dtype=float),
        stiffness=vehicle.stiffness,
        track_input_names=vehicle.track_input_names,
        track_input_delays_s=vehicle.track_input_delays_s,
        track_stiffness=vehicle.track_stiffness,
        track_damping=vehicle.track_damping,
        damper_deflection=np.vstack([vehicle.damper_deflection, rows]),
        # The creep elements have no carbody mount; their own coordinate stands in (an all-zero row would make
        # the compiled step's output structurally sparse, which the simulator's dense buffers do not expect).
        carbody_mount=np.vstack([vehicle.carbody_mount, rows]),
        speed_m_per_s=vehicle.speed_m_per_s,
        outputs=dict(vehicle.outputs),
    )
    return plain, elements


# --------------------------------------------------------------------------------------------------------------
# Extra delay whose length is part of the state


class VariableDelaySensing:
    """The sensing chain followed by a tapped delay line whose tap is a constant entry of its state.

    The line holds ``maximum_delay_steps`` past samples of each of the four signals; the tap (0 .. maximum, set in
    the initial state with :func:`set_delay`) chooses how old a sample the controller and the damper's
    command_for see. So one compiled step serves every delay, and with the tap at D it equals
    ``SensingChain(SensingSettings(delay_s=D*dt))``: filled with the first sample at the start (the steady
    state), the sample from D steps ago afterwards (tested). State: the chain's, the tap, a started flag, then
    per signal the samples from 1 .. maximum steps ago.

    Parameters
    ----------
    chain : noise and filter (its own delay should be 0)
    maximum_delay_steps : length of the line, control steps
    """

    def __init__(self, chain: SensingChain, maximum_delay_steps: int):
        if not (isinstance(maximum_delay_steps, int) and maximum_delay_steps >= 0):
            raise ValueError(
                f"VariableDelaySensing: maximum_delay_steps must be an integer >= 0, got {maximum_delay_steps}"
            )
        self.chain = chain
        self.maximum_delay_steps = maximum_delay_steps

    @property
    def state_size(self) -> int:
        return int(self.chain.state_size) + 2 + 4 * self.maximum_delay_steps

    @property
    def tap_index(self) -> int:
        """Position of the tap within this chain's state."""
        return int(self.chain.state_size)

    def initial_state(self) -> np.ndarray:
        return np.concatenate([self.chain.initial_state(), np.zeros(2 + 4 * self.maximum_delay_steps)])

    def step(self, operations: Operations, state: Any, measurement: Measurement, noise: Any = None):
        size = int(self.chain.state_size)
        chain_state, measured = self.chain.step(operations, state[:size], measurement, noise)
        tap = state[size]
        started = state[size + 1] > 0.5
        length = self.maximum_delay_steps
        # tap weights: 1 for the chosen age, 0 elsewhere (an exact selection, no interpolation)
        weights = [operations.if_else(operations.fabs(tap - age) < 0.5, 1.0, 0.0) for age in range(length + 1)]
        signals = [
            measured.carbody_acceleration,
            measured.carbody_velocity,
            measured.deflection,
            measured.deflection_rate,
        ]
        delayed, registers = [], []
        for index, signal in enumerate(signals):
            start = size + 2 + index * length
            history = [operations.if_else(started, state[start + age], signal) for age in range(length)]
            samples = [signal, *history]  # samples[age]: the value from `age` steps ago
            value = weights[0] * samples[0]
            for age in range(1, length + 1):
                value = value + weights[age] * samples[age]
            delayed.append(value)
            registers += [signal, *history[:-1]] if length else []
        parts = [chain_state] if size else []
        next_state = operations.vertcat(*parts, tap, 1.0 + 0.0 * tap, *registers)
        return next_state, Measurement(*delayed)


# --------------------------------------------------------------------------------------------------------------
# Speed profiles and piecewise simulation


@dataclass(frozen=True)
class HeldRamp(SpeedProfile):
    """A constant ``start_speed`` for ``hold_s``, then a linear ramp to ``end_speed`` over ``ramp_s``, then constant.

    Attributes
    ----------
    start_speed, end_speed : m/s (> 0)
    hold_s, ramp_s : s
    """

    start_speed: float
    end_speed: float
    hold_s: float
    ramp_s: float

    def __post_init__(self) -> None:
        if not (self.start_speed > 0 and self.end_speed > 0 and self.hold_s >= 0 and self.ramp_s > 0):
            raise InputError("a held speed ramp needs positive speeds, hold >= 0 and ramp > 0")

    @property
    def acceleration_m_per_s2(self) -> float:
        return (self.end_speed - self.start_speed) / self.ramp_s

    def speed_m_per_s(self, time_s):
        ramp_time = np.clip(np.asarray(time_s, dtype=float) - self.hold_s, 0.0, self.ramp_s)
        return self.start_speed + self.acceleration_m_per_s2 * ramp_time

    def distance_m(self, time_s):
        time = np.asarray(time_s, dtype=float)
        ramp_time = np.clip(time - self.hold_s, 0.0, self.ramp_s)
        after = np.clip(time - self.hold_s - self.ramp_s, 0.0, None)
        return (
            self.start_speed * np.minimum(time, self.hold_s)
            + self.start_speed * ramp_time
            + 0.5 * self.acceleration_m_per_s2 * ramp_time**2
            + self.end_speed * after
        )


@dataclass
class _SpeedVaryingLoop:
    loop: Any
    simulator: Any
    vehicle: FullVehicle
    creep_slices: list[Any]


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
    speed falls (fastest eigenvalue about 1.8e4/v 1/s), so the RK4 substeps follow from it
    (:func:`efclab.simulate.evaluation.stable_substeps`; 4 at 10 km/h). ``maximum_delay_steps``: None for no delay
    line, else the length of the :class:`VariableDelaySensing` line.
    """
    from efclab.simulate.closed_loop import ClosedLoop, CompiledSimulator, SimulationSettings

    check_strategy(strategy_name)
    substeps = settings.substeps or stable_substeps(profile, minimum_speed_km_per_h, damper, settings.control_step_s)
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
    entry = _SpeedVaryingLoop(loop, CompiledSimulator(loop), vehicle, loop.slices["damper"][count:])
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
    """
    dt = settings.control_step_s
    total_steps = round(duration_s / dt)
    if total_steps < 1:
        raise InputError(f"duration {duration_s} s is shorter than one control step")
    time_s = np.arange(total_steps + 1) * dt
    track = track_input_series(
        tuple(entry.vehicle.track_input_names),
        wheelset_distances_m(entry.vehicle),
        irregularity,
        speed_profile,
        time_s,
    )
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
            track.values[first : last + 1], noise=noise, parameters=parameters, initial_state=state
        )
        for name in outputs:
            kept[name].append(result[name])
        state = result.final_state
    values = {name: np.concatenate(parts) for name, parts in kept.items()}
    values["time_s"] = time_s[:-1]
    values["speed_m_per_s"] = speed_profile.speed_m_per_s(time_s[:-1])
    return values


# --------------------------------------------------------------------------------------------------------------
# Speed ramp (Fig. 12)


@dataclass(frozen=True)
class SpeedRampSettings:
    """The speed ramp of Fig. 12 (km/h, s).

    Attributes
    ----------
    profile : wheel profile (the paper does not say; the new LM wheel by default)
    start_speed_km_per_h : first simulated speed (the linear creep model stiffens without bound as v -> 0)
    end_speed_km_per_h : last speed (paper 140)
    paper_ramp_s : time the paper takes from 0 to end_speed (1000 s): fixes the rate, 0.0389 m/s^2
    hold_s : lead-in at the start speed, s
    window_s, step_s : RMS window and its step (paper 10 s and 1 s)
    wavelength_m, amplitude_m : the alignment sinusoid (paper 10 m, 4 mm)
    fade_in_s : the sinusoid fades in over this time at the start speed
    """

    profile: str = "lm"
    start_speed_km_per_h: float = 10.0
    end_speed_km_per_h: float = 140.0
    paper_ramp_s: float = 1000.0
    hold_s: float = 20.0
    window_s: float = 10.0
    step_s: float = 1.0
    wavelength_m: float = 10.0
    amplitude_m: float = 0.004
    fade_in_s: float = 5.0

    def __post_init__(self) -> None:
        if not (0 < self.start_speed_km_per_h < self.end_speed_km_per_h):
            raise ValueError("SpeedRampSettings: need 0 < start speed < end speed")
        for name in ("paper_ramp_s", "window_s", "step_s", "wavelength_m", "amplitude_m"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"SpeedRampSettings.{name} must be positive")
        if not (0 <= self.fade_in_s <= self.hold_s):
            raise ValueError("SpeedRampSettings: need 0 <= fade_in_s <= hold_s")

    @property
    def ramp_s(self) -> float:
        return self.paper_ramp_s * (self.end_speed_km_per_h - self.start_speed_km_per_h) / self.end_speed_km_per_h

    def speed_profile(self) -> HeldRamp:
        return HeldRamp(self.start_speed_km_per_h / 3.6, self.end_speed_km_per_h / 3.6, self.hold_s, self.ramp_s)


def sinusoid_track(wavelength_m: float, amplitude_m: float, fade_length_m: float) -> FadedIrregularity:
    return FadedIrregularity(SinusoidalIrregularity(wavelength_m, amplitude_m, 0.0), 0.0, fade_length_m)


def excitation_period_envelope(values: np.ndarray, time_s: np.ndarray, period_s: np.ndarray, centres_s) -> np.ndarray:
    """max |values| within one period (``period_s`` at each centre) around each centre time."""
    magnitude = np.abs(values)
    dt = time_s[1] - time_s[0]
    result = np.empty(len(centres_s))
    for index, (centre, period) in enumerate(zip(centres_s, period_s, strict=True)):
        first = max(0, round((centre - 0.5 * period - time_s[0]) / dt))
        last = min(magnitude.size, round((centre + 0.5 * period - time_s[0]) / dt) + 1)
        result[index] = float(np.max(magnitude[first:last]))
    return result


def speed_ramp(
    strategy_names: Sequence[str] = STRATEGY_ORDER,
    ramp: SpeedRampSettings | None = None,
    damper: DamperModel | None = None,
    settings: EvaluationSettings | None = None,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
):
    """Fig. 12: per strategy and 1 s step, the speed, the RMS front-floor acceleration over the 10 s window and the
    carbody yaw and roll angular-acceleration envelopes. Returns a DataFrame in compare/speed_ramp.csv's format."""
    import pandas

    ramp = ramp if ramp is not None else SpeedRampSettings()
    settings = settings if settings is not None else EvaluationSettings()
    damper = damper if damper is not None else load_damper(None)
    check_condition(ramp.profile, ramp.end_speed_km_per_h)
    profile = ramp.speed_profile()
    duration = ramp.hold_s + ramp.ramp_s
    track = sinusoid_track(ramp.wavelength_m, ramp.amplitude_m, profile.start_speed * ramp.fade_in_s)
    frames = []
    for index, name in enumerate(strategy_names):
        entry = speed_varying_loop(ramp.profile, name, damper, settings, ramp.start_speed_km_per_h)
        values = simulate_speed_profile(
            entry,
            track,
            profile,
            duration,
            (FRONT_FLOOR_ACCELERATION, YAW_ACCELERATION, ROLL_ACCELERATION),
            settings,
            breaks_s=(ramp.hold_s,),
            seed=seed,
        )
        time = values["time_s"]
        dt = settings.control_step_s
        half = 0.5 * ramp.window_s
        centres = np.arange(ramp.hold_s + half, duration - half + 1e-9, ramp.step_s)
        acceleration = values[FRONT_FLOOR_ACCELERATION]
        squares = np.concatenate([[0.0], np.cumsum(acceleration**2)])
        first = np.round((centres - half) / dt).astype(int)
        last = np.round((centres + half) / dt).astype(int)
        rms_values = np.sqrt((squares[last] - squares[first]) / (last - first))
        speeds = profile.speed_m_per_s(centres)
        periods = ramp.wavelength_m / speeds
        frames.append(
            pandas.DataFrame(
                {
                    "strategy": name,
                    "speed_km_per_h": 3.6 * speeds,
                    "acceleration_rms_m_per_s2": rms_values,
                    "yaw_envelope_rad_per_s2": excitation_period_envelope(
                        values[YAW_ACCELERATION], time, periods, centres
                    ),
                    "roll_envelope_rad_per_s2": excitation_period_envelope(
                        values[ROLL_ACCELERATION], time, periods, centres
                    ),
                }
            )
        )
        if progress is not None:
            progress(index + 1, len(strategy_names))
    return pandas.concat(frames, ignore_index=True)


# --------------------------------------------------------------------------------------------------------------
# Delay study (Fig. 13)


@dataclass(frozen=True)
class DelayStudySettings:
    """The delay study of Fig. 13.

    Attributes
    ----------
    profile : wheel profile (the paper does not say; the new LM wheel by default)
    delays_ms : extra control delays, ms (whole control steps)
    speed_ranges_km_per_h : speed sweeps (paper 30-50 and 80-100 km/h)
    sweep_s : duration of each sweep, s (paper 100 s)
    hold_s : lead-in at the start speed, s
    wavelength_m, amplitude_m : the alignment sinusoid (paper 10 m, 4 mm)
    fade_in_s : the sinusoid fades in over this time during the lead-in
    """

    profile: str = "lm"
    delays_ms: tuple[float, ...] = tuple(float(d) for d in range(0, 101, 10))
    speed_ranges_km_per_h: tuple[tuple[float, float], ...] = ((30.0, 50.0), (80.0, 100.0))
    sweep_s: float = 100.0
    hold_s: float = 20.0
    wavelength_m: float = 10.0
    amplitude_m: float = 0.004
    fade_in_s: float = 5.0

    def __post_init__(self) -> None:
        if not self.delays_ms or min(self.delays_ms) < 0:
            raise ValueError("DelayStudySettings.delays_ms must be a non-empty list of delays >= 0")
        if not self.speed_ranges_km_per_h or any(not (0 < a <= b) for a, b in self.speed_ranges_km_per_h):
            raise ValueError("DelayStudySettings: each speed range needs 0 < start <= end")
        if not (self.sweep_s > 0 and 0 <= self.fade_in_s <= self.hold_s):
            raise ValueError("DelayStudySettings: need sweep_s > 0 and 0 <= fade_in_s <= hold_s")

    def delay_steps(self, control_step_s: float) -> tuple[int, ...]:
        steps = []
        for delay in self.delays_ms:
            count = delay * 1e-3 / control_step_s
            if abs(count - round(count)) > 1e-6:
                raise ValueError(f"delay {delay} ms is not a whole number of control steps of {control_step_s} s")
            steps.append(round(count))
        return tuple(steps)


def range_label(speed_range: tuple[float, float]) -> str:
    return f"{speed_range[0]:g}-{speed_range[1]:g}"


def delay_run(
    entry: _SpeedVaryingLoop,
    speed_range: tuple[float, float],
    delay_steps: int,
    study: DelayStudySettings,
    settings: EvaluationSettings,
    seed: int = 0,
    parameters: Mapping[str, float] | None = None,
) -> float:
    """RMS front-floor lateral acceleration over one sweep with one extra delay, m/s^2."""
    profile = HeldRamp(speed_range[0] / 3.6, speed_range[1] / 3.6, study.hold_s, study.sweep_s)
    track = sinusoid_track(study.wavelength_m, study.amplitude_m, profile.start_speed * study.fade_in_s)
    result = simulate_speed_profile(
        entry,
        track,
        profile,
        study.hold_s + study.sweep_s,
        (FRONT_FLOOR_ACCELERATION,),
        settings,
        breaks_s=(study.hold_s,),
        parameters=parameters,
        seed=seed,
        delay_steps=delay_steps,
    )
    sweep = result["time_s"] >= study.hold_s - 1e-9
    return float(np.sqrt(np.mean(result[FRONT_FLOOR_ACCELERATION][sweep] ** 2)))


def delay_study(
    strategy_names: Sequence[str] = STRATEGY_ORDER,
    study: DelayStudySettings | None = None,
    damper: DamperModel | None = None,
    settings: EvaluationSettings | None = None,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
):
    """Fig. 13: RMS front-floor acceleration per strategy, speed range and extra delay (compare/delay.csv)."""
    import pandas

    study = study if study is not None else DelayStudySettings()
    settings = settings if settings is not None else EvaluationSettings()
    damper = damper if damper is not None else load_damper(None)
    for speed_range in study.speed_ranges_km_per_h:
        check_condition(study.profile, speed_range[1])
    steps = study.delay_steps(settings.control_step_s)
    rows = []
    total = len(strategy_names) * len(study.speed_ranges_km_per_h) * len(steps)
    for name in strategy_names:
        lowest = min(speed_range[0] for speed_range in study.speed_ranges_km_per_h)
        entry = speed_varying_loop(study.profile, name, damper, settings, lowest, maximum_delay_steps=max(steps))
        for speed_range in study.speed_ranges_km_per_h:
            for delay_ms, delay_steps in zip(study.delays_ms, steps, strict=True):
                rows.append(
                    {
                        "strategy": name,
                        "speed_range_km_per_h": range_label(speed_range),
                        "delay_ms": float(delay_ms),
                        "acceleration_rms_m_per_s2": delay_run(entry, speed_range, delay_steps, study, settings, seed),
                    }
                )
                if progress is not None:
                    progress(len(rows), total)
    return pandas.DataFrame(rows, columns=["strategy", "speed_range_km_per_h", "delay_ms", "acceleration_rms_m_per_s2"])


# --------------------------------------------------------------------------------------------------------------
# Per-condition signals (Figs. 18, 19)


@dataclass(frozen=True)
class SignalSettings:
    """What is kept of each condition's run for Figs. 18-19.

    Attributes
    ----------
    moving_window_s, moving_step_s : the moving-window Sperling index (paper 4 s; step 0.5 s)
    spectrum_maximum_Hz : highest frequency written to the spectra
    time_history_rate_Hz : sample rate of the written time histories (every n-th sample of the 1 kHz record)
    """

    moving_window_s: float = 4.0
    moving_step_s: float = 0.5
    spectrum_maximum_Hz: float = 10.0
    time_history_rate_Hz: float = 200.0


def condition_signals(run: EvaluationRun, signals: SignalSettings | None = None) -> dict[str, Any]:
    """Moving Sperling (time_s, sperling), amplitude spectrum (frequency_Hz, amplitude_m_per_s2) and the
    decimated time history (time_s, acceleration_m_per_s2) of the front-floor lateral acceleration."""
    import pandas

    from efclab.metrics.spectra import amplitude_spectrum
    from efclab.metrics.sperling import moving_sperling

    signals = signals if signals is not None else SignalSettings()
    acceleration = run.evaluated(FRONT_FLOOR_ACCELERATION)
    rate = 1.0 / run.settings.control_step_s
    moving = moving_sperling(acceleration, rate, window_s=signals.moving_window_s, step_s=signals.moving_step_s)
    spectrum_values = amplitude_spectrum(acceleration, rate)
    keep = (spectrum_values.frequency_Hz > 0) & (spectrum_values.frequency_Hz <= signals.spectrum_maximum_Hz)
    every = max(1, round(rate / signals.time_history_rate_Hz))
    labels = {
        "profile": run.indices.profile,
        "speed_km_per_h": run.indices.speed_km_per_h,
        "strategy": run.indices.strategy,
    }
    return {
        "moving_sperling": pandas.DataFrame({**labels, "time_s": moving.centre_time_s, "sperling": moving.sperling}),
        "spectra": pandas.DataFrame(
            {
                **labels,
                "frequency_Hz": spectrum_values.frequency_Hz[keep],
                "amplitude_m_per_s2": spectrum_values.amplitude[keep],
            }
        ),
        "time_histories": pandas.DataFrame(
            {**labels, "time_s": run.evaluated_time_s[::every], "acceleration_m_per_s2": acceleration[::every]}
        ),
    }


# --------------------------------------------------------------------------------------------------------------
# The bundle of `efclab compare`


@dataclass(frozen=True)
class CompareSettings:
    """Everything ``efclab compare`` computes.

    Attributes
    ----------
    conditions : (profile, speed km/h) pairs of the index table
    strategies : strategy names
    seed : irregularity (and noise) seed of the table, the same track for every strategy per condition
    evaluation : settings of each table run
    signals : what is kept for Figs. 18-19
    ramp : speed ramp settings, or None to skip it
    delay : delay study settings, or None to skip it
    table_seeds : seeds of the index table over several tracks (:func:`seed_table`: indices_by_seed.csv,
        indices_mean.csv, rankings.csv); () for none
    """

    conditions: tuple[tuple[str, float], ...]
    strategies: tuple[str, ...]
    seed: int
    evaluation: EvaluationSettings
    signals: SignalSettings
    ramp: SpeedRampSettings | None
    delay: DelayStudySettings | None
    table_seeds: tuple[int, ...] = ()

    @classmethod
    def paper(
        cls, seed: int = 0, strategies: Sequence[str] = STRATEGY_ORDER, evaluation: EvaluationSettings | None = None
    ) -> CompareSettings:
        """The paper's work: 20 s evaluations, the 1000 s ramp, delays 0-100 ms in 10 ms steps over 100 s sweeps."""
        from efclab.simulate.evaluation import PAPER_CONDITIONS

        return cls(
            PAPER_CONDITIONS,
            tuple(strategies),
            seed,
            evaluation if evaluation is not None else EvaluationSettings(),
            SignalSettings(),
            SpeedRampSettings(),
            DelayStudySettings(),
        )

    @classmethod
    def quick(
        cls, seed: int = 0, strategies: Sequence[str] = STRATEGY_ORDER, evaluation: EvaluationSettings | None = None
    ) -> CompareSettings:
        """Reduced: 10 s evaluations, the ramp 5x faster (200 s from 0 to 140 km/h), the delay study at 0-100 ms in
        20 ms steps over 20 s sweeps."""
        from efclab.simulate.evaluation import PAPER_CONDITIONS

        evaluation = evaluation if evaluation is not None else EvaluationSettings()
        return cls(
            PAPER_CONDITIONS,
            tuple(strategies),
            seed,
            dataclasses.replace(evaluation, duration_s=10.0),
            SignalSettings(),
            SpeedRampSettings(paper_ramp_s=200.0, hold_s=10.0),
            DelayStudySettings(delays_ms=(0.0, 20.0, 40.0, 60.0, 80.0, 100.0), sweep_s=20.0, hold_s=10.0),
        )

    def as_dict(self) -> dict[str, Any]:
        return {
            "conditions": [list(condition) for condition in self.conditions],
            "strategies": list(self.strategies),
            "seed": self.seed,
            "evaluation": self.evaluation.as_dict(),
            "signals": dataclasses.asdict(self.signals),
            "ramp": dataclasses.asdict(self.ramp) if self.ramp else None,
            "delay": dataclasses.asdict(self.delay) if self.delay else None,
            "table_seeds": list(self.table_seeds),
        }


@dataclass(frozen=True)
class CompareResult:
    """The tables and curves of ``efclab compare`` (each a DataFrame in its compare/*.csv format, or None)."""

    table: IndexTable
    moving_sperling: Any
    spectra: Any
    time_histories: Any
    speed_ramp: Any
    delay: Any
    seed_table: Any = None


def run_compare(
    settings: CompareSettings, damper: DamperModel | None = None, progress: Callable[[str], None] | None = None
) -> CompareResult:
    """The index table with its signals, then the speed ramp and the delay study."""
    import pandas

    damper = damper if damper is not None else load_damper(None)
    for profile, speed in settings.conditions:
        check_condition(profile, speed)
    for name in settings.strategies:
        check_strategy(name)
    rows, parts = [], {"moving_sperling": [], "spectra": [], "time_histories": []}
    total = len(settings.conditions) * len(settings.strategies)
    for profile, speed in settings.conditions:
        for name in settings.strategies:
            run = run_evaluation(profile, speed, name, None, settings.seed, damper, settings.evaluation)
            rows.append(run.indices)
            for key, frame in condition_signals(run, settings.signals).items():
                parts[key].append(frame)
            if progress is not None:
                progress(f"table {len(rows)}/{total}")
    speed_ramp_frame = None
    if settings.ramp is not None:
        speed_ramp_frame = speed_ramp(
            settings.strategies,
            settings.ramp,
            damper,
            settings.evaluation,
            settings.seed,
            progress=(lambda done, count: progress(f"speed ramp {done}/{count}")) if progress else None,
        )
    delay_frame = None
    if settings.delay is not None:
        delay_frame = delay_study(
            settings.strategies,
            settings.delay,
            damper,
            settings.evaluation,
            settings.seed,
            progress=(lambda done, count: progress(f"delay study {done}/{count}")) if progress else None,
        )
    seeds_frame = None
    if settings.table_seeds:
        seeds_frame = seed_table(
            settings.conditions,
            settings.strategies,
            settings.table_seeds,
            damper,
            settings.evaluation,
            progress=(lambda done, count: progress(f"seed table {done}/{count}")) if progress else None,
        )
    return CompareResult(
        table=IndexTable(tuple(rows)),
        moving_sperling=pandas.concat(parts["moving_sperling"], ignore_index=True),
        spectra=pandas.concat(parts["spectra"], ignore_index=True),
        time_histories=pandas.concat(parts["time_histories"], ignore_index=True),
        speed_ramp=speed_ramp_frame,
        delay=delay_frame,
        seed_table=seeds_frame,
    )


# --------------------------------------------------------------------------------------------------------------
# The index table over several seeds (docs/evaluation.md's Tables 2-4 are its means)

# The strategies the paper tested (it has no PDD) and its semi-active ones (the jerk comparison of section 6).
PAPER_STRATEGIES = ("soft", "hard", "sh", "add", "shadd", "efc")
PAPER_SEMI_ACTIVE = ("sh", "add", "shadd", "efc")
INDEX_COLUMNS = ("sperling", "jerk_rms_m_per_s3", "deflection_rms_mm", "track_shift_force_max_kN")


def seed_table(
    conditions: Sequence[tuple[str, float]],
    strategies: Sequence[str],
    seeds: Sequence[int],
    damper: DamperModel | None = None,
    settings: EvaluationSettings | None = None,
    progress: Callable[[int, int], None] | None = None,
):
    """The index table on each seed's track: one row per (seed, profile, speed, strategy) (indices_by_seed.csv).

    Every strategy of a seed and condition runs on the same track (common random numbers), so differences between
    strategies are not blurred by the track scatter between seeds.
    """
    import pandas

    from efclab.simulate.evaluation import evaluate_conditions

    damper = damper if damper is not None else load_damper(None)
    seeds = tuple(int(seed) for seed in seeds)
    total = len(seeds) * len(conditions) * len(strategies)
    frames = []
    for number, seed in enumerate(seeds):
        done = number * len(conditions) * len(strategies)

        def report(count: int, _total: int, done: int = done) -> None:
            if progress is not None:
                progress(done + count, total)

        frame = evaluate_conditions(conditions, strategies, seed, damper, settings, progress=report).to_pandas()
        frame.insert(0, "seed", seed)
        frames.append(frame)
    return pandas.concat(frames, ignore_index=True)


def seed_means(frame):
    """Mean and standard deviation over the seeds per (profile, speed, strategy), and the change of the means
    against soft in % (positive: better), as in Tables 2-4 (indices_mean.csv)."""
    import pandas

    keys = ["profile", "speed_km_per_h", "strategy"]
    grouped = frame.groupby(keys, sort=False)[list(INDEX_COLUMNS)]
    means = grouped.mean()
    deviations = grouped.std(ddof=1).add_suffix("_std")
    table = pandas.concat([means, deviations], axis=1).reset_index()
    for name in INDEX_COLUMNS:
        soft = table.loc[table["strategy"] == "soft"].set_index(["profile", "speed_km_per_h"])[name]
        conditions = zip(table["profile"], table["speed_km_per_h"], strict=True)
        reference = np.array([soft.get(condition, math.nan) for condition in conditions])
        table[f"{name}_change_percent"] = 100.0 * (reference - table[name]) / reference
    table["seeds"] = grouped.size().to_numpy()
    return table


def seed_rankings(frame):
    """How often each strategy is lowest (or highest) in an index over the runs (seed x condition) of a seed table
    (rankings.csv: criterion, strategy, runs, of_runs).

    Criteria: ``lowest <index>`` among all strategies of the table, ``lowest <index>, paper's strategies`` (no
    PDD), ``lowest jerk, paper's semi-active`` (SH, ADD, SH-ADD, EFC), ``highest deflection, paper's strategies``.
    """
    import pandas

    criteria: list[tuple[str, Sequence[str] | None, str, bool]] = []
    for name in INDEX_COLUMNS:
        criteria.append((f"lowest {name}", None, name, False))
        criteria.append((f"lowest {name}, paper's strategies", PAPER_STRATEGIES, name, False))
    criteria.append(("lowest jerk_rms_m_per_s3, paper's semi-active", PAPER_SEMI_ACTIVE, "jerk_rms_m_per_s3", False))
    criteria.append(("highest deflection_rms_mm, paper's strategies", PAPER_STRATEGIES, "deflection_rms_mm", True))
    rows = []
    runs = list(frame.groupby(["seed", "profile", "speed_km_per_h"], sort=False))
    for label, subset, name, highest in criteria:
        counts: dict[str, int] = {}
        counted = 0
        for _, run in runs:
            candidates = run if subset is None else run[run["strategy"].isin(subset)]
            if candidates.empty:
                continue
            index = candidates[name].idxmax() if highest else candidates[name].idxmin()
            winner = str(candidates.loc[index, "strategy"])
            counts[winner] = counts.get(winner, 0) + 1
            counted += 1
        for strategy, count in sorted(counts.items(), key=lambda item: -item[1]):
            rows.append({"criterion": label, "strategy": strategy, "runs": count, "of_runs": counted})
    return pandas.DataFrame(rows, columns=["criterion", "strategy", "runs", "of_runs"])


# --------------------------------------------------------------------------------------------------------------
# Files and quick-look figures of `efclab compare`

COMPARE_FILES = {
    "indices": "indices.csv",
    "moving_sperling": "moving_sperling.csv",
    "spectra": "spectra.csv",
    "time_histories": "time_histories.csv",
    "speed_ramp": "speed_ramp.csv",
    "delay": "delay.csv",
    "indices_by_seed": "indices_by_seed.csv",
    "indices_mean": "indices_mean.csv",
    "rankings": "rankings.csv",
}


def write_frame(frame, path) -> None:
    """A DataFrame to CSV atomically (full float precision, NaN as an empty cell)."""
    from efclab.fileio import atomic_path

    with atomic_path(path) as temporary:
        frame.to_csv(temporary, index=False, float_format="%.10g")


def write_compare(result: CompareResult, folder, figures: bool = True) -> list:
    """Write ``folder``/indices.csv and the other compare/*.csv (the formats of efclab.reports.sections.compare),
    and with ``figures`` a PNG beside each; returns the written paths."""
    from pathlib import Path

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    frames = {
        "indices": result.table.to_pandas(),
        "moving_sperling": result.moving_sperling,
        "spectra": result.spectra,
        "time_histories": result.time_histories,
        "speed_ramp": result.speed_ramp,
        "delay": result.delay,
        "indices_by_seed": result.seed_table,
        "indices_mean": None if result.seed_table is None else seed_means(result.seed_table),
        "rankings": None if result.seed_table is None else seed_rankings(result.seed_table),
    }
    written = []
    for key, frame in frames.items():
        if frame is None:
            continue
        path = folder / COMPARE_FILES[key]
        write_frame(frame, path)
        written.append(path)
    if figures:
        written += plot_compare(frames, folder)
    return written


def _strategy_styles() -> dict[str, dict[str, Any]]:
    colours = {
        "soft": "#0072B2",
        "hard": "#000000",
        "sh": "#009E73",
        "add": "#E69F00",
        "pdd": "#CC79A7",
        "shadd": "#56B4E9",
        "efc": "#D55E00",
    }
    return {name: {"color": colour, "linewidth": 1.8 if name == "efc" else 1.0} for name, colour in colours.items()}


def plot_compare(frames: Mapping[str, Any], folder) -> list:
    """Quick-look PNGs of the compare results (the PDF report draws its own pages from the CSVs)."""
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from efclab.fileio import atomic_path

    folder = Path(folder)
    styles = _strategy_styles()
    written = []

    def save(figure, name: str) -> None:
        path = folder / name
        with atomic_path(path) as temporary:
            figure.savefig(temporary, format="png", dpi=120)
        plt.close(figure)
        written.append(path)

    indices = frames.get("indices")
    if indices is not None and len(indices):
        labels = [
            ("sperling", "lateral Sperling index / –"),
            ("jerk_rms_m_per_s3", "RMS jerk / m s$^{-3}$"),
            ("deflection_rms_mm", "RMS deflection / mm"),
            ("track_shift_force_max_kN", "max. ΣY / kN"),
        ]
        conditions = list(dict.fromkeys(zip(indices["profile"], indices["speed_km_per_h"], strict=True)))
        strategies = list(dict.fromkeys(indices["strategy"]))
        figure, axes_row = plt.subplots(1, 4, figsize=(16, 4.2))
        width = 0.8 / max(len(strategies), 1)
        for axes, (column, label) in zip(axes_row, labels, strict=True):
            for offset, strategy in enumerate(strategies):
                values = []
                for profile, speed in conditions:
                    row = indices[
                        (indices["profile"] == profile)
                        & (indices["speed_km_per_h"] == speed)
                        & (indices["strategy"] == strategy)
                    ]
                    values.append(float(row[column].iloc[0]) if len(row) else np.nan)
                positions = np.arange(len(conditions)) + (offset - (len(strategies) - 1) / 2) * width
                axes.bar(positions, values, width, color=styles.get(strategy, {}).get("color"), label=strategy)
            axes.set_xticks(np.arange(len(conditions)), [f"{p}\n{s:g} km/h" for p, s in conditions])
            axes.set_ylabel(label)
        axes_row[0].legend(fontsize=7, ncol=2)
        figure.suptitle("Full vehicle: indices per condition and strategy (Tables 2-4)")
        figure.tight_layout()
        save(figure, "indices.png")

    for key, x, y, x_label, y_label, title in (
        ("moving_sperling", "time_s", "sperling", "time / s", "lateral Sperling index / –", "4 s moving window"),
        (
            "spectra",
            "frequency_Hz",
            "amplitude_m_per_s2",
            "frequency / Hz",
            "amplitude / m s$^{-2}$",
            "front-floor lateral acceleration spectrum",
        ),
    ):
        frame = frames.get(key)
        if frame is None or not len(frame):
            continue
        conditions = list(dict.fromkeys(zip(frame["profile"], frame["speed_km_per_h"], strict=True)))
        columns = 2 if len(conditions) > 1 else 1
        rows = int(math.ceil(len(conditions) / columns))
        figure, axes_grid = plt.subplots(rows, columns, figsize=(12, 3.6 * rows), squeeze=False)
        for axes, (profile, speed) in zip(axes_grid.ravel(), conditions, strict=False):
            selected = frame[(frame["profile"] == profile) & (frame["speed_km_per_h"] == speed)]
            for strategy in dict.fromkeys(selected["strategy"]):
                curve = selected[selected["strategy"] == strategy]
                axes.plot(curve[x], curve[y], label=strategy, **styles.get(strategy, {}))
            axes.set_title(f"{profile}, {speed:g} km/h")
            axes.set_xlabel(x_label)
            axes.set_ylabel(y_label)
        axes_grid.ravel()[0].legend(fontsize=7, ncol=4)
        figure.suptitle(f"Full vehicle: {title}")
        figure.tight_layout()
        save(figure, f"{key}.png")

    ramp = frames.get("speed_ramp")
    if ramp is not None and len(ramp):
        figure, (left, right) = plt.subplots(1, 2, figsize=(13, 4.2))
        for strategy in dict.fromkeys(ramp["strategy"]):
            curve = ramp[ramp["strategy"] == strategy]
            left.plot(
                curve["speed_km_per_h"], curve["acceleration_rms_m_per_s2"], label=strategy, **styles.get(strategy, {})
            )
        left.set_xlabel("speed / km h$^{-1}$")
        left.set_ylabel("RMS lateral acceleration (10 s window) / m s$^{-2}$")
        left.legend(fontsize=7)
        reference = "soft" if "soft" in set(ramp["strategy"]) else ramp["strategy"].iloc[0]
        curve = ramp[ramp["strategy"] == reference]
        right.plot(curve["speed_km_per_h"], curve["yaw_envelope_rad_per_s2"], label="yaw")
        right.plot(curve["speed_km_per_h"], curve["roll_envelope_rad_per_s2"], label="roll")
        right.set_xlabel("speed / km h$^{-1}$")
        right.set_ylabel("angular acceleration envelope / rad s$^{-2}$")
        right.set_title(f"carbody yaw and roll ({reference}; the model has no pitch)")
        right.legend(fontsize=7)
        figure.suptitle("Full vehicle: speed ramp on the 10 m / 4 mm sinusoid (Fig. 12)")
        figure.tight_layout()
        save(figure, "speed_ramp.png")

    delay = frames.get("delay")
    if delay is not None and len(delay):
        ranges = list(dict.fromkeys(delay["speed_range_km_per_h"]))
        figure, axes_row = plt.subplots(1, len(ranges), figsize=(6.5 * len(ranges), 4.2), squeeze=False)
        for axes, speed_range in zip(axes_row.ravel(), ranges, strict=True):
            selected = delay[delay["speed_range_km_per_h"] == speed_range]
            for strategy in dict.fromkeys(selected["strategy"]):
                curve = selected[selected["strategy"] == strategy]
                axes.plot(
                    curve["delay_ms"],
                    curve["acceleration_rms_m_per_s2"],
                    marker="o",
                    markersize=3,
                    label=strategy,
                    **styles.get(strategy, {}),
                )
            axes.set_title(f"{speed_range} km/h")
            axes.set_xlabel("extra control delay / ms")
            axes.set_ylabel("RMS lateral acceleration / m s$^{-2}$")
        axes_row.ravel()[0].legend(fontsize=7)
        figure.suptitle("Full vehicle: extra control delay (Fig. 13)")
        figure.tight_layout()
        save(figure, "delay.png")
    return written


__all__ = [
    "COMPARE_FILES",
    "CompareResult",
    "CompareSettings",
    "CreepDamping",
    "DelayStudySettings",
    "HeldRamp",
    "NoControl",
    "SignalSettings",
    "SpeedRampSettings",
    "VariableDelaySensing",
    "condition_signals",
    "delay_run",
    "delay_study",
    "plot_compare",
    "run_compare",
    "set_delay",
    "set_speed",
    "simulate_speed_profile",
    "speed_ramp",
    "speed_varying_loop",
    "speed_varying_vehicle",
    "write_compare",
]
