"""The interface of a controllable damper model, written once for NumPy and CasADi (see efclab.backend).

A damper sits between carbody and bogie frame. It receives the deflection y_cf across it and its rate, and
a command (a damping coefficient in N*s/m for the ideal damper, a current in A for the MR damper), and
returns its force F = c*dy_cf/dt for a linear damper (the carbody receives -F). Its internal states
(Maxwell spring, Bouc-Wen z, command lag) are integrated by the simulator together with the vehicle.
"""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from efclab.backend import Operations


@dataclass(frozen=True)
class Measurement:
    """What a controller measures at one bogie, after the sensing chain (SI units).

    Attributes
    ----------
    carbody_acceleration : lateral carbody acceleration at the damper mounting point, m/s^2
    carbody_velocity : lateral carbody velocity at the damper mounting point, m/s
    deflection : secondary lateral deflection y_cf = y_c - y_f, m
    deflection_rate : its rate dy_cf/dt, m/s
    """

    carbody_acceleration: Any
    carbody_velocity: Any
    deflection: Any
    deflection_rate: Any


class Demand(enum.Enum):
    """How a strategy states what it wants from the damper."""

    LEVEL = "level"  # a damping level u in [0, 1]: c_min + u*(c_max - c_min), or a current of u*1 A
    FORCE = "force"  # a desired force F_d on the carbody, N, realised semi-actively


class DamperModel(ABC):
    """A controllable damper: continuous dynamics plus how a strategy's demand becomes its command."""

    command_name: ClassVar[str]  # "damping_Ns_per_m" or "current_A"

    @property
    def state_size(self) -> int:
        return 0

    def initial_state(self) -> np.ndarray:
        return np.zeros(self.state_size)

    @property
    def command_delay_s(self) -> float:
        """Pure delay between command and damper (e.g. the MR current driver's tau); the simulator buffers it."""
        return 0.0

    @abstractmethod
    def derivative(
        self, operations: Operations, state: Any, deflection: Any, deflection_rate: Any, command: Any
    ) -> Any:
        """Time derivative of the damper state (same size as the state)."""

    @abstractmethod
    def force(self, operations: Operations, state: Any, deflection: Any, deflection_rate: Any, command: Any) -> Any:
        """Damper force F in N (the force on the carbody is -F)."""

    @abstractmethod
    def command_for(self, operations: Operations, demand: Demand, value: Any, measurement: Measurement) -> Any:
        """The command that realises a strategy's demand, given what the controller measured."""

    @abstractmethod
    def passive_command(self, level: float) -> float:
        """The constant command of a passive setting at damping level ``level`` in [0, 1] (soft 0.3, hard 0.7)."""
