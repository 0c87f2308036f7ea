"""The exported controller in the closed loop: the full vehicle on the compiled plant, the controller outside it.

Each 1 ms step k, per damper j:

1. the compiled plant (the evaluation's closed loop, :class:`efclab.simulate.closed_loop.ClosedLoop`, with the
   in-graph strategy replaced by :class:`ExternalCommand` and no sensing chain) gives the sensed signals at t_k:
   carbody acceleration and velocity at the mounting point, deflection and its rate, plus the measurement noise
   of the evaluation (the controller's own 30 Hz filter and delay are inside the exported step);
2. the exported step (the C library of ``efclab export --c-code`` through ctypes, or the FMU through FMPy's
   low-level API) returns the command;
3. the plant applies it through the damper model (its pure delay buffer and lag included) over the step.

The command of step k is the plant's input of step k (``transport_delay_steps = 0``: the same timing as the
in-graph run), or of step k + d (the rig's transport delay; the first d steps hold the damper's rest command).

The sensed signals at t_k do not depend on the command of step k, so the plant's step is run with the previous
command; only when the controller changes the command is the step run again with the new one. Everything the
plant computes is the compiled loop's own code (:meth:`ClosedLoop.stepper`, whichever integrator it uses).
"""

from __future__ import annotations

import ctypes
import logging
import shutil
import tempfile
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from efclab.backend import Operations
from efclab.control.base import Strategy, StrategyOutput
from efclab.control.sensing import SIGNAL_NAMES
from efclab.errors import InputError, SimulationDivergedError
from efclab.models.damper.base import DamperModel, Demand, Measurement

logger = logging.getLogger(__name__)

CONTROLLER_SUFFIXES = (".toml", ".fmu")


class ExternalCommand(Strategy):
    """A stand-in strategy for a controller outside the compiled step: its damping level is its own one-entry
    state, which the caller writes before each step (the plant then realises it as the damper's command)."""

    name: ClassVar[str] = "external"
    demand: ClassVar[Demand] = Demand.LEVEL

    @property
    def state_size(self) -> int:
        return 1

    def step(self, operations: Operations, state: Any, measurement: Measurement) -> StrategyOutput:
        return StrategyOutput(state=state, value=state[0])


# ------------------------------------------------------------------------------------------------ controllers


class ControllerInstance(ABC):
    """One instance of an exported controller (one per damper): ``step(raw) -> command``."""

    command_name: str  # "current_A" or "damping_Ns_per_m"
    strategy_name: str

    @abstractmethod
    def reset(self) -> None:
        """Back to the initial state (the documented all-zero state)."""

    @abstractmethod
    def step(self, raw: np.ndarray) -> float:
        """One 1 ms step on the four raw sensed signals (SI); returns the command in ``command_name``'s unit."""

    def close(self) -> None:  # noqa: B027 - most instances hold nothing to release
        """Release what the instance holds (the FMU instance)."""


class CLibrary:
    """The C code of ``efclab export CONFIG --c-code`` compiled with gcc (once per config), loaded with ctypes."""

    def __init__(self, config_path: str | Path, library: Path | None = None):
        from efclab.export.config import ControllerConfig, ExportedController

        config = ControllerConfig.read(config_path)
        self.command_name = config.damper_command.command_name
        self.strategy_name = config.strategy.name
        self.state_size = ExportedController(config).state_size
        self.path = library if library is not None else compile_c_library(config_path)
        function = ctypes.CDLL(str(self.path)).efclab_controller
        pointer = ctypes.POINTER(ctypes.c_double)
        function.argtypes = [pointer, pointer, pointer, pointer]
        function.restype = ctypes.c_int
        self.function = function


class CLibraryController(ControllerInstance):
    """One instance of a :class:`CLibrary` controller: its own state, the library's step."""

    def __init__(self, library: CLibrary):
        self.library = library
        self.command_name = library.command_name
        self.strategy_name = library.strategy_name
        self._state = np.zeros(max(library.state_size, 1))
        self._next_state = np.zeros_like(self._state)
        self._raw = np.zeros(len(SIGNAL_NAMES))
        self._outputs = np.zeros(3)
        pointer = ctypes.POINTER(ctypes.c_double)
        arrays = (self._state, self._raw, self._next_state, self._outputs)
        self._pointers = [array.ctypes.data_as(pointer) for array in arrays]

    def reset(self) -> None:
        self._state[:] = 0.0  # the documented start: all zeros

    def step(self, raw: np.ndarray) -> float:
        self._raw[:] = raw
        status = self.library.function(*self._pointers)
        if status != 0:
            raise RuntimeError(f"efclab_controller returned {status}")
        self._state[:] = self._next_state
        return float(self._outputs[0])


def compile_c_library(config_path: str | Path) -> Path:
    """The C code of a config (``efclab export --c-code``) compiled (gcc -O2) into a library, cached by its code.

    The four generated files are joined into one translation unit (the headers in place of their includes), so
    the library is :func:`efclab.codegen.cached_library`'s: compiled once per code, compiler and machine.
    """
    from efclab.codegen import cached_library
    from efclab.export.c_code import generate_c_code
    from efclab.export.fmu import FMU_COMPILER

    with tempfile.TemporaryDirectory(prefix="efclab-controller-") as folder:
        files = {path.name: path.read_text(encoding="utf-8") for path in generate_c_code(config_path, folder)}
    code = "\n".join(
        files[name]
        for name in (
            "efclab_controller_step.h",
            "efclab_controller.h",
            "efclab_controller_step.c",
            "efclab_controller.c",
        )
    )
    code = "\n".join(line for line in code.splitlines() if not line.startswith('#include "'))
    built = cached_library(code, FMU_COMPILER, prefix="efclab_controller")
    if built is None:
        raise InputError(f"running an exported C controller needs the C compiler '{FMU_COMPILER.command}'")
    return built[1]


class FMUController(ControllerInstance):
    """An instance of the controller FMU through FMPy's low-level FMI 2.0 API (set inputs, doStep, get outputs)."""

    def __init__(self, fmu_path: str | Path, instance_name: str = "controller", unzipped: str | Path | None = None):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        description = read_model_description(str(fmu_path))
        if description.coSimulation is None:
            raise InputError(f"{fmu_path}: not a co-simulation FMU")
        self._owns_unzipped = unzipped is None  # the first instance extracts, and removes the folder at close
        self.unzipped = Path(unzipped) if unzipped is not None else Path(extract(str(fmu_path)))
        self.fmu_path = Path(fmu_path)
        references = {variable.name: variable.valueReference for variable in description.modelVariables}
        missing = [name for name in SIGNAL_NAMES if name not in references]
        if missing or not ({"current", "damping"} & set(references)):
            raise InputError(f"{fmu_path}: not an efclab controller FMU (inputs {', '.join(SIGNAL_NAMES)})")
        self.command_name = "current_A" if "current" in references else "damping_Ns_per_m"
        self.strategy_name = description.modelName.removeprefix("efclab_")
        self.step_s = float(description.defaultExperiment.stepSize)
        self._inputs = [references[name] for name in SIGNAL_NAMES]
        self._command = [references["current" if "current" in references else "damping"]]
        self._description = description
        self._fmu = FMU2Slave(
            guid=description.guid,
            unzipDirectory=str(self.unzipped),
            modelIdentifier=description.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )
        self._fmu.instantiate()
        self._started = False
        self.reset()

    def reset(self) -> None:
        if self._started:
            self._fmu.reset()
        self._fmu.setupExperiment(startTime=0.0)
        self._fmu.enterInitializationMode()
        self._fmu.exitInitializationMode()
        self._started = True
        self._time_s = 0.0
        self._steps = 0

    def step(self, raw: np.ndarray) -> float:
        self._fmu.setReal(self._inputs, [float(value) for value in raw])
        self._fmu.doStep(self._time_s, self.step_s)
        self._steps += 1
        self._time_s = self._steps * self.step_s  # no accumulated rounding
        return float(self._fmu.getReal(self._command)[0])

    def instance(self, instance_name: str) -> FMUController:
        return FMUController(self.fmu_path, instance_name, self.unzipped)

    def close(self) -> None:
        try:
            self._fmu.terminate()
        finally:
            self._fmu.freeInstance()
            if self._owns_unzipped:
                shutil.rmtree(self.unzipped, ignore_errors=True)  # loaded libraries stay mapped


def check_controller_path(path: str | Path) -> Path:
    """An existing controller config (.toml) or FMU (.fmu); InputError otherwise."""
    path = Path(path)
    if path.suffix not in CONTROLLER_SUFFIXES:
        raise InputError(f"--controller {path}: give a controller config (.toml) or an FMU (.fmu)")
    if not path.is_file():
        raise InputError(f"--controller {path}: file not found")
    return path


def open_controllers(path: str | Path, count: int) -> list[ControllerInstance]:
    """``count`` independent instances of an exported controller: a config (.toml, run as its compiled C code)
    or an FMU (.fmu)."""
    path = check_controller_path(path)
    if path.suffix == ".fmu":
        first = FMUController(path, "controller_1")
        return [first] + [first.instance(f"controller_{index + 1}") for index in range(1, count)]
    library = CLibrary(path)
    return [CLibraryController(library) for _ in range(count)]


# ------------------------------------------------------------------------------------------------ the loop


@dataclass(frozen=True)
class ExportedRunInfo:
    """What an exported closed-loop run did besides its signals (the controller's round-trip cost, reruns)."""

    controller: str
    steps: int
    plant_reruns: int
    controller_seconds: float
    plant_seconds: float


def run_loop_with_controllers(
    loop: Any,
    controllers: Sequence[ControllerInstance],
    track_inputs: np.ndarray,
    noise: np.ndarray | None = None,
    transport_delay_steps: int = 0,
    exchange: Any = None,
) -> tuple[Any, ExportedRunInfo]:
    """Run a closed loop whose strategies are :class:`ExternalCommand` with the given controllers.

    Parameters
    ----------
    loop : the ClosedLoop (strategies ExternalCommand, sensing None)
    controllers : one controller instance per damper
    track_inputs, noise : as :meth:`efclab.simulate.closed_loop.CompiledSimulator.simulate`
    transport_delay_steps : the command of step k is applied in step k + this
    exchange : optional ``exchange(step, time_s, raw_rows) -> commands`` replacing the direct calls (the rig)

    Returns
    -------
    (SimulationResult, ExportedRunInfo)
    """
    import time

    from efclab.simulate.closed_loop import check_divergence, simulation_result

    if len(controllers) != len(loop.dampers) and exchange is None:
        raise InputError(f"the vehicle has {len(loop.dampers)} dampers; got {len(controllers)} controllers")
    for damper, controller in zip(loop.dampers, controllers, strict=False):
        if controller.command_name != damper.command_name:
            raise InputError(
                f"the controller commands {controller.command_name}, the damper model takes {damper.command_name}"
            )
    stepper = loop.stepper()
    inputs = loop.input_rows(track_inputs, noise)
    parameters = loop.parameter_vector(None)
    constants = loop.constants(parameters)
    steps = inputs.shape[0]
    dt = loop.settings.control_step_s
    count = len(loop.dampers)
    measured = np.array(
        [
            loop.output_names.index(f"controller_{j + 1}_measured_{name}")
            for j in range(count)
            for name in _MEASURED_NAMES
        ]
    )
    level_index = [piece.start for piece in loop.slices["strategy"]]
    states = np.empty((steps + 1, loop.state_size))
    outputs = np.empty((steps, len(loop.output_names)))
    state = loop.initial_state()
    # level = (command - rest) / (full - rest), per damper (see ExternalCommand)
    command_at_rest = [damper.passive_command(0.0) for damper in loop.dampers]
    command_range = [
        damper.passive_command(1.0) - rest for damper, rest in zip(loop.dampers, command_at_rest, strict=True)
    ]
    rest = [0.0] * len(loop.dampers)
    state[level_index] = rest
    states[0] = state
    pending: deque[list[float]] = deque([list(rest)] * transport_delay_steps)
    reruns = 0
    chunk_start = 0
    controller_seconds = plant_seconds = 0.0
    for k in range(steps):
        if transport_delay_steps and pending[0] != [float(state[index]) for index in level_index]:
            # with a transport delay this step's command is known already: no second run of the plant's step
            state = state.copy()
            state[level_index] = pending[0]
            states[k] = state
        started = time.perf_counter()
        next_states, row = stepper.run(state, inputs[k : k + 1], constants)
        plant_seconds += time.perf_counter() - started
        raw_rows = list(row[0, measured].reshape(count, len(_MEASURED_NAMES)))
        started = time.perf_counter()
        if exchange is not None:
            commands = list(exchange(k, k * dt, raw_rows))
        else:
            commands = [controller.step(raw) for controller, raw in zip(controllers, raw_rows, strict=True)]
        controller_seconds += time.perf_counter() - started
        levels = [
            (command - offset) / span
            for command, offset, span in zip(commands, command_at_rest, command_range, strict=True)
        ]
        if transport_delay_steps:
            pending.append(levels)
            levels = pending.popleft()
        if levels != [float(state[index]) for index in level_index]:
            state = state.copy()
            state[level_index] = levels
            started = time.perf_counter()
            next_states, row = stepper.run(state, inputs[k : k + 1], constants)
            plant_seconds += time.perf_counter() - started
            reruns += 1
            states[k] = state
        outputs[k] = row[0]
        state = next_states[0]
        states[k + 1] = state
        if k + 1 - chunk_start == loop.settings.chunk_steps or k + 1 == steps:
            check_divergence(loop, states[chunk_start + 1 : k + 2], chunk_start, dt)
            chunk_start = k + 1
    result = simulation_result(
        loop, states[:steps], outputs, state.copy(), parameters, "compiled plant + exported controller"
    )
    info = ExportedRunInfo(
        controller=type(controllers[0]).__name__ if controllers else "exchange",
        steps=steps,
        plant_reruns=reruns,
        controller_seconds=controller_seconds,
        plant_seconds=plant_seconds,
    )
    return result, info


_MEASURED_NAMES = (
    "carbody_acceleration_m_per_s2",
    "carbody_velocity_m_per_s",
    "deflection_m",
    "deflection_rate_m_per_s",
)


_PLANT_LOOPS: dict[tuple, Any] = {}  # one built plant per structure and process: the symbolic step is costly
_PLANT_LOOPS_SIZE = 16


def plant_loop(profile: str, speed_km_per_h: float, damper: DamperModel, settings: Any, substeps: int | None = None):
    """The evaluation's closed loop of a condition with :class:`ExternalCommand` in place of the strategies.

    Loops of one damper, substeps and settings structure share one symbolic step and compiled library across
    speeds and profiles (:meth:`ClosedLoop.with_vehicle`), as the evaluation's own loop cache does.
    """
    from efclab.simulate.closed_loop import ClosedLoop
    from efclab.simulate.conditions import condition_vehicle
    from efclab.simulate.damper_choice import damper_key
    from efclab.simulate.loop_cache import condition_substeps

    vehicle = condition_vehicle(profile, float(speed_km_per_h))
    substeps = substeps or condition_substeps(profile, speed_km_per_h, damper, settings)
    structure = (damper_key(damper), substeps, settings.structure_key())
    template = _PLANT_LOOPS.get(structure)
    if template is not None:
        return template.with_vehicle(vehicle)
    count = vehicle.damper_count
    strategies = [ExternalCommand() for _ in range(count)]
    loop = ClosedLoop(vehicle, [damper] * count, strategies, None, settings.simulation_settings(substeps))
    if len(_PLANT_LOOPS) >= _PLANT_LOOPS_SIZE:
        _PLANT_LOOPS.pop(next(iter(_PLANT_LOOPS)))
    _PLANT_LOOPS[structure] = loop
    return loop


def run_exported_evaluation(
    profile: str,
    speed_km_per_h: float,
    controller: str | Path,
    seed: int = 0,
    damper: DamperModel | str | Path | None = None,
    settings: Any = None,
    transport_delay_steps: int = 0,
    exchange: Any = None,
):
    """The evaluation of one condition with the exported controller in the loop (see the module notes).

    Same track, noise, substep rule (with its rerun when a run went faster than the substeps keep stable) and
    indices as :func:`efclab.simulate.full_vehicle_runs.run_evaluation`; the strategy is the controller's.

    Returns
    -------
    (EvaluationRun, ExportedRunInfo)
    """
    from efclab.simulate.conditions import (
        check_condition,
        condition_track_inputs,
        peak_deflection_rate_m_per_s,
        stable_substeps,
    )
    from efclab.simulate.damper_choice import load_damper
    from efclab.simulate.evaluation_settings import EvaluationSettings
    from efclab.simulate.full_vehicle_runs import EvaluationRun
    from efclab.simulate.loop_cache import measurement_noise
    from efclab.simulate.run_indices import EvaluationIndices, indices_of_run

    settings = settings if settings is not None else EvaluationSettings()
    check_condition(profile, speed_km_per_h)
    if not isinstance(damper, DamperModel):
        damper = load_damper(damper)
    if exchange is None:
        check_controller_path(controller)
    loop = plant_loop(profile, speed_km_per_h, damper, settings)
    controllers = open_controllers(controller, loop.vehicle.damper_count) if exchange is None else []
    try:
        track = condition_track_inputs(loop.vehicle, seed, settings)
        steps = track.time_s.size - 1
        noise = measurement_noise(loop, seed, steps, settings)

        def run(current_loop):
            for instance in controllers:
                instance.reset()
            return run_loop_with_controllers(
                current_loop, controllers, track.values, noise, transport_delay_steps, exchange
            )

        try:
            result, info = run(loop)
            needed = None
            if not settings.substeps:
                peak = peak_deflection_rate_m_per_s(result)
                needed = stable_substeps(
                    profile, speed_km_per_h, damper, settings.control_step_s, 1.25 * peak, settings.integrator
                )
        except SimulationDivergedError:
            if settings.substeps:
                raise
            substeps = loop.settings.substeps
            needed = max(
                2 * substeps,
                stable_substeps(profile, speed_km_per_h, damper, settings.control_step_s, None, settings.integrator),
            )
        if needed is not None and needed > loop.settings.substeps:
            logger.info("exported controller at %s %.0f km/h: rerun with %d substeps", profile, speed_km_per_h, needed)
            loop = plant_loop(profile, speed_km_per_h, damper, settings, needed)
            result, info = run(loop)
    finally:
        for instance in controllers:
            instance.close()
    numbers = indices_of_run(loop.vehicle, result, track, settings)
    strategy = controllers[0].strategy_name if controllers else "rig"
    indices = EvaluationIndices(
        profile=profile, speed_km_per_h=float(speed_km_per_h), strategy=strategy, seed=int(seed), **numbers
    )
    run_record = EvaluationRun(indices=indices, result=result, track=track, vehicle=loop.vehicle, settings=settings)
    return run_record, info


__all__ = [
    "CLibrary",
    "CLibraryController",
    "ExternalCommand",
    "FMUController",
    "open_controllers",
    "plant_loop",
    "run_exported_evaluation",
    "run_loop_with_controllers",
]
