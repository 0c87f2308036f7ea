"""The seven control strategies of the paper, each written once against :class:`Operations`.

    soft, hard  passive, constant damping level 0.3 / 0.7                       Demand.LEVEL
    sh          skyhook on-off, Eq. 10: 1 iff v_c * v_cf > 0                     Demand.LEVEL
    add         acceleration-driven damper, Eq. 14: 1 iff a_c * v_cf > 0         Demand.LEVEL
    pdd         power-driven damper, Eq. 19: F_d = k_s * y_cf                    Demand.FORCE
    shadd       SH-ADD, Eq. 21: ADD's level iff a_c^2 - a^2 v_c^2 > 0, else SH's Demand.LEVEL
    efc         energy flow control, Eqs. 25-32                                  Demand.FORCE

(v_c, a_c: carbody lateral velocity and acceleration at the damper mounting point; y_cf, v_cf: secondary
deflection and its rate.) A LEVEL u in [0, 1] means c_min + u*(c_max - c_min) on an ideal damper (or u*1 A on
the MR damper); a FORCE F_d is the force the damper should apply to the carbody, realised semi-actively
(efclab.models.damper.ideal_damper). PDD written as a force is exactly Eq. 19: realising F_d = k_s*y_cf gives
c = -k_s*y_cf/v_cf inside [c_min, c_max], c_max when that ratio is above c_max (k_s*y_cf*v_cf + c_max*v_cf^2 <= 0)
and c_min when it is below c_min, including every non-dissipative case (k_s*y_cf*v_cf + c_min*v_cf^2 > 0).

Build once, evaluate many (the protocol of efclab.simulate.closed_loop): ``tunable_parameters()`` gives the
numeric settings a compiled step may take as inputs ({} for SH and ADD), and ``with_parameters(mapping)`` returns a
strategy whose step uses the given values, which may be CasADi symbols. For EFC these are c_sky, alpha, beta and
k_sc: the Oustaloup sections are computed inside the step from a symbolic alpha, so one compiled step serves every
(c_sky, alpha, beta) of a tuning run. Band, approximation order and sample time fix the structure.
"""

from __future__ import annotations

import dataclasses
import math
from abc import abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any, ClassVar

import numpy as np

from efclab.backend import Operations
from efclab.control.base import Strategy, StrategyOutput
from efclab.control.fractional import FractionalOperator
from efclab.errors import InputError
from efclab.models.damper.base import Demand, Measurement

PASSIVE_LEVELS: dict[str, float] = {"soft": 0.3, "hard": 0.7}
STRATEGY_NAMES: tuple[str, ...] = ("soft", "hard", "sh", "add", "pdd", "shadd", "efc")

# Secondary lateral stiffness per bogie, N/m (paper §2.2 and Table 1): the default isolation gain of PDD and EFC.
SECONDARY_LATERAL_STIFFNESS_N_PER_M = 3.8e5

# SH-ADD frequency selector a, rad/s (see docs/control.md): Savaresi & Spelta (2007) put a at the crossover of the
# SH and ADD transmissibilities. In the half-vehicle model with the shipped ideal damper (15-115 kN*s/m) and the
# 4 mm sine sweep they cross at 0.87-0.88 Hz, i.e. a = 5.5 rad/s.
DEFAULT_FREQUENCY_SELECTOR_RAD_PER_S = 5.5


def _require_finite(owner: object, name: str, *, minimum: float | None = None) -> None:
    value = getattr(owner, name)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{type(owner).__name__}.{name} must be a finite number, got {value!r}")
    if minimum is not None and value < minimum:
        raise ValueError(f"{type(owner).__name__}.{name} must be >= {minimum}, got {value!r}")


def _on_off(operations: Operations, condition: Any) -> Any:
    """Damping level 1 where ``condition`` holds, else 0."""
    return operations.if_else(condition, 1.0, 0.0)


def skyhook_level(operations: Operations, measurement: Measurement) -> Any:
    """Eq. 10: c_max iff v_c * v_cf > 0 (the damper then does negative work on the carbody)."""
    return _on_off(operations, measurement.carbody_velocity * measurement.deflection_rate > 0)


def acceleration_driven_level(operations: Operations, measurement: Measurement) -> Any:
    """Eq. 14: c_max iff a_c * v_cf > 0, i.e. iff P_s < 0 (Eq. 16, since a_c*v_cf = -P_s/m_c)."""
    return _on_off(operations, measurement.carbody_acceleration * measurement.deflection_rate > 0)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)


class _TunableStrategy(Strategy):
    """A strategy whose numeric settings (``_tunable_fields``) may be replaced by symbols; see the module notes."""

    _tunable_fields: ClassVar[tuple[str, ...]] = ()

    def tunable_parameters(self) -> dict[str, float]:
        """The settings a compiled step may take as inputs, with this strategy's values."""
        return {name: float(getattr(self, name)) for name in self._tunable_fields}

    def with_parameters(self, values: Mapping[str, Any]) -> Strategy:
        """This strategy with some tunable settings replaced; numbers give a validated copy, symbols a view."""
        unknown = sorted(set(values) - set(self._tunable_fields))
        if unknown:
            offered = ", ".join(self._tunable_fields) or "none"
            raise InputError(
                f"strategy {self.name!r}: no tunable parameter(s) {', '.join(unknown)}; offered: {offered}"
            )
        if all(_is_number(value) for value in values.values()):
            numbers = {name: float(value) for name, value in values.items()}
            try:
                return dataclasses.replace(self, **numbers)  # type: ignore[type-var]
            except ValueError as error:
                raise InputError(f"strategy {self.name!r}: {error}") from None
        return _WithParameters(self, {**self.tunable_parameters(), **values})

    def step(self, operations: Operations, state: Any, measurement: Measurement) -> StrategyOutput:
        return self._law(operations, state, measurement, self.tunable_parameters())

    @abstractmethod
    def _law(
        self, operations: Operations, state: Any, measurement: Measurement, values: Mapping[str, Any]
    ) -> StrategyOutput:
        """The law, reading every tunable setting from ``values`` (numbers or symbols)."""

    def settings(self) -> dict[str, Any]:
        """The settings this strategy was made with: ``make_strategy(self.name, **settings)`` rebuilds it."""
        return {field.name: getattr(self, field.name) for field in fields(self)}  # type: ignore[arg-type]


class _WithParameters(Strategy):
    """A tunable strategy whose step reads (symbolic) values in place of its own settings."""

    def __init__(self, strategy: _TunableStrategy, values: dict[str, Any]):
        self.strategy = strategy
        self.values = values

    @property
    def name(self) -> str:  # type: ignore[override]
        return self.strategy.name

    @property
    def demand(self) -> Demand:  # type: ignore[override]
        return self.strategy.demand

    @property
    def state_size(self) -> int:
        return self.strategy.state_size

    @property
    def sample_time_s(self) -> float | None:
        return getattr(self.strategy, "sample_time_s", None)

    def initial_state(self) -> np.ndarray:
        return self.strategy.initial_state()

    def step(self, operations: Operations, state: Any, measurement: Measurement) -> StrategyOutput:
        return self.strategy._law(operations, state, measurement, self.values)


@dataclass(frozen=True)
class Passive(_TunableStrategy):
    """A constant damping level: "soft" (0.3) and "hard" (0.7), or any level in [0, 1].

    Attributes
    ----------
    level : damping level u in [0, 1], dimensionless, or the name "soft" / "hard"
    """

    level: float = PASSIVE_LEVELS["soft"]

    demand: ClassVar[Demand] = Demand.LEVEL
    _tunable_fields: ClassVar[tuple[str, ...]] = ("level",)

    def __post_init__(self) -> None:
        if isinstance(self.level, str):
            if self.level not in PASSIVE_LEVELS:
                raise ValueError(f"Passive.level: unknown name {self.level!r}; valid: {', '.join(PASSIVE_LEVELS)}")
            object.__setattr__(self, "level", PASSIVE_LEVELS[self.level])
        _require_finite(self, "level", minimum=0.0)
        if self.level > 1.0:
            raise ValueError(f"Passive.level must be in [0, 1], got {self.level!r}")

    @property
    def name(self) -> str:  # type: ignore[override]
        for label, level in PASSIVE_LEVELS.items():
            if self.level == level:
                return label
        return "passive"

    def settings(self) -> dict[str, Any]:
        return {} if self.name in PASSIVE_LEVELS else {"level": self.level}

    def _law(
        self, operations: Operations, state: Any, measurement: Measurement, values: Mapping[str, Any]
    ) -> StrategyOutput:
        return StrategyOutput(state=state, value=values["level"])


@dataclass(frozen=True)
class Skyhook(_TunableStrategy):
    """On-off skyhook (Eq. 10): regulates the carbody kinetic energy H_c through P_c."""

    name: ClassVar[str] = "sh"
    demand: ClassVar[Demand] = Demand.LEVEL

    def _law(
        self, operations: Operations, state: Any, measurement: Measurement, values: Mapping[str, Any]
    ) -> StrategyOutput:
        return StrategyOutput(state=state, value=skyhook_level(operations, measurement))


@dataclass(frozen=True)
class AccelerationDrivenDamper(_TunableStrategy):
    """On-off acceleration-driven damper (Eq. 14): drives the suspension power P_s towards zero."""

    name: ClassVar[str] = "add"
    demand: ClassVar[Demand] = Demand.LEVEL

    def _law(
        self, operations: Operations, state: Any, measurement: Measurement, values: Mapping[str, Any]
    ) -> StrategyOutput:
        return StrategyOutput(state=state, value=acceleration_driven_level(operations, measurement))


@dataclass(frozen=True)
class PowerDrivenDamper(_TunableStrategy):
    """Power-driven damper (Eq. 19) as the desired force F_d = k_s * y_cf realised semi-actively (Eq. 20).

    Attributes
    ----------
    secondary_stiffness_N_per_m : k_s of the secondary lateral spring at this damper, N/m
    """

    secondary_stiffness_N_per_m: float = SECONDARY_LATERAL_STIFFNESS_N_PER_M

    name: ClassVar[str] = "pdd"
    demand: ClassVar[Demand] = Demand.FORCE
    _tunable_fields: ClassVar[tuple[str, ...]] = ("secondary_stiffness_N_per_m",)

    def __post_init__(self) -> None:
        _require_finite(self, "secondary_stiffness_N_per_m", minimum=0.0)

    def _law(
        self, operations: Operations, state: Any, measurement: Measurement, values: Mapping[str, Any]
    ) -> StrategyOutput:
        return StrategyOutput(state=state, value=values["secondary_stiffness_N_per_m"] * measurement.deflection)


@dataclass(frozen=True)
class SkyhookAdd(_TunableStrategy):
    """SH-ADD (Eq. 21): ADD's level where a_c^2 > a^2 v_c^2 (acceleration dominates), SH's level elsewhere.

    Attributes
    ----------
    frequency_selector_rad_per_s : a, rad/s; for a sinusoid of angular frequency w, |a_c| = w |v_c|, so ADD acts
        above a and SH below it
    """

    frequency_selector_rad_per_s: float = DEFAULT_FREQUENCY_SELECTOR_RAD_PER_S

    name: ClassVar[str] = "shadd"
    demand: ClassVar[Demand] = Demand.LEVEL
    _tunable_fields: ClassVar[tuple[str, ...]] = ("frequency_selector_rad_per_s",)

    def __post_init__(self) -> None:
        _require_finite(self, "frequency_selector_rad_per_s", minimum=0.0)

    def _law(
        self, operations: Operations, state: Any, measurement: Measurement, values: Mapping[str, Any]
    ) -> StrategyOutput:
        selector = values["frequency_selector_rad_per_s"]
        acceleration = measurement.carbody_acceleration
        velocity = measurement.carbody_velocity
        acceleration_dominates = acceleration * acceleration - selector * selector * velocity * velocity > 0
        value = operations.if_else(
            acceleration_dominates,
            acceleration_driven_level(operations, measurement),
            skyhook_level(operations, measurement),
        )
        return StrategyOutput(state=state, value=value)


@dataclass(frozen=True)
class EnergyFlowControl(_TunableStrategy):
    """Energy flow control (Eqs. 25-32).

        F_KE = -c_sky * D^alpha(v_c)                      kinetic-energy regulation branch (Eq. 25)
        F_ISO = k_sc * y_cf                               suspension-input isolation branch (Eq. 29)
        lambda = tanh((beta * v_c)^4)                     energy-flow allocation factor (Eq. 32)
        F_d = lambda * F_KE + (1 - lambda) * F_ISO        desired force on the carbody (Eqs. 30-31)

    D^alpha is the Oustaloup filter over [band_low, band_high] with 2N + 1 first-order sections
    (:class:`efclab.control.fractional.FractionalOperator`). Returns Demand.FORCE with lambda as the allocation.

    Attributes
    ----------
    c_sky_Ns_per_m : kinetic-energy regulation gain c_sky, N*s/m (paper HIL value 1.1e5)
    fractional_order : alpha, dimensionless, in (-1, 1) (paper 0.2)
    beta_s_per_m : weighting coefficient beta, s/m, so that beta*v_c is dimensionless (paper 20)
    isolation_stiffness_N_per_m : isolation gain k_sc, N/m (paper: k_sc = k_s = 3.8e5)
    band_low_rad_per_s, band_high_rad_per_s : Oustaloup band, rad/s (paper 0.01, 100)
    approximation_order : Oustaloup N (paper 3)
    sample_time_s : control step, s
    start_in_steady_state : start the fractional filter in the steady state for its first input
    """

    c_sky_Ns_per_m: float = 1.1e5
    fractional_order: float = 0.2
    beta_s_per_m: float = 20.0
    isolation_stiffness_N_per_m: float = SECONDARY_LATERAL_STIFFNESS_N_PER_M
    band_low_rad_per_s: float = 0.01
    band_high_rad_per_s: float = 100.0
    approximation_order: int = 3
    sample_time_s: float = 1e-3
    start_in_steady_state: bool = True

    name: ClassVar[str] = "efc"
    demand: ClassVar[Demand] = Demand.FORCE
    _tunable_fields: ClassVar[tuple[str, ...]] = (
        "c_sky_Ns_per_m",
        "fractional_order",
        "beta_s_per_m",
        "isolation_stiffness_N_per_m",
    )

    def __post_init__(self) -> None:
        _require_finite(self, "c_sky_Ns_per_m", minimum=0.0)
        _require_finite(self, "beta_s_per_m", minimum=0.0)
        _require_finite(self, "isolation_stiffness_N_per_m", minimum=0.0)
        _require_finite(self, "fractional_order")
        # The operator validates alpha, band, order and sample time.
        object.__setattr__(
            self,
            "_operator",
            FractionalOperator(
                fractional_order=self.fractional_order,
                band_low_rad_per_s=self.band_low_rad_per_s,
                band_high_rad_per_s=self.band_high_rad_per_s,
                approximation_order=self.approximation_order,
                sample_time_s=self.sample_time_s,
                start_in_steady_state=self.start_in_steady_state,
            ),
        )

    @property
    def fractional_operator(self) -> FractionalOperator:
        return self._operator  # type: ignore[attr-defined]

    @property
    def state_size(self) -> int:
        return self.fractional_operator.state_size

    def allocation_factor(self, operations: Operations, carbody_velocity: Any, beta_s_per_m: Any = None) -> Any:
        """lambda = tanh((beta*v_c)^4) (Eq. 32), in [0, 1]."""
        beta = self.beta_s_per_m if beta_s_per_m is None else beta_s_per_m
        scaled = beta * carbody_velocity
        squared = scaled * scaled
        return operations.tanh(squared * squared)

    def _law(
        self, operations: Operations, state: Any, measurement: Measurement, values: Mapping[str, Any]
    ) -> StrategyOutput:
        velocity = measurement.carbody_velocity
        operator = self.fractional_operator
        alpha = values["fractional_order"]
        if _is_number(alpha) and float(alpha) == self.fractional_order:
            next_state, fractional_velocity = operator.step(operations, state, velocity)  # cached coefficients
        else:
            next_state, fractional_velocity = operator.step_with_order(operations, state, velocity, alpha)
        allocation = self.allocation_factor(operations, velocity, values["beta_s_per_m"])
        kinetic_energy_force = -values["c_sky_Ns_per_m"] * fractional_velocity
        isolation_force = values["isolation_stiffness_N_per_m"] * measurement.deflection
        force = allocation * kinetic_energy_force + (1.0 - allocation) * isolation_force
        return StrategyOutput(state=next_state, value=force, allocation=allocation)


_STRATEGY_CLASSES: dict[str, type[Strategy]] = {
    "sh": Skyhook,
    "add": AccelerationDrivenDamper,
    "pdd": PowerDrivenDamper,
    "shadd": SkyhookAdd,
    "efc": EnergyFlowControl,
}


def make_strategy(name: str, **settings: Any) -> Strategy:
    """Build a strategy by its name in :data:`STRATEGY_NAMES` with settings of its dataclass.

    Raises
    ------
    InputError
        for an unknown name (the message lists the valid ones), an unknown setting, or an invalid value.
    """
    if name not in STRATEGY_NAMES:
        raise InputError(f"unknown strategy {name!r}; valid strategies: {', '.join(STRATEGY_NAMES)}")
    if name in PASSIVE_LEVELS:
        if settings:
            raise InputError(f"strategy {name!r} takes no settings, got {', '.join(sorted(settings))}")
        return Passive(level=PASSIVE_LEVELS[name])
    strategy_class = _STRATEGY_CLASSES[name]
    valid = [field.name for field in fields(strategy_class)]  # type: ignore[arg-type]
    unknown = sorted(set(settings) - set(valid))
    if unknown:
        valid_text = ", ".join(valid) if valid else "none"
        raise InputError(f"strategy {name!r}: unknown setting(s) {', '.join(unknown)}; valid: {valid_text}")
    try:
        return strategy_class(**settings)
    except (TypeError, ValueError) as error:
        raise InputError(f"strategy {name!r}: {error}") from None


class NoControl(Strategy):
    """The placeholder controller of a :class:`CreepDamping` element (it takes no command)."""

    name: ClassVar[str] = "none"
    demand: ClassVar[Demand] = Demand.LEVEL

    def step(self, operations: Operations, state: Any, measurement: Measurement) -> StrategyOutput:
        return StrategyOutput(state=state, value=0.0 * measurement.deflection)
