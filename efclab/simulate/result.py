"""The result of a closed-loop simulation: time, states and named outputs, saved and loaded as one file."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from efclab.errors import InputError
from efclab.fileio import atomic_path, write_csv_atomic


@dataclass(frozen=True)
class SimulationResult:
    """Samples of a simulation on its control grid t_k = k*dt, k = 0 .. steps - 1 (SI units).

    Attributes
    ----------
    time_s : sampling instants, s
    state_names : names of the closed-loop state (vehicle q and dq/dt, damper, controller, sensing, buffers)
    states : the state at each instant, (steps x states); no rows for a run that kept its outputs only
    outputs : named signals at each instant, each (steps,): carbody mount accelerations, deflections, damper
        forces, commands, allocation factors, desired forces, track inputs, ... (names carry their units)
    final_state : the state after the last step, at t = steps*dt
    metadata : what was simulated (settings, parameters), JSON-serialisable
    """

    time_s: np.ndarray
    state_names: tuple[str, ...]
    states: np.ndarray
    outputs: dict[str, np.ndarray]
    final_state: np.ndarray
    metadata: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        """An output or a state by name."""
        if name in self.outputs:
            return self.outputs[name]
        if name in self.state_names:
            if self.states.shape[0] != self.time_s.size:
                raise KeyError(f"{name!r} is a state, and this run kept its outputs only (keep_states=False)")
            return self.states[:, self.state_names.index(name)]
        raise KeyError(f"no output or state named {name!r}; outputs: {', '.join(self.outputs)}")

    @property
    def control_step_s(self) -> float:
        return float(self.time_s[1] - self.time_s[0]) if self.time_s.size > 1 else float("nan")

    def window(self, start_s: float, stop_s: float | None = None) -> np.ndarray:
        """Boolean mask of the samples with start_s <= t < stop_s (half-open: whole cycles stay whole)."""
        step = self.control_step_s
        stop = np.inf if stop_s is None else stop_s
        # Compare on the integer grid, so that a window of whole periods has exactly the right sample count.
        index = np.arange(self.time_s.size)
        return (index >= round(start_s / step)) & (index < (round(stop / step) if np.isfinite(stop) else np.inf))

    def to_pandas(self):
        """All outputs and states as a DataFrame indexed by ``time_s``."""
        import pandas

        columns = {name: values for name, values in self.outputs.items()}
        for index, name in enumerate(self.state_names):
            columns.setdefault(name, self.states[:, index])
        frame = pandas.DataFrame(columns, index=pandas.Index(self.time_s, name="time_s"))
        return frame

    def save(self, path: str | Path) -> None:
        """Write the result atomically: ``.npz`` (everything, reloadable) or ``.csv`` (outputs and states)."""
        path = Path(path)
        if path.suffix == ".csv":
            write_csv_atomic(path, self.to_pandas(), index=True)
            return
        if path.suffix != ".npz":
            raise InputError(f"{path}: a simulation result is saved as .npz or .csv")
        arrays = {f"output:{name}": values for name, values in self.outputs.items()}
        with atomic_path(path) as temporary:
            with open(temporary, "wb") as stream:
                np.savez_compressed(
                    stream,
                    time_s=self.time_s,
                    states=self.states,
                    final_state=self.final_state,
                    state_names=np.array(self.state_names, dtype=str),
                    metadata=np.array(json.dumps(self.metadata)),
                    **arrays,
                )

    @classmethod
    def load(cls, path: str | Path) -> SimulationResult:
        """Read a result written by :meth:`save` as ``.npz``."""
        path = Path(path)
        try:
            archive = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as error:
            raise InputError(f"{path}: not a saved simulation result ({error})") from None
        with archive:
            outputs = {key.split(":", 1)[1]: archive[key] for key in archive.files if key.startswith("output:")}
            return cls(
                time_s=archive["time_s"],
                state_names=tuple(str(name) for name in archive["state_names"]),
                states=archive["states"],
                outputs=outputs,
                final_state=archive["final_state"],
                metadata=json.loads(str(archive["metadata"])),
            )
