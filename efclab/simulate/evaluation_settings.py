"""Settings of a full-vehicle evaluation: the track (calibrated spectrum), noise, durations, integration, strategies
and the paper's conditions (SI units; keys carry their unit).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from efclab.control.sensing import SensingSettings, butterworth_lowpass_coefficients
from efclab.control.strategies import STRATEGY_NAMES
from efclab.errors import InputError
from efclab.metrics.sperling import SperlingSettings
from efclab.models.track import GermanSpectrum, spectrum

STRATEGY_ORDER = STRATEGY_NAMES  # the paper's table order, defined once with the strategies


PAPER_CONDITIONS: tuple[tuple[str, float], ...] = (("worn", 80.0), ("worn", 100.0), ("lm", 80.0), ("lm", 100.0))


INDEX_NAMES = ("sperling", "jerk_rms_m_per_s3", "deflection_rms_mm", "track_shift_force_max_kN")


FRONT_FLOOR_ACCELERATION = "front_floor_lateral_acceleration_m_per_s2"


TRACK_FILE = ("track", "calibrated_track.toml")


# Aliases the tuner's ParameterPoint uses for EFC's settings.
PARAMETER_ALIASES = {"c_sky": "c_sky_Ns_per_m", "alpha": "fractional_order", "beta": "beta_s_per_m"}


def _is_real(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(value)


@dataclass(frozen=True)
class TrackSettings:
    """The random track of the evaluations (read from ``data/track/calibrated_track.toml``).

    Attributes
    ----------
    spectrum_name : an :func:`efclab.models.track.spectrum` name, e.g. "german_low"
    amplitude_factor : every irregularity amplitude (alignment and cross-level) times this; the PSDs times its
        square; the calibration of the file
    minimum_wavelength_m, maximum_wavelength_m : synthesised band, m
    spacing_m : sample spacing of the synthesised track, m
    cutoff_wavenumber_rad_per_m, roll_off_wavenumber_rad_per_m : the German spectrum's shape Omega_c and Omega_r,
        rad/m (default: the published 0.8246 and 0.0206); the multi-index calibration may set them
        (docs/evaluation.md); a non-German spectrum takes only the defaults
    """

    spectrum_name: str = "german_low"
    amplitude_factor: float = 1.0
    minimum_wavelength_m: float = 1.0
    maximum_wavelength_m: float = 120.0
    spacing_m: float = 0.05
    cutoff_wavenumber_rad_per_m: float = GermanSpectrum.cutoff_wavenumber_rad_per_m
    roll_off_wavenumber_rad_per_m: float = GermanSpectrum.roll_off_wavenumber_rad_per_m

    def __post_init__(self) -> None:
        self.irregularity_spectrum()  # validates the name and the shape
        for name in (
            "amplitude_factor",
            "minimum_wavelength_m",
            "maximum_wavelength_m",
            "spacing_m",
            "cutoff_wavenumber_rad_per_m",
            "roll_off_wavenumber_rad_per_m",
        ):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not (math.isfinite(value) and value > 0)
            ):
                raise ValueError(f"TrackSettings.{name} must be a finite positive number, got {value!r}")
        if self.minimum_wavelength_m >= self.maximum_wavelength_m:
            raise ValueError("TrackSettings: minimum wavelength must be below the maximum wavelength")

    def irregularity_spectrum(self):
        """The spectrum of the track, with the shape of these settings (amplitude not applied)."""
        base = spectrum(self.spectrum_name)
        shape = (self.cutoff_wavenumber_rad_per_m, self.roll_off_wavenumber_rad_per_m)
        if hasattr(base, "roll_off_wavenumber_rad_per_m"):
            return dataclasses.replace(
                base, cutoff_wavenumber_rad_per_m=float(shape[0]), roll_off_wavenumber_rad_per_m=float(shape[1])
            )
        if shape != (GermanSpectrum.cutoff_wavenumber_rad_per_m, GermanSpectrum.roll_off_wavenumber_rad_per_m):
            raise ValueError(f"TrackSettings: the {self.spectrum_name} spectrum has no Omega_c/Omega_r shape to set")
        return base


def read_track_settings(path: str | Path | None = None) -> TrackSettings:
    """The ``[track]`` table of a track file (default: the shipped calibrated track)."""
    from efclab.fileio import data_file
    from efclab.models.parameters import build_settings, read_parameter_file

    parameter_file = read_parameter_file(path if path is not None else data_file(*TRACK_FILE))
    return build_settings(TrackSettings, parameter_file.section("track"), str(parameter_file.path), every_key=True)


@functools.lru_cache(maxsize=1)
def calibrated_track() -> TrackSettings:
    """The shipped calibrated track (read once per process)."""
    return read_track_settings()


# Noise levels of ``--noise`` (assumed: the paper added measured idle noise of its sensors, values not given).
DEFAULT_NOISE = {
    "carbody_acceleration_noise_std_m_per_s2": 0.01,
    "carbody_velocity_noise_std_m_per_s": 0.5e-3,
    "deflection_noise_std_m": 0.05e-3,
    "deflection_rate_noise_std_m_per_s": 0.5e-3,
}


@dataclass(frozen=True)
class EvaluationSettings:
    """How one evaluation is run (SI units).

    Attributes
    ----------
    duration_s : evaluated time, s (paper: 20 s)
    lead_in_s : simulated before the evaluation and discarded, s (docs/evaluation.md: why 20 s)
    fade_in_s : the irregularity fades in (raised cosine) over the first fade_in_s of running, s
    control_step_s : the controllers' step, s (1 ms, as the paper's HIL)
    substeps : RK4 substeps per control step; None (default): the fewest that keep |lambda|*h <= 2.5 for the
        fastest eigenvalue of the vehicle and of the damper at 0.2 m/s deflection rate, each run checked
        afterwards against its peak deflection rate (:func:`stable_substeps`, :data:`SUBSTEP_DEFLECTION_RATE_M_PER_S`)
    integrator : the closed loop's integrator (:class:`efclab.simulate.closed_loop.SimulationSettings`):
        ``"rk4"`` of the whole loop, or ``"exponential"`` (the vehicle exact over the step, the dampers by RK4
        substeps, so only the damper's rate sets the substeps)
    cutoff_Hz : the sensing chain's Butterworth cut-off, Hz, or None for no filter
    delay_s : extra delay in the sensing chain, s (whole control steps)
    noise : add white measurement noise of the ``noise_*`` standard deviations, drawn from the seed
    noise_acceleration_m_per_s2, noise_velocity_m_per_s, noise_deflection_m, noise_deflection_rate_m_per_s :
        standard deviations of that noise
    jerk_cutoff_Hz : low-pass (2nd-order Butterworth) applied to the mounting-point acceleration before
        differentiating it for the jerk, Hz
    track : the random track
    sperling : Sperling index options (efclab.metrics defaults)
    """

    duration_s: float = 20.0
    lead_in_s: float = 20.0
    fade_in_s: float = 2.0
    control_step_s: float = 1e-3
    substeps: int | None = None
    integrator: str = "rk4"
    cutoff_Hz: float | None = 30.0
    delay_s: float = 0.0
    noise: bool = False
    noise_acceleration_m_per_s2: float = DEFAULT_NOISE["carbody_acceleration_noise_std_m_per_s2"]
    noise_velocity_m_per_s: float = DEFAULT_NOISE["carbody_velocity_noise_std_m_per_s"]
    noise_deflection_m: float = DEFAULT_NOISE["deflection_noise_std_m"]
    noise_deflection_rate_m_per_s: float = DEFAULT_NOISE["deflection_rate_noise_std_m_per_s"]
    jerk_cutoff_Hz: float = 30.0
    track: TrackSettings | None = None
    sperling: SperlingSettings = field(default_factory=SperlingSettings)

    def __post_init__(self) -> None:
        for name in ("duration_s", "control_step_s"):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not (math.isfinite(value) and value > 0)
            ):
                raise ValueError(f"EvaluationSettings.{name} must be a finite positive number, got {value!r}")
        for name in (
            "lead_in_s",
            "fade_in_s",
            "delay_s",
            "noise_acceleration_m_per_s2",
            "noise_velocity_m_per_s",
            "noise_deflection_m",
            "noise_deflection_rate_m_per_s",
        ):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not (math.isfinite(value) and value >= 0)
            ):
                raise ValueError(f"EvaluationSettings.{name} must be a finite number >= 0, got {value!r}")
        if self.fade_in_s > self.lead_in_s:
            raise ValueError("EvaluationSettings.fade_in_s must not exceed lead_in_s (the fade-in is not evaluated)")
        if self.substeps is not None and not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ValueError(f"EvaluationSettings.substeps must be None or an integer >= 1, got {self.substeps!r}")
        if self.integrator not in ("rk4", "exponential"):
            raise ValueError(f"EvaluationSettings.integrator must be 'rk4' or 'exponential', got {self.integrator!r}")
        if self.duration_s < self.sperling.segment_s:
            raise ValueError(
                f"EvaluationSettings.duration_s = {self.duration_s} s is shorter than one Sperling segment "
                f"({self.sperling.segment_s} s)"
            )
        self.sensing_settings()  # validates cut-off and delay against the control step
        butterworth_lowpass_coefficients(self.jerk_cutoff_Hz, self.control_step_s)

    @property
    def total_s(self) -> float:
        return self.lead_in_s + self.duration_s

    @property
    def track_settings(self) -> TrackSettings:
        return self.track if self.track is not None else calibrated_track()

    def sensing_settings(self, include_noise: bool | None = None) -> SensingSettings:
        noisy = self.noise if include_noise is None else include_noise
        try:
            return SensingSettings(
                carbody_acceleration_noise_std_m_per_s2=self.noise_acceleration_m_per_s2 if noisy else 0.0,
                carbody_velocity_noise_std_m_per_s=self.noise_velocity_m_per_s if noisy else 0.0,
                deflection_noise_std_m=self.noise_deflection_m if noisy else 0.0,
                deflection_rate_noise_std_m_per_s=self.noise_deflection_rate_m_per_s if noisy else 0.0,
                cutoff_Hz=self.cutoff_Hz,
                delay_s=self.delay_s,
                sample_time_s=self.control_step_s,
            )
        except ValueError as error:
            raise ValueError(f"EvaluationSettings: {error}") from None

    def simulation_settings(self, substeps: int):
        from efclab.simulate.closed_loop import SimulationSettings

        return SimulationSettings(control_step_s=self.control_step_s, substeps=substeps, integrator=self.integrator)

    def structure_key(self) -> tuple:
        """What fixes the compiled closed loop besides vehicle, strategy, damper and substeps (noise values and
        track do not: they are inputs)."""
        return (self.control_step_s, self.cutoff_Hz, self.delay_s, self.integrator)

    def as_dict(self) -> dict[str, Any]:
        values = dataclasses.asdict(self)
        values["track"] = dataclasses.asdict(self.track_settings)
        values["sperling"] = dataclasses.asdict(self.sperling)
        return values


def settings_for(duration_s: float | None = None, **changes: Any) -> EvaluationSettings:
    """Default settings with a duration and other fields changed; ValueError becomes InputError."""
    if duration_s is not None:
        changes["duration_s"] = duration_s
    try:
        return EvaluationSettings(**changes)
    except (TypeError, ValueError) as error:
        raise InputError(str(error)) from None


def check_strategy(name: str) -> None:
    from efclab.control.strategies import STRATEGY_NAMES

    if name not in STRATEGY_NAMES:
        raise InputError(f"unknown strategy '{name}'; valid strategies: {', '.join(STRATEGY_NAMES)}")


def parse_strategies(text: str) -> tuple[str, ...]:
    """A comma-separated list of strategy names, each checked, in the order given, no duplicates."""
    names = tuple(dict.fromkeys(item.strip() for item in text.split(",") if item.strip()))
    if not names:
        raise InputError("no strategy given")
    for name in names:
        check_strategy(name)
    return names


def canonical_parameters(parameters: Mapping[str, float] | None) -> dict[str, float]:
    """Strategy parameters by the strategies' own names (the tuner's c_sky/alpha/beta are accepted too)."""
    if not parameters:
        return {}
    result: dict[str, float] = {}
    for name, value in dict(parameters).items():
        key = PARAMETER_ALIASES.get(name, name)
        if key in result:
            raise InputError(f"parameter {key} given twice (as {name} and its alias)")
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise InputError(f"parameter {name} must be a number, got {value!r}") from None
        if not math.isfinite(number):
            raise InputError(f"parameter {name} must be finite, got {value!r}")
        result[key] = number
    return result
