"""The half-vehicle frequency sweep (paper §3.3, §4.4, Figs. 5-7).

A sinusoidal lateral track displacement (4 mm, 0.1-10 Hz in 0.1 Hz steps) drives the half-vehicle with the ideal
variable damper under each strategy. Each point starts at rest, runs ``settling_time_s`` to reach the periodic
steady state and is then evaluated over whole excitation cycles lasting at least ``evaluation_time_s``:

    transmissibility = sqrt(sum a_c^2 / sum y_r^2)      (Eq. 22, (m/s^2)/m)
    H_c,max = m_c * max(v_c)^2 / 2                       (Eq. 23, J)
    lambda_mean = mean of EFC's allocation factor        (Eq. 33, EFC only)

Settling time: the slowest closed-loop transient is the carbody sway mode (0.69 Hz) at the least damping the
damper can give, c_min = 15 kN*s/m (damping ratio 0.085, decay time constant 2.7 s); with soft damping it is
0.9 s. Measured on every strategy and frequency (docs/sweep.md): after 10 s the evaluated transmissibility
differs from that after 40 s by less than 0.1 %, so 10 s is the default. Each point also reports how much its
two half windows differ (``steady_state_difference``), a built-in check.

Every simulation of one strategy reuses one compiled step: frequency and amplitude enter as the track input
sequence, strategy settings such as EFC's beta as parameter inputs. Points run on a process pool (each worker
builds and loads the compiled step once per strategy, from the disk cache) or serially.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from efclab.errors import InputError
from efclab.models.damper.ideal_damper import IdealDamper
from efclab.models.linearise import LinearisedSystem, damper_equilibrium, linearise
from efclab.models.vehicle.half_vehicle import HalfVehicleParameters, half_vehicle, load_half_vehicle_parameters
from efclab.parallel import process_pool
from efclab.simulate.closed_loop import ClosedLoop, CompiledSimulator, SimulationSettings, tunable_parameters
from efclab.simulate.inputs import control_grid, delayed_track_inputs, sinusoidal_input

logger = logging.getLogger(__name__)

DEFAULT_FREQUENCIES_HZ: tuple[float, ...] = tuple(round(0.1 * index, 10) for index in range(1, 101))
SWEEP_COLUMNS = ("strategy", "frequency_Hz", "transmissibility", "hc_max_J", "lambda_mean")
EXECUTORS = ("process", "serial", "map")
_MAP_BATCH = 20


@dataclass(frozen=True)
class SweepSettings:
    """How the sweep is run (SI units).

    Attributes
    ----------
    amplitude_m : track displacement amplitude, m (paper: 4 mm)
    frequencies_Hz : excitation frequencies, Hz (paper: 0.1-10 Hz in 0.1 Hz steps)
    settling_time_s : simulated time before the evaluation window, s
    evaluation_time_s : the evaluation window is the smallest whole number of cycles at least this long, s
    start_in_steady_state : start each point in the periodic steady state of the linear model with the damper
        at a constant command (the strategy's own level if passive, else soft), on a track that has always been
        sinusoidal, instead of at rest on a straight track; the closed loop then only has to travel from that
        orbit to its own, which shortens the transients (see the module notes)
    workers : processes of the pool (1: run in this process)
    executor : "process" (a pool of ``workers`` processes), "map" (CasADi's map over ``workers`` threads, in
        this process) or "serial"
    simulation : control step, RK4 substeps, compiler
    """

    amplitude_m: float = 0.004
    frequencies_Hz: tuple[float, ...] = DEFAULT_FREQUENCIES_HZ
    settling_time_s: float = 10.0
    evaluation_time_s: float = 5.0
    start_in_steady_state: bool = True
    workers: int = 2
    executor: str = "process"
    simulation: SimulationSettings = field(default_factory=SimulationSettings)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.amplitude_m) and self.amplitude_m > 0):
            raise ValueError(f"SweepSettings.amplitude_m must be positive, got {self.amplitude_m!r}")
        if not self.frequencies_Hz or not all(math.isfinite(f) and f > 0 for f in self.frequencies_Hz):
            raise ValueError("SweepSettings.frequencies_Hz must be a non-empty list of positive frequencies")
        nyquist = 0.5 / self.simulation.control_step_s
        if max(self.frequencies_Hz) >= 0.1 * nyquist:
            raise ValueError(f"SweepSettings.frequencies_Hz must stay below {0.1 * nyquist:g} Hz (10 % of Nyquist)")
        for name in ("settling_time_s", "evaluation_time_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"SweepSettings.{name} must be positive, got {value!r}")
        if not (isinstance(self.workers, int) and self.workers >= 1):
            raise ValueError(f"SweepSettings.workers must be an integer >= 1, got {self.workers!r}")
        if self.executor not in EXECUTORS:
            raise ValueError(f"SweepSettings.executor must be one of {', '.join(EXECUTORS)}, got {self.executor!r}")

    def evaluation_cycles(self, frequency_Hz: float) -> int:
        """Whole cycles in the evaluation window at this frequency."""
        return max(1, math.ceil(self.evaluation_time_s * frequency_Hz - 1e-9))

    def duration_s(self, frequency_Hz: float) -> float:
        return self.settling_time_s + self.evaluation_cycles(frequency_Hz) / frequency_Hz


@dataclass(frozen=True)
class StrategySpec:
    """A strategy of the sweep: its label in the results, its name for ``make_strategy`` and its settings."""

    label: str
    name: str
    settings: Mapping[str, Any] = field(default_factory=dict)

    def build(self):
        from efclab.control.strategies import make_strategy

        return make_strategy(self.name, **dict(self.settings))


def strategy_specs(names: Sequence[str], beta_s_per_m: float | None = None) -> tuple[StrategySpec, ...]:
    """Specs for strategy names (checked against ``STRATEGY_NAMES``); ``beta_s_per_m`` sets EFC's beta."""
    from efclab.control.strategies import STRATEGY_NAMES

    specs = []
    for name in names:
        if name not in STRATEGY_NAMES:
            raise InputError(f"unknown strategy {name!r}; valid strategies: {', '.join(STRATEGY_NAMES)}")
        settings = {"beta_s_per_m": float(beta_s_per_m)} if (name == "efc" and beta_s_per_m is not None) else {}
        specs.append(StrategySpec(label=name, name=name, settings=settings))
    labels = [spec.label for spec in specs]
    if len(set(labels)) != len(labels):
        raise InputError(f"strategy listed twice: {', '.join(labels)}")
    return tuple(specs)


@dataclass(frozen=True)
class SweepPoint:
    """One (strategy, frequency) result.

    Attributes
    ----------
    strategy : the strategy's label
    frequency_Hz : excitation frequency, Hz
    transmissibility : Eq. 22 over the evaluation window, (m/s^2)/m
    hc_max_J : Eq. 23 over the evaluation window, J
    lambda_mean : Eq. 33 over the evaluation window (EFC only, else NaN)
    steady_state_difference : relative difference of the transmissibility over the two halves of the window
        (NaN when the window is one cycle)
    simulated_s : simulated time of this point, s
    """

    strategy: str
    frequency_Hz: float
    transmissibility: float
    hc_max_J: float
    lambda_mean: float
    steady_state_difference: float
    simulated_s: float


@dataclass(frozen=True)
class SweepResult:
    """All points of a sweep with the settings and the measured cost."""

    points: tuple[SweepPoint, ...]
    settings: SweepSettings
    strategies: tuple[StrategySpec, ...]
    elapsed_s: float

    @property
    def simulated_s(self) -> float:
        return float(sum(point.simulated_s for point in self.points))

    @property
    def real_time_factor(self) -> float:
        """Simulated time per wall-clock time of the whole sweep."""
        return self.simulated_s / self.elapsed_s if self.elapsed_s > 0 else float("nan")

    def to_pandas(self, diagnostics: bool = False):
        """One row per (strategy, frequency): the columns of ``SWEEP_COLUMNS`` (plus diagnostics if asked)."""
        import pandas

        rows = []
        for point in self.points:
            row = {
                "strategy": point.strategy,
                "frequency_Hz": point.frequency_Hz,
                "transmissibility": point.transmissibility,
                "hc_max_J": point.hc_max_J,
                "lambda_mean": point.lambda_mean,
            }
            if diagnostics:
                row["steady_state_difference"] = point.steady_state_difference
                row["simulated_s"] = point.simulated_s
            rows.append(row)
        return pandas.DataFrame(rows)

    def curve(self, strategy: str, column: str = "transmissibility") -> tuple[np.ndarray, np.ndarray]:
        """(frequencies in Hz, values) of one strategy, sorted by frequency."""
        selected = sorted((p for p in self.points if p.strategy == strategy), key=lambda p: p.frequency_Hz)
        if not selected:
            raise KeyError(f"no points for strategy {strategy!r}")
        return np.array([p.frequency_Hz for p in selected]), np.array([getattr(p, column) for p in selected])

    def value(self, strategy: str, frequency_Hz: float, column: str = "transmissibility") -> float:
        for point in self.points:
            if point.strategy == strategy and math.isclose(point.frequency_Hz, frequency_Hz, abs_tol=1e-9):
                return float(getattr(point, column))
        raise KeyError(f"no point for strategy {strategy!r} at {frequency_Hz} Hz")

    def summary(self) -> dict[str, Any]:
        """Settings and diagnostics for the manifest."""
        differences = [p.steady_state_difference for p in self.points if np.isfinite(p.steady_state_difference)]
        return {
            "amplitude_m": self.settings.amplitude_m,
            "frequencies_Hz": [min(self.settings.frequencies_Hz), max(self.settings.frequencies_Hz)],
            "frequency_count": len(self.settings.frequencies_Hz),
            "settling_time_s": self.settings.settling_time_s,
            "evaluation_time_s": self.settings.evaluation_time_s,
            "control_step_s": self.settings.simulation.control_step_s,
            "substeps": self.settings.simulation.substeps,
            "executor": self.settings.executor,
            "workers": self.settings.workers,
            "strategies": [{"label": s.label, "name": s.name, "settings": dict(s.settings)} for s in self.strategies],
            "simulations": len(self.points),
            "simulated_s": self.simulated_s,
            "elapsed_s": self.elapsed_s,
            "real_time_factor": self.real_time_factor,
            "steady_state_difference_max": max(differences) if differences else None,
        }


# -------------------------------------------------------------------------------------------- the workers
@dataclass(frozen=True)
class _Task:
    spec: StrategySpec
    frequencies_Hz: tuple[float, ...]
    settings: SweepSettings
    vehicle_parameters: HalfVehicleParameters
    damper: IdealDamper


# One compiled closed loop per (strategy structure, model) in each process, reused over its tasks.
_SIMULATORS: dict[Any, tuple[CompiledSimulator, dict[str, float]]] = {}


def _simulator_for(task: _Task) -> tuple[CompiledSimulator, dict[str, float]]:
    strategy = task.spec.build()
    parameters = tunable_parameters(strategy)
    # Tunable settings are inputs of the compiled step: strategies differing only in them share a simulator.
    structure = tuple(sorted((k, repr(v)) for k, v in task.spec.settings.items() if k not in parameters))
    key = (task.spec.name, structure, task.vehicle_parameters, task.damper, task.settings.simulation)
    if key not in _SIMULATORS:
        loop = ClosedLoop(
            half_vehicle(task.vehicle_parameters), [task.damper], [strategy], settings=task.settings.simulation
        )
        _SIMULATORS[key] = (CompiledSimulator(loop), parameters)
        return _SIMULATORS[key]
    return _SIMULATORS[key][0], parameters


def starting_level(strategy) -> float:
    """The constant damping level whose linear steady state a sweep point starts from: a passive strategy's
    own level, otherwise soft (0.3)."""
    from efclab.control.strategies import PASSIVE_LEVELS, Passive

    return float(strategy.level) if isinstance(strategy, Passive) else PASSIVE_LEVELS["soft"]


def periodic_start(
    loop: ClosedLoop, linear: LinearisedSystem, command: float, amplitude_m: float, frequency_Hz: float
) -> np.ndarray:
    """Closed-loop state at t = 0 on the periodic orbit of the linear model (dampers at a constant command),
    for the leading input amplitude*sin(2*pi*f*t); controller and sensing states at their initial values."""
    response = linear.frequency_response([frequency_Hz])
    state = loop.initial_state()
    n = loop.vehicle.size
    # x(t) = amplitude * Im(X exp(j w t)), so x(0) = amplitude * Im(X).
    state[:n] = amplitude_m * np.imag(response.displacement[0])
    state[n : 2 * n] = amplitude_m * np.imag(response.velocity[0])
    offset = 0
    for j, damper in enumerate(loop.dampers):
        piece = loop.slices["damper"][j]
        size = damper.state_size
        equilibrium = damper_equilibrium(damper, command)
        state[piece.start : piece.stop] = equilibrium + amplitude_m * np.imag(
            response.damper_states[0, offset : offset + size]
        )
        offset += size
    return state


def _run_task(task: _Task) -> list[SweepPoint]:
    simulator, parameters = _simulator_for(task)
    loop = simulator.loop
    mass_kg = task.vehicle_parameters.carbody_mass_kg
    allocation_reported = task.spec.name == "efc"
    linear, command = None, None
    if task.settings.start_in_steady_state:
        command = task.damper.passive_command(starting_level(task.spec.build()))
        linear = linearise(loop.vehicle, [task.damper], [command])
    points = []
    for frequency in task.frequencies_Hz:
        initial = None
        if linear is not None:
            initial = periodic_start(loop, linear, command, task.settings.amplitude_m, frequency)
        points.append(
            sweep_point(
                simulator, frequency, task.settings, parameters, mass_kg, task.spec.label, allocation_reported, initial
            )
        )
    return points


def point_track(
    vehicle, frequency_Hz: float, settings: SweepSettings, duration_s: float | None = None, straight: bool = True
) -> np.ndarray:
    """Track input samples of one sweep point (``duration_s`` default: settling plus the evaluation window)."""
    duration = settings.duration_s(frequency_Hz) if duration_s is None else duration_s
    time_s = control_grid(duration, settings.simulation.control_step_s)
    leading = sinusoidal_input(settings.amplitude_m, frequency_Hz)
    return delayed_track_inputs(vehicle, leading, time_s, straight_before_start=straight)


def evaluate_point(
    result,
    frequency_Hz: float,
    settings: SweepSettings,
    carbody_mass_kg: float,
    label: str,
    allocation_reported: bool,
    track_input_name: str,
) -> SweepPoint:
    """Eqs. 22, 23, 33 over the whole cycles after the settling time of a simulated sweep point."""
    from efclab.metrics import hc_max, lambda_mean, transmissibility

    cycles = settings.evaluation_cycles(frequency_Hz)
    window_s = cycles / frequency_Hz
    acceleration = result["carbody_mount_1_acceleration_m_per_s2"]
    velocity = result["carbody_mount_1_velocity_m_per_s"]
    displacement = result[track_input_name]
    start = settings.settling_time_s
    mask = result.window(start, start + window_s)
    value = transmissibility(acceleration[mask], displacement[mask])
    difference = float("nan")
    if cycles >= 2:
        half = (cycles // 2) / frequency_Hz
        first, second = result.window(start, start + half), result.window(start + half, start + 2 * half)
        halves = [transmissibility(acceleration[m], displacement[m]) for m in (first, second)]
        difference = abs(halves[1] - halves[0]) / max(abs(halves[1]), 1e-300)
    allocation = float("nan")
    if allocation_reported:
        allocation = lambda_mean(np.clip(result["controller_1_allocation"][mask], 0.0, 1.0))
    return SweepPoint(
        strategy=label,
        frequency_Hz=float(frequency_Hz),
        transmissibility=value,
        hc_max_J=hc_max(velocity[mask], carbody_mass_kg),
        lambda_mean=allocation,
        steady_state_difference=difference,
        simulated_s=result.time_s.size * settings.simulation.control_step_s,
    )


def sweep_point(
    simulator: CompiledSimulator,
    frequency_Hz: float,
    settings: SweepSettings,
    parameters: Mapping[str, float] | None,
    carbody_mass_kg: float,
    label: str,
    allocation_reported: bool,
    initial_state: np.ndarray | None = None,
) -> SweepPoint:
    """Simulate one frequency to steady state and evaluate it over whole cycles.

    ``initial_state`` None starts at rest on a straight track; a state (see :func:`periodic_start`) starts on
    a track that has always been sinusoidal.
    """
    vehicle = simulator.loop.vehicle
    track = point_track(vehicle, frequency_Hz, settings, straight=initial_state is None)
    result = simulator.simulate(track, parameters=dict(parameters) if parameters else None, initial_state=initial_state)
    return evaluate_point(
        result, frequency_Hz, settings, carbody_mass_kg, label, allocation_reported, vehicle.track_input_names[0]
    )


def _run_task_mapped(task: _Task, threads: int) -> list[SweepPoint]:
    """A task's points as batches of equal length on CasADi's thread map (each padded to its batch's longest)."""
    simulator, parameters = _simulator_for(task)
    loop = simulator.loop
    settings = task.settings
    mass_kg = task.vehicle_parameters.carbody_mass_kg
    linear = command = None
    if settings.start_in_steady_state:
        command = task.damper.passive_command(starting_level(task.spec.build()))
        linear = linearise(loop.vehicle, [task.damper], [command])
    # Batches of similar duration, so that padding wastes little.
    frequencies = sorted(task.frequencies_Hz, key=settings.duration_s)
    points = []
    for index in range(0, len(frequencies), _MAP_BATCH):
        batch = frequencies[index : index + _MAP_BATCH]
        duration = max(settings.duration_s(f) for f in batch)
        tracks = [point_track(loop.vehicle, f, settings, duration, straight=linear is None) for f in batch]
        starts = [
            periodic_start(loop, linear, command, settings.amplitude_m, f) if linear is not None else None
            for f in batch
        ]
        values = dict(parameters) if parameters else None
        results = simulator.simulate_many(tracks, [values] * len(batch), starts, threads=threads)
        for frequency, result in zip(batch, results, strict=True):
            points.append(
                evaluate_point(
                    result,
                    frequency,
                    settings,
                    mass_kg,
                    task.spec.label,
                    task.spec.name == "efc",
                    loop.vehicle.track_input_names[0],
                )
            )
    return points


def run_sweep(
    strategies: Sequence[StrategySpec] | Sequence[str],
    settings: SweepSettings | None = None,
    vehicle_parameters: HalfVehicleParameters | None = None,
    damper: IdealDamper | None = None,
    executor: Executor | None = None,
    progress: Any = None,
) -> SweepResult:
    """Run the frequency sweep for each strategy.

    Parameters
    ----------
    strategies : specs, or names of ``efclab.control.strategies.STRATEGY_NAMES``
    settings : sweep settings (default: the paper's sweep, 2 worker processes)
    vehicle_parameters : half-vehicle parameters (default: the shipped file)
    damper : the ideal variable damper (default: the shipped file)
    executor : run the tasks on this executor instead of creating one
    progress : optional callable ``progress(done, total)`` called as tasks finish
    """
    settings = settings if settings is not None else SweepSettings()
    specs = tuple(s if isinstance(s, StrategySpec) else strategy_specs([s])[0] for s in strategies)
    if not specs:
        raise InputError("no strategies to sweep")
    vehicle_parameters = vehicle_parameters if vehicle_parameters is not None else load_half_vehicle_parameters()
    damper = damper if damper is not None else IdealDamper.from_file()
    for spec in specs:
        spec.build()  # unknown names and invalid settings fail here, before any work starts
    frequencies = tuple(settings.frequencies_Hz)
    # Tasks of a few frequencies each: enough of them to balance two workers, few enough to keep overhead low.
    per_task = max(1, math.ceil(len(frequencies) / (4 * settings.workers)))
    tasks = [
        _Task(spec, frequencies[index : index + per_task], settings, vehicle_parameters, damper)
        for spec in specs
        for index in range(0, len(frequencies), per_task)
    ]
    started = time.perf_counter()
    points: list[SweepPoint] = []
    if executor is None and settings.executor == "map":
        # One task per strategy: the thread map parallelises inside each batch.
        whole = [_Task(spec, frequencies, settings, vehicle_parameters, damper) for spec in specs]
        for done, task in enumerate(whole, start=1):
            points.extend(_run_task_mapped(task, settings.workers))
            if progress is not None:
                progress(done, len(whole))
    elif executor is None and (settings.executor == "serial" or settings.workers == 1):
        for done, task in enumerate(tasks, start=1):
            points.extend(_run_task(task))
            if progress is not None:
                progress(done, len(tasks))
    else:
        owned = executor is None
        pool = executor or process_pool(settings.workers)
        try:
            futures = [pool.submit(_run_task, task) for task in tasks]
            for done, future in enumerate(futures, start=1):
                points.extend(future.result())
                if progress is not None:
                    progress(done, len(tasks))
        finally:
            if owned:
                pool.shutdown(wait=True, cancel_futures=True)
    elapsed = time.perf_counter() - started
    order = {spec.label: index for index, spec in enumerate(specs)}
    points.sort(key=lambda p: (order[p.strategy], p.frequency_Hz))
    return SweepResult(points=tuple(points), settings=settings, strategies=specs, elapsed_s=elapsed)


def beta_study(
    betas_s_per_m: Sequence[float],
    settings: SweepSettings | None = None,
    vehicle_parameters: HalfVehicleParameters | None = None,
    damper: IdealDamper | None = None,
):
    """EFC swept at several beta (paper Fig. 6): a DataFrame ``beta, frequency_Hz, transmissibility, lambda_mean``.

    Beta is an input of the compiled step, so all betas share one compiled function.
    """
    import pandas

    specs = [
        StrategySpec(label=f"efc_beta_{b:g}", name="efc", settings={"beta_s_per_m": float(b)}) for b in betas_s_per_m
    ]
    result = run_sweep(specs, settings, vehicle_parameters, damper)
    betas = {spec.label: float(spec.settings["beta_s_per_m"]) for spec in specs}
    frame = pandas.DataFrame(
        [
            {
                "beta": betas[p.strategy],
                "frequency_Hz": p.frequency_Hz,
                "transmissibility": p.transmissibility,
                "lambda_mean": p.lambda_mean,
            }
            for p in result.points
        ]
    )
    return frame, result


def with_settling(settings: SweepSettings, settling_time_s: float) -> SweepSettings:
    """The same sweep with another settling time (for the steady-state check)."""
    return replace(settings, settling_time_s=settling_time_s)


def write_sweep_csv(frame, path) -> None:
    """Write sweep rows atomically: the columns of ``SWEEP_COLUMNS``, ``lambda_mean`` empty where undefined."""
    from efclab.fileio import write_csv_atomic

    write_csv_atomic(path, frame)
