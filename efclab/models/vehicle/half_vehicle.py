"""The half-vehicle lateral model of the paper (Eq. 1): carbody, bogie frame and two wheelsets.

Coordinates q = (y_c, y_f, y_w1, y_w2), lateral displacements in m. Track inputs w = (y_r1, y_r2), the rear
one the front one delayed by l/v. The model is derived from its energy functions, never hand-copied:

    T = 1/2 m_c dy_c^2 + 1/2 m_f dy_f^2 + 1/2 m_w (dy_w1^2 + dy_w2^2)                       kinetic, J
    V = 1/2 k_s (y_c - y_f)^2 + 1/2 k_p sum_i (y_f - y_wi)^2 + 1/2 k_gy sum_i (y_wi - y_ri)^2  potential, J
    R = 1/2 (2 f_22 / v) sum_i dy_wi^2                                                     dissipation, W/2

so that M = d2T/dq'2, K = d2V/dq2, K_w = -d2V/dq dw, C = d2R/dq'2 (CasADi does the differentiation). The
creep damping acts on the absolute wheelset velocity, as in Eq. 1, so C_w = 0. The controllable secondary
damper acts across y_cf = y_c - y_f and stays outside the matrices (a DamperModel).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import casadi
import numpy as np

from efclab.fileio import data_file
from efclab.models.parameters import build_settings, read_parameter_file, require_positive
from efclab.models.vehicle.base import LinearVehicle

COORDINATE_NAMES = ("carbody_lateral_m", "bogie_frame_lateral_m", "wheelset_1_lateral_m", "wheelset_2_lateral_m")
TRACK_INPUT_NAMES = ("track_lateral_wheelset_1_m", "track_lateral_wheelset_2_m")


@dataclass(frozen=True)
class HalfVehicleParameters:
    """Parameters of the half-vehicle lateral model (SI units; paper section 2.2).

    Attributes
    ----------
    carbody_mass_kg : m_c, the carbody half carried by one bogie, kg
    bogie_frame_mass_kg : m_f, kg
    wheelset_mass_kg : m_w, each of the two wheelsets, kg
    secondary_lateral_stiffness_N_per_m : k_s, N/m
    primary_lateral_stiffness_N_per_m : k_p, per wheelset, N/m
    wheel_rail_lateral_stiffness_N_per_m : k_gy, equivalent wheel-rail lateral stiffness, N/m
    wheel_rail_lateral_creep_coefficient_N : f_22, lateral creep coefficient, N
    geometry_wheelbase_m : l, distance between the two wheelsets, m
    running_speed_m_per_s : v, m/s
    """

    carbody_mass_kg: float
    bogie_frame_mass_kg: float
    wheelset_mass_kg: float
    secondary_lateral_stiffness_N_per_m: float
    primary_lateral_stiffness_N_per_m: float
    wheel_rail_lateral_stiffness_N_per_m: float
    wheel_rail_lateral_creep_coefficient_N: float
    geometry_wheelbase_m: float
    running_speed_m_per_s: float

    def __post_init__(self) -> None:
        require_positive(
            self,
            "carbody_mass_kg",
            "bogie_frame_mass_kg",
            "wheelset_mass_kg",
            "secondary_lateral_stiffness_N_per_m",
            "primary_lateral_stiffness_N_per_m",
            "geometry_wheelbase_m",
            "running_speed_m_per_s",
        )
        # The wheel-rail terms may be zero: a free track gives the rigid-body mode (a model check).
        for name in ("wheel_rail_lateral_stiffness_N_per_m", "wheel_rail_lateral_creep_coefficient_N"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and np.isfinite(value) and value >= 0):
                raise ValueError(f"HalfVehicleParameters.{name} must be a finite number >= 0, got {value!r}")

    @property
    def creep_damping_Ns_per_m(self) -> float:
        """Lateral creep damping of one wheelset, 2*f_22/v, N*s/m."""
        return 2.0 * self.wheel_rail_lateral_creep_coefficient_N / self.running_speed_m_per_s

    @property
    def rear_input_delay_s(self) -> float:
        """Delay of the rear wheelset's track input behind the front one, l/v, s."""
        return self.geometry_wheelbase_m / self.running_speed_m_per_s

    def with_speed(self, speed_m_per_s: float) -> HalfVehicleParameters:
        return dataclasses.replace(self, running_speed_m_per_s=speed_m_per_s)


def default_parameter_path() -> Path:
    return data_file("vehicle", "half_vehicle.toml")


def load_half_vehicle_parameters(path: str | Path | None = None) -> HalfVehicleParameters:
    """Read the half-vehicle parameter file (default: the shipped ``data/vehicle/half_vehicle.toml``).

    Each ``[section] key`` becomes the field ``section_key`` of :class:`HalfVehicleParameters`.
    """
    parameter_file = read_parameter_file(path if path is not None else default_parameter_path())
    flat = {
        f"{section}_{key}": parameter_file.number(section, key)
        for section, entries in parameter_file.values.items()
        for key in entries
    }
    return build_settings(HalfVehicleParameters, flat, str(parameter_file.path))


@dataclass(frozen=True)
class EnergyFunctions:
    """The energy functions the model is derived from, as CasADi functions (for checks and tests).

    ``kinetic(dq)``, ``potential(q, w)`` and ``dissipation(dq)`` return J, J and W/2 (Rayleigh function).
    """

    kinetic: casadi.Function
    potential: casadi.Function
    dissipation: casadi.Function


def energy_functions(parameters: HalfVehicleParameters) -> EnergyFunctions:
    p = parameters
    q = casadi.SX.sym("q", 4)
    dq = casadi.SX.sym("dq", 4)
    w = casadi.SX.sym("w", 2)
    carbody, frame, wheelset_1, wheelset_2 = (q[i] for i in range(4))
    kinetic = 0.5 * (
        p.carbody_mass_kg * dq[0] ** 2
        + p.bogie_frame_mass_kg * dq[1] ** 2
        + p.wheelset_mass_kg * (dq[2] ** 2 + dq[3] ** 2)
    )
    potential = 0.5 * (
        p.secondary_lateral_stiffness_N_per_m * (carbody - frame) ** 2
        + p.primary_lateral_stiffness_N_per_m * ((frame - wheelset_1) ** 2 + (frame - wheelset_2) ** 2)
        + p.wheel_rail_lateral_stiffness_N_per_m * ((wheelset_1 - w[0]) ** 2 + (wheelset_2 - w[1]) ** 2)
    )
    dissipation = 0.5 * p.creep_damping_Ns_per_m * (dq[2] ** 2 + dq[3] ** 2)
    return EnergyFunctions(
        kinetic=casadi.Function("kinetic_energy_J", [dq], [kinetic]),
        potential=casadi.Function("potential_energy_J", [q, w], [potential]),
        dissipation=casadi.Function("dissipation_function_W", [dq], [dissipation]),
    )


def half_vehicle(parameters: HalfVehicleParameters | None = None) -> LinearVehicle:
    """The half-vehicle lateral model as a :class:`LinearVehicle` (matrices from the energy functions).

    Parameters
    ----------
    parameters : the model parameters; default the shipped file (paper values, 80 km/h)

    Returns
    -------
    LinearVehicle with one controllable damper across y_cf = y_c - y_f, mounted on the carbody (row y_c),
    two track inputs (front, rear delayed by l/v) and no further outputs.
    """
    parameters = parameters if parameters is not None else load_half_vehicle_parameters()
    energy = energy_functions(parameters)
    q = casadi.SX.sym("q", 4)
    dq = casadi.SX.sym("dq", 4)
    w = casadi.SX.sym("w", 2)
    kinetic = energy.kinetic(dq)
    potential = energy.potential(q, w)
    dissipation = energy.dissipation(dq)
    gradient_q = casadi.gradient(potential, q)
    matrices = casadi.Function(
        "half_vehicle_matrices",
        [q, dq, w],
        [
            casadi.hessian(kinetic, dq)[0],
            casadi.hessian(dissipation, dq)[0],
            casadi.jacobian(gradient_q, q),
            -casadi.jacobian(gradient_q, w),
        ],
    )
    # The energies are quadratic, so the derivatives are constant; evaluate them anywhere.
    mass, damping, stiffness, track_stiffness = (
        np.array(matrix, dtype=float) for matrix in matrices(np.zeros(4), np.zeros(4), np.zeros(2))
    )
    return LinearVehicle(
        coordinate_names=COORDINATE_NAMES,
        mass=mass,
        damping=damping,
        stiffness=stiffness,
        track_input_names=TRACK_INPUT_NAMES,
        track_input_delays_s=(0.0, parameters.rear_input_delay_s),
        track_stiffness=track_stiffness,
        track_damping=np.zeros((4, 2)),
        damper_deflection=np.array([[1.0, -1.0, 0.0, 0.0]]),
        carbody_mount=np.array([[1.0, 0.0, 0.0, 0.0]]),
        speed_m_per_s=parameters.running_speed_m_per_s,
    )
