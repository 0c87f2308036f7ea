"""Calibrating the track spectrum's amplitude factor on the paper's soft LM 80 km/h Sperling, and the track file that
records it (with the damper's sha256).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from efclab.errors import InputError
from efclab.models.damper.base import DamperModel
from efclab.simulate.damper_choice import default_damper_file, describe_damper, load_damper
from efclab.simulate.evaluation_settings import EvaluationSettings, TrackSettings
from efclab.simulate.full_vehicle_runs import evaluate_indices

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


def track_file_text(
    calibration: TrackCalibration, settings: EvaluationSettings, note: str = "", shape_note: str = "", how: str = ""
) -> str:
    """The track file (``data/track/calibrated_track.toml`` format) of a calibration, with its provenance."""
    track = calibration.track
    per_seed = ", ".join(f"{value:.4f}" for value in calibration.sperling_per_seed)
    spread = float(np.std(calibration.sperling_per_seed))
    damper = calibration.damper
    if calibration.damper_file:
        # the file and its hash name the damper exactly (an MR damper's description is its whole table)
        damper = f"{damper.split('(')[0].strip()} of {calibration.damper_file} (sha256 {calibration.damper_sha256})"
    how = how or (
        f"calibrated: {calibration.strategy} suspension, {calibration.profile} wheel, "
        f"{calibration.speed_km_per_h:g} km/h, {settings.duration_s:g} s after a {settings.lead_in_s:g} s lead-in, "
        f"damper {damper}, mean lateral Sperling index over seeds "
        f"{calibration.seeds[0]}-{calibration.seeds[-1]} = {calibration.mean_sperling:.4f} "
        f"(target {calibration.target_sperling:g}, the paper's Table 3; per seed {per_seed}; standard deviation "
        f"{spread:.4f}); every amplitude of the spectrum times this factor, its PSDs times the square "
        f"({track.amplitude_factor**2:.4f}); the same factor for every condition and strategy"
    )
    import tomli_w

    meta: dict[str, str] = {
        "description": "Calibrated random track: spectrum, band and amplitude factor",
        "documentation": "docs/evaluation.md",
        "calibration": how,
    }
    if calibration.damper_file:
        meta["damper_file"] = calibration.damper_file
        meta["damper_sha256"] = calibration.damper_sha256
    if note:
        meta["note"] = note
    spectrum_source = (
        "choice: German low-interference spectrum (DESIGN.md constants), alignment and cross-level "
        "independent; the paper gives no track spectrum for its HIL runs"
    )
    band_source = "choice: efclab.models.track defaults; 1 m is 22-28 Hz and 120 m 0.19-0.23 Hz at 80-100 km/h"
    shape_source = shape_note or "the German spectrum's published shape (DESIGN.md constants); not calibrated"
    entries = {
        "spectrum_name": (track.spectrum_name, spectrum_source),
        "amplitude_factor": (track.amplitude_factor, how),
        "minimum_wavelength_m": (track.minimum_wavelength_m, band_source),
        "maximum_wavelength_m": (track.maximum_wavelength_m, band_source),
        "spacing_m": (track.spacing_m, "choice: 5 cm, 20 samples per 1 m"),
        "cutoff_wavenumber_rad_per_m": (track.cutoff_wavenumber_rad_per_m, shape_source),
        "roll_off_wavenumber_rad_per_m": (track.roll_off_wavenumber_rad_per_m, shape_source),
    }
    document = {
        "meta": meta,
        "track": {key: {"value": value, "source": source} for key, (value, source) in entries.items()},
    }
    header = (
        "# The random track of the full-vehicle evaluations (efclab.simulate.full_vehicle_runs, docs/evaluation.md).\n"
        "# Written by `efclab calibrate-track`; SI units, the unit in every key.\n\n"
    )
    return header + tomli_w.dumps(document)


# --------------------------------------------------------------------------------------------------------------
# Multi-index calibration of the spectrum's amplitude and shape on the paper's soft suspension (issue 14)

# The paper's soft suspension (HIL, Tables 2-3): (Sperling, RMS deflection mm, RMS jerk m/s^3) per condition.
PAPER_SOFT_INDICES: dict[tuple[str, float], tuple[float, float, float]] = {
    ("worn", 80.0): (2.33, 5.78, 3.41),
    ("worn", 100.0): (2.42, 6.32, 4.13),
    ("lm", 80.0): (2.29, 7.92, 3.16),
    ("lm", 100.0): (2.37, 6.85, 3.93),
}
SOFT_INDEX_NAMES = ("sperling", "deflection_rms_mm", "jerk_rms_m_per_s3")
# Bounds of the calibrated quantities: amplitude factor, Omega_c and Omega_r (rad/m).
SHAPE_BOUNDS = {"amplitude_factor": (0.2, 20.0), "cutoff": (0.05, 10.0), "roll_off": (0.002, 0.5)}


def _soft_condition(profile: str, speed_km_per_h: float, seed: int, damper: Any, settings: EvaluationSettings):
    """Soft's (Sperling, deflection mm, jerk) of one condition and seed (module-level: runs in worker processes)."""
    indices = evaluate_indices(profile, speed_km_per_h, "soft", None, seed, settings.duration_s, damper, settings)
    return (indices.sperling, indices.deflection_rms_mm, indices.jerk_rms_m_per_s3)


@dataclass(frozen=True)
class SoftIndexCalibration:
    """The result of :func:`calibrate_soft_indices`.

    Attributes
    ----------
    before, after : the track settings before and after
    seeds : the irregularity seeds every evaluation averages over
    soft_before, soft_after : {(profile, speed): (Sperling, deflection mm, jerk m/s^3)}, seed means
    cost_before, cost_after : the sum of squared relative errors against :data:`PAPER_SOFT_INDICES`
    evaluations : points evaluated (each: every condition x seed), within the budget
    stop_reason : scipy's message, or "budget"
    damper_file, damper_sha256 : the damper's file and its hash ("" if not known)
    """

    before: TrackSettings
    after: TrackSettings
    seeds: tuple[int, ...]
    soft_before: dict
    soft_after: dict
    cost_before: float
    cost_after: float
    evaluations: int
    stop_reason: str
    damper_file: str = ""
    damper_sha256: str = ""

    def rows(self) -> list[dict[str, Any]]:
        """Per condition and index: the paper's value, ours before and after, and the relative errors."""
        rows = []
        for condition, paper in PAPER_SOFT_INDICES.items():
            if condition not in self.soft_after:
                continue
            for name, target, before, after in zip(
                SOFT_INDEX_NAMES, paper, self.soft_before[condition], self.soft_after[condition], strict=True
            ):
                rows.append(
                    {
                        "profile": condition[0],
                        "speed_km_per_h": condition[1],
                        "index": name,
                        "paper": target,
                        "before": before,
                        "after": after,
                        "error_before_percent": 100.0 * (before / target - 1.0),
                        "error_after_percent": 100.0 * (after / target - 1.0),
                    }
                )
        return rows

    def as_dict(self) -> dict[str, Any]:
        def shape(track: TrackSettings) -> dict[str, float]:
            return {
                "amplitude_factor": track.amplitude_factor,
                "cutoff_wavenumber_rad_per_m": track.cutoff_wavenumber_rad_per_m,
                "roll_off_wavenumber_rad_per_m": track.roll_off_wavenumber_rad_per_m,
            }

        return {
            "before": shape(self.before),
            "after": shape(self.after),
            "seeds": list(self.seeds),
            "cost_before": self.cost_before,
            "cost_after": self.cost_after,
            "rms_relative_error_before": math.sqrt(self.cost_before / max(1, len(self.rows()))),
            "rms_relative_error_after": math.sqrt(self.cost_after / max(1, len(self.rows()))),
            "evaluations": self.evaluations,
            "stop_reason": self.stop_reason,
            "rows": self.rows(),
            "damper_file": self.damper_file,
            "damper_sha256": self.damper_sha256,
        }

    def calibration(self, settings: EvaluationSettings) -> TrackCalibration:
        """As a :class:`TrackCalibration` of soft LM 80 km/h (what the track file's provenance records)."""
        sperling = self.soft_after.get(("lm", 80.0), (math.nan,))[0]
        return TrackCalibration(
            self.after,
            PAPER_SOFT_LM_80_SPERLING,
            "lm",
            80.0,
            "soft",
            self.seeds,
            (sperling,),
            "multi-index calibration",
            self.evaluations,
            self.damper_file,
            self.damper_sha256,
        )


class _BudgetSpent(Exception):
    """Raised inside the least-squares callbacks when the evaluation budget is spent."""


def calibrate_soft_indices(
    seeds: Sequence[int] = tuple(range(4)),
    damper: DamperModel | str | Path | None = None,
    settings: EvaluationSettings | None = None,
    budget: int = 30,
    executor: Any = None,
    conditions: Sequence[tuple[str, float]] = tuple(PAPER_SOFT_INDICES),
) -> SoftIndexCalibration:
    """Amplitude and shape (Omega_c, Omega_r) of the German spectrum that make soft match the paper's soft indices.

    Least squares (scipy.optimize.least_squares, trust-region reflective, in log coordinates, bounded by
    :data:`SHAPE_BOUNDS`) on the relative errors model/paper - 1 of the Sperling index, the RMS deflection and the
    RMS jerk in every condition (12 residuals, equal weights), each model value the mean over ``seeds`` (common
    random numbers: the same seeds for every point, so the objective is smooth in the parameters). Soft is the same
    passive reference in the paper and here, so the calibration favours no controller. ``budget`` caps the
    evaluated points (each = every condition x seed; the finite-difference Jacobian's three points are one batch
    on ``executor``); the best point seen is returned.
    """
    from scipy.optimize import least_squares

    from efclab.parallel import SerialExecutor

    settings = settings if settings is not None else EvaluationSettings()
    executor = executor if executor is not None else SerialExecutor()
    seeds = tuple(int(seed) for seed in seeds)
    if not seeds:
        raise InputError("calibration needs at least one seed")
    if budget < 2:
        raise InputError(f"the calibration budget must be at least 2 evaluations, got {budget}")
    unknown = [condition for condition in conditions if tuple(condition) not in PAPER_SOFT_INDICES]
    if unknown:
        raise InputError(f"no paper soft values for condition(s) {unknown}")
    damper_file, damper_sha256 = "", ""
    if not isinstance(damper, DamperModel):
        from efclab.fileio import sha256_of_file

        path = Path(damper) if damper is not None else default_damper_file()
        damper = load_damper(path)
        damper_file, damper_sha256 = _data_relative(path), sha256_of_file(path)
    start = settings.track_settings
    lower = np.log([SHAPE_BOUNDS[name][0] for name in ("amplitude_factor", "cutoff", "roll_off")])
    upper = np.log([SHAPE_BOUNDS[name][1] for name in ("amplitude_factor", "cutoff", "roll_off")])
    history: list[tuple[np.ndarray, dict, np.ndarray]] = []

    def track_at(x: np.ndarray) -> TrackSettings:
        factor, cutoff, roll_off = np.exp(x)
        return dataclasses.replace(
            start,
            amplitude_factor=float(factor),
            cutoff_wavenumber_rad_per_m=float(cutoff),
            roll_off_wavenumber_rad_per_m=float(roll_off),
        )

    def evaluate(points: list[np.ndarray]) -> list[np.ndarray]:
        if len(history) + len(points) > budget:
            raise _BudgetSpent
        futures = []
        for x in points:
            trial = dataclasses.replace(settings, track=track_at(x))
            futures.append(
                [
                    executor.submit(_soft_condition, profile, speed, seed, damper, trial)
                    for profile, speed in conditions
                    for seed in seeds
                ]
            )
        residuals = []
        for x, batch in zip(points, futures, strict=True):
            values = np.array([future.result() for future in batch]).reshape(len(conditions), len(seeds), 3)
            means = {tuple(condition): tuple(values[k].mean(axis=0)) for k, condition in enumerate(conditions)}
            residual = np.concatenate(
                [np.array(means[tuple(c)]) / np.array(PAPER_SOFT_INDICES[tuple(c)]) - 1.0 for c in conditions]
            )
            history.append((np.array(x, dtype=float), means, residual))
            residuals.append(residual)
        return residuals

    step = 0.05  # forward-difference step in log coordinates (5 %); the seed-mean objective is smooth at this scale

    def residuals_of(x: np.ndarray) -> np.ndarray:
        return evaluate([x])[0]

    def jacobian_of(x: np.ndarray) -> np.ndarray:
        base = next((residual for point, _, residual in reversed(history) if np.array_equal(point, x)), None)
        shifted = []
        for axis in range(3):
            point = np.array(x, dtype=float)
            point[axis] += step if point[axis] + step <= upper[axis] else -step
            shifted.append(point)
        values = evaluate(shifted if base is not None else [np.array(x, dtype=float), *shifted])
        if base is None:
            base, values = values[0], values[1:]
        columns = [
            (value - base) / (point[axis] - x[axis])
            for axis, (value, point) in enumerate(zip(values, shifted, strict=True))
        ]
        return np.column_stack(columns)

    x0 = np.clip(
        np.log([start.amplitude_factor, start.cutoff_wavenumber_rad_per_m, start.roll_off_wavenumber_rad_per_m]),
        lower + 1e-9,
        upper - 1e-9,
    )
    stop_reason = "budget"
    try:
        outcome = least_squares(
            residuals_of, x0, jac=jacobian_of, bounds=(lower, upper), method="trf", x_scale=1.0, xtol=1e-3, ftol=1e-4
        )
        stop_reason = str(outcome.message)
    except _BudgetSpent:
        pass
    if not history:
        raise InputError("the calibration budget did not allow one evaluation")
    first = history[0]
    best = min(history, key=lambda entry: float(entry[2] @ entry[2]))
    return SoftIndexCalibration(
        before=track_at(first[0]),
        after=track_at(best[0]),
        seeds=seeds,
        soft_before=first[1],
        soft_after=best[1],
        cost_before=float(first[2] @ first[2]),
        cost_after=float(best[2] @ best[2]),
        evaluations=len(history),
        stop_reason=stop_reason,
        damper_file=damper_file,
        damper_sha256=damper_sha256,
    )
