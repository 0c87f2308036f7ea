"""A sensing chain followed by a tapped delay line whose length is part of the state: one compiled step for every extra
delay (the delay study, paper Fig. 13).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from efclab.backend import Operations
from efclab.control.sensing import SensingChain
from efclab.models.damper.base import Measurement


class VariableDelaySensing:
    """The sensing chain followed by a tapped delay line whose tap is a constant entry of its state.

    The line holds ``maximum_delay_steps`` past samples of each of the four signals; the tap (0 .. maximum, set in
    the initial state with :func:`set_delay`) chooses how old a sample the controller and the damper's
    command_for see. So one compiled step serves every delay, and with the tap at D it equals
    ``SensingChain(SensingSettings(delay_s=D*dt))``: filled with the first sample at the start (the steady
    state), the sample from D steps ago afterwards (tested). State: the chain's, the tap, a started flag, then
    per signal the samples from 1 .. maximum steps ago.

    Parameters
    ----------
    chain : noise and filter (its own delay should be 0)
    maximum_delay_steps : length of the line, control steps
    """

    def __init__(self, chain: SensingChain, maximum_delay_steps: int):
        if not (isinstance(maximum_delay_steps, int) and maximum_delay_steps >= 0):
            raise ValueError(
                f"VariableDelaySensing: maximum_delay_steps must be an integer >= 0, got {maximum_delay_steps}"
            )
        self.chain = chain
        self.maximum_delay_steps = maximum_delay_steps

    @property
    def state_size(self) -> int:
        return int(self.chain.state_size) + 2 + 4 * self.maximum_delay_steps

    @property
    def tap_index(self) -> int:
        """Position of the tap within this chain's state."""
        return int(self.chain.state_size)

    def initial_state(self) -> np.ndarray:
        return np.concatenate([self.chain.initial_state(), np.zeros(2 + 4 * self.maximum_delay_steps)])

    def step(self, operations: Operations, state: Any, measurement: Measurement, noise: Any = None):
        size = int(self.chain.state_size)
        chain_state, measured = self.chain.step(operations, state[:size], measurement, noise)
        tap = state[size]
        started = state[size + 1] > 0.5
        length = self.maximum_delay_steps
        # tap weights: 1 for the chosen age, 0 elsewhere (an exact selection, no interpolation)
        weights = [operations.if_else(operations.fabs(tap - age) < 0.5, 1.0, 0.0) for age in range(length + 1)]
        signals = [
            measured.carbody_acceleration,
            measured.carbody_velocity,
            measured.deflection,
            measured.deflection_rate,
        ]
        delayed, registers = [], []
        for index, signal in enumerate(signals):
            start = size + 2 + index * length
            history = [operations.if_else(started, state[start + age], signal) for age in range(length)]
            samples = [signal, *history]  # samples[age]: the value from `age` steps ago
            value = weights[0] * samples[0]
            for age in range(1, length + 1):
                value = value + weights[age] * samples[age]
            delayed.append(value)
            registers += [signal, *history[:-1]] if length else []
        parts = [chain_state] if size else []
        next_state = operations.vertcat(*parts, tap, 1.0 + 0.0 * tap, *registers)
        return next_state, Measurement(*delayed)
