"""The full vehicle with its speed as a state: creep damping (which scales with 1/v) as a damper model, for the speed-
ramp and delay studies.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from efclab.backend import Operations
from efclab.models.damper.base import DamperModel, Demand, Measurement
from efclab.models.vehicle.base import LinearVehicle
from efclab.models.vehicle.full_vehicle import FullVehicle


@dataclass(frozen=True)
class CreepDamping(DamperModel):
    """The speed-dependent creep damping of one wheelset coordinate as a damper element: F = c_ref v_ref / v * rate.

    State: (v, a), the running speed in m/s and its rate in m/s^2, integrated with the vehicle (dv/dt = a). The
    "deflection" is the wheelset's lateral displacement (force in N) or yaw angle (moment in N*m). It takes no
    command.

    Attributes
    ----------
    reference_coefficient : creep damping at the reference speed, N*s/m or N*m*s/rad
    reference_speed_m_per_s : the speed it was computed for, m/s
    """

    command_name: ClassVar[str] = "unused"

    reference_coefficient: float
    reference_speed_m_per_s: float

    @property
    def state_size(self) -> int:
        return 2

    def initial_state(self) -> np.ndarray:
        return np.array([self.reference_speed_m_per_s, 0.0])

    def derivative(self, operations: Operations, state: Any, deflection: Any, deflection_rate: Any, command: Any):
        return operations.vertcat(state[1], 0.0 * state[1])

    def force(self, operations: Operations, state: Any, deflection: Any, deflection_rate: Any, command: Any) -> Any:
        return self.reference_coefficient * self.reference_speed_m_per_s / state[0] * deflection_rate

    def command_for(self, operations: Operations, demand: Demand, value: Any, measurement: Measurement) -> Any:
        return 0.0 * value

    def passive_command(self, level: float) -> float:
        return 0.0


def speed_varying_vehicle(vehicle: FullVehicle) -> tuple[LinearVehicle, list[CreepDamping]]:
    """The vehicle without its creep damping, and the creep damping as one element per wheelset coordinate.

    Rows 1..d of the returned vehicle's dampers are the vehicle's controllable dampers; the creep elements follow
    (their "mount" outputs are their own coordinate).
    """
    creep = np.asarray(vehicle.damping_creep, dtype=float)
    off_diagonal = creep - np.diag(np.diag(creep))
    if np.any(off_diagonal != 0.0):
        raise ValueError("speed_varying_vehicle: the creep damping is expected to be diagonal")
    indices = [int(i) for i in np.nonzero(np.diag(creep))[0]]
    rows = np.zeros((len(indices), vehicle.size))
    for row, index in enumerate(indices):
        rows[row, index] = 1.0
    elements = [CreepDamping(float(creep[i, i]), float(vehicle.speed_m_per_s)) for i in indices]
    plain = LinearVehicle(
        coordinate_names=vehicle.coordinate_names,
        mass=vehicle.mass,
        damping=np.asarray(vehicle.damping_dissipative, dtype=float),
        stiffness=vehicle.stiffness,
        track_input_names=vehicle.track_input_names,
        track_input_delays_s=vehicle.track_input_delays_s,
        track_stiffness=vehicle.track_stiffness,
        track_damping=vehicle.track_damping,
        damper_deflection=np.vstack([vehicle.damper_deflection, rows]),
        # The creep elements have no carbody mount; their own coordinate stands in (an all-zero row would make
        # the compiled step's output structurally sparse, which the simulator's dense buffers do not expect).
        carbody_mount=np.vstack([vehicle.carbody_mount, rows]),
        speed_m_per_s=vehicle.speed_m_per_s,
        outputs=dict(vehicle.outputs),
    )
    return plain, elements
