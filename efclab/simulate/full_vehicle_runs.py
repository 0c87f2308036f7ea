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
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from efclab.errors import InputError, SimulationDivergedError
from efclab.metrics.indices import change_against_reference_percent
from efclab.models.damper.base import DamperModel
from efclab.models.track import (
    TrackInputSeries,
)
from efclab.models.vehicle.full_vehicle import FullVehicle
from efclab.simulate.conditions import (
    check_condition,
    condition_track,
    peak_deflection_rate_m_per_s,
    stable_substeps,
)
from efclab.simulate.damper_choice import load_damper
from efclab.simulate.evaluation_settings import (
    INDEX_NAMES,
    PAPER_CONDITIONS,
    STRATEGY_ORDER,
    EvaluationSettings,
    canonical_parameters,
    check_strategy,
)
from efclab.simulate.loop_cache import compiled_condition, measurement_noise
from efclab.simulate.run_indices import EvaluationIndices, indices_of_run

logger = logging.getLogger(__name__)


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


def _simulate_stably(compiled, profile, speed_km_per_h, strategy_name, damper, settings, track, noise, value_sets):
    """Run a compiled condition once per parameter set (up to LANES at a time: :meth:`CompiledSimulator.
    simulate_lanes`); rerun a run with more substeps if its peak deflection rate needed them.

    The substeps of ``compiled`` are stable up to :data:`SUBSTEP_DEFLECTION_RATE_M_PER_S`; a run that went
    faster (or diverged, which an unstable step would cause) is repeated with the substeps its peak needs (x1.25
    margin; a diverged run: those of the damper's design velocity, at least twice as many). A run that still
    diverges is returned as its SimulationDivergedError (one per parameter set, in order).
    """
    count = len(value_sets)
    outcomes = compiled.simulator.simulate_lanes([track] * count, [noise] * count, value_sets, keep_states=True)
    if settings.substeps:
        return outcomes
    substeps = compiled.loop.settings.substeps
    dt = settings.control_step_s
    checked = []
    for outcome, values in zip(outcomes, value_sets, strict=True):
        if isinstance(outcome, SimulationDivergedError):
            needed = max(2 * substeps, stable_substeps(profile, speed_km_per_h, damper, dt, None, settings.integrator))
            reason = "the run diverged"
        else:
            peak = peak_deflection_rate_m_per_s(outcome)
            needed = stable_substeps(profile, speed_km_per_h, damper, dt, 1.25 * peak, settings.integrator)
            if needed <= substeps:
                checked.append(outcome)
                continue
            reason = f"its peak deflection rate {peak:.3f} m/s exceeds what {substeps} substeps keep stable"
        logger.info(
            "%s at %s %.0f km/h: %s; rerun with %d substeps", strategy_name, profile, speed_km_per_h, reason, needed
        )
        finer = compiled_condition(
            profile, speed_km_per_h, strategy_name, damper, dataclasses.replace(settings, substeps=needed)
        )
        try:
            checked.append(finer.simulator.simulate(track, noise=noise, parameters=values))
        except SimulationDivergedError as error:
            checked.append(error)
    return checked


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
    (run,) = run_evaluations(profile, speed_km_per_h, strategy_name, [parameters], seed, damper, settings)
    if isinstance(run, Exception):
        raise run
    return run


def run_evaluations(
    profile: str,
    speed_km_per_h: float,
    strategy_name: str,
    parameter_sets: Sequence[Mapping[str, float] | None],
    seed: int = 0,
    damper: DamperModel | str | Path | None = None,
    settings: EvaluationSettings | None = None,
) -> list[EvaluationRun | SimulationDivergedError]:
    """:func:`run_evaluation` for several parameter sets of one strategy on the same track, in order; the runs
    share the compiled loop's SIMD lanes (a group of 2-4 sets in one call). A run that diverged is returned as
    its SimulationDivergedError; a bad input raises (InputError)."""
    settings = settings if settings is not None else EvaluationSettings()
    check_strategy(strategy_name)
    check_condition(profile, speed_km_per_h)
    if not isinstance(damper, DamperModel):
        damper = load_damper(damper)
    value_sets = [canonical_parameters(parameters) for parameters in parameter_sets]
    compiled = compiled_condition(profile, float(speed_km_per_h), strategy_name, damper, settings)
    track = condition_track(profile, float(speed_km_per_h), seed, settings)
    steps = track.time_s.size - 1
    noise = measurement_noise(compiled.loop, seed, steps, settings)
    outcomes = _simulate_stably(
        compiled,
        profile,
        speed_km_per_h,
        strategy_name,
        damper,
        settings,
        track.values,
        noise,
        [values or None for values in value_sets],
    )
    runs: list[EvaluationRun | SimulationDivergedError] = []
    for result, values in zip(outcomes, value_sets, strict=True):
        if isinstance(result, SimulationDivergedError):
            runs.append(result)
            continue
        numbers = indices_of_run(compiled.vehicle, result, track, settings)
        indices = EvaluationIndices(
            profile=profile,
            speed_km_per_h=float(speed_km_per_h),
            strategy=strategy_name,
            seed=int(seed),
            parameters=tuple(sorted(values.items())),
            **numbers,
        )
        runs.append(
            EvaluationRun(indices=indices, result=result, track=track, vehicle=compiled.vehicle, settings=settings)
        )
    return runs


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
    return run_evaluation(
        profile, speed_km_per_h, strategy_name, parameters, seed, damper, _with_duration(settings, duration_s)
    ).indices


def evaluate_indices_many(
    profile: str,
    speed_km_per_h: float,
    strategy_name: str,
    parameter_sets: Sequence[Mapping[str, float] | None],
    seed: int = 0,
    duration_s: float | None = None,
    damper: DamperModel | str | Path | None = None,
    settings: EvaluationSettings | None = None,
) -> list[EvaluationIndices | SimulationDivergedError]:
    """:func:`evaluate_indices` for several parameter sets at once (:func:`run_evaluations`: the tuner's batches
    share the SIMD lanes); a diverged run is its SimulationDivergedError, in order."""
    runs = run_evaluations(
        profile, speed_km_per_h, strategy_name, parameter_sets, seed, damper, _with_duration(settings, duration_s)
    )
    return [run if isinstance(run, SimulationDivergedError) else run.indices for run in runs]


def _with_duration(settings: EvaluationSettings | None, duration_s: float | None) -> EvaluationSettings:
    settings = settings if settings is not None else EvaluationSettings()
    if duration_s is not None and duration_s != settings.duration_s:
        try:
            settings = dataclasses.replace(settings, duration_s=float(duration_s))
        except (TypeError, ValueError) as error:
            raise InputError(str(error)) from None
    return settings


def change_against_soft_percent(value: float, soft: float) -> float:
    """The paper's change relative to soft, % (positive: better, i.e. lower than soft)."""
    return change_against_reference_percent(value, soft)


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
