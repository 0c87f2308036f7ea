"""The paper's speed ramp (0-140 km/h on the 10 m / 4 mm sinusoid, Fig. 12) and delay study (0-100 ms, Fig. 13)."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from efclab.models.damper.base import DamperModel
from efclab.models.track import (
    FadedIrregularity,
    HeldRamp,
    SinusoidalIrregularity,
)
from efclab.simulate.conditions import check_condition
from efclab.simulate.damper_choice import load_damper
from efclab.simulate.evaluation_settings import FRONT_FLOOR_ACCELERATION, STRATEGY_ORDER, EvaluationSettings
from efclab.simulate.speed_varying import _SpeedVaryingLoop, simulate_speed_profile, speed_varying_loop

YAW_ACCELERATION = "carbody_yaw_acceleration_rad_per_s2"


ROLL_ACCELERATION = "carbody_roll_acceleration_rad_per_s2"


@dataclass(frozen=True)
class SpeedRampSettings:
    """The speed ramp of Fig. 12 (km/h, s).

    Attributes
    ----------
    profile : wheel profile (the paper does not say; the new LM wheel by default)
    start_speed_km_per_h : first simulated speed (the linear creep model stiffens without bound as v -> 0)
    end_speed_km_per_h : last speed (paper 140)
    paper_ramp_s : time the paper takes from 0 to end_speed (1000 s): fixes the rate, 0.0389 m/s^2
    hold_s : lead-in at the start speed, s
    window_s, step_s : RMS window and its step (paper 10 s and 1 s)
    wavelength_m, amplitude_m : the alignment sinusoid (paper 10 m, 4 mm)
    fade_in_s : the sinusoid fades in over this time at the start speed
    """

    profile: str = "lm"
    start_speed_km_per_h: float = 10.0
    end_speed_km_per_h: float = 140.0
    paper_ramp_s: float = 1000.0
    hold_s: float = 20.0
    window_s: float = 10.0
    step_s: float = 1.0
    wavelength_m: float = 10.0
    amplitude_m: float = 0.004
    fade_in_s: float = 5.0

    def __post_init__(self) -> None:
        if not (0 < self.start_speed_km_per_h < self.end_speed_km_per_h):
            raise ValueError("SpeedRampSettings: need 0 < start speed < end speed")
        for name in ("paper_ramp_s", "window_s", "step_s", "wavelength_m", "amplitude_m"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"SpeedRampSettings.{name} must be positive")
        if not (0 <= self.fade_in_s <= self.hold_s):
            raise ValueError("SpeedRampSettings: need 0 <= fade_in_s <= hold_s")

    @property
    def ramp_s(self) -> float:
        return self.paper_ramp_s * (self.end_speed_km_per_h - self.start_speed_km_per_h) / self.end_speed_km_per_h

    def speed_profile(self) -> HeldRamp:
        return HeldRamp(self.start_speed_km_per_h / 3.6, self.end_speed_km_per_h / 3.6, self.hold_s, self.ramp_s)


def sinusoid_track(wavelength_m: float, amplitude_m: float, fade_length_m: float) -> FadedIrregularity:
    return FadedIrregularity(SinusoidalIrregularity(wavelength_m, amplitude_m, 0.0), 0.0, fade_length_m)


def excitation_period_envelope(values: np.ndarray, time_s: np.ndarray, period_s: np.ndarray, centres_s) -> np.ndarray:
    """max |values| within one period (``period_s`` at each centre) around each centre time."""
    magnitude = np.abs(values)
    dt = time_s[1] - time_s[0]
    result = np.empty(len(centres_s))
    for index, (centre, period) in enumerate(zip(centres_s, period_s, strict=True)):
        first = max(0, round((centre - 0.5 * period - time_s[0]) / dt))
        last = min(magnitude.size, round((centre + 0.5 * period - time_s[0]) / dt) + 1)
        result[index] = float(np.max(magnitude[first:last]))
    return result


def speed_ramp(
    strategy_names: Sequence[str] = STRATEGY_ORDER,
    ramp: SpeedRampSettings | None = None,
    damper: DamperModel | None = None,
    settings: EvaluationSettings | None = None,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
):
    """Fig. 12: per strategy and 1 s step, the speed, the RMS front-floor acceleration over the 10 s window and the
    carbody yaw and roll angular-acceleration envelopes. Returns a DataFrame in compare/speed_ramp.csv's format."""
    import pandas

    ramp = ramp if ramp is not None else SpeedRampSettings()
    settings = settings if settings is not None else EvaluationSettings()
    damper = damper if damper is not None else load_damper(None)
    check_condition(ramp.profile, ramp.end_speed_km_per_h)
    profile = ramp.speed_profile()
    duration = ramp.hold_s + ramp.ramp_s
    track = sinusoid_track(ramp.wavelength_m, ramp.amplitude_m, profile.start_speed * ramp.fade_in_s)
    frames = []
    for index, name in enumerate(strategy_names):
        entry = speed_varying_loop(ramp.profile, name, damper, settings, ramp.start_speed_km_per_h)
        values = simulate_speed_profile(
            entry,
            track,
            profile,
            duration,
            (FRONT_FLOOR_ACCELERATION, YAW_ACCELERATION, ROLL_ACCELERATION),
            settings,
            breaks_s=(ramp.hold_s,),
            seed=seed,
        )
        time = values["time_s"]
        dt = settings.control_step_s
        half = 0.5 * ramp.window_s
        centres = np.arange(ramp.hold_s + half, duration - half + 1e-9, ramp.step_s)
        acceleration = values[FRONT_FLOOR_ACCELERATION]
        squares = np.concatenate([[0.0], np.cumsum(acceleration**2)])
        first = np.round((centres - half) / dt).astype(int)
        last = np.round((centres + half) / dt).astype(int)
        rms_values = np.sqrt((squares[last] - squares[first]) / (last - first))
        speeds = profile.speed_m_per_s(centres)
        periods = ramp.wavelength_m / speeds
        frames.append(
            pandas.DataFrame(
                {
                    "strategy": name,
                    "speed_km_per_h": 3.6 * speeds,
                    "acceleration_rms_m_per_s2": rms_values,
                    "yaw_envelope_rad_per_s2": excitation_period_envelope(
                        values[YAW_ACCELERATION], time, periods, centres
                    ),
                    "roll_envelope_rad_per_s2": excitation_period_envelope(
                        values[ROLL_ACCELERATION], time, periods, centres
                    ),
                }
            )
        )
        if progress is not None:
            progress(index + 1, len(strategy_names))
    return pandas.concat(frames, ignore_index=True)


@dataclass(frozen=True)
class DelayStudySettings:
    """The delay study of Fig. 13.

    Attributes
    ----------
    profile : wheel profile (the paper does not say; the new LM wheel by default)
    delays_ms : extra control delays, ms (whole control steps)
    speed_ranges_km_per_h : speed sweeps (paper 30-50 and 80-100 km/h)
    sweep_s : duration of each sweep, s (paper 100 s)
    hold_s : lead-in at the start speed, s
    wavelength_m, amplitude_m : the alignment sinusoid (paper 10 m, 4 mm)
    fade_in_s : the sinusoid fades in over this time during the lead-in
    """

    profile: str = "lm"
    delays_ms: tuple[float, ...] = tuple(float(d) for d in range(0, 101, 10))
    speed_ranges_km_per_h: tuple[tuple[float, float], ...] = ((30.0, 50.0), (80.0, 100.0))
    sweep_s: float = 100.0
    hold_s: float = 20.0
    wavelength_m: float = 10.0
    amplitude_m: float = 0.004
    fade_in_s: float = 5.0

    def __post_init__(self) -> None:
        if not self.delays_ms or min(self.delays_ms) < 0:
            raise ValueError("DelayStudySettings.delays_ms must be a non-empty list of delays >= 0")
        if not self.speed_ranges_km_per_h or any(not (0 < a <= b) for a, b in self.speed_ranges_km_per_h):
            raise ValueError("DelayStudySettings: each speed range needs 0 < start <= end")
        if not (self.sweep_s > 0 and 0 <= self.fade_in_s <= self.hold_s):
            raise ValueError("DelayStudySettings: need sweep_s > 0 and 0 <= fade_in_s <= hold_s")

    def delay_steps(self, control_step_s: float) -> tuple[int, ...]:
        steps = []
        for delay in self.delays_ms:
            count = delay * 1e-3 / control_step_s
            if abs(count - round(count)) > 1e-6:
                raise ValueError(f"delay {delay} ms is not a whole number of control steps of {control_step_s} s")
            steps.append(round(count))
        return tuple(steps)


def range_label(speed_range: tuple[float, float]) -> str:
    return f"{speed_range[0]:g}-{speed_range[1]:g}"


def delay_run(
    entry: _SpeedVaryingLoop,
    speed_range: tuple[float, float],
    delay_steps: int,
    study: DelayStudySettings,
    settings: EvaluationSettings,
    seed: int = 0,
    parameters: Mapping[str, float] | None = None,
) -> float:
    """RMS front-floor lateral acceleration over one sweep with one extra delay, m/s^2."""
    profile = HeldRamp(speed_range[0] / 3.6, speed_range[1] / 3.6, study.hold_s, study.sweep_s)
    track = sinusoid_track(study.wavelength_m, study.amplitude_m, profile.start_speed * study.fade_in_s)
    result = simulate_speed_profile(
        entry,
        track,
        profile,
        study.hold_s + study.sweep_s,
        (FRONT_FLOOR_ACCELERATION,),
        settings,
        breaks_s=(study.hold_s,),
        parameters=parameters,
        seed=seed,
        delay_steps=delay_steps,
    )
    sweep = result["time_s"] >= study.hold_s - 1e-9
    return float(np.sqrt(np.mean(result[FRONT_FLOOR_ACCELERATION][sweep] ** 2)))


def delay_study(
    strategy_names: Sequence[str] = STRATEGY_ORDER,
    study: DelayStudySettings | None = None,
    damper: DamperModel | None = None,
    settings: EvaluationSettings | None = None,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
):
    """Fig. 13: RMS front-floor acceleration per strategy, speed range and extra delay (compare/delay.csv)."""
    import pandas

    study = study if study is not None else DelayStudySettings()
    settings = settings if settings is not None else EvaluationSettings()
    damper = damper if damper is not None else load_damper(None)
    for speed_range in study.speed_ranges_km_per_h:
        check_condition(study.profile, speed_range[1])
    steps = study.delay_steps(settings.control_step_s)
    rows = []
    total = len(strategy_names) * len(study.speed_ranges_km_per_h) * len(steps)
    for name in strategy_names:
        lowest = min(speed_range[0] for speed_range in study.speed_ranges_km_per_h)
        entry = speed_varying_loop(study.profile, name, damper, settings, lowest, maximum_delay_steps=max(steps))
        for speed_range in study.speed_ranges_km_per_h:
            for delay_ms, delay_steps in zip(study.delays_ms, steps, strict=True):
                rows.append(
                    {
                        "strategy": name,
                        "speed_range_km_per_h": range_label(speed_range),
                        "delay_ms": float(delay_ms),
                        "acceleration_rms_m_per_s2": delay_run(entry, speed_range, delay_steps, study, settings, seed),
                    }
                )
                if progress is not None:
                    progress(len(rows), total)
    return pandas.DataFrame(rows, columns=["strategy", "speed_range_km_per_h", "delay_ms", "acceleration_rms_m_per_s2"])
