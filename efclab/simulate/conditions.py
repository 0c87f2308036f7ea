"""An operating condition of the paper (wheel profile x speed): the vehicle, its critical speed, the random track of a
seed at each wheelset, and the substep rule of the integration.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from efclab.errors import InputError
from efclab.models.damper.base import DamperModel
from efclab.models.track import (
    ConstantSpeed,
    FadedIrregularity,
    SampledIrregularity,
    SpeedProfile,
    TrackInputSeries,
    synthesise_irregularity,
    track_input_series,
)
from efclab.models.vehicle.full_vehicle import PROFILES, FullVehicle, build_full_vehicle
from efclab.simulate.damper_choice import damper_rate_per_s
from efclab.simulate.evaluation_settings import EvaluationSettings, TrackSettings

# RK4 is stable for |lambda|*h < 2.785 on the negative real axis and < 2.62 anywhere in the left half-plane (the
# smallest radius of its stability region there); 2.5 keeps a margin below both.
STABLE_RATE_STEP_PRODUCT = 2.5
# More substeps than this and one run takes hours (the cost grows with them): the shipped dampers need 1-2 at
# 80 km/h, the MR damper 6 at 5 km/h; an ideal damper of 20e12 N/m series stiffness (N/mm read as N/m) would need
# half a million.
MAXIMUM_SUBSTEPS = 64


# The evaluations choose their substeps for the damper's stiffness at this deflection rate, and check each run's
# peak deflection rate against it afterwards (rerun with more substeps if it was exceeded; run_evaluation). The 28
# runs of the four conditions peak at 0.05-0.165 m/s (PDD, worn wheel, 100 km/h), so with the MR damper 2 substeps
# of 0.5 ms serve them (stable up to about 0.22 m/s). Measured against 3 and 12 substeps: Sperling, jerk and
# deflection equal to 6 digits, except the switching strategies ADD and SH-ADD, whose switching instants move
# (up to 0.13 % in Sperling at LM 100 km/h).
SUBSTEP_DEFLECTION_RATE_M_PER_S = 0.2

# Stability is not accuracy: the evaluations never take fewer than 2 substeps of 0.5 ms. Measured against 12
# substeps on the 4 conditions x 7 strategies: 2 substeps keep every index of the non-switching strategies within
# 2e-6 (docs/evaluation.md); 1 substep, which the stability rule allows for a softer identified damper, left SH's
# track shift force 0.35 % off and ADD / SH-ADD up to 2.2 % (both integrators alike).
MINIMUM_SUBSTEPS = 2


@functools.lru_cache(maxsize=32)
def vehicle_rate_per_s(profile: str, speed_km_per_h: float) -> float:
    """The largest |eigenvalue| of the full vehicle with soft damping at a speed, 1/s (the creep modes: ~1/v)."""
    from efclab.models.vehicle.modal import state_matrix

    vehicle = build_full_vehicle(profile=profile, speed_m_per_s=speed_km_per_h / 3.6)
    mass, damping = vehicle.with_secondary_damping(
        vehicle.parameters.controlled_damper.soft_equivalent_damping_Ns_per_m
    )
    return float(np.max(np.abs(np.linalg.eigvals(state_matrix(mass, damping, vehicle.stiffness)))))


def stable_substeps(
    profile: str,
    speed_km_per_h: float,
    damper: DamperModel,
    control_step_s: float,
    deflection_rate_m_per_s: float | None = None,
    integrator: str = "rk4",
) -> int:
    """The fewest RK4 substeps per control step with |lambda|*h <= 2.5 for the vehicle and the damper.

    ``deflection_rate_m_per_s``: the largest deflection rate the damper's rate is taken at (None: its design
    velocity, the conservative choice for runs that are not checked afterwards). With the ``"exponential"``
    integrator the vehicle is integrated exactly and only the damper's rate counts.
    """
    rate = damper_rate_per_s(damper, deflection_rate_m_per_s)
    if integrator != "exponential":
        rate = max(vehicle_rate_per_s(profile, float(speed_km_per_h)), rate)
    substeps = max(1, math.ceil(rate * control_step_s / STABLE_RATE_STEP_PRODUCT - 1e-9))
    if substeps > MAXIMUM_SUBSTEPS:
        raise InputError(
            f"the closed loop would need {substeps} RK4 substeps per {control_step_s * 1e3:g} ms step (at most "
            f"{MAXIMUM_SUBSTEPS}): its fastest rate, {rate:.3g} 1/s, is beyond a damper or vehicle of this kind "
            "(a stiffness in the wrong unit?)"
        )
    return substeps


def peak_deflection_rate_m_per_s(result) -> float:
    """The largest |deflection rate| across the dampers of a closed-loop result, m/s."""
    names = [
        name for name in result.outputs if name.startswith("damper_") and name.endswith("_deflection_rate_m_per_s")
    ]
    return float(max(np.max(np.abs(result.outputs[name])) for name in names))


@functools.lru_cache(maxsize=8)
def critical_speed_km_per_h(profile: str) -> float:
    """The linear critical speed of a profile with the soft equivalent damping (efclab modes --critical-speed)."""
    from efclab.models.vehicle.modal import critical_speed_m_per_s

    return critical_speed_m_per_s(profile) * 3.6


def check_condition(profile: str, speed_km_per_h: float) -> None:
    """InputError for an unknown profile, a speed <= 0 or one at or above the profile's critical speed."""
    if profile not in PROFILES:
        raise InputError(f"unknown wheel profile '{profile}' (choose from {', '.join(PROFILES)})")
    if isinstance(speed_km_per_h, bool) or not isinstance(speed_km_per_h, int | float):
        raise InputError(f"speed must be a number in km/h, got {speed_km_per_h!r}")
    if not (math.isfinite(speed_km_per_h) and speed_km_per_h > 0):
        raise InputError(f"speed must be positive, got {speed_km_per_h} km/h")
    critical = critical_speed_km_per_h(profile)
    if speed_km_per_h >= critical:
        raise InputError(
            f"speed {speed_km_per_h:g} km/h is at or above the model's critical speed for the {profile} profile "
            f"({critical:.1f} km/h)"
        )


@functools.lru_cache(maxsize=16)
def condition_vehicle(profile: str, speed_km_per_h: float) -> FullVehicle:
    """The full-vehicle model of a condition (checked, cached per process)."""
    check_condition(profile, speed_km_per_h)
    return build_full_vehicle(profile=profile, speed_m_per_s=speed_km_per_h / 3.6)


def seed_generators(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """Independent generators for the track and the measurement noise of one seed (the track never depends
    on whether noise is drawn)."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    track_sequence, noise_sequence = np.random.SeedSequence(int(seed)).spawn(2)
    return np.random.default_rng(track_sequence), np.random.default_rng(noise_sequence)


def random_track(track: TrackSettings, seed: int, length_m: float) -> SampledIrregularity:
    """A scaled random irregularity from ``track``'s spectrum, from s = 0 to ``length_m`` (and 50 m before)."""
    track_rng, _ = seed_generators(seed)
    base = synthesise_irregularity(
        track.irregularity_spectrum(),
        track_rng,
        length_m=length_m + 50.0,
        start_m=-50.0,
        spacing_m=track.spacing_m,
        minimum_wavelength_m=track.minimum_wavelength_m,
        maximum_wavelength_m=track.maximum_wavelength_m,
    )
    return SampledIrregularity(
        base.distance_m,
        track.amplitude_factor * base.alignment,
        track.amplitude_factor * base.cross_level,
        source=f"{base.source} x {track.amplitude_factor:g}, seed {seed}",
    )


def wheelset_distances_m(vehicle: FullVehicle) -> tuple[float, ...]:
    """Distance of each track input's wheelset behind the leading one, m."""
    return tuple(delay * vehicle.speed_m_per_s for delay in vehicle.track_input_delays_s)


@functools.lru_cache(maxsize=16)
def condition_track(profile: str, speed_km_per_h: float, seed: int, settings: EvaluationSettings) -> TrackInputSeries:
    """:func:`condition_track_inputs` of a condition's vehicle, computed once per process: every strategy and
    parameter set of a condition and seed runs on the same track (a compare table ran the irregularity synthesis
    once per strategy: 10 % of a quick compare). Read-only: its arrays are shared."""
    return read_only(condition_track_inputs(condition_vehicle(profile, speed_km_per_h), seed, settings))


def read_only(track: TrackInputSeries) -> TrackInputSeries:
    """``track`` with its arrays made read-only, to be shared by the runs of a process (caches)."""
    for array in (track.time_s, track.values, track.rates):
        array.setflags(write=False)
    return track


def condition_track_inputs(
    vehicle: FullVehicle, seed: int, settings: EvaluationSettings, speed_profile: SpeedProfile | None = None
) -> TrackInputSeries:
    """The track inputs of one evaluation on the control grid (lead-in included), the irregularity faded in."""
    from efclab.simulate.inputs import control_grid

    time_s = control_grid(settings.total_s, settings.control_step_s)
    speed_profile = speed_profile if speed_profile is not None else ConstantSpeed(vehicle.speed_m_per_s)
    length = float(speed_profile.distance_m(np.array([time_s[-1]]))[0]) + 10.0
    irregularity = FadedIrregularity(
        random_track(settings.track_settings, seed, length), 0.0, vehicle.speed_m_per_s * settings.fade_in_s
    )
    return track_input_series(
        tuple(vehicle.track_input_names), wheelset_distances_m(vehicle), irregularity, speed_profile, time_s
    )
