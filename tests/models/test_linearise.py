"""The damper's rest state: found where it exists (checked against the closed form), refused where it does not."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from efclab.errors import EfclabError
from efclab.models.damper.base import DamperModel
from efclab.models.damper.ideal_damper import IdealDamper
from efclab.models.linearise import damper_equilibrium


def test_ideal_damper_rests_with_no_force_at_its_commanded_damping():
    damper = IdealDamper.from_file()
    command = 0.5 * (damper.minimum_damping_Ns_per_m + damper.maximum_damping_Ns_per_m)
    state = damper_equilibrium(damper, command)
    assert state == pytest.approx([0.0, command], abs=1e-6)


class _NoRest(DamperModel):
    """A damper whose state can never be at rest: ds/dt = s^2 + command (command > 0)."""

    command_name = "current_A"

    @property
    def state_size(self) -> int:
        return 1

    def initial_state(self) -> np.ndarray:
        return np.array([1.0])  # away from s = 0, where the Jacobian 2 s vanishes

    def derivative(self, operations, state, deflection, deflection_rate, command) -> Any:
        return state[0] * state[0] + command

    def force(self, operations, state, deflection, deflection_rate, command) -> Any:
        return state[0]

    def command_for(self, operations, demand, value, measurement) -> Any:
        return value

    def passive_command(self, level: float) -> float:
        return level


def test_a_damper_without_a_rest_state_is_refused_not_returned():
    with pytest.raises(EfclabError, match="no rest state of _NoRest at command 1"):
        damper_equilibrium(_NoRest(), 1.0)
    # With a rest state (command < 0: s = +-sqrt(-command)) the same model is solved.
    assert abs(damper_equilibrium(_NoRest(), -4.0)[0]) == pytest.approx(2.0, rel=1e-9)
    assert np.isfinite(damper_equilibrium(_NoRest(), -4.0)).all()
