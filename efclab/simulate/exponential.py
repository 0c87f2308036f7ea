"""Exact discretisation of the linear vehicle for the exponential integrator of the closed loop.

Between the damper forces the vehicle is linear, with constant matrices at one speed::

    x' = A x + B_w w(t) + B_wd w'(t) + B_F F(t),    x = (q, q'),
    A = [[0, I], [-M^-1 K, -M^-1 C]],  B_w = [0; M^-1 K_w],  B_wd = [0; M^-1 C_w],  B_F = [0; -M^-1 e^T]

Over one control step h, with the track input w linear in time (as the RK4 loop interpolates it) and the damper
forces piecewise linear through their values at the damper's substep points t_i = i h / N (i = 0..N), the state
after the step is exactly::

    x(h) = Phi x(0) + G_w0 w(0) + G_w1 w(h) + sum_i G_F,i F(t_i)

Phi = e^{A h}; the input integrals come from the exponential of the block matrix [[A, B, 0], [0, 0, I], [0, 0, 0]]
(Van Loan's form of the first-order hold): its top row is (Phi, int_0^h e^{A s} ds B, int_0^h e^{A(h-s)} s ds B).
They are computed once per vehicle (speed, wheel profile) with ``scipy.linalg.expm`` and passed to the compiled
loop as numbers, so one compiled library serves every speed. No eigenvalue of A enters a stability rule: the
stiff creep modes of the wheelsets are integrated exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from efclab.models.vehicle.base import LinearVehicle


def first_order_hold(state_matrix: np.ndarray, input_matrix: np.ndarray, step_s: float):
    """(Phi, Gamma_start, Gamma_end) of x' = A x + B u with u linear over the step from u(0) to u(h).

    x(h) = Phi x(0) + Gamma_start u(0) + Gamma_end u(h), exact for a linear u (one ``expm`` of the block matrix).
    """
    a = np.asarray(state_matrix, dtype=float)
    b = np.asarray(input_matrix, dtype=float)
    n, m = a.shape[0], b.shape[1]
    block = np.zeros((n + 2 * m, n + 2 * m))
    block[:n, :n] = a * step_s
    block[:n, n : n + m] = b * step_s
    block[n : n + m, n + m :] = np.eye(m)
    exponential = scipy.linalg.expm(block)
    transition = exponential[:n, :n]
    held = exponential[:n, n : n + m]  # int_0^h e^{A s} ds B: the response to a constant input
    ramp = exponential[:n, n + m :]  # int_0^h e^{A (h - s)} (s / h) ds B: to an input rising from 0 to 1
    return transition, held - ramp, ramp


def state_space(vehicle: LinearVehicle) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B_w, B_wd, B_F) of the vehicle in first-order form x = (q, q'), SI units."""
    n = vehicle.size
    mass_inverse = np.linalg.inv(vehicle.mass)
    a = np.zeros((2 * n, 2 * n))
    a[:n, n:] = np.eye(n)
    a[n:, :n] = -mass_inverse @ vehicle.stiffness
    a[n:, n:] = -mass_inverse @ vehicle.damping

    def lower(matrix: np.ndarray) -> np.ndarray:
        return np.vstack([np.zeros((n, matrix.shape[1])), mass_inverse @ matrix])

    return a, lower(vehicle.track_stiffness), lower(vehicle.track_damping), lower(-vehicle.damper_deflection.T)


@dataclass(frozen=True)
class VehicleDiscretisation:
    """The vehicle over one control step, exactly (see the module docstring).

    Attributes
    ----------
    step_s : the control step h, s
    substeps : N, the damper's substeps: the forces are given at N + 1 points t_i = i h / N
    transition : Phi = e^{A h}, (2n x 2n)
    track_gain : [G_w0, G_w1], (2n x 2m): the columns of w(0), then of w(h), per m of track input
    force_gain : (2n x d (N + 1)): column j (N + 1) + i is G_F,i of damper j, per N of its force at t_i
    """

    step_s: float
    substeps: int
    transition: np.ndarray
    track_gain: np.ndarray
    force_gain: np.ndarray


def discretise(vehicle: LinearVehicle, step_s: float, substeps: int) -> VehicleDiscretisation:
    """Phi, the track gains (w linear over the step) and the force gains (F piecewise linear over N substeps)."""
    if not (isinstance(substeps, int) and substeps >= 1):
        raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
    a, track_stiffness, track_damping, force_input = state_space(vehicle)
    m = track_stiffness.shape[1]
    # w linear, w' = (w(h) - w(0)) / h constant: B_w w(t) + B_wd w' is linear with end values
    # B_w w(0) + B_wd w' and B_w w(h) + B_wd w'.
    transition, start, end = first_order_hold(a, np.hstack([track_stiffness, track_damping]), step_s)
    stiffness_start, damping_start = start[:, :m], start[:, m:]
    stiffness_end, damping_end = end[:, :m], end[:, m:]
    damping_total = (damping_start + damping_end) / step_s
    track_gain = np.hstack([stiffness_start - damping_total, stiffness_end + damping_total])

    substep = step_s / substeps
    sub_transition, sub_start, sub_end = first_order_hold(a, force_input, substep)
    # The response at t = h to the force of substep k: propagated over the substeps after it.
    powers = [np.eye(a.shape[0])]
    for _ in range(substeps - 1):
        powers.append(sub_transition @ powers[-1])
    dampers = force_input.shape[1]
    force_gain = np.zeros((a.shape[0], dampers * (substeps + 1)))
    for k in range(substeps):
        after = powers[substeps - 1 - k]
        for j in range(dampers):
            force_gain[:, j * (substeps + 1) + k] += after @ sub_start[:, j]
            force_gain[:, j * (substeps + 1) + k + 1] += after @ sub_end[:, j]
    return VehicleDiscretisation(
        step_s=float(step_s),
        substeps=int(substeps),
        transition=transition,
        track_gain=track_gain,
        force_gain=force_gain,
    )


__all__ = ["VehicleDiscretisation", "discretise", "first_order_hold", "state_space"]
