"""The two numeric back-ends every model and control law is written against: plain NumPy and CasADi symbols.

A strategy's ``step``, a damper's ``derivative`` and ``force`` are written once against :class:`Operations`, so the
same law is evaluated by the plain NumPy reference (``NUMPY``) and built into the compiled CasADi step (``CASADI``).
Part of the ground floor: imports nothing of efclab.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar

import casadi
import numpy as np


class Operations:
    """Elementwise operations a control law may use; ``NUMPY`` and ``CASADI`` implement them."""

    name: ClassVar[str]

    def if_else(self, condition: Any, if_true: Any, if_false: Any) -> Any: ...
    def tanh(self, x: Any) -> Any: ...
    def fabs(self, x: Any) -> Any: ...
    def fmin(self, a: Any, b: Any) -> Any: ...
    def fmax(self, a: Any, b: Any) -> Any: ...
    def sqrt(self, x: Any) -> Any: ...
    def sign(self, x: Any) -> Any: ...
    def vertcat(self, *parts: Any) -> Any: ...

    def clip(self, x: Any, lower: Any, upper: Any) -> Any:
        return self.fmin(self.fmax(x, lower), upper)


class _NumpyOperations(Operations):
    name = "numpy"

    def if_else(self, condition, if_true, if_false):
        return np.where(condition, if_true, if_false)

    def tanh(self, x):
        return np.tanh(x)

    def fabs(self, x):
        return np.abs(x)

    def fmin(self, a, b):
        return np.minimum(a, b)

    def fmax(self, a, b):
        return np.maximum(a, b)

    def sqrt(self, x):
        return np.sqrt(x)

    def sign(self, x):
        return np.sign(x)

    def vertcat(self, *parts):
        if not parts:
            return np.zeros(0)
        return np.concatenate([np.atleast_1d(np.asarray(part, dtype=float)).ravel() for part in parts])


class _CasadiOperations(Operations):
    name = "casadi"

    def if_else(self, condition, if_true, if_false):
        return casadi.if_else(condition, if_true, if_false)

    def tanh(self, x):
        return casadi.tanh(x)

    def fabs(self, x):
        return casadi.fabs(x)

    def fmin(self, a, b):
        return casadi.fmin(a, b)

    def fmax(self, a, b):
        return casadi.fmax(a, b)

    def sqrt(self, x):
        return casadi.sqrt(x)

    def sign(self, x):
        return casadi.sign(x)

    def vertcat(self, *parts):
        return casadi.vertcat(*parts)


NUMPY: Operations = _NumpyOperations()
CASADI: Operations = _CasadiOperations()


def rk4_steps(derivative: Callable[[float, Any], Any], state: Any, duration: float, substeps: int) -> Any:
    """The state ``duration`` later by ``substeps`` classical Runge-Kutta steps (NumPy arrays or CasADi symbols).

    ``derivative(fraction, state)`` is the rate at ``fraction`` (0 .. 1) of the interval, so that inputs
    interpolated over the interval are the caller's. The one RK4 of efclab: the compiled closed loop, the NumPy
    reference simulator and the identification's damper simulation all step with it.
    """
    step = duration / substeps
    for index in range(substeps):
        start, middle, end = index / substeps, (index + 0.5) / substeps, (index + 1) / substeps
        k1 = derivative(start, state)
        k2 = derivative(middle, state + step / 2 * k1)
        k3 = derivative(middle, state + step / 2 * k2)
        k4 = derivative(end, state + step * k3)
        state = state + step / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return state
