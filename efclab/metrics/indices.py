"""Ride and energy-flow indices of sampled signals (paper Eqs. 3, 4, 7, 9, 11, 22, 23, 33).

Sign convention (the paper's): y_cf = y_c - y_f is the secondary deflection; the secondary suspension force
F_s = k_s * y_cf + F_damper (Eq. 6, F_damper = c_s * dy_cf/dt for a linear damper) acts on the carbody as -F_s.
All inputs are NumPy arrays in SI units; all outputs are floats or arrays in SI units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from efclab.errors import InputError
from efclab.metrics.spectra import as_signal

DERIVATIVE_SCHEMES = ("central", "backward")


def _positive(value: float, name: str) -> float:
    number = float(value)
    if not np.isfinite(number) or number <= 0.0:
        raise InputError(f"{name} must be a positive finite number, got {value!r}")
    return number


def _same_length(*named: tuple[str, np.ndarray]) -> None:
    lengths = {name: array.shape for name, array in named}
    if len(set(lengths.values())) > 1:
        raise InputError("signals differ in shape: " + ", ".join(f"{name} {shape}" for name, shape in lengths.items()))


def rms(signal: np.ndarray) -> float:
    """Root mean square sqrt(sum x_i^2 / N), in the signal's unit (paper Eqs. 3 and 4)."""
    values = as_signal(signal)
    return float(np.sqrt(np.mean(values**2)))


def jerk_from_acceleration(
    acceleration_m_per_s2: np.ndarray, time_step_s: float, scheme: str = "central"
) -> np.ndarray:
    """Jerk in m/s^3 by finite differences of a uniformly sampled acceleration.

    Parameters
    ----------
    acceleration_m_per_s2
        Acceleration in m/s^2.
    time_step_s
        Sample interval in s.
    scheme
        "central" (default): second-order central differences inside, second-order one-sided at the ends
        (``numpy.gradient(..., edge_order=2)``), exact for quadratics. "backward": (a_i - a_{i-1}) / dt, what a
        1 kHz controller sees, first order, the first sample repeated.

    Notes
    -----
    Differentiation amplifies measurement noise by about 1 / dt; low-pass the acceleration first when it is
    measured (the paper's signals pass a 30 Hz Butterworth filter).
    """
    acceleration = as_signal(acceleration_m_per_s2, "acceleration")
    step = _positive(time_step_s, "time step in s")
    if acceleration.size < 3:
        raise InputError(f"jerk needs at least 3 samples, got {acceleration.size}")
    if scheme == "central":
        return np.gradient(acceleration, step, edge_order=2)
    if scheme == "backward":
        difference = np.diff(acceleration) / step
        return np.concatenate(([difference[0]], difference))
    raise InputError(f"derivative scheme must be one of {', '.join(DERIVATIVE_SCHEMES)}, got {scheme!r}")


def rms_jerk(
    acceleration_m_per_s2: np.ndarray | None = None,
    time_step_s: float | None = None,
    scheme: str = "central",
    *,
    jerk_m_per_s3: np.ndarray | None = None,
) -> float:
    """RMS carbody jerk in m/s^3 (paper Eq. 3), from the acceleration or from a given jerk signal.

    Parameters
    ----------
    acceleration_m_per_s2, time_step_s, scheme
        Acceleration in m/s^2 at a uniform step in s, differentiated as :func:`jerk_from_acceleration` says.
    jerk_m_per_s3
        The jerk itself in m/s^3 (e.g. from the simulated state); give either this or the acceleration.
    """
    if (jerk_m_per_s3 is None) == (acceleration_m_per_s2 is None):
        raise InputError("rms_jerk needs either an acceleration with its time step or a jerk signal, not both")
    if jerk_m_per_s3 is not None:
        return rms(jerk_m_per_s3)
    if time_step_s is None:
        raise InputError("rms_jerk from acceleration needs the time step in s")
    return rms(jerk_from_acceleration(acceleration_m_per_s2, time_step_s, scheme))


def rms_deflection(deflection_m: np.ndarray, about_mean: bool = False) -> float:
    """RMS secondary suspension dynamic deflection in m (paper Eq. 4).

    Parameters
    ----------
    deflection_m
        y_cf = y_c - y_f in m.
    about_mean
        Subtract the record's mean first (dynamic part only, e.g. on a curve); the paper's Eq. 4 does not (False).
    """
    deflection = as_signal(deflection_m, "deflection")
    if about_mean:
        deflection = deflection - deflection.mean()
    return rms(deflection)


def sliding_mean(signal: np.ndarray, samples: int) -> np.ndarray:
    """Mean over ``samples`` consecutive samples along axis 0 (only positions where the window fits)."""
    if samples < 1 or samples > signal.shape[0]:
        raise InputError(f"sliding mean over {samples} samples does not fit a record of {signal.shape[0]}")
    cumulative = np.cumsum(np.concatenate((np.zeros((1, *signal.shape[1:])), signal), axis=0), axis=0)
    return (cumulative[samples:] - cumulative[:-samples]) / samples


def max_track_shift_force(
    track_shift_force_N: np.ndarray,
    sliding_distance_m: float | None = None,
    speed_m_per_s: float | None = None,
    time_step_s: float | None = None,
) -> np.ndarray:
    """Maximum absolute track shift force (sum Y, the lateral wheel-rail force of a wheelset) in N, per wheelset.

    Parameters
    ----------
    track_shift_force_N
        sum Y per wheelset in N, shape (samples,) or (samples, wheelsets).
    sliding_distance_m
        When given, take the maximum of the sliding mean over this running distance (EN 14363 uses 2 m);
        ``speed_m_per_s`` and ``time_step_s`` are then needed to turn it into samples.
    speed_m_per_s, time_step_s
        Running speed in m/s and sample interval in s, for the sliding mean.

    Returns
    -------
    numpy.ndarray
        max |sum Y| per wheelset in N (a 0-d array for one wheelset).
    """
    force = np.asarray(track_shift_force_N, dtype=float)
    if force.ndim not in (1, 2) or force.shape[0] == 0:
        raise InputError(f"track shift force: expected shape (samples,) or (samples, wheelsets), got {force.shape}")
    if not np.all(np.isfinite(force)):
        raise InputError("track shift force: non-finite value")
    if sliding_distance_m is not None:
        if speed_m_per_s is None or time_step_s is None:
            raise InputError("a sliding mean over a distance needs the speed in m/s and the time step in s")
        distance = _positive(sliding_distance_m, "sliding distance in m")
        travelled_per_sample_m = _positive(speed_m_per_s, "speed in m/s") * _positive(time_step_s, "time step in s")
        force = sliding_mean(force, max(1, round(distance / travelled_per_sample_m)))
    return np.max(np.abs(force), axis=0)


def transmissibility(carbody_acceleration_m_per_s2: np.ndarray, track_displacement_m: np.ndarray) -> float:
    """Acceleration transmissibility sqrt(sum a_c^2 / sum y_r^2) in (m/s^2)/m = 1/s^2 (paper Eq. 22).

    Evaluate it over whole excitation cycles in steady state: then, for sines, it is the ratio of amplitudes.
    """
    acceleration = as_signal(carbody_acceleration_m_per_s2, "carbody acceleration")
    displacement = as_signal(track_displacement_m, "track displacement")
    _same_length(("carbody acceleration", acceleration), ("track displacement", displacement))
    displacement_square_sum = float(np.sum(displacement**2))
    if displacement_square_sum == 0.0:
        raise InputError("track displacement is zero throughout: transmissibility undefined")
    return float(np.sqrt(np.sum(acceleration**2) / displacement_square_sum))


def carbody_kinetic_energy(carbody_velocity_m_per_s: np.ndarray, carbody_mass_kg: float) -> np.ndarray:
    """H_c = m_c * v_c^2 / 2 in J (paper Eq. 11)."""
    velocity = as_signal(carbody_velocity_m_per_s, "carbody velocity")
    return 0.5 * _positive(carbody_mass_kg, "carbody mass in kg") * velocity**2


def hc_max(carbody_velocity_m_per_s: np.ndarray, carbody_mass_kg: float) -> float:
    """H_c,max = m_c * max|v_c|^2 / 2 in J (paper Eq. 23)."""
    return float(np.max(carbody_kinetic_energy(carbody_velocity_m_per_s, carbody_mass_kg)))


def lambda_mean(allocation_factor: np.ndarray) -> float:
    """lambda_mean = sum lambda_i / n, the mean EFC allocation factor (paper Eq. 33), dimensionless in [0, 1]."""
    values = as_signal(allocation_factor, "allocation factor")
    if np.any(values < 0.0) or np.any(values > 1.0):
        raise InputError("allocation factor must lie in [0, 1]")
    return float(values.mean())


def secondary_force(
    deflection_m: np.ndarray,
    deflection_rate_m_per_s: np.ndarray,
    stiffness_N_per_m: float,
    damping_Ns_per_m: np.ndarray | float | None = None,
    damper_force_N: np.ndarray | None = None,
) -> np.ndarray:
    """Secondary suspension force F_s = k_s * y_cf + F_damper in N (paper Eq. 6); the carbody receives -F_s.

    Parameters
    ----------
    deflection_m, deflection_rate_m_per_s
        y_cf in m and dy_cf/dt in m/s.
    stiffness_N_per_m
        k_s in N/m.
    damping_Ns_per_m
        c_s(t) in N*s/m (scalar or per sample): F_damper = c_s * dy_cf/dt.
    damper_force_N
        Or the damper force itself in N (e.g. of a Maxwell or MR damper), positive when it opposes dy_cf/dt > 0.
        Give exactly one of ``damping_Ns_per_m`` and ``damper_force_N``.
    """
    deflection = as_signal(deflection_m, "deflection")
    rate = as_signal(deflection_rate_m_per_s, "deflection rate")
    _same_length(("deflection", deflection), ("deflection rate", rate))
    if (damping_Ns_per_m is None) == (damper_force_N is None):
        raise InputError("give exactly one of the damping coefficient and the damper force")
    if damper_force_N is not None:
        damper_force = as_signal(damper_force_N, "damper force")
        _same_length(("deflection", deflection), ("damper force", damper_force))
    else:
        damping = np.broadcast_to(np.asarray(damping_Ns_per_m, dtype=float), deflection.shape)
        damper_force = damping * rate
    return float(stiffness_N_per_m) * deflection + damper_force


def carbody_power(carbody_velocity_m_per_s: np.ndarray, secondary_force_N: np.ndarray) -> np.ndarray:
    """P_c = -F_s * v_c in W, the power the secondary suspension puts into the carbody (paper Eq. 7).

    P_c > 0: the suspension feeds the carbody; P_c = dH_c/dt when the secondary force is the only lateral force
    on the carbody.
    """
    velocity = as_signal(carbody_velocity_m_per_s, "carbody velocity")
    force = as_signal(secondary_force_N, "secondary force")
    _same_length(("carbody velocity", velocity), ("secondary force", force))
    return -force * velocity


def suspension_power(deflection_rate_m_per_s: np.ndarray, secondary_force_N: np.ndarray) -> np.ndarray:
    """P_s = F_s * dy_cf/dt in W, the net power flowing into the secondary suspension (paper Eqs. 8, 9).

    With the carbody moved by the suspension alone, a_c * dy_cf/dt = -P_s / m_c (paper Eq. 15).
    """
    rate = as_signal(deflection_rate_m_per_s, "deflection rate")
    force = as_signal(secondary_force_N, "secondary force")
    _same_length(("deflection rate", rate), ("secondary force", force))
    return force * rate


@dataclass(frozen=True, eq=False)
class EnergyFlow:
    """Energy-flow quantities along a trajectory (paper Eqs. 6, 7, 9, 11), one value per sample.

    Attributes
    ----------
    secondary_force_N
        F_s in N.
    carbody_power_W
        P_c in W.
    suspension_power_W
        P_s in W.
    carbody_energy_J
        H_c in J.
    """

    secondary_force_N: np.ndarray
    carbody_power_W: np.ndarray
    suspension_power_W: np.ndarray
    carbody_energy_J: np.ndarray


def energy_flow(
    carbody_velocity_m_per_s: np.ndarray,
    deflection_m: np.ndarray,
    deflection_rate_m_per_s: np.ndarray,
    stiffness_N_per_m: float,
    carbody_mass_kg: float,
    damping_Ns_per_m: np.ndarray | float | None = None,
    damper_force_N: np.ndarray | None = None,
) -> EnergyFlow:
    """F_s, P_c, P_s and H_c of a trajectory; damper given by its damping or its force (see :func:`secondary_force`)."""
    force = secondary_force(deflection_m, deflection_rate_m_per_s, stiffness_N_per_m, damping_Ns_per_m, damper_force_N)
    return EnergyFlow(
        secondary_force_N=force,
        carbody_power_W=carbody_power(carbody_velocity_m_per_s, force),
        suspension_power_W=suspension_power(deflection_rate_m_per_s, force),
        carbody_energy_J=carbody_kinetic_energy(carbody_velocity_m_per_s, carbody_mass_kg),
    )


def change_against_reference_percent(value, reference):
    """The paper's change of an index against a reference (soft): 100 (reference - value) / reference, %.

    Positive when the index fell, an improvement for every index of Tables 2-4 (Sperling, jerk, deflection, track
    shift force). NaN where the reference is zero or either is not finite. Scalars give a float, arrays an array.
    """
    value = np.asarray(value, dtype=float)
    reference = np.asarray(reference, dtype=float)
    defined = np.isfinite(value) & np.isfinite(reference) & (reference != 0)
    safe_reference = np.where(defined, reference, 1.0)
    change = np.where(defined, 100.0 * (safe_reference - value) / safe_reference, np.nan)
    return float(change) if change.ndim == 0 else change
