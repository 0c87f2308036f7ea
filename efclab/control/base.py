"""The interface every control strategy implements.

A strategy is a small object with a state vector, stepped at the control rate (1 kHz by default). Its
``step`` is written against an :class:`efclab.backend.Operations` back-end, so the same law is evaluated by the
plain NumPy reference (``NUMPY``) and built into the compiled CasADi step (``CASADI``). What it measures
(:class:`Measurement`) and how it states its demand (:class:`Demand`) are the damper interface's
(:mod:`efclab.models.damper.base`).

Sign convention (paper): y_cf = y_c - y_f is the secondary deflection; the secondary force on the carbody is
-k_s*y_cf - F_damper with F_damper = c*dy_cf/dt for a linear damper. A *desired force* F_d is the force the
damper applies to the carbody; a semi-active damper realises it only when F_d*dy_cf/dt < 0.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from efclab.backend import Operations
from efclab.models.damper.base import Demand, Measurement

__all__ = ["Demand", "Measurement", "Strategy", "StrategyOutput"]


@dataclass(frozen=True)
class StrategyOutput:
    """One control step's result: the next state, the demand value, and EFC's allocation factor (0 else)."""

    state: Any
    value: Any
    allocation: Any = 0.0


class Strategy(ABC):
    """A discrete control law with state, stepped every ``sample_time_s``."""

    name: ClassVar[str]
    demand: ClassVar[Demand]

    @property
    def state_size(self) -> int:
        return 0

    def initial_state(self) -> np.ndarray:
        return np.zeros(self.state_size)

    @abstractmethod
    def step(self, operations: Operations, state: Any, measurement: Measurement) -> StrategyOutput:
        """Advance one control step from ``state`` given ``measurement``."""
