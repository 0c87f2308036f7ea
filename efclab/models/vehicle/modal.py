"""Modal analysis and linear stability of the full-vehicle lateral model.

The controllable dampers are replaced by a linear damper of the soft setting (per bogie) unless another damping
is given. Each eigenvalue s of the first-order system gives

    frequency (natural) |s|/(2 pi),  damped frequency |Im s|/(2 pi),  damping ratio -Re(s)/|s|

and a label from the modal kinetic energy of the DOF groups (carbody lateral/roll/yaw, bogie frames,
wheelsets, motors). The carbody sway modes are told apart by their roll centre: ``carbody_lower_sway`` rolls
about a point below the carbody's centre of gravity, ``carbody_upper_sway`` about a point above it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from efclab.errors import InputError
from efclab.models.vehicle.full_vehicle import (
    COORDINATE_GROUPS,
    FullVehicle,
    FullVehicleParameters,
    build_full_vehicle,
    default_parameters,
)

# Share of kinetic energy above which a group "owns" a mode
# A mode is the bogies' kinematic mode when the running gear holds at least this share of its kinetic energy
# and the wheelsets roll within this factor of kinematically (see kinematic_ratio)
_KINEMATIC_MINIMUM_SHARE = 0.15
_KINEMATIC_BAND = 2.0
_BODY_GROUPS = {
    "carbody": ("carbody_lateral", "carbody_roll", "carbody_yaw"),
    "bogie": ("bogie_lateral", "bogie_roll", "bogie_yaw"),
    "wheelset": ("wheelset_lateral", "wheelset_yaw"),
    "motor": ("motor_lateral",),
}


@dataclass(frozen=True)
class Mode:
    """One eigenvalue of the vehicle and what moves in it.

    Attributes
    ----------
    label : e.g. "carbody_lower_sway", "carbody_yaw", "bogie_kinematic", "wheelset_lateral"; a carbody label
        with "_coupled" appended marks a further mode of that shape with less carbody energy
    eigenvalue : s, 1/s (the one with Im s >= 0 of a conjugate pair)
    frequency_Hz : natural frequency |s|/(2 pi), Hz; with damping_ratio it fixes s (as in modal tables)
    damped_frequency_Hz : |Im s|/(2 pi), Hz (0 for a real eigenvalue)
    damping_ratio : -Re(s)/|s| (1 for a real negative eigenvalue, negative when unstable)
    energy_shares : modal kinetic energy share of each DOF group (sums to 1)
    oscillatory : whether the eigenvalue is complex
    """

    label: str
    eigenvalue: complex
    frequency_Hz: float
    damped_frequency_Hz: float
    damping_ratio: float
    energy_shares: dict[str, float]
    oscillatory: bool

    def as_dict(self) -> dict[str, object]:
        return {
            "label": self.label,
            "frequency_Hz": self.frequency_Hz,
            "damping_ratio": self.damping_ratio,
            "damped_frequency_Hz": self.damped_frequency_Hz,
            "oscillatory": self.oscillatory,
            "energy_shares": self.energy_shares,
        }


def state_matrix(mass: np.ndarray, damping: np.ndarray, stiffness: np.ndarray) -> np.ndarray:
    """A of x' = A x with x = (q, q')."""
    n = mass.shape[0]
    mass_inverse_stiffness = np.linalg.solve(mass, stiffness)
    mass_inverse_damping = np.linalg.solve(mass, damping)
    return np.block([[np.zeros((n, n)), np.eye(n)], [-mass_inverse_stiffness, -mass_inverse_damping]])


def kinematic_ratio(vehicle: FullVehicle, shape: np.ndarray, eigenvalue: complex) -> float:
    """sum |v psi_w|^2 / sum |s y_w|^2 over the wheelsets: 1 when they roll without lateral creep (psi = y'/v).

    A bogie's kinematic (hunting) mode is the one whose wheelsets roll kinematically; in a lateral mode of
    the bogie on the creep damping the wheelsets slide (ratio << 1).
    """
    lateral = [vehicle.coordinate(f"wheelset_{j}_lateral_m") for j in range(1, 5)]
    yaw = [vehicle.coordinate(f"wheelset_{j}_yaw_rad") for j in range(1, 5)]
    numerator = float(np.sum(np.abs(vehicle.speed_m_per_s * shape[yaw]) ** 2))
    denominator = float(np.sum(np.abs(eigenvalue * shape[lateral]) ** 2))
    return numerator / denominator if denominator > 0 else math.inf


def _label(vehicle: FullVehicle, shape: np.ndarray, eigenvalue: complex, shares: dict[str, float]) -> str:
    body_shares = {body: sum(shares[g] for g in groups) for body, groups in _BODY_GROUPS.items()}
    running_gear_share = body_shares["bogie"] + body_shares["wheelset"] + body_shares["motor"]
    ratio = kinematic_ratio(vehicle, shape, eigenvalue)
    if running_gear_share >= _KINEMATIC_MINIMUM_SHARE and abs(math.log(ratio)) < math.log(_KINEMATIC_BAND):
        return "bogie_kinematic"
    body = max(body_shares, key=body_shares.get)
    if body == "carbody":
        if shares["carbody_yaw"] >= shares["carbody_lateral"] + shares["carbody_roll"]:
            return "carbody_yaw"
        lateral = shape[vehicle.coordinate("carbody_lateral_m")]
        roll = shape[vehicle.coordinate("carbody_roll_rad")]
        if abs(roll) < 1e-12 * max(abs(lateral), 1e-300):
            return "carbody_lateral"
        # a point at height z above the centre of gravity moves by y - z*phi: the roll centre is z = y/phi
        roll_centre_above_cg_m = float(np.real(lateral / roll))
        return "carbody_lower_sway" if roll_centre_above_cg_m < 0 else "carbody_upper_sway"
    if body == "motor":
        return "motor_lateral"
    bogie_and_wheelset = {g: shares[g] for g in _BODY_GROUPS["bogie"] + _BODY_GROUPS["wheelset"]}
    return max(bogie_and_wheelset, key=bogie_and_wheelset.get)


def _mark_coupled(modes: list[Mode]) -> list[Mode]:
    """Of several oscillatory modes with one carbody label, the one with most carbody energy keeps it."""
    carbody_groups = _BODY_GROUPS["carbody"]
    best: dict[str, Mode] = {}
    for mode in modes:
        if mode.oscillatory and mode.label.startswith("carbody_"):
            share = sum(mode.energy_shares[g] for g in carbody_groups)
            current = best.get(mode.label)
            if current is None or share > sum(current.energy_shares[g] for g in carbody_groups):
                best[mode.label] = mode
    result = []
    for mode in modes:
        if mode.label.startswith("carbody_") and best.get(mode.label) is not mode:
            mode = dataclasses.replace(mode, label=f"{mode.label}_coupled")
        result.append(mode)
    return result


def vehicle_modes(vehicle: FullVehicle, secondary_damping_Ns_per_m: float | None = None) -> list[Mode]:
    """Every mode of ``vehicle`` with a linear secondary damper of c per bogie, sorted by natural frequency.

    Parameters
    ----------
    vehicle : the full-vehicle model at its speed
    secondary_damping_Ns_per_m : damping of each controllable damper, N*s/m per bogie (default: the soft
        setting's equivalent linear damping of the parameter set; 0 for the undamped secondary)
    """
    if secondary_damping_Ns_per_m is None:
        secondary_damping_Ns_per_m = vehicle.parameters.controlled_damper.soft_equivalent_damping_Ns_per_m
    mass, damping = vehicle.with_secondary_damping(secondary_damping_Ns_per_m)
    eigenvalues, eigenvectors = np.linalg.eig(state_matrix(mass, damping, vehicle.stiffness))
    n = vehicle.size
    modes = []
    tolerance = 1e-9
    for k, s in enumerate(eigenvalues):
        if s.imag < -tolerance * max(abs(s), 1.0):
            continue  # keep one of each conjugate pair
        shape = eigenvectors[:n, k]
        velocity = s * shape
        energy = np.real(np.conj(velocity) * (mass @ velocity))
        total = float(np.sum(energy))
        shares = {
            group: float(np.sum(energy[list(vehicle.coordinate_groups[group])]) / total) for group in COORDINATE_GROUPS
        }
        oscillatory = bool(abs(s.imag) > tolerance * max(abs(s), 1.0))
        modes.append(
            Mode(
                label=_label(vehicle, shape, s, shares),
                eigenvalue=complex(s),
                frequency_Hz=float(abs(s) / (2 * math.pi)),
                damped_frequency_Hz=float(abs(s.imag) / (2 * math.pi)) if oscillatory else 0.0,
                damping_ratio=float(-s.real / abs(s)) if abs(s) > 0 else 1.0,
                energy_shares=shares,
                oscillatory=oscillatory,
            )
        )
    return _mark_coupled(sorted(modes, key=lambda mode: mode.frequency_Hz))


def carbody_modes(modes: list[Mode]) -> dict[str, Mode]:
    """The carbody modes by label ("carbody_lower_sway", "carbody_yaw", "carbody_upper_sway"), coupled ones left out."""
    return {
        mode.label: mode
        for mode in modes
        if mode.oscillatory and mode.label.startswith("carbody_") and not mode.label.endswith("_coupled")
    }


def bogie_kinematic_mode(modes: list[Mode]) -> Mode | None:
    """The least damped of the bogies' kinematic modes (the one that becomes hunting), if any."""
    kinematic = [mode for mode in modes if mode.oscillatory and mode.label == "bogie_kinematic"]
    return min(kinematic, key=lambda mode: mode.damping_ratio) if kinematic else None


def least_damping_ratio(
    parameters: FullVehicleParameters,
    profile: str,
    speed_m_per_s: float,
    secondary_damping_Ns_per_m: float | None = None,
) -> float:
    """The smallest damping ratio over all modes at one speed (negative: unstable)."""
    vehicle = build_full_vehicle(parameters, profile, speed_m_per_s)
    if secondary_damping_Ns_per_m is None:
        secondary_damping_Ns_per_m = parameters.controlled_damper.soft_equivalent_damping_Ns_per_m
    mass, damping = vehicle.with_secondary_damping(secondary_damping_Ns_per_m)
    eigenvalues = np.linalg.eigvals(state_matrix(mass, damping, vehicle.stiffness))
    return float(np.min(-eigenvalues.real / np.maximum(np.abs(eigenvalues), 1e-300)))


def critical_speed_m_per_s(
    profile: str,
    parameters: FullVehicleParameters | None = None,
    secondary_damping_Ns_per_m: float | None = None,
    maximum_speed_m_per_s: float = 400.0 / 3.6,
    scan_step_m_per_s: float = 2.5 / 3.6,
    tolerance_m_per_s: float = 0.01,
) -> float:
    """The lowest speed at which any mode's damping ratio crosses zero (linear critical speed), m/s.

    Scans upward from one scan step in steps of ``scan_step_m_per_s`` for the first unstable speed (a coarse scan
    first, since a stable-unstable-stable pattern would fool a root finder), then finds the crossing of the least
    damping ratio between it and the last stable speed with ``scipy.optimize.brentq`` to ``tolerance_m_per_s``.
    Returns ``math.inf`` when the model is stable up to ``maximum_speed_m_per_s``.
    """
    from scipy.optimize import brentq

    parameters = parameters if parameters is not None else default_parameters()
    parameters.profile(profile)  # validates the name
    if not (scan_step_m_per_s > 0 and maximum_speed_m_per_s > scan_step_m_per_s):
        raise InputError("critical speed scan needs 0 < step < maximum speed")

    def damping_ratio(speed: float) -> float:
        return least_damping_ratio(parameters, profile, speed, secondary_damping_Ns_per_m)

    speed = scan_step_m_per_s
    if not damping_ratio(speed) > 0:
        return speed
    while speed < maximum_speed_m_per_s:
        upper = min(speed + scan_step_m_per_s, maximum_speed_m_per_s)
        if not damping_ratio(upper) > 0:
            return float(brentq(damping_ratio, speed, upper, xtol=tolerance_m_per_s))
        speed = upper
    return math.inf


def frequency_response(
    vehicle: FullVehicle, frequencies_Hz: np.ndarray, secondary_damping_Ns_per_m: float | None = None
) -> np.ndarray:
    """Receptance from each track input to q: H(f) = (K - w^2 M + i w C)^-1 (K_w + i w C_w), shape (F, n, m).

    The controllable dampers are linear of c per bogie (default: the soft setting's equivalent damping).
    """
    if secondary_damping_Ns_per_m is None:
        secondary_damping_Ns_per_m = vehicle.parameters.controlled_damper.soft_equivalent_damping_Ns_per_m
    mass, damping = vehicle.with_secondary_damping(secondary_damping_Ns_per_m)
    omegas = 2 * math.pi * np.asarray(frequencies_Hz, dtype=float)
    responses = np.empty((omegas.size, vehicle.size, len(vehicle.track_input_names)), dtype=complex)
    for k, omega in enumerate(omegas):
        dynamic_stiffness = vehicle.stiffness - omega**2 * mass + 1j * omega * damping
        responses[k] = np.linalg.solve(dynamic_stiffness, vehicle.track_stiffness + 1j * omega * vehicle.track_damping)
    return responses


def track_acceleration_psd(
    vehicle: FullVehicle,
    output_row: np.ndarray,
    track_spectrum,
    frequencies_Hz: np.ndarray,
    secondary_damping_Ns_per_m: float | None = None,
) -> np.ndarray:
    """One-sided PSD of the acceleration of ``output_row @ q`` on a random track at constant speed, (m/s^2)^2/Hz.

    Alignment and cross-level are independent stationary processes with the spectrum's PSDs; every wheelset sees
    them delayed by its distance behind the leader over v (phase e^{-i w tau_j}). A spatial PSD S(Omega) becomes
    the temporal one (2 pi / v) S(2 pi f / v).
    """
    frequencies_Hz = np.asarray(frequencies_Hz, dtype=float)
    omegas = 2 * math.pi * frequencies_Hz
    speed = vehicle.speed_m_per_s
    responses = frequency_response(vehicle, frequencies_Hz, secondary_damping_Ns_per_m)
    delays = np.asarray(vehicle.track_input_delays_s)
    phase = np.exp(-1j * omegas[:, None] * delays[None, :])
    kinds = np.array([name.startswith("cross_level") for name in vehicle.track_input_names])
    row = np.asarray(output_row, dtype=float).ravel()
    output_per_input = np.einsum("i,fij->fj", row, responses) * phase
    alignment_gain = np.sum(output_per_input[:, ~kinds], axis=1)
    cross_level_gain = np.sum(output_per_input[:, kinds], axis=1)
    wavenumbers = omegas / speed
    alignment_psd = track_spectrum.alignment_psd(wavenumbers) * 2 * math.pi / speed
    cross_level_psd = track_spectrum.cross_level_psd(wavenumbers) * 2 * math.pi / speed
    return omegas**4 * (np.abs(alignment_gain) ** 2 * alignment_psd + np.abs(cross_level_gain) ** 2 * cross_level_psd)
