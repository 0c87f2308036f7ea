"""Linear frequency response of a vehicle with its dampers held at constant commands (paper Fig. 3).

With every damper's command constant, the closed loop is the linear system

    x = (q, dq/dt, s),   dx/dt = A x + B_w w + B_dw dw/dt

with s the damper states (linearised about their equilibrium at that command; for the ideal damper the
linearisation is exact). A sinusoidal leading-wheelset input y_r = exp(j*omega*t) reaches track input i as
exp(j*omega*(t - tau_i)), so each frequency's response is one complex linear solve. This is the yardstick the
time-domain simulator is checked against (passive sweeps within 1 %) and the source of paper Fig. 3: the phase
between dy_c and dy_cf and the magnitude from y_r to dy_c.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi
import numpy as np

from efclab.backend import CASADI
from efclab.models.damper.base import DamperModel
from efclab.models.vehicle.base import LinearVehicle


@dataclass(frozen=True)
class LinearisedSystem:
    """A vehicle with its dampers at constant commands, as dx/dt = A x + B_w w + B_dw dw/dt.

    Attributes
    ----------
    vehicle : the vehicle model
    state_matrix : A, (2n + s) x (2n + s)
    input_matrix : B_w, (2n + s) x m (per track input, m)
    input_rate_matrix : B_dw, (2n + s) x m (per track input rate, m/s)
    damper_state_sizes : state count of each damper, in the order of ``vehicle.damper_deflection``
    """

    vehicle: LinearVehicle
    state_matrix: np.ndarray
    input_matrix: np.ndarray
    input_rate_matrix: np.ndarray
    damper_state_sizes: tuple[int, ...]

    def frequency_response(self, frequencies_Hz: Sequence[float] | np.ndarray) -> FrequencyResponse:
        """Steady-state response to a unit sinusoidal leading-wheelset displacement (1 m amplitude).

        Each track input i is that input delayed by ``vehicle.track_input_delays_s[i]``.
        """
        frequencies = np.atleast_1d(np.asarray(frequencies_Hz, dtype=float))
        n = self.vehicle.size
        size = self.state_matrix.shape[0]
        delays = np.asarray(self.vehicle.track_input_delays_s, dtype=float)
        states = np.empty((frequencies.size, size), dtype=complex)
        for index, frequency in enumerate(frequencies):
            omega = 2.0 * np.pi * frequency
            track = np.exp(-1j * omega * delays)
            right_hand_side = (self.input_matrix + 1j * omega * self.input_rate_matrix) @ track
            states[index] = np.linalg.solve(1j * omega * np.eye(size) - self.state_matrix, right_hand_side)
        return FrequencyResponse(
            vehicle=self.vehicle, frequency_Hz=frequencies, displacement=states[:, :n], damper_states=states[:, 2 * n :]
        )


@dataclass(frozen=True)
class FrequencyResponse:
    """Complex amplitudes per unit leading-wheelset track displacement.

    Attributes
    ----------
    vehicle : the vehicle model
    frequency_Hz : the frequencies, Hz
    displacement : q per unit track displacement, (frequencies x n), m/m (rad/m for angles)
    damper_states : damper states per unit track displacement, (frequencies x s)
    """

    vehicle: LinearVehicle
    frequency_Hz: np.ndarray
    displacement: np.ndarray
    damper_states: np.ndarray

    @property
    def angular_frequency_rad_per_s(self) -> np.ndarray:
        return 2.0 * np.pi * self.frequency_Hz

    @property
    def velocity(self) -> np.ndarray:
        """dq/dt per unit track displacement, (m/s)/m."""
        return 1j * self.angular_frequency_rad_per_s[:, None] * self.displacement

    @property
    def acceleration(self) -> np.ndarray:
        """d2q/dt2 per unit track displacement, (m/s^2)/m."""
        return -(self.angular_frequency_rad_per_s[:, None] ** 2) * self.displacement

    def carbody_mount_velocity(self, damper_index: int = 0) -> np.ndarray:
        return self.velocity @ self.vehicle.carbody_mount[damper_index]

    def carbody_mount_acceleration(self, damper_index: int = 0) -> np.ndarray:
        return self.acceleration @ self.vehicle.carbody_mount[damper_index]

    def deflection_rate(self, damper_index: int = 0) -> np.ndarray:
        return self.velocity @ self.vehicle.damper_deflection[damper_index]

    def transmissibility(self, damper_index: int = 0) -> np.ndarray:
        """|carbody acceleration at the mount / track displacement|, (m/s^2)/m: paper Eq. 22 in steady state."""
        return np.abs(self.carbody_mount_acceleration(damper_index))

    def velocity_phase_deg(self, damper_index: int = 0) -> np.ndarray:
        """Phase of dy_c (at the mount) relative to dy_cf, degrees in (-180, 180] (paper Fig. 3a)."""
        return np.degrees(np.angle(self.carbody_mount_velocity(damper_index) / self.deflection_rate(damper_index)))

    def velocity_magnitude_per_s(self, damper_index: int = 0) -> np.ndarray:
        """|dy_c / y_r| at the mount, (m/s)/m = 1/s (paper Fig. 3b)."""
        return np.abs(self.carbody_mount_velocity(damper_index))


def damper_equilibrium(damper: DamperModel, command: float) -> np.ndarray:
    """The damper state at rest (no deflection, no rate) under a constant command.

    Solved with ``scipy.optimize.root`` (Levenberg-Marquardt, with CasADi's exact Jacobian): some states are
    undetermined at rest (the Bouc-Wen z has dz/dt = 0 for any z when the rate is zero), and LM then stays at the
    initial state's value for them. A solve that does not bring the residual to zero raises an error.
    """
    from scipy.optimize import root

    from efclab.errors import EfclabError

    state = casadi.SX.sym("state", damper.state_size)
    residual = casadi.vertcat(damper.derivative(CASADI, state, 0.0, 0.0, command))
    function = casadi.Function("damper_equilibrium", [state], [residual, casadi.jacobian(residual, state)])

    def residual_and_jacobian(value: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        residual_value, jacobian_value = function(value)
        return np.array(residual_value, dtype=float).ravel(), np.array(jacobian_value, dtype=float)

    initial = np.asarray(damper.initial_state(), dtype=float)
    solution = root(residual_and_jacobian, initial, jac=True, method="lm", options={"xtol": 1e-14, "ftol": 1e-14})
    remaining = float(np.linalg.norm(residual_and_jacobian(solution.x)[0]))
    tolerance = 1e-9 * (1.0 + float(np.linalg.norm(residual_and_jacobian(initial)[0])))
    if not (np.all(np.isfinite(solution.x)) and remaining <= tolerance):
        raise EfclabError(
            f"no rest state of {type(damper).__name__} at command {command:g}: {solution.message} "
            f"(residual {remaining:.3g})"
        )
    return solution.x


def linearise(vehicle: LinearVehicle, dampers: Sequence[DamperModel], commands: Sequence[float]) -> LinearisedSystem:
    """The linear system of ``vehicle`` with damper j held at the constant ``commands[j]``.

    Each damper's force and state derivative are linearised (CasADi Jacobians) about its equilibrium at that
    command; for the ideal variable damper this is exact.
    """
    if len(dampers) != vehicle.damper_count or len(commands) != vehicle.damper_count:
        raise ValueError(f"the vehicle has {vehicle.damper_count} dampers; give one damper model and command each")
    n = vehicle.size
    m = len(vehicle.track_input_names)
    sizes = tuple(damper.state_size for damper in dampers)
    size = 2 * n + sum(sizes)
    mass_inverse = np.linalg.inv(vehicle.mass)
    state_matrix = np.zeros((size, size))
    input_matrix = np.zeros((size, m))
    input_rate_matrix = np.zeros((size, m))
    state_matrix[:n, n : 2 * n] = np.eye(n)
    state_matrix[n : 2 * n, :n] = -mass_inverse @ vehicle.stiffness
    state_matrix[n : 2 * n, n : 2 * n] = -mass_inverse @ vehicle.damping
    input_matrix[n : 2 * n] = mass_inverse @ vehicle.track_stiffness
    input_rate_matrix[n : 2 * n] = mass_inverse @ vehicle.track_damping
    offset = 2 * n
    for index, (damper, command) in enumerate(zip(dampers, commands, strict=True)):
        row = np.asarray(vehicle.damper_deflection[index], dtype=float)
        equilibrium = damper_equilibrium(damper, float(command))
        state = casadi.SX.sym("state", damper.state_size)
        deflection = casadi.SX.sym("deflection")
        rate = casadi.SX.sym("rate")
        derivative = casadi.vertcat(damper.derivative(CASADI, state, deflection, rate, command))
        force = damper.force(CASADI, state, deflection, rate, command)
        arguments = casadi.vertcat(state, deflection, rate)
        jacobians = casadi.Function(
            "damper_jacobians", [arguments], [casadi.jacobian(derivative, arguments), casadi.jacobian(force, arguments)]
        )
        derivative_jacobian, force_jacobian = (
            np.array(item, dtype=float) for item in jacobians(np.concatenate([equilibrium, [0.0, 0.0]]))
        )
        s = damper.state_size
        force_by_state, force_by_deflection, force_by_rate = (
            force_jacobian[0, :s],
            force_jacobian[0, s],
            force_jacobian[0, s + 1],
        )
        # Generalised damper force -e^T F, with F linear in (s, e q, e dq).
        generalised = -mass_inverse @ row[:, None]
        state_matrix[n : 2 * n, :n] += generalised @ (force_by_deflection * row[None, :])
        state_matrix[n : 2 * n, n : 2 * n] += generalised @ (force_by_rate * row[None, :])
        state_matrix[n : 2 * n, offset : offset + s] += generalised @ force_by_state[None, :]
        state_matrix[offset : offset + s, offset : offset + s] = derivative_jacobian[:, :s]
        state_matrix[offset : offset + s, :n] = derivative_jacobian[:, s : s + 1] @ row[None, :]
        state_matrix[offset : offset + s, n : 2 * n] = derivative_jacobian[:, s + 1 : s + 2] @ row[None, :]
        offset += s
    return LinearisedSystem(
        vehicle=vehicle,
        state_matrix=state_matrix,
        input_matrix=input_matrix,
        input_rate_matrix=input_rate_matrix,
        damper_state_sizes=sizes,
    )
