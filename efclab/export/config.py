"""The controller for a real-time target: a TOML config and the same controller in Python.

The controller of one damper, stepped every ``sample_time_s`` (1 ms), is the chain

    raw sensor values --scaling--> SI signals --sensing chain (Butterworth, delay)--> measurement
        --strategy (soft, hard, SH, ADD, PDD, SH-ADD or EFC: efclab.control.strategies)--> demand (a level, or
        a desired force F_d and, for EFC, the allocation lambda) --damper command stage--> command, clipped

written once against :class:`~efclab.backend.Operations`: :class:`ExportedController` runs it on NumPy (the
Python controller) and builds it as a ``casadi.Function`` on CasADi symbols, which
:func:`efclab.export.c_code.generate_c_code` turns into C. The state (sensing chain, then EFC's fractional
filter) goes in and out of the step: the target owns it, and starts from all zeros (the chain and the filter
then start in the steady state of the first input).

The strategy's tunable settings (``tunable_parameters()``: c_sky, alpha, beta, k_sc for EFC; k_s for PDD; a for
SH-ADD; the level of a passive setting) and the command limits are the *parameters* of the step
(:meth:`ExportedController.parametric_functions`), as in the compiled closed loop, so an FMU's user can change
them before initialisation.

Config file (``efclab tune --out efc.toml``), units in the keys::

    [meta]             format, version, created_utc
    [strategy]         name (soft, hard, passive, sh, add, pdd, shadd, efc), sample_time_s and the strategy's
                       settings: level (passive), secondary_stiffness_N_per_m (pdd),
                       frequency_selector_rad_per_s (shadd); for efc c_sky_Ns_per_m, alpha, beta_s_per_m,
                       isolation_stiffness_N_per_m
    [fractional_operator]  (efc only) band and order, and the discrete first-order sections at the control rate
                       (gain, numerator_0, numerator_1, denominator_1): y = gain * prod (b0 + b1 q^-1)/(1 + a1 q^-1)
    [sensing]          cutoff_Hz, delay_s, butterworth_numerator, butterworth_denominator (bilinear, prewarped)
    [sensor_scaling]   SI value = <signal>_scale * raw + <signal>_offset, per measured signal
    [damper_command]   kind = "ideal" (c_min, c_max: damping_Ns_per_m command) or "mr" (current_A command: the
                       inverse table, force scale and velocity-gain ramp, and the identified damper document)
    [limits]           command_minimum / command_maximum in the command's unit
    [provenance]       objective and its value, seeds, optimiser settings, damper file and sha256, versions

Reading a config back checks that the listed sections and Butterworth coefficients are the ones the parameters
give (so an edited number cannot silently disagree with the controller that runs).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from efclab.backend import CASADI, NUMPY, Operations
from efclab.control.base import Strategy
from efclab.control.sensing import SIGNAL_NAMES, SensingChain, SensingSettings, butterworth_lowpass_coefficients
from efclab.control.strategies import (
    PASSIVE_LEVELS,
    SECONDARY_LATERAL_STIFFNESS_N_PER_M,
    EnergyFlowControl,
    Passive,
    make_strategy,
)
from efclab.errors import InputError
from efclab.fileio import package_versions, sha256_of_file, write_text_atomic
from efclab.models.damper.base import Demand, Measurement
from efclab.models.damper.ideal_damper import damping_for_demand

CONFIG_FORMAT = "efclab-controller-config"
CONFIG_VERSION = 1
STEP_FUNCTION_NAME = "efclab_controller_step"
PARAMETRIC_STEP_FUNCTION_NAME = "efclab_controller_parametric_step"
CONSTANTS_FUNCTION_NAME = "efclab_controller_constants"
_SI_UNITS = {
    "carbody_acceleration": "m_per_s2",
    "carbody_velocity": "m_per_s",
    "deflection": "m",
    "deflection_rate": "m_per_s",
}
_COEFFICIENT_TOLERANCE = 1e-12  # relative: listed coefficients must be the ones the parameters give

# Valid ranges of the strategies' tunable settings in an exported config: an order of magnitude around what the
# tuner searches (c_sky 1e4-1e6 N*s/m, alpha -0.6-0.8, beta 0-3000 s/m, k_sc 0.1-10 k_s), the Oustaloup
# approximation's |alpha| < 1 and the 1 kHz step's Nyquist limit for SH-ADD's frequency selector.
PARAMETER_RANGES = {
    "c_sky_Ns_per_m": (0.0, 1.0e7, "N*s/m"),
    "fractional_order": (-0.999, 0.999, ""),
    "beta_s_per_m": (0.0, 1.0e4, "s/m"),
    "isolation_stiffness_N_per_m": (0.0, 1.0e8, "N/m"),
    "secondary_stiffness_N_per_m": (0.0, 1.0e8, "N/m"),
    "frequency_selector_rad_per_s": (0.0, 3141.6, "rad/s"),
}


@dataclass(frozen=True)
class SensorScaling:
    """Raw sensor value to SI: value = scale * raw + offset, per signal in ``SIGNAL_NAMES`` order.

    Attributes
    ----------
    scale : SI units per raw unit (e.g. m/s^2 per V), one per signal
    offset : SI offset, one per signal
    """

    scale: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
    offset: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("scale", "offset"):
            values = tuple(float(value) for value in getattr(self, name))
            if len(values) != len(SIGNAL_NAMES) or not all(math.isfinite(value) for value in values):
                raise ValueError(f"SensorScaling.{name} needs {len(SIGNAL_NAMES)} finite numbers")
            object.__setattr__(self, name, values)
        if any(value == 0 for value in self.scale):
            raise ValueError("SensorScaling.scale must not be zero")

    def as_dict(self) -> dict[str, float]:
        entries = {}
        for index, signal in enumerate(SIGNAL_NAMES):
            unit = _SI_UNITS[signal]
            entries[f"{signal}_scale_{unit}_per_raw_unit"] = self.scale[index]
            entries[f"{signal}_offset_{unit}"] = self.offset[index]
        return entries

    @classmethod
    def from_dict(cls, mapping: Mapping[str, Any]) -> SensorScaling:
        scale = []
        offset = []
        for signal in SIGNAL_NAMES:
            unit = _SI_UNITS[signal]
            scale.append(mapping[f"{signal}_scale_{unit}_per_raw_unit"])
            offset.append(mapping[f"{signal}_offset_{unit}"])
        return cls(tuple(scale), tuple(offset))


@dataclass(frozen=True)
class IdealDamperCommand:
    """Semi-active realisation on an ideal variable damper: the command is a damping coefficient, N*s/m."""

    minimum_damping_Ns_per_m: float
    maximum_damping_Ns_per_m: float

    kind = "ideal"
    command_name = "damping_Ns_per_m"

    def __post_init__(self) -> None:
        if not (0 < self.minimum_damping_Ns_per_m <= self.maximum_damping_Ns_per_m < math.inf):
            raise ValueError("IdealDamperCommand needs 0 < minimum_damping_Ns_per_m <= maximum_damping_Ns_per_m")

    @property
    def limits(self) -> tuple[float, float]:
        return (self.minimum_damping_Ns_per_m, self.maximum_damping_Ns_per_m)

    def command(self, operations: Operations, demand: Demand, value: Any, measurement: Measurement) -> Any:
        return damping_for_demand(
            operations, demand, value, measurement, self.minimum_damping_Ns_per_m, self.maximum_damping_Ns_per_m
        )

    def as_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "command": self.command_name,
            "minimum_damping_Ns_per_m": self.minimum_damping_Ns_per_m,
            "maximum_damping_Ns_per_m": self.maximum_damping_Ns_per_m,
        }


class MRInverseCommand:
    """The MR damper's inverse model (paper Eqs. 36-38): desired force -> current, A, through the identified
    damper's own ``command_for`` (the same code the simulations ran).

    The config carries the inverse table (lab scale: |F| per current and |v|), the force scale and the
    velocity-gain ramp as plain tables for a target implementer, and the whole damper document, from which the
    Python controller is rebuilt; reading checks that the two agree.
    """

    kind = "mr"
    command_name = "current_A"

    def __init__(self, document: Mapping[str, Any]):
        from efclab.models.damper.mr_damper import model_from_json

        self.document = _plain(dict(document))
        self.model = model_from_json(self.document)

    @classmethod
    def of(cls, damper: Any) -> MRInverseCommand:
        from efclab.models.damper.mr_damper import DAMPER_FILE_FORMAT, DAMPER_FILE_VERSION

        return cls({"format": DAMPER_FILE_FORMAT, "format_version": DAMPER_FILE_VERSION, "model": damper.to_json()})

    @property
    def limits(self) -> tuple[float, float]:
        from efclab.models.damper.mr_damper import MAXIMUM_CURRENT_A

        return (0.0, float(MAXIMUM_CURRENT_A))

    def command(self, operations: Operations, demand: Demand, value: Any, measurement: Measurement) -> Any:
        return self.model.command_for(operations, demand, value, measurement)

    def as_dict(self) -> dict[str, Any]:
        table = self.model.inverse_table
        return {
            "kind": self.kind,
            "command": self.command_name,
            "force_scale": self.model.force_scale,
            "velocity_gain_ramp_m_per_s": self.model.velocity_gain_ramp_m_per_s,
            "inverse_table": {
                "description": "lab-scale |F| (N) at each current (rows) and |v| (columns); the vehicle force is "
                "force_scale times it; piecewise-linear in |v| and |F|, 0 A when F_d does not dissipate",
                "velocity_m_per_s": list(table.velocity_m_per_s),
                "current_A": list(table.current_A),
                "force_N": [list(row) for row in table.force_N],
            },
            "damper": self.document,
        }


def damper_command_from_dict(mapping: Mapping[str, Any]) -> IdealDamperCommand | MRInverseCommand:
    kind = mapping.get("kind")
    if kind == "ideal":
        return IdealDamperCommand(mapping["minimum_damping_Ns_per_m"], mapping["maximum_damping_Ns_per_m"])
    if kind == "mr":
        command = MRInverseCommand(mapping["damper"])
        listed = mapping["inverse_table"]
        table = command.model.inverse_table
        for name in ("velocity_m_per_s", "current_A", "force_N"):
            _check_listed("", f"damper_command.inverse_table.{name}", listed[name], getattr(table, name))
        for name in ("force_scale", "velocity_gain_ramp_m_per_s"):
            _check_listed("", f"damper_command.{name}", [mapping[name]], [getattr(command.model, name)])
        return command
    raise ValueError(f"unknown damper command kind {kind!r}")


@dataclass(frozen=True)
class ControllerConfig:
    """Everything the real-time controller needs, plus where it came from."""

    strategy: Strategy
    sensing: SensingSettings
    damper_command: IdealDamperCommand | MRInverseCommand
    scaling: SensorScaling = field(default_factory=SensorScaling)
    provenance: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        sample_time = getattr(self.strategy, "sample_time_s", None)
        if sample_time is not None and not math.isclose(sample_time, self.sensing.sample_time_s, rel_tol=1e-12):
            raise ValueError("ControllerConfig: the strategy and the sensing chain need the same sample_time_s")
        if self.strategy.name not in (*EXPORTABLE_STRATEGY_NAMES, "passive"):
            raise ValueError(f"ControllerConfig: strategy {self.strategy.name!r} is not exportable")

    @property
    def sample_time_s(self) -> float:
        """The control step, s."""
        return self.sensing.sample_time_s

    def to_document(self) -> dict[str, Any]:
        """The TOML document (nested dicts of plain numbers and strings)."""
        strategy = self.strategy
        document: dict[str, Any] = {
            "meta": {
                "format": CONFIG_FORMAT,
                "version": CONFIG_VERSION,
                "description": f"{strategy.name} controller of one secondary lateral damper, stepped every "
                "sample_time_s",
                "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
            },
            "strategy": _strategy_table(strategy, self.sample_time_s),
        }
        if isinstance(strategy, EnergyFlowControl):
            cascade = strategy.fractional_operator.cascade
            document["fractional_operator"] = {
                "method": "Oustaloup, 2N+1 first-order sections, each discretised by Tustin",
                "band_low_rad_per_s": strategy.band_low_rad_per_s,
                "band_high_rad_per_s": strategy.band_high_rad_per_s,
                "approximation_order": strategy.approximation_order,
                "start_in_steady_state": strategy.start_in_steady_state,
                "gain": cascade.gain,
                "numerator_0": list(cascade.numerator_0),
                "numerator_1": list(cascade.numerator_1),
                "denominator_1": list(cascade.denominator_1),
            }
        document |= {
            "sensing": {
                "signals": list(SIGNAL_NAMES),
                "cutoff_Hz": self.sensing.cutoff_Hz if self.sensing.cutoff_Hz is not None else 0.0,
                "delay_s": self.sensing.delay_s,
                "start_in_steady_state": self.sensing.start_in_steady_state,
            },
            "sensor_scaling": self.scaling.as_dict(),
            "damper_command": self.damper_command.as_dict(),
            "limits": {
                "command": self.damper_command.command_name,
                "command_minimum": self.damper_command.limits[0],
                "command_maximum": self.damper_command.limits[1],
            },
            "provenance": _plain(self.provenance),
        }
        if self.sensing.cutoff_Hz is not None:
            numerator, denominator = butterworth_lowpass_coefficients(
                self.sensing.cutoff_Hz, self.sensing.sample_time_s
            )
            document["sensing"]["butterworth_numerator"] = numerator.tolist()
            document["sensing"]["butterworth_denominator"] = denominator.tolist()
        return document

    def write(self, path: str | os.PathLike[str]) -> None:
        import tomli_w

        write_text_atomic(path, tomli_w.dumps(self.to_document()))

    @classmethod
    def from_document(cls, document: Mapping[str, Any], where: str) -> ControllerConfig:
        try:
            meta = document["meta"]
            if meta.get("format") != CONFIG_FORMAT or meta.get("version") != CONFIG_VERSION:
                raise ValueError(f"not an efclab controller config of version {CONFIG_VERSION}")
            strategy_table = document["strategy"]
            strategy = _strategy_from_document(document, where)
            sensing_table = document["sensing"]
            cutoff = float(sensing_table["cutoff_Hz"]) or None
            sensing = SensingSettings(
                cutoff_Hz=cutoff,
                delay_s=sensing_table["delay_s"],
                sample_time_s=strategy_table["sample_time_s"],
                start_in_steady_state=sensing_table["start_in_steady_state"],
            )
            if cutoff is not None:
                numerator, denominator = butterworth_lowpass_coefficients(cutoff, sensing.sample_time_s)
                _check_listed(where, "sensing.butterworth_numerator", sensing_table["butterworth_numerator"], numerator)
                _check_listed(
                    where, "sensing.butterworth_denominator", sensing_table["butterworth_denominator"], denominator
                )
            damper_command = damper_command_from_dict(document["damper_command"])
            limits = document["limits"]
            if (limits["command_minimum"], limits["command_maximum"]) != damper_command.limits:
                raise ValueError("[limits] disagree with [damper_command]")
            return cls(
                strategy=strategy,
                sensing=sensing,
                damper_command=damper_command,
                scaling=SensorScaling.from_dict(document["sensor_scaling"]),
                provenance=dict(document.get("provenance", {})),
            )
        except KeyError as error:
            raise InputError(f"{where}: missing key {error}") from None
        except (TypeError, ValueError) as error:
            raise InputError(f"{where}: {error}") from None

    @classmethod
    def read(cls, path: str | os.PathLike[str]) -> ControllerConfig:
        from efclab.fileio import read_toml_file

        path = Path(path)
        return cls.from_document(read_toml_file(path, "controller config"), str(path))


def _check_listed(where: str, name: str, listed: Any, expected: Any) -> None:
    listed = np.asarray(listed, dtype=float)
    expected = np.asarray(expected, dtype=float)
    scale = max(float(np.max(np.abs(expected))), 1e-300)
    if listed.shape != expected.shape or float(np.max(np.abs(listed - expected))) > _COEFFICIENT_TOLERANCE * scale:
        raise ValueError(f"{name} does not match the coefficients its parameters give (edited by hand?)")


EXPORTABLE_STRATEGY_NAMES: tuple[str, ...] = ("soft", "hard", "sh", "add", "pdd", "shadd", "efc")


def _strategy_table(strategy: Strategy, sample_time_s: float) -> dict[str, Any]:
    """The [strategy] table: name, control step and the strategy's settings (EFC's under its historic keys)."""
    if isinstance(strategy, EnergyFlowControl):
        return {
            "name": strategy.name,
            "c_sky_Ns_per_m": strategy.c_sky_Ns_per_m,
            "alpha": strategy.fractional_order,
            "beta_s_per_m": strategy.beta_s_per_m,
            "isolation_stiffness_N_per_m": strategy.isolation_stiffness_N_per_m,
            "sample_time_s": strategy.sample_time_s,
        }
    table: dict[str, Any] = {"name": strategy.name, "sample_time_s": sample_time_s}
    if isinstance(strategy, Passive):
        table["level"] = strategy.level  # dimensionless in [0, 1]: soft 0.3, hard 0.7
    else:
        table |= strategy.settings()  # type: ignore[attr-defined]
    return table


def _strategy_from_document(document: Mapping[str, Any], where: str) -> Strategy:
    table = dict(document["strategy"])
    name = table.pop("name")
    sample_time_s = table.pop("sample_time_s")
    if name == "efc":
        fractional = document["fractional_operator"]
        strategy = EnergyFlowControl(
            c_sky_Ns_per_m=table["c_sky_Ns_per_m"],
            fractional_order=table["alpha"],
            beta_s_per_m=table["beta_s_per_m"],
            isolation_stiffness_N_per_m=table["isolation_stiffness_N_per_m"],
            band_low_rad_per_s=fractional["band_low_rad_per_s"],
            band_high_rad_per_s=fractional["band_high_rad_per_s"],
            approximation_order=fractional["approximation_order"],
            sample_time_s=sample_time_s,
            start_in_steady_state=fractional["start_in_steady_state"],
        )
        cascade = strategy.fractional_operator.cascade
        _check_listed(where, "fractional_operator.gain", [fractional["gain"]], [cascade.gain])
        for key in ("numerator_0", "numerator_1", "denominator_1"):
            _check_listed(where, f"fractional_operator.{key}", fractional[key], getattr(cascade, key))
        return strategy
    if name in (*PASSIVE_LEVELS, "passive"):
        strategy = Passive(level=table.pop("level"))
        if name != strategy.name:
            raise ValueError(f"strategy {name!r} has level {strategy.level}, which is {strategy.name!r}")
    elif name in EXPORTABLE_STRATEGY_NAMES:
        try:
            strategy = make_strategy(name, **table)
        except InputError as error:
            raise ValueError(str(error)) from None
        table = {}
    else:
        raise ValueError(f"strategy {name!r} is not exportable; valid: {', '.join(EXPORTABLE_STRATEGY_NAMES)}")
    if table:
        raise ValueError(f"strategy {name!r}: unknown setting(s) {', '.join(sorted(table))}")
    return strategy


def _plain(value: Any) -> Any:
    """TOML has no null and no non-finite-safe floats everywhere: drop None, stringify what is not plain."""
    if isinstance(value, Mapping):
        return {str(key): _plain(item) for key, item in value.items() if item is not None}
    if isinstance(value, list | tuple):
        return [_plain(item) for item in value if item is not None]
    if isinstance(value, bool | int | str):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)
    return str(value)


class ExportedController:
    """The controller a config describes, written once for NumPy and CasADi.

    State: [sensing chain state, strategy state]; inputs: the four raw sensor values in ``SIGNAL_NAMES`` order;
    outputs: next state, command (clipped to the limits), the demand (desired force F_d in N, or the damping
    level in [0, 1] of a level strategy), allocation factor lambda (EFC; 0 for the others).
    """

    def __init__(self, config: ControllerConfig):
        self.config = config
        self.sensing = SensingChain(config.sensing)
        self.strategy = config.strategy

    @property
    def state_size(self) -> int:
        return self.sensing.state_size + self.strategy.state_size

    def initial_state(self) -> np.ndarray:
        return np.concatenate([self.sensing.initial_state(), self.strategy.initial_state()])

    def parameters(self) -> dict[str, float]:
        """The step's parameters and their values: the strategy's tunable settings, then the command limits."""
        lower, upper = self.config.damper_command.limits
        values = dict(self.strategy.tunable_parameters())  # type: ignore[attr-defined]
        return values | {"command_minimum": float(lower), "command_maximum": float(upper)}

    def step(
        self, operations: Operations, state: Any, raw: Any, parameters: Mapping[str, Any] | None = None
    ) -> tuple[Any, Any, Any, Any]:
        """One control step: (next state, command, demand, allocation factor).

        ``parameters`` (numbers or CasADi symbols, names of :meth:`parameters`) replace the config's values.
        """
        strategy = self.strategy
        lower, upper = self.config.damper_command.limits
        if parameters is not None:
            values = dict(parameters)
            lower = values.pop("command_minimum", lower)
            upper = values.pop("command_maximum", upper)
            strategy = strategy.with_parameters(values) if values else strategy  # type: ignore[attr-defined]
        scaling = self.config.scaling
        signals = [scaling.scale[index] * raw[index] + scaling.offset[index] for index in range(len(SIGNAL_NAMES))]
        sensing_size = self.sensing.state_size
        sensing_state = state[0:sensing_size] if sensing_size else state
        strategy_state = state[sensing_size : self.state_size]
        sensing_next, measured = self.sensing.step(operations, sensing_state, Measurement(*signals), None)
        output = strategy.step(operations, strategy_state, measured)
        command = self.config.damper_command.command(operations, strategy.demand, output.value, measured)
        command = operations.clip(command, lower, upper)
        parts = [sensing_next, output.state] if sensing_size else [output.state]
        return operations.vertcat(*parts), command, output.value, output.allocation

    def run(self, raw_sequence: np.ndarray, state: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The Python controller over a recorded sequence (rows: steps, columns: SIGNAL_NAMES raw values)."""
        raw_sequence = np.asarray(raw_sequence, dtype=float)
        if raw_sequence.ndim != 2 or raw_sequence.shape[1] != len(SIGNAL_NAMES):
            raise ValueError(f"raw_sequence must have shape (steps, {len(SIGNAL_NAMES)})")
        state = self.initial_state() if state is None else np.asarray(state, dtype=float)
        outputs = {name: np.empty(len(raw_sequence)) for name in ("command", "force_N", "allocation")}
        for index, raw in enumerate(raw_sequence):
            state, command, force, allocation = self.step(NUMPY, state, raw)
            outputs["command"][index] = float(command)
            outputs["force_N"][index] = float(force)
            outputs["allocation"][index] = float(allocation)
        outputs["final_state"] = np.asarray(state, dtype=float)
        return outputs

    def casadi_function(self):
        """The step as ``casadi.Function(STEP_FUNCTION_NAME, [state, raw], [next_state, command, force, lambda])``."""
        import casadi

        state = casadi.SX.sym("state", self.state_size)
        raw = casadi.SX.sym("raw", len(SIGNAL_NAMES))
        next_state, command, force, allocation = self.step(CASADI, state, raw)
        return casadi.Function(
            STEP_FUNCTION_NAME,
            [state, raw],
            [next_state, command, force, allocation],
            ["state", "raw"],
            ["next_state", "command", "force_N", "allocation"],
        )

    def parametric_functions(self):
        """The step with its parameters as inputs, split as the compiled closed loop splits its step.

        Returns ``(step, constants)``: ``constants(p) -> q`` computes, once, everything that depends only on the
        parameters p (:meth:`parameters` order; e.g. the Oustaloup sections of alpha), and
        ``step(state, raw, q) -> (next_state, command, demand, allocation)`` is the 1 ms step
        (CasADi ``extract_parametric``, repeated subexpressions computed once with ``cse``).
        """
        import casadi

        names = list(self.parameters())
        state = casadi.SX.sym("state", self.state_size)
        raw = casadi.SX.sym("raw", len(SIGNAL_NAMES))
        p = casadi.SX.sym("p", len(names))
        outputs = self.step(CASADI, state, raw, {name: p[index] for index, name in enumerate(names)})
        outputs = [casadi.densify(casadi.SX(output)) for output in outputs]
        expressions, symbols, parametric = casadi.extract_parametric(outputs, p)
        expressions = [casadi.densify(expression) for expression in casadi.cse(expressions)]
        q = casadi.vertcat(p, *symbols)
        step = casadi.Function(
            PARAMETRIC_STEP_FUNCTION_NAME,
            [state, raw, q],
            expressions,
            ["state", "raw", "q"],
            ["next_state", "command", "demand", "allocation"],
        )
        constants = casadi.Function(
            CONSTANTS_FUNCTION_NAME, [p], [casadi.densify(casadi.vertcat(p, *parametric))], ["p"], ["q"]
        )
        return step, constants


def config_for_strategy(
    strategy: Strategy,
    damper_command: IdealDamperCommand | MRInverseCommand | None = None,
    sensing: SensingSettings | None = None,
    scaling: SensorScaling | None = None,
    provenance: Mapping[str, Any] | None = None,
) -> ControllerConfig:
    """A config for any exportable strategy; damper command defaults to the shipped ideal damper's range.

    The sensing settings keep only filter, delay and start (the target runs without simulated noise).
    """
    if damper_command is None:
        from efclab.models.damper.ideal_damper import IdealDamper

        damper = IdealDamper.from_file()
        damper_command = IdealDamperCommand(damper.minimum_damping_Ns_per_m, damper.maximum_damping_Ns_per_m)
    sample_time_s = getattr(strategy, "sample_time_s", None) or (sensing.sample_time_s if sensing else 1e-3)
    sensing = sensing or SensingSettings(sample_time_s=sample_time_s)
    sensing = SensingSettings(
        cutoff_Hz=sensing.cutoff_Hz,
        delay_s=sensing.delay_s,
        sample_time_s=sensing.sample_time_s,
        start_in_steady_state=sensing.start_in_steady_state,
    )
    return ControllerConfig(
        strategy=strategy,
        sensing=sensing,
        damper_command=damper_command,
        scaling=scaling or SensorScaling(),
        provenance=dict(provenance or {}),
    )


def controller_config_for(
    c_sky_Ns_per_m: float,
    alpha: float,
    beta_s_per_m: float,
    damper_command: IdealDamperCommand | MRInverseCommand | None = None,
    sensing: SensingSettings | None = None,
    scaling: SensorScaling | None = None,
    provenance: Mapping[str, Any] | None = None,
    isolation_stiffness_N_per_m: float = SECONDARY_LATERAL_STIFFNESS_N_PER_M,
    sample_time_s: float = 1e-3,
) -> ControllerConfig:
    """A config for given EFC parameters; damper command defaults to the shipped ideal damper's range."""
    strategy = EnergyFlowControl(
        c_sky_Ns_per_m=c_sky_Ns_per_m,
        fractional_order=alpha,
        beta_s_per_m=beta_s_per_m,
        isolation_stiffness_N_per_m=isolation_stiffness_N_per_m,
        sample_time_s=sample_time_s,
    )
    return config_for_strategy(strategy, damper_command, sensing, scaling, provenance)


def write_controller_config(
    path: str | os.PathLike[str],
    result: Any,
    objective: Any,
    damper_file: str | os.PathLike[str] | None = None,
) -> ControllerConfig:
    """Write the config of a tuning result's best point, with its provenance; returns the config."""
    best = result.best_summary()
    if best is None:
        raise ValueError("the tuning result has no successful evaluation to export")
    provenance: dict[str, Any] = {
        "objective": objective.describe(),
        "objective_value": {name: best[name] for name in ("L_tos", "W_tos", "J_tos", "D_tos")},
        "optimiser": result.settings.as_dict(),
        "evaluations": result.evaluations,
        "stop_reason": result.stop_reason,
        "versions": package_versions(),
    }
    if damper_file is not None:
        provenance["damper_file"] = str(damper_file)
        provenance["damper_sha256"] = sha256_of_file(damper_file)
    command = getattr(objective, "damper_command", None)
    config = controller_config_for(
        best["c_sky_Ns_per_m"],
        best["alpha"],
        best["beta"],
        damper_command=command() if callable(command) else None,
        sensing=getattr(objective, "sensing_settings", None),
        provenance=provenance,
        isolation_stiffness_N_per_m=best.get("k_sc_N_per_m", SECONDARY_LATERAL_STIFFNESS_N_PER_M),
    )
    config.write(path)
    return config
