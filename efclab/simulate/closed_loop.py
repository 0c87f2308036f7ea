"""The compiled closed-loop simulator: vehicle + dampers + sensing + controllers, one symbolic step, compiled once.

Each control step (1 ms by default) of the closed loop, at t_k = k*dt:

1. the carbody acceleration follows from the state at t_k, the track input and the damper forces under the
   command applied over the previous step;
2. each controller j measures its own bogie: carbody acceleration and velocity at its damper's mounting point,
   deflection y_cf across its damper and its rate; measurement noise is added and the sensing chain (filter,
   delay) applied;
3. strategy j turns the measurement into a demand (a level or a desired force), damper j's ``command_for`` into
   a command; the command enters a buffer of the damper's pure delay (at the control rate);
4. the delayed command is held over the step while RK4 (4 substeps by default) integrates the vehicle and the
   damper states, the track input interpolated linearly within the step; or, with ``integrator="exponential"``,
   the vehicle is advanced exactly (e^{A h} and its input integrals, :mod:`efclab.simulate.exponential`) and only
   the dampers' states by RK4 substeps, their forces fed back within the step (:meth:`ClosedLoop._exponential_step`).

The step is built once in CasADi SX, generated to C with a loop over the steps of a chunk, compiled and cached
(:func:`efclab.codegen.compile_stepper`; the exponential loop :func:`efclab.codegen.compile_linear_stepper`, whose C
does the dense products of the vehicle). Two kinds of numbers are inputs of the compiled code rather
than built into it, so one library serves them all: the vehicle's matrices (their nonzeros — another speed or
wheel profile loads the same library) and the strategy parameters a tuning loop varies (a strategy that offers
``tunable_parameters() -> dict[str, float]`` and ``with_parameters(mapping) -> Strategy``, returning a copy whose
``step`` accepts symbolic values; any other strategy has its values built into the code and its cache key).
Everything that depends only on those numbers (filter coefficients from the fractional order, products of
matrix entries and step sizes) is computed once per run, not per step (CasADi ``extract_parametric``), and
repeated subexpressions are computed once per step (``cse``).

A sensing chain (:class:`efclab.control.sensing.SensingChain`, or any object with ``state_size``,
``initial_state()`` and ``step(operations, state, measurement, noise) -> (state, Measurement)``) receives the true
signals and this step's noise samples; without one (``None``) the noise is added to the true signals directly.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import casadi
import numpy as np
import scipy.linalg
from numpy.lib.stride_tricks import as_strided

from efclab.backend import CASADI, rk4_steps
from efclab.codegen import (
    CompilerSettings,
    DelayLine,
    ImplausibleStateError,
    Stepper,
    cached_functions,
    compile_linear_stepper,
    compile_stepper,
    fingerprint,
    first_implausible_row,
)
from efclab.codegen.lanes import LANES, LaneStepper, compile_lane_stepper
from efclab.control.base import Strategy
from efclab.errors import InputError, SimulationDivergedError
from efclab.models.damper.base import DamperModel, Demand, Measurement
from efclab.models.vehicle.base import LinearVehicle
from efclab.parallel import retain_freed_memory
from efclab.simulate.exponential import VehicleDiscretisation, discretise
from efclab.simulate.result import SimulationResult

logger = logging.getLogger(__name__)

MEASUREMENT_CHANNELS = ("carbody_acceleration", "carbody_velocity", "deflection", "deflection_rate")
INTEGRATORS = ("rk4", "exponential")


@dataclass(frozen=True)
class SimulationSettings:
    """Numerical settings of a closed-loop simulation.

    Attributes
    ----------
    control_step_s : the controller's sample time, s (1 kHz by default, as the paper's HIL)
    substeps : RK4 substeps per control step (4 x 0.25 ms by default): of the whole closed loop with
        ``integrator="rk4"``, of the dampers' own states only with ``"exponential"``
    chunk_steps : control steps per call of the compiled loop (which checks every state for divergence as it runs).
        A call and its chunk of input rows cost ~45 us of Python: 5000 steps a call ran a 20 s exponential EFC run
        in 0.97x the time of 1000 (median of 30 paired rounds), and keep the delay study's chunk of 918 states at
        37 MB when it keeps no states
    state_limit : a vehicle coordinate or velocity beyond this (m, rad, m/s, rad/s) counts as diverged
    compiler : how the step is compiled
    integrator : ``"rk4"``: classical RK4 of vehicle and dampers together; ``"exponential"``: the linear
        vehicle exactly over the step (:mod:`efclab.simulate.exponential`), the dampers by RK4 substeps on the
        predicted deflection rate, their forces fed back piecewise linearly (see :class:`ClosedLoop`)
    corrections : with ``"exponential"``: damper integrations per step (1: predictor only; 2: once more on the
        deflection rate the first pass's forces give)
    """

    control_step_s: float = 1e-3
    substeps: int = 4
    chunk_steps: int = 5000
    state_limit: float = 10.0
    compiler: CompilerSettings = field(default_factory=CompilerSettings)
    integrator: str = "rk4"
    corrections: int = 1

    def __post_init__(self) -> None:
        if not (math.isfinite(self.control_step_s) and self.control_step_s > 0):
            raise ValueError(f"SimulationSettings.control_step_s must be positive, got {self.control_step_s!r}")
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"SimulationSettings.integrator must be one of {INTEGRATORS}, got {self.integrator!r}")
        for name in ("substeps", "chunk_steps", "corrections"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"SimulationSettings.{name} must be an integer >= 1, got {value!r}")
        if not (math.isfinite(self.state_limit) and self.state_limit > 0):
            raise ValueError(f"SimulationSettings.state_limit must be positive, got {self.state_limit!r}")


def delay_steps(delay_s: float, control_step_s: float) -> int:
    """A pure delay as a whole number of control steps (rounded to the nearest)."""
    steps = round(delay_s / control_step_s)
    if abs(steps * control_step_s - delay_s) > 1e-9 + 1e-6 * delay_s:
        logger.info("delay %.6f s rounded to %d control steps of %.6f s", delay_s, steps, control_step_s)
    return int(steps)


def tunable_parameters(strategy: Strategy) -> dict[str, float]:
    """The parameters a strategy offers as inputs of the compiled step (empty if it offers none)."""
    method = getattr(strategy, "tunable_parameters", None)
    if method is None:
        return {}
    return {str(name): float(value) for name, value in dict(method()).items()}


def _with_parameters(strategy: Strategy, values: Mapping[str, Any]) -> Strategy:
    if not values:
        return strategy
    return strategy.with_parameters(dict(values))  # type: ignore[attr-defined]


def derived_name(name: str, order: int) -> str:
    """Name of the rate (order 1) or acceleration (order 2) of a coordinate named with its unit (``_m``, ``_rad``)."""
    kind = ("velocity", "acceleration")[order - 1]
    for unit in ("m", "rad"):
        if name.endswith(f"_{unit}"):
            suffix = f"{unit}_per_s" if order == 1 else f"{unit}_per_s2"
            return f"{name[: -len(unit) - 1]}_{kind}_{suffix}"
    return f"{name}_{kind}"


@dataclass(frozen=True)
class _Slice:
    start: int
    stop: int

    @property
    def size(self) -> int:
        return self.stop - self.start


class ClosedLoop:
    """A vehicle with one damper model, one strategy and (optionally) one sensing chain per damper.

    Parameters
    ----------
    vehicle : the linear vehicle model
    dampers : one damper model per row of ``vehicle.damper_deflection``
    strategies : one control strategy per damper, each fed by its own damper's measurements
    sensing : one sensing chain per damper, or ``None`` (ideal measurement)
    settings : numerical settings
    """

    def __init__(
        self,
        vehicle: LinearVehicle,
        dampers: Sequence[DamperModel],
        strategies: Sequence[Strategy],
        sensing: Sequence[Any | None] | None = None,
        settings: SimulationSettings | None = None,
    ):
        count = vehicle.damper_count
        dampers = tuple(dampers)
        strategies = tuple(strategies)
        sensing = tuple(sensing) if sensing is not None else (None,) * count
        for label, items in (("damper models", dampers), ("strategies", strategies), ("sensing chains", sensing)):
            if len(items) != count:
                raise InputError(f"the vehicle has {count} damper(s); got {len(items)} {label}")
        self.vehicle = vehicle
        self.dampers = dampers
        self.strategies = strategies
        self.sensing = sensing
        self.settings = settings if settings is not None else SimulationSettings()
        for strategy in strategies:
            sample_time = getattr(strategy, "sample_time_s", None)
            if sample_time is not None and not math.isclose(sample_time, self.settings.control_step_s, rel_tol=1e-9):
                raise InputError(
                    f"strategy {strategy.name} is discretised for {sample_time} s, "
                    f"the simulation steps {self.settings.control_step_s} s"
                )
        self.delay_steps = tuple(delay_steps(d.command_delay_s, self.settings.control_step_s) for d in dampers)
        self.default_parameters = tuple(tunable_parameters(strategy) for strategy in strategies)
        self._build_layout()
        self._step_functions: tuple[casadi.Function, casadi.Function] | None = None
        self._stepper: Stepper | None = None
        self._lane_stepper: LaneStepper | None = None
        self._discretisation: VehicleDiscretisation | None = None
        self._vehicle_values: np.ndarray | None = None

    # ----------------------------------------------------------------------------------------------- layout
    def _build_layout(self) -> None:
        vehicle = self.vehicle
        names: list[str] = list(vehicle.coordinate_names)
        names += [derived_name(name, 1) for name in vehicle.coordinate_names]
        slices: dict[str, list[_Slice]] = {
            "damper": [],
            "strategy": [],
            "sensing": [],
            "buffer": [],
            "previous": [],
            "line": [],
        }

        def add(kind: str, labels: list[str]) -> None:
            start = len(names)
            names.extend(labels)
            slices[kind].append(_Slice(start, len(names)))

        for j, damper in enumerate(self.dampers):
            add("damper", [f"damper_{j + 1}_state_{i}" for i in range(damper.state_size)])
        for j, strategy in enumerate(self.strategies):
            add("strategy", [f"controller_{j + 1}_state_{i}" for i in range(strategy.state_size)])
        for j, chain in enumerate(self.sensing):
            size = 0 if chain is None else int(chain.state_size)
            add("sensing", [f"sensing_{j + 1}_state_{i}" for i in range(size)])
        for j, steps in enumerate(self.delay_steps):
            add("buffer", [f"damper_{j + 1}_command_buffer_{i}" for i in range(steps)])
        for j, damper in enumerate(self.dampers):
            add("previous", [f"damper_{j + 1}_applied_{damper.command_name}"])
        for j, chain in enumerate(self.sensing):  # last: the step does not give them, the loop does (delay_lines)
            add("line", [f"sensing_{j + 1}_line_{i}" for i in range(int(getattr(chain, "line_size", 0)))])
        self.state_names = tuple(names)
        self.slices = slices
        self.continuous_size = 2 * vehicle.size + sum(d.state_size for d in self.dampers)
        self.input_size = 2 * len(vehicle.track_input_names) + len(MEASUREMENT_CHANNELS) * vehicle.damper_count
        self.parameter_names = tuple(
            f"controller_{j + 1}.{name}" for j, values in enumerate(self.default_parameters) for name in values
        )
        output_names: list[str] = [derived_name(name, 2) for name in vehicle.coordinate_names]
        for j, damper in enumerate(self.dampers):
            label = f"damper_{j + 1}"
            demand_name = "desired_force_N" if self.strategies[j].demand is Demand.FORCE else "level"
            output_names += [
                f"carbody_mount_{j + 1}_displacement_m",
                f"carbody_mount_{j + 1}_velocity_m_per_s",
                f"carbody_mount_{j + 1}_acceleration_m_per_s2",
                f"{label}_deflection_m",
                f"{label}_deflection_rate_m_per_s",
                f"{label}_force_N",
                f"{label}_command_{damper.command_name}",
                f"{label}_applied_{damper.command_name}",
                f"controller_{j + 1}_{demand_name}",
                f"controller_{j + 1}_allocation",
                f"controller_{j + 1}_measured_carbody_acceleration_m_per_s2",
                f"controller_{j + 1}_measured_carbody_velocity_m_per_s",
                f"controller_{j + 1}_measured_deflection_m",
                f"controller_{j + 1}_measured_deflection_rate_m_per_s",
            ]
        for name in vehicle.outputs:
            output_names += [name, derived_name(name, 1), derived_name(name, 2)]
        output_names += list(vehicle.track_input_names)
        self.output_names = tuple(output_names)

    @property
    def state_size(self) -> int:
        return len(self.state_names)

    def initial_state(self) -> np.ndarray:
        """At rest: vehicle still, each model's own initial state, buffers at the damper's level-0 command."""
        state = np.zeros(self.state_size)
        for j, damper in enumerate(self.dampers):
            piece = self.slices["damper"][j]
            state[piece.start : piece.stop] = damper.initial_state()
            rest = damper.passive_command(0.0)
            state[self.slices["buffer"][j].start : self.slices["buffer"][j].stop] = rest
            state[self.slices["previous"][j].start] = rest
        for j, strategy in enumerate(self.strategies):
            piece = self.slices["strategy"][j]
            state[piece.start : piece.stop] = strategy.initial_state()
        for j, chain in enumerate(self.sensing):
            if chain is not None:
                piece = self.slices["sensing"][j]
                state[piece.start : piece.stop] = chain.initial_state()
        return state

    def parameter_vector(self, parameters: Mapping[str, float] | Sequence[Mapping[str, float]] | None) -> np.ndarray:
        """The parameter input of the compiled step.

        ``parameters`` is a mapping applied to every controller that has those names, or one mapping per
        controller; names a controller does not offer are an error. Missing names keep the strategy's values.
        """
        count = len(self.strategies)
        if parameters is None:
            per_controller: list[Mapping[str, float]] = [{}] * count
        elif isinstance(parameters, Mapping):
            offered = {name for values in self.default_parameters for name in values}
            unknown = sorted(set(parameters) - offered)
            if unknown:
                raise InputError(f"unknown controller parameter(s) {', '.join(unknown)}; offered: {sorted(offered)}")
            per_controller = [
                {k: v for k, v in parameters.items() if k in self.default_parameters[j]} for j in range(count)
            ]
        else:
            per_controller = list(parameters)
            if len(per_controller) != count:
                raise InputError(f"give one parameter mapping per controller ({count})")
            for j, values in enumerate(per_controller):
                unknown = sorted(set(values) - set(self.default_parameters[j]))
                if unknown:
                    raise InputError(f"controller {j + 1} has no parameter(s) {', '.join(unknown)}")
        vector = [
            float(per_controller[j].get(name, default))
            for j, values in enumerate(self.default_parameters)
            for name, default in values.items()
        ]
        return np.asarray(vector, dtype=float)

    def input_rows(self, track_inputs: np.ndarray, noise: np.ndarray | None = None) -> np.ndarray:
        """Per-step inputs (steps x inputs): track samples at both ends of each step, then the noise.

        Parameters
        ----------
        track_inputs : (steps + 1) x m samples of every track input on the control grid, m
        noise : steps x dampers x 4 measurement noise (acceleration m/s^2, velocity m/s, deflection m, rate m/s)
        """
        track, noise_matrix = self.checked_inputs(track_inputs, noise)
        return self.input_block(
            track, noise_matrix, 0, track.shape[0] - 1, np.empty((track.shape[0] - 1, self.input_size))
        )

    def checked_inputs(
        self, track_inputs: np.ndarray, noise: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """(track, noise as steps x channels or None), validated (see :meth:`input_rows`)."""
        track = np.asarray(track_inputs, dtype=float)
        m = len(self.vehicle.track_input_names)
        if track.ndim != 2 or track.shape[1] != m or track.shape[0] < 2:
            raise InputError(f"track inputs must be (steps + 1) x {m} samples, got shape {track.shape}")
        if not np.all(np.isfinite(track)):
            raise InputError("track inputs contain NaN or infinite values")
        steps = track.shape[0] - 1
        if noise is None:
            return track, None
        noise = np.asarray(noise, dtype=float)
        expected = (steps, self.vehicle.damper_count, len(MEASUREMENT_CHANNELS))
        if noise.shape != expected:
            raise InputError(f"measurement noise must have shape {expected}, got {noise.shape}")
        if not np.all(np.isfinite(noise)):
            raise InputError("measurement noise contains NaN or infinite values")
        return track, noise.reshape(steps, len(MEASUREMENT_CHANNELS) * self.vehicle.damper_count)

    def input_block(
        self,
        track: np.ndarray,
        noise: np.ndarray | None,
        first: int,
        stop: int,
        rows: np.ndarray,
        zero_noise: bool = True,
    ) -> np.ndarray:
        """The input rows of steps first..stop - 1 written into ``rows`` (stop - first rows); ``zero_noise``
        False: without noise, the noise columns of ``rows`` are zero already (a buffer made with np.zeros)."""
        m = track.shape[1]
        if track.flags.c_contiguous:  # samples k and k + 1 are 2m contiguous numbers: one copy, not two
            rows[:, : 2 * m] = as_strided(track[first:], shape=(stop - first, 2 * m), strides=track.strides)
        else:
            rows[:, :m], rows[:, m : 2 * m] = track[first:stop], track[first + 1 : stop + 1]
        if noise is not None:
            rows[:, 2 * m :] = noise[first:stop]
        elif zero_noise:
            rows[:, 2 * m :] = 0.0
        return rows

    # ------------------------------------------------------------------------------------- symbolic step
    def _vehicle_matrices(self) -> dict[str, casadi.DM]:
        """M^-1 K, M^-1 C, M^-1 K_w, M^-1 C_w and M^-1 e^T as sparse matrices (their nonzeros are code inputs)."""
        vehicle = self.vehicle
        mass_inverse = np.linalg.inv(vehicle.mass)
        products = {
            "stiffness": mass_inverse @ vehicle.stiffness,
            "damping": mass_inverse @ vehicle.damping,
            "track_stiffness": mass_inverse @ vehicle.track_stiffness,
            "track_damping": mass_inverse @ vehicle.track_damping,
            "damper_gain": mass_inverse @ vehicle.damper_deflection.T,
        }
        matrices = {name: casadi.sparsify(casadi.DM(value)) for name, value in products.items()}
        if self.settings.integrator == "exponential":
            # How the dampers' forces over the step move their own deflection rates at its end (the predictor's
            # matrix; dense, so every speed has the same structure).
            rates = np.hstack([np.zeros_like(vehicle.damper_deflection), vehicle.damper_deflection])
            matrices["rate_coupling"] = casadi.DM(rates @ self.discretisation().force_gain)
        return matrices

    def discretisation(self) -> VehicleDiscretisation:
        """The vehicle over one control step (exponential integrator), computed once per loop."""
        if self._discretisation is None:
            self._discretisation = discretise(self.vehicle, self.settings.control_step_s, self.settings.substeps)
        return self._discretisation

    def with_vehicle(self, vehicle: LinearVehicle) -> ClosedLoop:
        """The same loop on another vehicle of the same structure (another speed, wheel profile or parameter set).

        The symbolic step and the compiled loop are shared when only the vehicle's matrix entries differ (same
        names, same sparsity, same measurement and output rows, which are built into the code); otherwise the
        new loop builds its own.
        """
        loop = ClosedLoop(vehicle, self.dampers, self.strategies, self.sensing, self.settings)
        if self._same_structure(loop):
            loop._step_functions = self._step_functions
            loop._stepper = self._stepper
            loop._lane_stepper = self._lane_stepper
        return loop

    def _same_structure(self, other: ClosedLoop) -> bool:
        mine, theirs = self.vehicle, other.vehicle
        if (mine.coordinate_names, mine.track_input_names) != (theirs.coordinate_names, theirs.track_input_names):
            return False
        if mine.outputs.keys() != theirs.outputs.keys():
            return False
        rows = [(mine.damper_deflection, theirs.damper_deflection), (mine.carbody_mount, theirs.carbody_mount)]
        rows += [(mine.outputs[name], theirs.outputs[name]) for name in mine.outputs]
        if not all(np.array_equal(np.asarray(a), np.asarray(b)) for a, b in rows):
            return False
        matrices = zip(self._vehicle_matrices().values(), other._vehicle_matrices().values(), strict=True)
        return all(a.sparsity() == b.sparsity() for a, b in matrices)

    def vehicle_values(self) -> np.ndarray:
        """The nonzeros of :meth:`_vehicle_matrices`, in order: the vehicle input of the compiled step (computed
        once per loop: the vehicle does not change)."""
        if self._vehicle_values is None:
            values = [np.asarray(matrix.nonzeros(), dtype=float) for matrix in self._vehicle_matrices().values()]
            self._vehicle_values = np.concatenate(values) if values else np.zeros(0)
        return self._vehicle_values.copy()

    def step_functions(self) -> tuple[casadi.Function, casadi.Function]:
        """The control step as CasADi SX functions: ``step (z, u, q) -> (z_next, y)`` and ``constants (p, v) -> q``.

        ``p`` are the strategy parameters (:meth:`parameter_vector`), ``v`` the vehicle's matrix entries
        (:meth:`vehicle_values`), ``q`` every expression of the step that depends on nothing else. With the
        exponential integrator the step is ``(z, u, q, f) -> (z_next, y, r)`` (see :meth:`stepper`). With delay lines
        (:meth:`delay_lines`) z_next omits their registers, the end of z: the compiled loop moves them.
        """
        if self._step_functions is None:
            self._step_functions = cached_functions(self._structure_fingerprint(), self._built_step_functions)
        return self._step_functions

    def _structure_fingerprint(self) -> str | None:
        """What the symbolic step is built from (:func:`efclab.codegen.fingerprint`): dampers, strategies,
        sensing, settings and the vehicle's structure (names, measurement and output rows, the sparsity of its
        matrices; their values are inputs of the step)."""
        vehicle = self.vehicle
        structure = (
            tuple(vehicle.coordinate_names),
            tuple(vehicle.track_input_names),
            tuple((name, np.asarray(row, dtype=float)) for name, row in vehicle.outputs.items()),
            np.asarray(vehicle.damper_deflection, dtype=float),
            np.asarray(vehicle.carbody_mount, dtype=float),
            tuple(matrix.sparsity().serialize() for matrix in self._vehicle_matrices().values()),
        )
        return fingerprint(("closed-loop step", self.dampers, self.strategies, self.sensing, self.settings, structure))

    def _built_step_functions(self) -> tuple[casadi.Function, casadi.Function]:
        step = self._step_expressions()
        inputs, outputs = [step["z"], step["u"]], [step["z_next"], step["y"]]
        input_names, output_names = ["z", "u", "q"], ["z_next", "y"]
        if "f" in step:
            outputs.append(step["r"])
            input_names.append("f")
            output_names.append("r")
        p, v = step["p"], step["v"]
        expressions, symbols, parametric = casadi.extract_parametric(outputs, casadi.vertcat(p, v))
        expressions = casadi.cse(expressions)
        # p and v themselves stay inputs where they appear alone; the extracted expressions follow them.
        q = casadi.vertcat(p, v, *symbols)
        inputs.append(q)
        if "f" in step:
            inputs.append(step["f"])
        constants = casadi.densify(casadi.vertcat(p, v, *parametric))
        function = casadi.Function(
            "closed_loop_step", inputs, [casadi.densify(e) for e in expressions], input_names, output_names
        )
        return function, casadi.Function("closed_loop_constants", [p, v], [constants], ["p", "v"], ["q"])

    def constants(self, parameter_vector: np.ndarray) -> np.ndarray:
        """The constants input of the compiled loop for these strategy parameters and this vehicle.

        The step's q; with the exponential integrator followed by the vehicle's Phi, track gain and force gain
        (column-major), the numbers of this speed and profile.
        """
        _, function = self.step_functions()
        q = np.asarray(function(parameter_vector, self.vehicle_values()), dtype=float).reshape(-1)
        if self.settings.integrator != "exponential":
            return q
        exact = self.discretisation()
        matrices = (
            np.vstack([exact.transition, exact.acceleration_transition]),
            np.vstack([exact.track_gain, exact.acceleration_track_gain]),
            exact.force_gain,
        )
        return np.concatenate([q, *(matrix.ravel(order="F") for matrix in matrices)])

    def stepper(self) -> Stepper:
        """The compiled loop over the steps (cached on disk by its code, which holds no vehicle numbers).

        With the exponential integrator the loop's C computes the vehicle's free response f = Phi x + G (w(0),
        w(h)) and the accelerations without the damper forces before the step, and adds the dampers' forces H r
        after it (:func:`efclab.codegen.compile_linear_stepper`).
        """
        if self._stepper is None:
            step = self.step_functions()[0]
            lines = self.delay_lines()
            if self.settings.integrator == "exponential":
                linear_size, track_inputs = 2 * self.vehicle.size, 2 * len(self.vehicle.track_input_names)
                self._stepper = compile_linear_stepper(step, linear_size, track_inputs, self.settings.compiler)
            else:
                self._stepper = compile_stepper(step, self.settings.compiler, lines)
        return self._stepper

    def lane_stepper(self) -> LaneStepper:
        """The compiled loop for up to LANES runs at once (parameter points, seeds), one per SIMD lane
        (:func:`efclab.codegen.lanes.compile_lane_stepper`); the RK4 loop's runs go one by one."""
        if self._lane_stepper is None:
            single = self.stepper()
            if self.settings.integrator == "exponential":
                step = self.step_functions()[0]
                linear_size, track_inputs = 2 * self.vehicle.size, 2 * len(self.vehicle.track_input_names)
                self._lane_stepper = compile_lane_stepper(
                    step, single, linear_size, track_inputs, self.settings.compiler
                )
            else:
                self._lane_stepper = LaneStepper(single, single.constant_size, "single", None)
        return self._lane_stepper

    def delay_lines(self) -> tuple[DelayLine, ...]:
        """The delay lines of the sensing chains that have one (their taps picked by the compiled loop)."""
        lines = []
        for chain, piece, registers in zip(self.sensing, self.slices["sensing"], self.slices["line"], strict=True):
            line = chain.delay_line(piece.start, registers.start) if hasattr(chain, "delay_line") else None
            if line is not None:
                lines.append(line)
        if lines and self.settings.integrator == "exponential":
            raise InputError("a variable delay line runs in the RK4 loop only (integrator = 'rk4')")
        return tuple(lines)

    def _step_expressions(self):
        """One control step: the symbols (z, u, p, v) and the expressions (z_next, y)."""
        vehicle = self.vehicle
        n = vehicle.size
        m = len(vehicle.track_input_names)
        dt = self.settings.control_step_s
        z = casadi.SX.sym("z", self.state_size)
        u = casadi.SX.sym("u", self.input_size)
        p = casadi.SX.sym("p", len(self.parameter_names))
        track_start = u[:m]
        track_end = u[m : 2 * m]
        noise = u[2 * m :]
        track_rate = (track_end - track_start) / dt

        v = casadi.SX.sym("v", self.vehicle_values().size)
        matrices, position = {}, 0
        for name, matrix in self._vehicle_matrices().items():
            count = matrix.nnz()
            matrices[name] = casadi.SX(matrix.sparsity(), v[position : position + count])
            position += count
        stiffness, damping = matrices["stiffness"], matrices["damping"]
        track_stiffness, track_damping = matrices["track_stiffness"], matrices["track_damping"]
        damper_gain = matrices["damper_gain"]
        deflection_rows = [casadi.sparsify(casadi.DM(row[None, :])) for row in vehicle.damper_deflection]
        mount_rows = [casadi.sparsify(casadi.DM(row[None, :])) for row in vehicle.carbody_mount]
        damper_offsets = np.cumsum([2 * n] + [d.state_size for d in self.dampers])

        def dynamics(x, track, rate_of_track, commands):
            """Continuous closed-loop state derivative and the damper forces, commands held."""
            q, dq = x[:n], x[n : 2 * n]
            forces, derivatives = [], []
            for j, damper in enumerate(self.dampers):
                state = x[int(damper_offsets[j]) : int(damper_offsets[j + 1])]
                deflection = casadi.mtimes(deflection_rows[j], q)
                deflection_rate = casadi.mtimes(deflection_rows[j], dq)
                forces.append(damper.force(CASADI, state, deflection, deflection_rate, commands[j]))
                derivatives.append(damper.derivative(CASADI, state, deflection, deflection_rate, commands[j]))
            force_vector = casadi.vertcat(*forces)
            acceleration = (
                -casadi.mtimes(stiffness, q)
                - casadi.mtimes(damping, dq)
                + casadi.mtimes(track_stiffness, track)
                + casadi.mtimes(track_damping, rate_of_track)
                - casadi.mtimes(damper_gain, force_vector)
            )
            return casadi.vertcat(dq, acceleration, *derivatives), acceleration, forces

        x = z[: self.continuous_size]
        previous = [z[piece.start] for piece in self.slices["previous"]]
        exponential = self.settings.integrator == "exponential"
        if exponential:
            # The loop's C gives the vehicle after the step without the damper forces (2n) and the accelerations
            # now without them (n): dense products that vectorise there.
            free_response = casadi.SX.sym("f", 3 * n)
            _, _, forces = dynamics(x, track_start, track_rate, previous)
            acceleration = free_response[2 * n :] - casadi.mtimes(damper_gain, casadi.vertcat(*forces))
        else:
            _, acceleration, forces = dynamics(x, track_start, track_rate, previous)
        q, dq = x[:n], x[n : 2 * n]

        parameter_offset = 0
        next_pieces: dict[str, list[Any]] = {"strategy": [], "sensing": [], "buffer": [], "previous": []}
        outputs: list[Any] = [acceleration[i] for i in range(n)]
        applied_commands = []
        for j, (damper, strategy, chain) in enumerate(zip(self.dampers, self.strategies, self.sensing, strict=True)):
            names = list(self.default_parameters[j])
            symbols = {name: p[parameter_offset + i] for i, name in enumerate(names)}
            parameter_offset += len(names)
            strategy = _with_parameters(strategy, symbols)
            displacement_mount = casadi.mtimes(mount_rows[j], q)
            velocity_mount = casadi.mtimes(mount_rows[j], dq)
            acceleration_mount = casadi.mtimes(mount_rows[j], acceleration)
            deflection = casadi.mtimes(deflection_rows[j], q)
            deflection_rate = casadi.mtimes(deflection_rows[j], dq)
            channel = noise[len(MEASUREMENT_CHANNELS) * j : len(MEASUREMENT_CHANNELS) * (j + 1)]
            true = Measurement(acceleration_mount, velocity_mount, deflection, deflection_rate)
            if chain is None:
                measured = Measurement(
                    *(getattr(true, name) + channel[i] for i, name in enumerate(MEASUREMENT_CHANNELS))
                )
            else:
                piece = self.slices["sensing"][j]
                sensing_state, measured = chain.step(CASADI, z[piece.start : piece.stop], true, channel)
                next_pieces["sensing"].append(sensing_state)
            piece = self.slices["strategy"][j]
            result = strategy.step(CASADI, z[piece.start : piece.stop], measured)
            next_pieces["strategy"].append(result.state)
            command = damper.command_for(CASADI, strategy.demand, result.value, measured)
            buffer = self.slices["buffer"][j]
            if buffer.size:
                applied = z[buffer.start]
                next_pieces["buffer"].append(casadi.vertcat(z[buffer.start + 1 : buffer.stop], command))
            else:
                applied = command
            applied_commands.append(applied)
            next_pieces["previous"].append(applied)
            outputs += [
                displacement_mount,
                velocity_mount,
                acceleration_mount,
                deflection,
                deflection_rate,
                forces[j],
                command,
                applied,
                result.value,
                result.allocation,
                measured.carbody_acceleration,
                measured.carbody_velocity,
                measured.deflection,
                measured.deflection_rate,
            ]
        for row in vehicle.outputs.values():
            row = casadi.sparsify(casadi.DM(np.asarray(row, dtype=float).reshape(1, -1)))
            outputs += [casadi.mtimes(row, q), casadi.mtimes(row, dq), casadi.mtimes(row, acceleration)]
        outputs += [track_start[i] for i in range(m)]

        symbols = {"z": z, "u": u, "p": p, "v": v}
        if exponential:
            x, coupling = self._exponential_step(
                x, free_response[: 2 * n], acceleration, applied_commands, matrices["rate_coupling"], deflection_rows
            )
            symbols.update(f=free_response, r=coupling)
        else:
            # RK4 over the substeps, commands held, track interpolated linearly within the step.
            def derivative(fraction, state):
                track = track_start + fraction * (track_end - track_start)
                return dynamics(state, track, track_rate, applied_commands)[0]

            x = rk4_steps(derivative, x, dt, self.settings.substeps)

        z_next = casadi.vertcat(
            x,
            *next_pieces["strategy"],
            *next_pieces["sensing"],
            *next_pieces["buffer"],
            *next_pieces["previous"],
        )
        stepped = self.state_size - sum(piece.size for piece in self.slices["line"])  # the loop moves the lines
        if z_next.numel() != stepped:
            raise ValueError(f"closed-loop state size changed over a step: {z_next.numel()} != {stepped}")
        # Dense outputs: a structurally zero row would change the layout of the results.
        return {**symbols, "z_next": casadi.densify(z_next), "y": casadi.densify(casadi.vertcat(*outputs))}

    def _exponential_step(self, x, free_response, acceleration, commands, rate_coupling, deflection_rows):
        """The continuous state after one step of the exponential integrator, and the forces the vehicle gets.

        The vehicle's part is the free response f (computed in the loop's C) plus H r after the step, r the
        dampers' forces at the ends and middles of their substeps, t_p = p h / 2N (the force piecewise quadratic
        through them; the state at a middle from the cubic Hermite interpolant of its substep, whose end slope is
        the next substep's first RK4 stage).

        The dampers' states are integrated by RK4 over the N substeps, each on the deflection rate of its own
        damper, quadratic in time through its value and slope (the deflection acceleration) at the step start and
        its predicted value at the end; the deflection is its integral. The prediction closes the loop within
        the step: the end rate of the free response plus the effect of the forces, predicted to first order from
        the force and its rate at the step start (predictor; measured: index errors 1e-5 of the RMS jerk, 1e-6
        of the others, against 12-substep RK4). Each further correction (``corrections``) integrates the dampers
        again on the end rate the last pass's forces give. The vehicle then takes the forces of the last pass,
        so the damper states stay with the rate they were integrated on (a mismatch of O(h^3) at the step end).
        A damper's linear states (the MR damper's current lag) are exact at every stage instead
        (:func:`_exact_linear_states`; the EFC loop 10 % faster).
        """
        vehicle = self.vehicle
        n, dt, substeps = vehicle.size, self.settings.control_step_s, self.settings.substeps
        substep = dt / substeps
        q, dq = x[:n], x[n : 2 * n]
        offsets = np.cumsum([2 * n] + [d.state_size for d in self.dampers])
        starts = []
        for j, damper in enumerate(self.dampers):
            state = x[int(offsets[j]) : int(offsets[j + 1])]
            deflection = casadi.mtimes(deflection_rows[j], q)
            rate = casadi.mtimes(deflection_rows[j], dq)
            rate_of_rate = casadi.mtimes(deflection_rows[j], acceleration)
            force = damper.force(CASADI, state, deflection, rate, commands[j])
            force_rate = _damper_force_rate(damper)(state, deflection, rate, rate_of_rate, commands[j])
            starts.append((state, deflection, rate, rate_of_rate, force, force_rate))
        points = [p * substep / 2 for p in range(2 * substeps + 1)]
        forces = [force + force_rate * t for (*_, force, force_rate) in starts for t in points]
        end_rates = [casadi.mtimes(deflection_rows[j], free_response[n : 2 * n]) for j in range(len(self.dampers))]
        for _ in range(self.settings.corrections):
            predicted = casadi.vertcat(*end_rates) + casadi.mtimes(rate_coupling, casadi.vertcat(*forces))
            forces, ends = [], []
            for j, damper in enumerate(self.dampers):
                state, deflection, rate, rate_of_rate, force, _ = starts[j]
                # rate(t) = v0 + a0 t + c t^2 through v(h) = predicted; deflection(t) its integral.
                curvature = (predicted[j] - rate - rate_of_rate * dt) / dt**2

                def motion(t, deflection=deflection, rate=rate, rate_of_rate=rate_of_rate, curvature=curvature):
                    return (
                        deflection + rate * t + rate_of_rate * t**2 / 2 + curvature * t**3 / 3,
                        rate + rate_of_rate * t + curvature * t**2,
                    )

                def derivative(s, t, damper=damper, command=commands[j], motion=motion):
                    return damper.derivative(CASADI, s, *motion(t), command)

                exact = _exact_linear_states(damper, state, commands[j], points)
                forces.append(force)
                k1 = derivative(state, 0.0)
                for index in range(substeps):
                    t = index * substep
                    k2 = derivative(exact(state + 0.5 * substep * k1, 2 * index + 1), t + 0.5 * substep)
                    k3 = derivative(exact(state + 0.5 * substep * k2, 2 * index + 1), t + 0.5 * substep)
                    k4 = derivative(exact(state + substep * k3, 2 * index + 2), t + substep)
                    end = exact(state + (substep / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4), 2 * index + 2)
                    end_rate = derivative(end, t + substep)  # the next substep's k1
                    # The state at the middle from the cubic Hermite interpolant of the substep (O(h^4)).
                    middle = exact(0.5 * (state + end) + (substep / 8.0) * (k1 - end_rate), 2 * index + 1)
                    forces.append(damper.force(CASADI, middle, *motion(t + 0.5 * substep), commands[j]))
                    forces.append(damper.force(CASADI, end, *motion(t + substep), commands[j]))
                    state, k1 = end, end_rate
                ends.append(state)
        return casadi.vertcat(free_response, *ends), casadi.vertcat(*forces)


def _exact_linear_states(damper: DamperModel, start: Any, command: Any, times_s: Sequence[float]):
    """``exact(state, p)``: ``state`` with the damper's linear states (if it declares them) replaced by their exact
    values at times_s[p] from ``start`` under the held command.

    A damper may offer ``linear_states() -> (first, A, b)``: state[first:] follows s' = A s + b c on its own (the
    MR damper's current lag). Its RK4 stages at one time then carry the same values, so the expressions that
    depend on them only (the MR damper's current law: two exponentials) are computed once per time, 2N + 1
    times per step instead of 4N + 3, and the lag is exact rather than RK4's.
    """
    linear = getattr(damper, "linear_states", None)
    if linear is None:
        return lambda state, _point: state
    first, matrix, gain = linear()
    size = matrix.shape[0]
    block = np.zeros((size + 1, size + 1))
    block[:size, :size], block[:size, size] = matrix, gain
    values = []
    for time_s in times_s:
        # [[A, b], [0, 0]] exponentiated: the response to the initial state and to the held command.
        propagator = scipy.linalg.expm(block * time_s)
        values.append(
            casadi.mtimes(casadi.DM(propagator[:size, :size]), start[first:]) + propagator[:size, size] * command
        )
    return lambda state, point: casadi.vertcat(state[:first], values[point])


def _damper_force_rate(damper: DamperModel) -> casadi.Function:
    """(state, deflection, rate, its rate, command) -> dF/dt of a damper at a held command (SX, inlined)."""
    state = casadi.SX.sym("state", damper.state_size)
    deflection, rate, rate_of_rate, command = (casadi.SX.sym(name) for name in ("x", "v", "a", "c"))
    force = damper.force(CASADI, state, deflection, rate, command)
    derivative = damper.derivative(CASADI, state, deflection, rate, command)
    arguments = casadi.vertcat(state, deflection, rate)
    force_rate = casadi.jtimes(force, arguments, casadi.vertcat(derivative, rate, rate_of_rate))
    return casadi.Function("damper_force_rate", [state, deflection, rate, rate_of_rate, command], [force_rate])


class CompiledSimulator:
    """Runs a :class:`ClosedLoop` through its compiled loop, chunk by chunk."""

    def __init__(self, loop: ClosedLoop):
        self.loop = loop
        self.stepper = loop.stepper()
        retain_freed_memory()  # every run allocates its states and outputs anew (tens of MB)

    def simulate(
        self,
        track_inputs: np.ndarray,
        noise: np.ndarray | None = None,
        parameters: Mapping[str, float] | Sequence[Mapping[str, float]] | None = None,
        initial_state: np.ndarray | None = None,
        keep_states: bool = True,
    ) -> SimulationResult:
        """Simulate the closed loop over the track input samples.

        Parameters
        ----------
        track_inputs : (steps + 1) x m samples of each track input on the control grid (each already delayed
            by its own ``track_input_delays_s``; see :mod:`efclab.simulate.inputs`), m
        noise : optional steps x dampers x 4 measurement noise, precomputed from a numpy Generator
        parameters : values of the strategies' tunable parameters (see :meth:`ClosedLoop.parameter_vector`)
        initial_state : closed-loop state at t = 0 (default: at rest)
        keep_states : False: the result holds the outputs and the final state only (its ``states`` has no rows).
            The delay study's loop has 918 states (its delay lines): its 120 s runs wrote 880 MB of states that
            nothing read.

        Raises
        ------
        SimulationDivergedError : the state became non-finite or left ``state_limit``
        """
        loop = self.loop
        track, noise_matrix = loop.checked_inputs(track_inputs, noise)
        parameter_vector = loop.parameter_vector(parameters)
        constants = loop.constants(parameter_vector)
        state = loop.initial_state() if initial_state is None else np.asarray(initial_state, dtype=float).copy()
        if state.shape != (loop.state_size,):
            raise InputError(f"initial state must have {loop.state_size} entries, got shape {state.shape}")
        steps = track.shape[0] - 1
        chunk = loop.settings.chunk_steps
        # Row k of all_states is the state at t_k; a chunk writes the states after its steps (without
        # keep_states, into the rows of one chunk, reused).
        all_states = np.empty((steps + 1 if keep_states else min(chunk, steps) + 1, loop.state_size))
        all_states[0] = state
        outputs = np.empty((steps, len(loop.output_names)))
        bound = (2 * loop.vehicle.size, loop.settings.state_limit)
        # The input rows chunk by chunk in one small buffer: the whole run's (3.8 MB for 20 s) cost more in
        # first-touch page faults than the loop's work on them (measured 3-7 ms of a 40 ms run).
        buffer = np.zeros((min(chunk, steps), loop.input_size))  # its noise columns stay 0 without noise
        for first in range(0, steps, chunk):
            stop = min(first + chunk, steps)
            row = first if keep_states else 0
            states = all_states[row + 1 : row + 1 + stop - first]
            inputs = loop.input_block(track, noise_matrix, first, stop, buffer[: stop - first], zero_noise=False)
            try:
                self.stepper.run(all_states[row], inputs, constants, states, outputs[first:stop], bound)
            except ImplausibleStateError as error:
                raise divergence_error(loop, first + error.row + 1) from None
            if not keep_states:
                all_states[0] = states[-1]  # the next chunk's start
        if keep_states:
            kept, final = all_states[:steps], all_states[steps].copy()
        else:
            kept, final = np.empty((0, loop.state_size)), all_states[0].copy()
        return simulation_result(loop, kept, outputs, final, parameter_vector, "compiled")

    def simulate_lanes(
        self,
        track_inputs: Sequence[np.ndarray],
        noises: Sequence[np.ndarray | None] | None = None,
        parameters: Sequence[Mapping[str, float] | Sequence[Mapping[str, float]] | None] | None = None,
        keep_states: bool = False,
    ) -> list[SimulationResult | SimulationDivergedError]:
        """Several runs of equal length, LANES at a time in one compiled call (:meth:`ClosedLoop.lane_stepper`).

        One track (and noise, parameters) per run, as :meth:`simulate` takes them. A run is the same run
        whichever group or lane it is in (each lane does exactly its own arithmetic); a group of one goes through
        the single loop (:meth:`simulate`), whose numbers are the lanes' to rounding (~1e-13 of an output's
        peak). A run that diverges is returned as its :class:`SimulationDivergedError` (as :meth:`simulate`
        would raise it), the others run on.
        """
        loop = self.loop
        count = len(track_inputs)
        noises = list(noises) if noises is not None else [None] * count
        parameters = list(parameters) if parameters is not None else [None] * count
        if len(noises) != count or len(parameters) != count:
            raise InputError("give one noise array (or None) and one parameter set (or None) per run")
        checked = [loop.checked_inputs(track, noise) for track, noise in zip(track_inputs, noises, strict=True)]
        if any(track.shape[0] != checked[0][0].shape[0] for track, _ in checked):
            raise InputError("simulate_lanes needs track inputs of equal length")
        vectors = [loop.parameter_vector(values) for values in parameters]
        results: list[SimulationResult | SimulationDivergedError] = []
        for first in range(0, count, LANES):
            group = range(first, min(first + LANES, count))
            if len(group) == 1:
                try:
                    results.append(
                        self.simulate(track_inputs[first], noises[first], parameters[first], keep_states=keep_states)
                    )
                except SimulationDivergedError as error:
                    results.append(error)
                continue
            # the tuner's runs share the track and the noise (one seed): one input row per step, broadcast in the loop
            shared = all(track_inputs[i] is track_inputs[first] and noises[i] is noises[first] for i in group)
            group_inputs = [checked[i] for i in group]
            results.extend(self._lanes_group(group_inputs, [vectors[i] for i in group], keep_states, shared))
        return results

    def _lanes_group(
        self,
        inputs: list[tuple[np.ndarray, np.ndarray | None]],
        vectors: list[np.ndarray],
        keep_states: bool,
        shared: bool,
    ) -> list[SimulationResult | SimulationDivergedError]:
        loop = self.loop
        stepper = loop.lane_stepper()
        lanes = len(vectors)
        steps = inputs[0][0].shape[0] - 1
        chunk = loop.settings.chunk_steps
        constants = np.ascontiguousarray(np.stack([loop.constants(vector) for vector in vectors], axis=-1))
        rows = steps + 1 if keep_states else min(chunk, steps) + 1
        all_states = [np.empty((rows, loop.state_size)) for _ in vectors]  # one run's arrays, as simulate's
        outputs = [np.empty((steps, len(loop.output_names))) for _ in vectors]
        for states in all_states:
            states[0] = loop.initial_state()
        buffer = np.zeros((min(chunk, steps), loop.input_size) + (() if shared else (lanes,)))
        bound = (2 * loop.vehicle.size, loop.settings.state_limit)
        stopped = np.full(lanes, -1, dtype=np.int64)
        diverged_after = np.full(lanes, -1, dtype=np.int64)  # control steps run when a lane became implausible
        for first in range(0, steps, chunk):
            stop = min(first + chunk, steps)
            row = first if keep_states else 0
            block = buffer[: stop - first]
            if shared:
                loop.input_block(*inputs[0], first, stop, block, zero_noise=False)
            else:
                for lane, (track, noise) in enumerate(inputs):
                    loop.input_block(track, noise, first, stop, block[:, :, lane], zero_noise=False)
            start = np.ascontiguousarray(np.stack([states[row] for states in all_states], axis=-1))
            chunk_states = [states[row + 1 : row + 1 + stop - first] for states in all_states]
            chunk_outputs = [lane_outputs[first:stop] for lane_outputs in outputs]
            before = stopped.copy()
            stopped = stepper.run(
                start, np.ascontiguousarray(block), constants, chunk_states, chunk_outputs, bound, stopped
            )
            new = (before < 0) & (stopped >= 0)
            diverged_after[new] = first + stopped[new] + 1
            if np.all(stopped >= 0):
                break
            if not keep_states:
                for states in all_states:
                    states[0] = states[stop - first]
        results: list[SimulationResult | SimulationDivergedError] = []
        for lane, vector in enumerate(vectors):
            if diverged_after[lane] >= 0:
                results.append(divergence_error(loop, int(diverged_after[lane])))
                continue
            if keep_states:
                kept, final = all_states[lane][:steps], all_states[lane][steps].copy()
            else:
                kept, final = np.empty((0, loop.state_size)), all_states[lane][0].copy()
            results.append(simulation_result(loop, kept, outputs[lane], final, vector, "compiled-lanes"))
        return results

    def simulate_many(
        self,
        track_inputs: Sequence[np.ndarray],
        parameters: Sequence[Mapping[str, float] | Sequence[Mapping[str, float]] | None] | None = None,
        initial_states: Sequence[np.ndarray | None] | None = None,
        threads: int = 2,
    ) -> list[SimulationResult]:
        """Several simulations of equal length at once, on threads (the compiled loop releases the GIL).

        Same arguments as :meth:`simulate`, one per simulation (no measurement noise). Each simulation's
        divergence is reported as for :meth:`simulate`.
        """
        count = len(track_inputs)
        if count == 0:
            return []
        parameters = list(parameters) if parameters is not None else [None] * count
        initial_states = list(initial_states) if initial_states is not None else [None] * count
        if len(parameters) != count or len(initial_states) != count:
            raise InputError("give one parameter set and one initial state (or None) per simulation")
        if any(np.shape(track)[0] != np.shape(track_inputs[0])[0] for track in track_inputs):
            raise InputError("simulate_many needs track inputs of equal length")

        def one(index: int) -> SimulationResult:
            return self.simulate(track_inputs[index], parameters=parameters[index], initial_state=initial_states[index])

        if threads <= 1 or count == 1:
            return [one(index) for index in range(count)]
        with ThreadPoolExecutor(max_workers=min(threads, count)) as pool:
            return list(pool.map(one, range(count)))


def check_divergence(loop: ClosedLoop, block: np.ndarray, first_step: int, dt: float) -> None:
    """Raise if any state of ``block`` (the states after steps first_step, first_step + 1, ...) is implausible:
    not finite, or a vehicle coordinate or velocity beyond ``state_limit`` (the compiled loop's own check)."""
    row = first_implausible_row(block, (2 * loop.vehicle.size, loop.settings.state_limit))
    if row is not None:
        raise divergence_error(loop, first_step + row + 1, dt)


def divergence_error(loop: ClosedLoop, steps: int, dt: float | None = None) -> SimulationDivergedError:
    """The error of a run whose state became implausible after ``steps`` control steps."""
    dt = loop.settings.control_step_s if dt is None else dt
    return SimulationDivergedError(
        f"closed-loop state non-finite or beyond {loop.settings.state_limit} (SI) "
        f"with strategies {', '.join(s.name for s in loop.strategies)}",
        time_s=steps * dt,
    )


def simulation_result(
    loop: ClosedLoop, states: np.ndarray, outputs: np.ndarray, final: np.ndarray, parameters: np.ndarray, kind: str
) -> SimulationResult:
    """The result of a run of ``loop``: named outputs and states per control step (``kind`` names the simulator;
    ``states`` without rows: a run that kept its outputs only)."""
    steps = outputs.shape[0]
    dt = loop.settings.control_step_s
    metadata = {
        "simulator": kind,
        "control_step_s": dt,
        "substeps": loop.settings.substeps,
        "integrator": loop.settings.integrator,
        "strategies": [strategy.name for strategy in loop.strategies],
        "damper_command_delay_steps": list(loop.delay_steps),
        "parameters": dict(zip(loop.parameter_names, (float(v) for v in parameters), strict=True)),
    }
    return SimulationResult(
        time_s=np.arange(steps) * dt,
        state_names=loop.state_names,
        states=states,
        outputs={name: outputs[:, index] for index, name in enumerate(loop.output_names)},
        final_state=final,
        metadata=metadata,
    )


def simulate(
    vehicle: LinearVehicle,
    dampers: Sequence[DamperModel],
    strategies: Sequence[Strategy],
    track_inputs: np.ndarray,
    noise: np.ndarray | None = None,
    sensing: Sequence[Any | None] | None = None,
    settings: SimulationSettings | None = None,
    parameters: Mapping[str, float] | Sequence[Mapping[str, float]] | None = None,
) -> SimulationResult:
    """Build, compile (cached) and run a closed loop once: the convenience form of :class:`CompiledSimulator`."""
    loop = ClosedLoop(vehicle, dampers, strategies, sensing=sensing, settings=settings)
    return CompiledSimulator(loop).simulate(track_inputs, noise=noise, parameters=parameters)


__all__ = [
    "ClosedLoop",
    "CompiledSimulator",
    "MEASUREMENT_CHANNELS",
    "SimulationSettings",
    "simulate",
    "tunable_parameters",
]
