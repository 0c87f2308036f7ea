"""Closed-loop evaluation of the full vehicle on a random track: the paper's indices (Tables 2-4) per strategy.

One evaluation = one wheel profile ("lm", conicity 0.1; "worn", 0.39), one speed, one strategy, one irregularity
seed. Both bogies carry a controllable secondary lateral damper, each driven by its own controller fed by its
own bogie's signals (carbody acceleration and velocity at the damper's mounting point, deflection and its rate)
through the sensing chain (noise optional, 30 Hz Butterworth, optional extra delay), stepped at 1 ms.

Track: the spectrum of ``data/track/calibrated_track.toml`` (German low interference, alignment and cross-level,
1-120 m wavelengths) synthesised from the seed, every amplitude multiplied by the calibrated factor. The track is
straight up to s = 0 and its irregularity fades in over the first ``fade_in_s`` of running (raised cosine), so
the vehicle starts at rest without a step. The first ``lead_in_s`` are simulated and discarded (transients of the
carbody modes and of the EFC Oustaloup filter, docs/evaluation.md); the indices come from the next
``duration_s``.

Indices (paper section 2.3, Tables 2-4), over the evaluation window:

- ``sperling``: lateral Sperling index of the front-floor acceleration (above the leading bogie), efclab.metrics
  defaults (GB/T 5599-2019 frequency domain, 5 s segments, rectangular window, mean of the segments);
- ``jerk_rms_m_per_s3``: RMS carbody lateral jerk at the damper mounting points (quadratic mean over both
  bogies); the true mounting-point acceleration passes the same 2nd-order 30 Hz Butterworth low-pass as the
  controllers' signals (causal, over the whole run) and is then differentiated by central differences;
- ``deflection_rms_mm``: RMS secondary lateral deflection across the dampers (quadratic mean over both, mean not
  removed: Eq. 4), mm;
- ``track_shift_force_max_kN``: the largest |sum Y| of any wheelset (no sliding mean), kN.

The tuner's objective (picklable, module-level)::

    evaluate_indices(profile, speed_km_per_h, strategy_name, parameters=None, seed=0, duration_s=None,
                     damper=None) -> EvaluationIndices

Each process keeps its compiled closed loops (per profile, speed, strategy, damper and settings); EFC's c_sky,
alpha, beta and k_sc are inputs of the compiled step, so one compiled step serves every parameter point.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from efclab.control.sensing import SensingChain, SensingSettings, butterworth_lowpass_coefficients
from efclab.errors import InputError
from efclab.metrics.sperling import SperlingSettings
from efclab.models.damper.base import DamperModel
from efclab.models.track import (
    ConstantSpeed,
    SampledIrregularity,
    SpeedProfile,
    TrackInputSeries,
    TrackIrregularity,
    spectrum,
    synthesise_irregularity,
    track_input_series,
)
from efclab.models.vehicle.full_vehicle import PROFILES, FullVehicle, build_full_vehicle

logger = logging.getLogger(__name__)

STRATEGY_ORDER = ("soft", "hard", "sh", "add", "pdd", "shadd", "efc")
PAPER_CONDITIONS: tuple[tuple[str, float], ...] = (("worn", 80.0), ("worn", 100.0), ("lm", 80.0), ("lm", 100.0))
INDEX_NAMES = ("sperling", "jerk_rms_m_per_s3", "deflection_rms_mm", "track_shift_force_max_kN")
FRONT_FLOOR_ACCELERATION = "front_floor_lateral_acceleration_m_per_s2"
TRACK_FILE = ("track", "calibrated_track.toml")
# Aliases the tuner's ParameterPoint uses for EFC's settings.
PARAMETER_ALIASES = {"c_sky": "c_sky_Ns_per_m", "alpha": "fractional_order", "beta": "beta_s_per_m"}


# --------------------------------------------------------------------------------------------------------------
# Settings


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
    """

    spectrum_name: str = "german_low"
    amplitude_factor: float = 1.0
    minimum_wavelength_m: float = 1.0
    maximum_wavelength_m: float = 120.0
    spacing_m: float = 0.05

    def __post_init__(self) -> None:
        spectrum(self.spectrum_name)  # validates the name
        for name in ("amplitude_factor", "minimum_wavelength_m", "maximum_wavelength_m", "spacing_m"):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not (math.isfinite(value) and value > 0)
            ):
                raise ValueError(f"TrackSettings.{name} must be a finite positive number, got {value!r}")
        if self.minimum_wavelength_m >= self.maximum_wavelength_m:
            raise ValueError("TrackSettings: minimum wavelength must be below the maximum wavelength")


def read_track_settings(path: str | Path | None = None) -> TrackSettings:
    """The ``[track]`` table of a track file (default: the shipped calibrated track)."""
    from efclab.fileio import data_file
    from efclab.models.parameters import build_settings, read_parameter_file

    parameter_file = read_parameter_file(path if path is not None else data_file(*TRACK_FILE))
    return build_settings(TrackSettings, parameter_file.section("track"), str(parameter_file.path))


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

        return SimulationSettings(control_step_s=self.control_step_s, substeps=substeps)

    def structure_key(self) -> tuple:
        """What fixes the compiled closed loop besides vehicle, strategy, damper and substeps (noise values and
        track do not: they are inputs)."""
        return (self.control_step_s, self.cutoff_Hz, self.delay_s)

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


# --------------------------------------------------------------------------------------------------------------
# Dampers


# The damper of the evaluations when none is given: "mr", the shipped identified MR damper
# (data/damper/mr_damper.json, docs/identify.md). "ideal" (data/damper/ideal_damper.toml) stays available as a file
# (`--damper data/damper/ideal_damper.toml`). The track is calibrated with the default damper: when the default or
# its file changes, rerun the refresh of docs/evaluation.md (`efclab calibrate-track` first).
DEFAULT_DAMPER = "mr"
IDEAL_DAMPER_FILE = ("damper", "ideal_damper.toml")


def default_damper_file() -> Path:
    """The file of the default damper (:data:`DEFAULT_DAMPER`): the shipped MR damper JSON or the ideal damper TOML."""
    from efclab.fileio import data_file

    if DEFAULT_DAMPER == "mr":
        module = _mr_damper_module()
        if module is None:
            raise InputError("the default damper is the MR damper, but efclab.models.damper.mr_damper is missing")
        return Path(module.default_damper_file())
    return data_file(*IDEAL_DAMPER_FILE)


def default_damper() -> DamperModel:
    """The damper of the evaluations when none is given (:data:`DEFAULT_DAMPER`).

    "mr": the shipped identified MR damper (Bouc-Wen with the current law, current lag, x5 force scale, inverse
    table; docs/identify.md). "ideal": the ideal variable damper of ``data/damper/ideal_damper.toml`` (Maxwell
    element with 20 MN/m series stiffness, 25*pi rad/s command lag, 15-115 kN*s/m; soft 0.3 -> 45 kN*s/m, hard
    0.7 -> 85 kN*s/m), the default before the MR damper was identified.
    """
    return load_damper(default_damper_file())


def _mr_damper_module():
    import importlib

    try:
        return importlib.import_module("efclab.models.damper.mr_damper")
    except ModuleNotFoundError as error:
        if error.name != "efclab.models.damper.mr_damper":
            raise
        return None


def load_damper(path: str | Path | None) -> DamperModel:
    """A damper from a file: ``.toml`` -> ideal variable damper, ``.json`` -> identified MR damper; None: default.

    Raises
    ------
    InputError : missing file, unknown type, or a file that fails its schema (one line naming the file)
    """
    if path is None:
        return default_damper()
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: damper file not found")
    if path.suffix == ".toml":
        from efclab.models.damper.ideal_damper import IdealDamper

        return IdealDamper.from_file(path)
    if path.suffix == ".json":
        module = _mr_damper_module()
        if module is None:
            raise InputError(f"{path}: an MR damper file, but the MR damper model is not available in this version")
        try:
            return module.load_damper_file(path)
        except InputError:
            raise
        except (KeyError, TypeError, ValueError) as error:
            raise InputError(f"{path}: not a valid damper file ({error})") from None
    raise InputError(f"{path}: unknown damper file type '{path.suffix}' (.toml: ideal damper, .json: MR damper)")


def damper_rate_per_s(damper: DamperModel, deflection_rate_m_per_s: float | None = None) -> float:
    """The fastest rate of a damper's own dynamics, 1/s (0 if it does not say).

    The ideal damper's Maxwell element relaxes at k_m/c, fastest at c_min, whatever the motion. The MR damper
    offers ``fastest_rate_per_s``, taken at its design velocity (0.3 m/s): its Bouc-Wen z relaxes at about
    2|v|/z_y, in proportion to the deflection rate v, so at another ``deflection_rate_m_per_s`` the rate is
    scaled in proportion (measured: 2256, 4520, 6783 1/s at 0.1, 0.2, 0.3 m/s, 1 A — proportional within 0.2 %;
    at 0 A the rate grows a little faster than v, so the scaling from 0.3 m/s overestimates), never below the
    current lag's 1/T_p.
    """
    from efclab.models.damper.ideal_damper import IdealDamper

    if isinstance(damper, IdealDamper):
        return damper.series_stiffness_N_per_m / damper.minimum_damping_Ns_per_m
    fastest = float(getattr(damper, "fastest_rate_per_s", 0.0) or 0.0)
    if deflection_rate_m_per_s is None or not hasattr(damper, "lag"):
        return fastest
    from efclab.models.damper.mr_damper import DESIGN_VELOCITY_M_PER_S

    lag_rates = [1.0 / value for value in damper.lag.pole_time_constants_s]
    return max([fastest * abs(deflection_rate_m_per_s) / DESIGN_VELOCITY_M_PER_S, *lag_rates])


# RK4 is stable for |lambda|*h < 2.785 on the negative real axis and < 2.62 anywhere in the left half-plane (the
# smallest radius of its stability region there); 2.5 keeps a margin below both.
STABLE_RATE_STEP_PRODUCT = 2.5

# The evaluations choose their substeps for the damper's stiffness at this deflection rate, and check each run's
# peak deflection rate against it afterwards (rerun with more substeps if it was exceeded; run_evaluation). The 28
# runs of the four conditions peak at 0.05-0.165 m/s (PDD, worn wheel, 100 km/h), so with the MR damper 2 substeps
# of 0.5 ms serve them (stable up to about 0.22 m/s). Measured against 3 and 12 substeps: Sperling, jerk and
# deflection equal to 6 digits, except the switching strategies ADD and SH-ADD, whose switching instants move
# (up to 0.13 % in Sperling at LM 100 km/h).
SUBSTEP_DEFLECTION_RATE_M_PER_S = 0.2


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
) -> int:
    """The fewest RK4 substeps per control step with |lambda|*h <= 2.5 for the vehicle and the damper.

    ``deflection_rate_m_per_s``: the largest deflection rate the damper's rate is taken at (None: its design
    velocity, the conservative choice for runs that are not checked afterwards).
    """
    rate = max(vehicle_rate_per_s(profile, float(speed_km_per_h)), damper_rate_per_s(damper, deflection_rate_m_per_s))
    return max(1, math.ceil(rate * control_step_s / STABLE_RATE_STEP_PRODUCT - 1e-9))


def peak_deflection_rate_m_per_s(result) -> float:
    """The largest |deflection rate| across the dampers of a closed-loop result, m/s."""
    names = [
        name for name in result.outputs if name.startswith("damper_") and name.endswith("_deflection_rate_m_per_s")
    ]
    return float(max(np.max(np.abs(result.outputs[name])) for name in names))


def describe_damper(damper: DamperModel) -> str:
    """One line naming the damper model and its parameters."""
    if dataclasses.is_dataclass(damper):
        values = ", ".join(f"{item.name}={getattr(damper, item.name)!r}" for item in dataclasses.fields(damper))
        return f"{type(damper).__name__}({values})"
    return f"{type(damper).__name__} ({damper.command_name})"


def damper_key(damper: DamperModel) -> Any:
    """A cache key for a damper model: the model itself if hashable, else its identity."""
    try:
        hash(damper)
    except TypeError:
        return ("id", id(damper))
    return damper


# --------------------------------------------------------------------------------------------------------------
# Conditions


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


# --------------------------------------------------------------------------------------------------------------
# Track


@dataclass(frozen=True)
class FadedIrregularity(TrackIrregularity):
    """An irregularity that is zero up to ``start_m`` and fades in (raised cosine) over ``length_m``."""

    base: TrackIrregularity
    start_m: float
    length_m: float

    def _taper(self, distance_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        distance = np.asarray(distance_m, dtype=float)
        if self.length_m <= 0:
            taper = (distance >= self.start_m).astype(float)
            return taper, np.zeros_like(distance)
        fraction = np.clip((distance - self.start_m) / self.length_m, 0.0, 1.0)
        taper = 0.5 - 0.5 * np.cos(np.pi * fraction)
        inside = (fraction > 0.0) & (fraction < 1.0)
        slope = np.where(inside, 0.5 * np.pi / self.length_m * np.sin(np.pi * fraction), 0.0)
        return taper, slope

    def _clipped(self, distance_m: np.ndarray) -> np.ndarray:
        # Before start_m the base is not needed (and a sampled track may not exist there).
        return np.maximum(np.asarray(distance_m, dtype=float), self.start_m)

    def alignment_m(self, distance_m):
        taper, _ = self._taper(distance_m)
        return taper * self.base.alignment_m(self._clipped(distance_m))

    def cross_level_m(self, distance_m):
        taper, _ = self._taper(distance_m)
        return taper * self.base.cross_level_m(self._clipped(distance_m))

    def alignment_slope(self, distance_m):
        taper, slope = self._taper(distance_m)
        clipped = self._clipped(distance_m)
        return slope * self.base.alignment_m(clipped) + taper * self.base.alignment_slope(clipped)

    def cross_level_slope(self, distance_m):
        taper, slope = self._taper(distance_m)
        clipped = self._clipped(distance_m)
        return slope * self.base.cross_level_m(clipped) + taper * self.base.cross_level_slope(clipped)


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
        spectrum(track.spectrum_name),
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


# --------------------------------------------------------------------------------------------------------------
# Compiled closed loops, cached per process


@dataclass
class _CompiledCondition:
    loop: Any
    simulator: Any
    vehicle: FullVehicle


_CACHE: dict[tuple, _CompiledCondition] = {}
_TEMPLATES: dict[tuple, Any] = {}  # one built loop per structure (strategy, damper, substeps, settings)
_CACHE_LOCK = threading.Lock()
_CACHE_SIZE = 48


def strategy_for(name: str, settings: EvaluationSettings):
    """The strategy object of a name, discretised for the control step."""
    from efclab.control.strategies import make_strategy

    check_strategy(name)
    if name == "efc":
        return make_strategy(name, sample_time_s=settings.control_step_s)
    return make_strategy(name)


def compiled_condition(
    profile: str, speed_km_per_h: float, strategy_name: str, damper: DamperModel, settings: EvaluationSettings
) -> _CompiledCondition:
    """The closed loop of a condition and its compiled simulator, built once per process.

    The loops of one strategy, damper and settings share one symbolic step and one compiled library across
    speeds and wheel profiles (the vehicle's matrices are inputs of the code): only the first is built.
    """
    from efclab.simulate.closed_loop import ClosedLoop, CompiledSimulator

    vehicle = condition_vehicle(profile, float(speed_km_per_h))
    substeps = settings.substeps or stable_substeps(
        profile, speed_km_per_h, damper, settings.control_step_s, SUBSTEP_DEFLECTION_RATE_M_PER_S
    )
    structure = (strategy_name, damper_key(damper), substeps, settings.structure_key())
    key = (profile, float(speed_km_per_h), *structure)
    with _CACHE_LOCK:
        cached = _CACHE.get(key)
        template = _TEMPLATES.get(structure)
    if cached is not None:
        return cached
    if template is not None:
        loop = template.with_vehicle(vehicle)
    else:
        count = vehicle.damper_count
        sensing = settings.sensing_settings()
        loop = ClosedLoop(
            vehicle,
            [damper] * count,
            [strategy_for(strategy_name, settings) for _ in range(count)],
            [SensingChain(sensing) for _ in range(count)],
            settings.simulation_settings(substeps),
        )
    entry = _CompiledCondition(loop=loop, simulator=CompiledSimulator(loop), vehicle=vehicle)
    with _CACHE_LOCK:
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = entry
        if len(_TEMPLATES) >= _CACHE_SIZE:
            _TEMPLATES.pop(next(iter(_TEMPLATES)))
        _TEMPLATES.setdefault(structure, loop)
    return entry


def clear_cache() -> None:
    """Forget the compiled closed loops of this process (the disk cache of compiled code stays)."""
    with _CACHE_LOCK:
        _CACHE.clear()
        _TEMPLATES.clear()


def measurement_noise(loop, seed: int, steps: int, settings: EvaluationSettings) -> np.ndarray | None:
    """steps x dampers x 4 noise samples from the seed's noise generator, or None without noise."""
    if not settings.noise:
        return None
    _, noise_rng = seed_generators(seed)
    chain = SensingChain(settings.sensing_settings(include_noise=True))
    return np.stack([chain.noise_sequence(noise_rng, steps) for _ in range(loop.vehicle.damper_count)], axis=1)


# --------------------------------------------------------------------------------------------------------------
# Indices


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


# --------------------------------------------------------------------------------------------------------------
# Running an evaluation


@dataclass(frozen=True)
class EvaluationRun:
    """One simulated evaluation: its indices, the simulation result (whole run) and its track inputs.

    ``window`` selects the evaluated samples of ``result``; ``vehicle`` is the model it ran on.
    """

    indices: EvaluationIndices
    result: Any
    track: TrackInputSeries
    vehicle: FullVehicle
    settings: EvaluationSettings

    @property
    def window(self) -> np.ndarray:
        return self.result.window(self.settings.lead_in_s, self.settings.total_s)

    def evaluated(self, name: str) -> np.ndarray:
        """An output of the evaluation window by name."""
        return self.result[name][self.window]

    @property
    def evaluated_time_s(self) -> np.ndarray:
        """Time within the evaluation window, from 0, s."""
        return self.result.time_s[self.window] - self.settings.lead_in_s


def _simulate_stably(compiled, profile, speed_km_per_h, strategy_name, damper, settings, track, noise, values):
    """Run a compiled condition; rerun with more substeps if its peak deflection rate needed them.

    The substeps of ``compiled`` are stable up to :data:`SUBSTEP_DEFLECTION_RATE_M_PER_S`; a run that went
    faster (or diverged, which an unstable step would cause) is repeated with the substeps its peak needs (x1.25
    margin; a diverged run: those of the damper's design velocity, at least twice as many). A run that still
    diverges raises.
    """
    from efclab.errors import SimulationDivergedError

    substeps = compiled.loop.settings.substeps
    try:
        result = compiled.simulator.simulate(track, noise=noise, parameters=values)
    except SimulationDivergedError:
        if settings.substeps:
            raise
        result = None
    if settings.substeps:
        return result
    dt = settings.control_step_s
    if result is None:
        needed = max(2 * substeps, stable_substeps(profile, speed_km_per_h, damper, dt))
        reason = "the run diverged"
    else:
        peak = peak_deflection_rate_m_per_s(result)
        needed = stable_substeps(profile, speed_km_per_h, damper, dt, 1.25 * peak)
        if needed <= substeps:
            return result
        reason = f"its peak deflection rate {peak:.3f} m/s exceeds what {substeps} substeps keep stable"
    logger.info(
        "%s at %s %.0f km/h: %s; rerun with %d substeps", strategy_name, profile, speed_km_per_h, reason, needed
    )
    finer = compiled_condition(
        profile, speed_km_per_h, strategy_name, damper, dataclasses.replace(settings, substeps=needed)
    )
    return finer.simulator.simulate(track, noise=noise, parameters=values)


def run_evaluation(
    profile: str,
    speed_km_per_h: float,
    strategy_name: str,
    parameters: Mapping[str, float] | None = None,
    seed: int = 0,
    damper: DamperModel | str | Path | None = None,
    settings: EvaluationSettings | None = None,
) -> EvaluationRun:
    """Simulate one condition and strategy on the seed's random track; the indices and the signals.

    Raises
    ------
    InputError : unknown profile or strategy, speed <= 0 or above the critical speed, bad parameters or damper
    SimulationDivergedError : the closed loop diverged (with the time it did)
    """
    settings = settings if settings is not None else EvaluationSettings()
    check_strategy(strategy_name)
    check_condition(profile, speed_km_per_h)
    if not isinstance(damper, DamperModel):
        damper = load_damper(damper)
    values = canonical_parameters(parameters)
    compiled = compiled_condition(profile, float(speed_km_per_h), strategy_name, damper, settings)
    track = condition_track_inputs(compiled.vehicle, seed, settings)
    steps = track.time_s.size - 1
    noise = measurement_noise(compiled.loop, seed, steps, settings)
    result = _simulate_stably(
        compiled, profile, speed_km_per_h, strategy_name, damper, settings, track.values, noise, values or None
    )
    numbers = indices_of_run(compiled.vehicle, result, track, settings)
    indices = EvaluationIndices(
        profile=profile,
        speed_km_per_h=float(speed_km_per_h),
        strategy=strategy_name,
        seed=int(seed),
        parameters=tuple(sorted(values.items())),
        **numbers,
    )
    return EvaluationRun(indices=indices, result=result, track=track, vehicle=compiled.vehicle, settings=settings)


def evaluate_indices(
    profile: str,
    speed_km_per_h: float,
    strategy_name: str,
    parameters: Mapping[str, float] | None = None,
    seed: int = 0,
    duration_s: float | None = None,
    damper: DamperModel | str | Path | None = None,
    settings: EvaluationSettings | None = None,
) -> EvaluationIndices:
    """The indices of one condition, strategy, parameter set and seed: the tuner's picklable objective.

    Parameters
    ----------
    profile : "lm" or "worn"
    speed_km_per_h : running speed, km/h (0 < v < the profile's critical speed)
    strategy_name : one of soft, hard, sh, add, pdd, shadd, efc
    parameters : strategy parameters, e.g. {"c_sky_Ns_per_m": 1.1e5, "fractional_order": 0.2,
        "beta_s_per_m": 20.0} (aliases c_sky, alpha, beta); None: the strategy's defaults (paper HIL values)
    seed : irregularity seed (the same seed gives the same track for every strategy and parameter set)
    duration_s : evaluated time, s (after the lead-in); None: the settings' (20 s by default)
    damper : a DamperModel, a damper file, or None for the default damper
    settings : everything else (``duration_s``, when given, overrides its duration)
    """
    settings = settings if settings is not None else EvaluationSettings()
    if duration_s is not None and duration_s != settings.duration_s:
        try:
            settings = dataclasses.replace(settings, duration_s=float(duration_s))
        except (TypeError, ValueError) as error:
            raise InputError(str(error)) from None
    return run_evaluation(profile, speed_km_per_h, strategy_name, parameters, seed, damper, settings).indices


def change_against_soft_percent(value: float, soft: float) -> float:
    """The paper's change relative to soft, % (positive: better, i.e. lower than soft)."""
    return 100.0 * (soft - value) / soft if soft else math.nan


@dataclass(frozen=True)
class IndexTable:
    """Indices of several strategies and conditions (Tables 2-4), one row per (profile, speed, strategy)."""

    rows: tuple[EvaluationIndices, ...]

    def find(self, profile: str, speed_km_per_h: float, strategy: str) -> EvaluationIndices | None:
        for row in self.rows:
            if row.profile == profile and row.speed_km_per_h == float(speed_km_per_h) and row.strategy == strategy:
                return row
        return None

    def change_against_soft(self, row: EvaluationIndices, name: str) -> float:
        soft = self.find(row.profile, row.speed_km_per_h, "soft")
        return change_against_soft_percent(row.index(name), soft.index(name)) if soft is not None else math.nan

    def to_pandas(self):
        """compare/indices.csv: profile, speed_km_per_h, strategy, sperling, jerk, deflection, track shift force."""
        import pandas

        return pandas.DataFrame(
            [
                {
                    "profile": row.profile,
                    "speed_km_per_h": row.speed_km_per_h,
                    "strategy": row.strategy,
                    **{name: row.index(name) for name in INDEX_NAMES},
                }
                for row in self.rows
            ],
            columns=["profile", "speed_km_per_h", "strategy", *INDEX_NAMES],
        )


def evaluate_strategies(
    profile: str,
    speed_km_per_h: float,
    strategy_names: Sequence[str],
    seed: int = 0,
    damper: DamperModel | str | Path | None = None,
    settings: EvaluationSettings | None = None,
    parameters: Mapping[str, float] | None = None,
    progress=None,
) -> IndexTable:
    """Several strategies on the same track (one condition, one seed); ``parameters`` apply to EFC."""
    settings = settings if settings is not None else EvaluationSettings()
    check_condition(profile, speed_km_per_h)
    for name in strategy_names:
        check_strategy(name)
    if not isinstance(damper, DamperModel):
        damper = load_damper(damper)
    rows = []
    for index, name in enumerate(strategy_names):
        values = parameters if name == "efc" else None
        rows.append(run_evaluation(profile, speed_km_per_h, name, values, seed, damper, settings).indices)
        if progress is not None:
            progress(index + 1, len(strategy_names))
    return IndexTable(tuple(rows))


def evaluate_conditions(
    conditions: Sequence[tuple[str, float]] = PAPER_CONDITIONS,
    strategy_names: Sequence[str] = STRATEGY_ORDER,
    seed: int = 0,
    damper: DamperModel | str | Path | None = None,
    settings: EvaluationSettings | None = None,
    progress=None,
) -> IndexTable:
    """The 4-condition x 7-strategy table of the paper (Tables 2-4), every strategy on the same track per
    condition (the seed's)."""
    settings = settings if settings is not None else EvaluationSettings()
    for profile, speed in conditions:
        check_condition(profile, speed)
    if not isinstance(damper, DamperModel):
        damper = load_damper(damper)
    total = len(conditions) * len(strategy_names)
    rows: list[EvaluationIndices] = []
    for profile, speed in conditions:
        done = len(rows)

        def report(count: int, _total: int, done: int = done) -> None:
            if progress is not None:
                progress(done + count, total)

        rows += evaluate_strategies(profile, speed, strategy_names, seed, damper, settings, progress=report).rows
    return IndexTable(tuple(rows))


# --------------------------------------------------------------------------------------------------------------
# Calibration of the track amplitude

# Paper Table 3: soft suspension, LM wheel, 80 km/h.
PAPER_SOFT_LM_80_SPERLING = 2.29
# The Sperling index goes as (amplitude^3)^0.1 for a linear response: W ~ a^0.3.
SPERLING_AMPLITUDE_EXPONENT = 0.3


@dataclass(frozen=True)
class TrackCalibration:
    """The result of :func:`calibrate_track`.

    Attributes
    ----------
    track : the calibrated track settings
    target_sperling : the Sperling index aimed at
    profile, speed_km_per_h, strategy : the condition it was calibrated on
    seeds : irregularity seeds averaged over
    sperling_per_seed : the index of each seed with the calibrated factor
    damper : description of the damper used
    iterations : factor updates made
    damper_file : the damper's file (relative to the data folder when it is a shipped file), "" if not known
    damper_sha256 : sha256 of that file, "" if not known (a changed damper file means the track needs recalibrating)
    """

    track: TrackSettings
    target_sperling: float
    profile: str
    speed_km_per_h: float
    strategy: str
    seeds: tuple[int, ...]
    sperling_per_seed: tuple[float, ...]
    damper: str
    iterations: int
    damper_file: str = ""
    damper_sha256: str = ""

    @property
    def mean_sperling(self) -> float:
        return float(np.mean(self.sperling_per_seed))

    def as_dict(self) -> dict[str, Any]:
        return {
            "amplitude_factor": self.track.amplitude_factor,
            "spectrum": self.track.spectrum_name,
            "target_sperling": self.target_sperling,
            "mean_sperling": self.mean_sperling,
            "sperling_per_seed": list(self.sperling_per_seed),
            "seeds": list(self.seeds),
            "profile": self.profile,
            "speed_km_per_h": self.speed_km_per_h,
            "strategy": self.strategy,
            "damper": self.damper,
            "damper_file": self.damper_file,
            "damper_sha256": self.damper_sha256,
            "iterations": self.iterations,
        }


def calibrate_track(
    target_sperling: float = PAPER_SOFT_LM_80_SPERLING,
    seeds: Sequence[int] = tuple(range(8)),
    profile: str = "lm",
    speed_km_per_h: float = 80.0,
    strategy: str = "soft",
    damper: DamperModel | str | Path | None = None,
    settings: EvaluationSettings | None = None,
    tolerance: float = 1e-3,
    maximum_iterations: int = 10,
) -> TrackCalibration:
    """The amplitude factor that gives ``strategy`` the target mean Sperling index over ``seeds``.

    Starts from the settings' track and updates a <- a * (target / W)^(1/0.3) (exact in one step for a linear
    suspension, a few steps for a nonlinear damper) until the mean is within ``tolerance`` (relative).
    ``damper``: a DamperModel, a damper file or None (the default damper); for a file (or the default) the
    calibration records the file and its sha256.
    """
    settings = settings if settings is not None else EvaluationSettings()
    if not (math.isfinite(target_sperling) and target_sperling > 0):
        raise InputError(f"target Sperling index must be positive, got {target_sperling}")
    seeds = tuple(int(seed) for seed in seeds)
    if not seeds:
        raise InputError("calibration needs at least one seed")
    damper_file, damper_sha256 = "", ""
    if not isinstance(damper, DamperModel):
        from efclab.fileio import sha256_of_file

        path = Path(damper) if damper is not None else default_damper_file()
        damper = load_damper(path)
        damper_file, damper_sha256 = _data_relative(path), sha256_of_file(path)
    track = settings.track_settings
    for iteration in range(maximum_iterations + 1):
        trial = dataclasses.replace(settings, track=track)
        values = tuple(
            evaluate_indices(profile, speed_km_per_h, strategy, None, seed, trial.duration_s, damper, trial).sperling
            for seed in seeds
        )
        mean = float(np.mean(values))
        if abs(mean / target_sperling - 1.0) <= tolerance or iteration == maximum_iterations:
            return TrackCalibration(
                track,
                target_sperling,
                profile,
                float(speed_km_per_h),
                strategy,
                seeds,
                values,
                describe_damper(damper),
                iteration,
                damper_file,
                damper_sha256,
            )
        factor = track.amplitude_factor * (target_sperling / mean) ** (1.0 / SPERLING_AMPLITUDE_EXPONENT)
        track = dataclasses.replace(track, amplitude_factor=float(factor))
    raise AssertionError("unreachable")


def _data_relative(path: Path) -> str:
    """A path relative to the shipped data folder when it is inside it (as the data files name each other)."""
    from efclab.fileio import data_directory

    try:
        return Path(path).resolve().relative_to(data_directory().resolve()).as_posix()
    except ValueError:
        return str(path)


def _toml_string(text: str) -> str:
    import json

    return json.dumps(text, ensure_ascii=False)


def track_file_text(calibration: TrackCalibration, settings: EvaluationSettings, note: str = "") -> str:
    """The track file (``data/track/calibrated_track.toml`` format) of a calibration, with its provenance."""
    track = calibration.track
    per_seed = ", ".join(f"{value:.4f}" for value in calibration.sperling_per_seed)
    spread = float(np.std(calibration.sperling_per_seed))
    damper = calibration.damper
    if calibration.damper_file:
        # the file and its hash name the damper exactly (an MR damper's description is its whole table)
        damper = f"{damper.split('(')[0].strip()} of {calibration.damper_file} (sha256 {calibration.damper_sha256})"
    how = (
        f"calibrated: {calibration.strategy} suspension, {calibration.profile} wheel, "
        f"{calibration.speed_km_per_h:g} km/h, {settings.duration_s:g} s after a {settings.lead_in_s:g} s lead-in, "
        f"damper {damper}, mean lateral Sperling index over seeds "
        f"{calibration.seeds[0]}-{calibration.seeds[-1]} = {calibration.mean_sperling:.4f} "
        f"(target {calibration.target_sperling:g}, the paper's Table 3; per seed {per_seed}; standard deviation "
        f"{spread:.4f}); every amplitude of the spectrum times this factor, its PSDs times the square "
        f"({track.amplitude_factor**2:.4f}); the same factor for every condition and strategy"
    )
    lines = [
        "# The random track of the full-vehicle evaluations (efclab.simulate.evaluation, docs/evaluation.md).",
        "# Written by `efclab calibrate-track`; SI units, the unit in every key.",
        "",
        "[meta]",
        f"description = {_toml_string('Calibrated random track: spectrum, band and amplitude factor')}",
        f"documentation = {_toml_string('docs/evaluation.md')}",
        f"calibration = {_toml_string(how)}",
    ]
    if calibration.damper_file:
        lines.append(f"damper_file = {_toml_string(calibration.damper_file)}")
        lines.append(f"damper_sha256 = {_toml_string(calibration.damper_sha256)}")
    if note:
        lines.append(f"note = {_toml_string(note)}")
    spectrum_source = (
        "choice: German low-interference spectrum (DESIGN.md constants), alignment and cross-level "
        "independent; the paper gives no track spectrum for its HIL runs"
    )
    band_source = "choice: efclab.models.track defaults; 1 m is 22-28 Hz and 120 m 0.19-0.23 Hz at 80-100 km/h"
    lines += [
        "",
        "[track]",
        f"spectrum_name = {{ value = {_toml_string(track.spectrum_name)}, source = {_toml_string(spectrum_source)} }}",
        f"amplitude_factor = {{ value = {track.amplitude_factor!r}, source = {_toml_string(how)} }}",
        f"minimum_wavelength_m = {{ value = {track.minimum_wavelength_m!r}, source = {_toml_string(band_source)} }}",
        f"maximum_wavelength_m = {{ value = {track.maximum_wavelength_m!r}, source = {_toml_string(band_source)} }}",
        f"spacing_m = {{ value = {track.spacing_m!r}, source = {_toml_string('choice: 5 cm, 20 samples per 1 m')} }}",
        "",
    ]
    return "\n".join(lines)


__all__ = [
    "EvaluationIndices",
    "EvaluationRun",
    "EvaluationSettings",
    "FadedIrregularity",
    "INDEX_NAMES",
    "IndexTable",
    "PAPER_CONDITIONS",
    "STRATEGY_ORDER",
    "TrackCalibration",
    "TrackSettings",
    "calibrate_track",
    "calibrated_track",
    "change_against_soft_percent",
    "check_condition",
    "clear_cache",
    "condition_vehicle",
    "critical_speed_km_per_h",
    "default_damper",
    "default_damper_file",
    "evaluate_conditions",
    "evaluate_indices",
    "evaluate_strategies",
    "load_damper",
    "read_track_settings",
    "run_evaluation",
    "track_file_text",
]
