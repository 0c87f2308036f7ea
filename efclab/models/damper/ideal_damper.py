"""The ideal variable damper of the half-vehicle studies (paper section 3.3).

A Maxwell element: a viscous damper of coefficient c in series with a spring of stiffness k_m. Its force F is
the spring force, and with y_cf the deflection across the whole element

    dF/dt = k_m * (dy_cf/dt - F/c)

The damping coefficient does not follow its command u_c at once: a first-order lag of bandwidth b (Eq. 24)

    dc/dt = b * (u_c - c),   u_c in [c_min, c_max]

State: (F in N, c in N*s/m). The dashpot dissipates F^2/c >= 0 at every instant, so the element is passive
whatever the command does: the power it takes from the system, F*dy_cf, equals F^2/c plus the rate of change
of the spring energy F^2/(2 k_m). (F*dy_cf itself may be briefly negative while the small spring gives back
what it stored.)

Realising a strategy's demand (the damper's inverse): a desired force F_d (the force the damper should apply to
the carbody) can be realised only when it dissipates, F_d * dy_cf/dt < 0; then c = -F_d / (dy_cf/dt), clipped to
[c_min, c_max]; otherwise the damper goes to its minimum. A damping level u in [0, 1] means c_min + u*(c_max - c_min).
Written against :class:`Operations` with safe denominators, so that neither NumPy (warnings are errors here) nor
CasADi (NaN derivatives) ever divides by zero, including in the branch an ``if_else`` does not select.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from efclab.backend import NUMPY, Operations
from efclab.fileio import data_file
from efclab.models.damper.base import DamperModel, Demand, Measurement
from efclab.models.parameters import build_settings, read_parameter_file, require_positive

# Below this |dy_cf/dt|, m/s, the division -F_d*v / max(v^2, eps^2) no longer equals -F_d/v; by then the ratio
# exceeds any realistic c_max (|F_d| would have to be below c_max * 1e-9 N), so the result is clipped anyway.
SMALLEST_RATE_M_PER_S = 1e-9


def damping_for_force(
    operations: Operations,
    force_N: Any,
    deflection_rate_m_per_s: Any,
    minimum_damping_Ns_per_m: Any,
    maximum_damping_Ns_per_m: Any,
) -> Any:
    """Damping coefficient, N*s/m, that realises the desired force on the carbody as well as a damper can.

    c = clip(-F_d / v, c_min, c_max) if F_d * v < 0, else c_min (v = dy_cf/dt, m/s).
    """
    rate = deflection_rate_m_per_s
    dissipative = force_N * rate < 0
    # -F*v / max(v^2, eps^2) equals -F/v whenever |v| >= eps, and never divides by zero.
    ratio = -force_N * rate / operations.fmax(rate * rate, SMALLEST_RATE_M_PER_S**2)
    clipped = operations.clip(ratio, minimum_damping_Ns_per_m, maximum_damping_Ns_per_m)
    return operations.if_else(dissipative, clipped, minimum_damping_Ns_per_m)


def damping_for_level(
    operations: Operations, level: Any, minimum_damping_Ns_per_m: Any, maximum_damping_Ns_per_m: Any
) -> Any:
    """Damping coefficient, N*s/m, of a damping level u (clipped to [0, 1]): c_min + u * (c_max - c_min)."""
    return minimum_damping_Ns_per_m + operations.clip(level, 0.0, 1.0) * (
        maximum_damping_Ns_per_m - minimum_damping_Ns_per_m
    )


def damping_for_demand(
    operations: Operations,
    demand: Demand,
    value: Any,
    measurement: Measurement,
    minimum_damping_Ns_per_m: Any,
    maximum_damping_Ns_per_m: Any,
) -> Any:
    """Damping coefficient, N*s/m, for a strategy's demand (a level, or a force realised at the measured rate)."""
    if demand is Demand.LEVEL:
        return damping_for_level(operations, value, minimum_damping_Ns_per_m, maximum_damping_Ns_per_m)
    if demand is Demand.FORCE:
        return damping_for_force(
            operations, value, measurement.deflection_rate, minimum_damping_Ns_per_m, maximum_damping_Ns_per_m
        )
    raise ValueError(f"damping_for_demand: unknown demand {demand!r}")


@dataclass(frozen=True)
class IdealDamper(DamperModel):
    """Ideal variable damper: Maxwell element with a first-order lag on the commanded damping.

    Attributes
    ----------
    series_stiffness_N_per_m : k_m, the Maxwell series stiffness, N/m
    command_bandwidth_rad_per_s : b, bandwidth of the first-order lag on the commanded damping, rad/s
    minimum_damping_Ns_per_m : c_min, N*s/m
    maximum_damping_Ns_per_m : c_max, N*s/m
    """

    command_name: ClassVar[str] = "damping_Ns_per_m"

    series_stiffness_N_per_m: float
    command_bandwidth_rad_per_s: float
    minimum_damping_Ns_per_m: float
    maximum_damping_Ns_per_m: float

    def __post_init__(self) -> None:
        require_positive(
            self,
            "series_stiffness_N_per_m",
            "command_bandwidth_rad_per_s",
            "minimum_damping_Ns_per_m",
            "maximum_damping_Ns_per_m",
        )
        if self.maximum_damping_Ns_per_m < self.minimum_damping_Ns_per_m:
            raise ValueError("IdealDamper.maximum_damping_Ns_per_m must be >= minimum_damping_Ns_per_m")

    @classmethod
    def from_file(cls, path: str | Path | None = None) -> IdealDamper:
        """Read the ``[damper]`` table of a parameter file (default: the shipped ``data/damper/ideal_damper.toml``)."""
        parameter_file = read_parameter_file(path if path is not None else data_file("damper", "ideal_damper.toml"))
        return build_settings(cls, parameter_file.section("damper"), str(parameter_file.path))

    @property
    def state_size(self) -> int:
        return 2

    def initial_state(self) -> np.ndarray:
        """At rest: no force, the damping at its minimum."""
        return np.array([0.0, self.minimum_damping_Ns_per_m])

    def damping_for_level(self, level: float) -> float:
        """Damping coefficient of level u in [0, 1] (clipped): c_min + u*(c_max - c_min), N*s/m."""
        return float(damping_for_level(NUMPY, level, self.minimum_damping_Ns_per_m, self.maximum_damping_Ns_per_m))

    def derivative(self, operations: Operations, state: Any, deflection: Any, deflection_rate: Any, command: Any):
        force, damping = state[0], state[1]
        # Guard against a state of zero damping set by hand; the lag keeps c >= c_min otherwise.
        damping_positive = operations.fmax(damping, 1e-6 * self.minimum_damping_Ns_per_m)
        force_rate = self.series_stiffness_N_per_m * (deflection_rate - force / damping_positive)
        damping_rate = self.command_bandwidth_rad_per_s * (command - damping)
        return operations.vertcat(force_rate, damping_rate)

    def force(self, operations: Operations, state: Any, deflection: Any, deflection_rate: Any, command: Any) -> Any:
        return state[0]

    def command_for(self, operations: Operations, demand: Demand, value: Any, measurement: Measurement) -> Any:
        """Commanded damping for a strategy's demand (:func:`damping_for_demand`).

        A level u gives c_min + u*(c_max - c_min). A desired force F_d on the carbody is realised semi-actively:
        c = -F_d/(dy_cf/dt) when F_d*dy_cf/dt < 0 (the damper can push that way), clipped to [c_min, c_max];
        otherwise c_min.
        """
        return damping_for_demand(
            operations, demand, value, measurement, self.minimum_damping_Ns_per_m, self.maximum_damping_Ns_per_m
        )

    def passive_command(self, level: float) -> float:
        return self.damping_for_level(level)
