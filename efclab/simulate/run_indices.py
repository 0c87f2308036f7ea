"""The paper's indices of one full-vehicle run (Tables 2-4): Sperling of the front floor, RMS jerk at the mounting
points, RMS deflection, maximum track shift force.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from efclab.control.sensing import butterworth_lowpass_coefficients
from efclab.models.track import (
    TrackInputSeries,
)
from efclab.models.vehicle.full_vehicle import FullVehicle
from efclab.simulate.evaluation_settings import FRONT_FLOOR_ACCELERATION, INDEX_NAMES, EvaluationSettings


@dataclass(frozen=True)
class EvaluationIndices:
    """The paper's indices for one (profile, speed, strategy, seed), over the evaluation window.

    Attributes
    ----------
    profile, speed_km_per_h, strategy, seed : the condition
    sperling : lateral Sperling index at the front floor, dimensionless
    jerk_rms_m_per_s3 : RMS carbody lateral jerk at the damper mounting points, m/s^3
    deflection_rms_mm : RMS secondary lateral deflection, mm
    track_shift_force_max_kN : largest |sum Y| of any wheelset, kN
    parameters : strategy parameters given (by the strategy's names), sorted (name, value) pairs
    """

    profile: str
    speed_km_per_h: float
    strategy: str
    seed: int
    sperling: float
    jerk_rms_m_per_s3: float
    deflection_rms_mm: float
    track_shift_force_max_kN: float
    parameters: tuple[tuple[str, float], ...] = ()

    @property
    def deflection_rms_m(self) -> float:
        return self.deflection_rms_mm * 1e-3

    def index(self, name: str) -> float:
        if name not in INDEX_NAMES:
            raise KeyError(name)
        return float(getattr(self, name))

    def as_dict(self) -> dict[str, Any]:
        return {
            "strategy": self.strategy,
            "sperling": self.sperling,
            "jerk_rms_m_per_s3": self.jerk_rms_m_per_s3,
            "deflection_rms_mm": self.deflection_rms_mm,
            "track_shift_force_max_kN": self.track_shift_force_max_kN,
            "profile": self.profile,
            "speed_km_per_h": self.speed_km_per_h,
            "seed": self.seed,
            "parameters": dict(self.parameters),
        }


def lowpass(signal: np.ndarray, cutoff_Hz: float, time_step_s: float) -> np.ndarray:
    """The 2nd-order Butterworth low-pass of the sensing chain, causal, started in the steady state."""
    from scipy.signal import lfilter, lfilter_zi

    numerator, denominator = butterworth_lowpass_coefficients(cutoff_Hz, time_step_s)
    values = np.asarray(signal, dtype=float)
    filtered, _ = lfilter(numerator, denominator, values, zi=lfilter_zi(numerator, denominator) * values[0])
    return filtered


def mount_jerk_m_per_s3(result, damper_count: int, settings: EvaluationSettings) -> list[np.ndarray]:
    """Jerk at each damper mounting point over the whole run: 30 Hz low-pass, then central differences."""
    from efclab.metrics.indices import jerk_from_acceleration

    dt = settings.control_step_s
    jerks = []
    for j in range(damper_count):
        acceleration = result[f"carbody_mount_{j + 1}_acceleration_m_per_s2"]
        jerks.append(jerk_from_acceleration(lowpass(acceleration, settings.jerk_cutoff_Hz, dt), dt, "central"))
    return jerks


def track_shift_forces_N(vehicle: FullVehicle, result, track: TrackInputSeries) -> np.ndarray:
    """sum Y of each wheelset at every sample of ``result`` (samples x 4), N."""
    n = vehicle.size
    steps = result.time_s.size
    return vehicle.wheel_rail_forces.lateral_force_N(
        result.states[:, :n], result.states[:, n : 2 * n], track.values[:steps], track.rates[:steps]
    )


def indices_of_run(
    vehicle: FullVehicle, result, track: TrackInputSeries, settings: EvaluationSettings
) -> dict[str, float]:
    """The four indices of a simulated run, over its evaluation window (after the lead-in)."""
    from efclab.metrics.indices import max_track_shift_force, rms
    from efclab.metrics.sperling import sperling_index

    window = result.window(settings.lead_in_s, settings.total_s)
    rate = 1.0 / settings.control_step_s
    sperling = sperling_index(result[FRONT_FLOOR_ACCELERATION][window], rate, settings.sperling).sperling
    count = vehicle.damper_count
    jerks = mount_jerk_m_per_s3(result, count, settings)
    jerk = math.sqrt(np.mean([rms(j[window]) ** 2 for j in jerks]))
    deflection = math.sqrt(np.mean([rms(result[f"damper_{j + 1}_deflection_m"][window]) ** 2 for j in range(count)]))
    force = float(np.max(max_track_shift_force(track_shift_forces_N(vehicle, result, track)[window])))
    return {
        "sperling": float(sperling),
        "jerk_rms_m_per_s3": float(jerk),
        "deflection_rms_mm": 1e3 * float(deflection),
        "track_shift_force_max_kN": 1e-3 * force,
    }
