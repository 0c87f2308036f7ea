"""Exact discretisation of the linear vehicle for the exponential integrator of the closed loop.

Between the damper forces the vehicle is linear, with constant matrices at one speed::

    x' = A x + B_w w(t) + B_wd w'(t) + B_F F(t),    x = (q, q'),
    A = [[0, I], [-M^-1 K, -M^-1 C]],  B_w = [0; M^-1 K_w],  B_wd = [0; M^-1 C_w],  B_F = [0; -M^-1 e^T]

Over one control step h, with the track input w linear in time (as the RK4 loop interpolates it) and each damper
force piecewise quadratic through its values at the ends and middles of the damper's N substeps, t_p = p h / 2N
(p = 0..2N), the state after the step is exactly::

    x(h) = Phi x(0) + G_w0 w(0) + G_w1 w(h) + sum_p G_F,p F(t_p)

Phi = e^{A h}; the input integrals come from the exponential of the block matrix that chains integrators behind
B (Van Loan): the top row of expm([[A h, B h, 0, 0], [0, 0, I, 0], [0, 0, 0, I], [0, 0, 0, 0]]) holds Phi and the
responses to the inputs 1, t/h and (t/h)^2 / 2. (A piecewise-linear force would leave an O(h^2) error that
shows in the jerk: measured 3e-5 of its RMS with 2 substeps, against 6e-8 for the RK4 loop.)
They are computed once per vehicle (speed, wheel profile) with ``scipy.linalg.expm`` and passed to the compiled
loop as numbers, so one compiled library serves every speed. No eigenvalue of A enters a stability rule: the
stiff creep modes of the wheelsets are integrated exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from efclab.models.vehicle.base import LinearVehicle


def polynomial_hold(state_matrix: np.ndarray, input_matrix: np.ndarray, step_s: float, degree: int):
    """(Phi, [R_0, ..., R_degree]) of x' = A x + B u over one step: R_j is the response at t = h to the input
    u = (t/h)^j / j! (one ``expm`` of the block matrix that chains ``degree`` integrators behind B)."""
    a = np.asarray(state_matrix, dtype=float)
    b = np.asarray(input_matrix, dtype=float)
    n, m = a.shape[0], b.shape[1]
    size = n + (degree + 1) * m
    block = np.zeros((size, size))
    block[:n, :n] = a * step_s
    block[:n, n : n + m] = b * step_s
    for j in range(degree):
        block[n + j * m : n + (j + 1) * m, n + (j + 1) * m : n + (j + 2) * m] = np.eye(m)
    exponential = scipy.linalg.expm(block)
    responses = [exponential[:n, n + j * m : n + (j + 1) * m] for j in range(degree + 1)]
    return exponential[:n, :n], responses


def first_order_hold(state_matrix: np.ndarray, input_matrix: np.ndarray, step_s: float):
    """(Phi, Gamma_start, Gamma_end) of x' = A x + B u with u linear over the step from u(0) to u(h).

    x(h) = Phi x(0) + Gamma_start u(0) + Gamma_end u(h), exact for a linear u.
    """
    transition, (held, ramp) = polynomial_hold(state_matrix, input_matrix, step_s, 1)
    return transition, held - ramp, ramp


def quadratic_hold(state_matrix: np.ndarray, input_matrix: np.ndarray, step_s: float):
    """(Phi, Gamma_start, Gamma_middle, Gamma_end): u quadratic through u(0), u(h/2), u(h), exactly."""
    transition, (constant, linear, square) = polynomial_hold(state_matrix, input_matrix, step_s, 2)
    # Lagrange basis on s = t/h through 0, 1/2, 1 in the responses to 1, s and s^2/2.
    return transition, constant - 3 * linear + 4 * square, 4 * linear - 8 * square, 4 * square - linear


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
    substeps : N, the damper's substeps: the forces are given at 2N + 1 points t_p = p h / 2N
    transition : Phi = e^{A h}, (2n x 2n)
    track_gain : [G_w0, G_w1], (2n x 2m): the columns of w(0), then of w(h), per m of track input
    force_gain : (2n x d (2N + 1)): column j (2N + 1) + p is G_F,p of damper j, per N of its force at t_p
    acceleration_transition, acceleration_track_gain : q'' at the step's start without the damper forces, from
        x(0) (n x 2n) and from (w(0), w(h)) (n x 2m, w' the step's slope), the loop's outputs and measurements
    """

    step_s: float
    substeps: int
    transition: np.ndarray
    track_gain: np.ndarray
    force_gain: np.ndarray
    acceleration_transition: np.ndarray
    acceleration_track_gain: np.ndarray


def discretise(vehicle: LinearVehicle, step_s: float, substeps: int) -> VehicleDiscretisation:
    """Phi, the track gains (w linear over the step) and the force gains (F piecewise quadratic over N substeps)."""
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
    sub_transition, sub_start, sub_middle, sub_end = quadratic_hold(a, force_input, substep)
    # The response at t = h to the force over substep k: propagated over the substeps after it.
    powers = [np.eye(a.shape[0])]
    for _ in range(substeps - 1):
        powers.append(sub_transition @ powers[-1])
    dampers = force_input.shape[1]
    points = 2 * substeps + 1
    force_gain = np.zeros((a.shape[0], dampers * points))
    for k in range(substeps):
        after = powers[substeps - 1 - k]
        for j in range(dampers):
            for offset, gain in enumerate((sub_start, sub_middle, sub_end)):
                force_gain[:, j * points + 2 * k + offset] += after @ gain[:, j]
    n = vehicle.size
    slope = track_damping[n:] / step_s
    return VehicleDiscretisation(
        step_s=float(step_s),
        substeps=int(substeps),
        transition=transition,
        track_gain=track_gain,
        force_gain=force_gain,
        acceleration_transition=a[n:],
        acceleration_track_gain=np.hstack([track_stiffness[n:] - slope, slope]),
    )


__all__ = [
    "VehicleDiscretisation",
    "discretise",
    "first_order_hold",
    "polynomial_hold",
    "quadratic_hold",
    "state_space",
]
