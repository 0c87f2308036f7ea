"""A sensing chain followed by a tapped delay line whose length is part of the state: one compiled step for every extra
delay (the delay study, paper Fig. 13).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from efclab.backend import Operations
from efclab.codegen import DelayLine
from efclab.control.sensing import SensingChain
from efclab.models.damper.base import Measurement


class VariableDelaySensing:
    """The sensing chain followed by a tapped delay line whose tap is a constant entry of its state.

    The line holds ``maximum_delay_steps`` past samples of each of the four signals; the tap (0 .. maximum, set in
    the initial state with :func:`set_delay`) chooses how old a sample the controller and the damper's
    command_for see. So one compiled step serves every delay, and with the tap at D it equals
    ``SensingChain(SensingSettings(delay_s=D*dt))``: filled with the first sample at the start (the steady
    state), the sample from D steps ago afterwards (tested). State: the chain's, the tap, a started flag and the
    four picked samples; the line's registers (per signal the samples from 1 .. maximum steps ago) are
    :attr:`line_size` further entries the closed loop keeps at the end of its state. The compiled loop shifts and
    taps the line after each step (:meth:`delay_line`, :class:`efclab.codegen.DelayLine`), so a step costs the same
    whatever the line's length.

    Parameters
    ----------
    chain : noise and filter (its own delay should be 0)
    maximum_delay_steps : length of the line, control steps
    """

    signal_count = 4

    def __init__(self, chain: SensingChain, maximum_delay_steps: int):
        if not (isinstance(maximum_delay_steps, int) and maximum_delay_steps >= 0):
            raise ValueError(
                f"VariableDelaySensing: maximum_delay_steps must be an integer >= 0, got {maximum_delay_steps}"
            )
        self.chain = chain
        self.maximum_delay_steps = maximum_delay_steps

    @property
    def state_size(self) -> int:
        return int(self.chain.state_size) + 2 + self.signal_count

    @property
    def line_size(self) -> int:
        """Registers of the line (kept at the end of the closed loop's state)."""
        return self.signal_count * self.maximum_delay_steps

    @property
    def tap_index(self) -> int:
        """Position of the tap within this chain's state."""
        return int(self.chain.state_size)

    def initial_state(self) -> np.ndarray:
        return np.concatenate([self.chain.initial_state(), np.zeros(2 + self.signal_count)])

    def delay_line(self, offset: int, registers: int) -> DelayLine | None:
        """The line for the compiled loop, this chain's state at ``offset`` of the loop's state and its registers at
        ``registers`` (None: a line of length 0, no line)."""
        if self.maximum_delay_steps == 0:
            return None
        tap = offset + self.tap_index
        return DelayLine(tap, tap + 1, tap + 2, registers, self.maximum_delay_steps, self.signal_count)

    def step(self, operations: Operations, state: Any, measurement: Measurement, noise: Any = None):
        size = int(self.chain.state_size)
        chain_state, measured = self.chain.step(operations, state[:size], measurement, noise)
        tap = state[size]
        signals = [
            measured.carbody_acceleration,
            measured.carbody_velocity,
            measured.deflection,
            measured.deflection_rate,
        ]
        # the age of the sample seen: the tap once started (the loop wrote the picked samples after the last step),
        # 0 (this step's samples) on the first step or without a line
        age = operations.if_else(state[size + 1] > 0.5, tap, 0.0)
        delayed = [
            operations.if_else(age > 0.5, state[size + 2 + index], signal) if self.maximum_delay_steps else signal
            for index, signal in enumerate(signals)
        ]
        parts = [chain_state] if size else []
        # the picked entries carry this step's samples to the loop, which shifts them into the line
        next_state = operations.vertcat(*parts, tap, 1.0 + 0.0 * tap, *signals)
        return next_state, Measurement(*delayed)
