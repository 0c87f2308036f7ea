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
        "# The random track of the full-vehicle evaluations (efclab.simulate.full_vehicle_runs, docs/evaluation.md).",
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
