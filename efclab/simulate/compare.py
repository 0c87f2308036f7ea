"""The compare bundle: Tables 2-4 over seeds, moving Sperling, spectra, time histories, the ramp and delay studies, and
its files (docs/results.md).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Any

import numpy as np

from efclab.control.catalogue import PAPER_SEMI_ACTIVE, PAPER_STRATEGIES
from efclab.metrics.indices import change_against_reference_percent
from efclab.models.damper.base import DamperModel
from efclab.simulate.conditions import check_condition
from efclab.simulate.damper_choice import load_damper
from efclab.simulate.evaluation_settings import (
    FRONT_FLOOR_ACCELERATION,
    STRATEGY_ORDER,
    EvaluationSettings,
    check_strategy,
)
from efclab.simulate.full_vehicle_runs import EvaluationRun, IndexTable, run_evaluation
from efclab.simulate.plotting import plot_compare
from efclab.simulate.ramp_and_delay import DelayStudySettings, SpeedRampSettings, delay_study, speed_ramp
from efclab.simulate.run_indices import EvaluationIndices
from efclab.simulate.seed_statistics import condition_rankings, paired_differences, ranking_groups
from efclab.simulate.tuned_controllers import TunedController, run_tuned


@dataclass(frozen=True)
class SignalSettings:
    """What is kept of each condition's run for Figs. 18-19.

    Attributes
    ----------
    moving_window_s, moving_step_s : the moving-window Sperling index (paper 4 s; step 0.5 s)
    spectrum_maximum_Hz : highest frequency written to the spectra
    time_history_rate_Hz : sample rate of the written time histories (every n-th sample of the 1 kHz record)
    """

    moving_window_s: float = 4.0
    moving_step_s: float = 0.5
    spectrum_maximum_Hz: float = 10.0
    time_history_rate_Hz: float = 200.0


def condition_signals(run: EvaluationRun, signals: SignalSettings | None = None) -> dict[str, Any]:
    """Moving Sperling (time_s, sperling), amplitude spectrum (frequency_Hz, amplitude_m_per_s2) and the
    decimated time history (time_s, acceleration_m_per_s2) of the front-floor lateral acceleration."""
    import pandas

    from efclab.metrics.spectra import amplitude_spectrum
    from efclab.metrics.sperling import moving_sperling

    signals = signals if signals is not None else SignalSettings()
    acceleration = run.evaluated(FRONT_FLOOR_ACCELERATION)
    rate = 1.0 / run.settings.control_step_s
    moving = moving_sperling(acceleration, rate, window_s=signals.moving_window_s, step_s=signals.moving_step_s)
    spectrum_values = amplitude_spectrum(acceleration, rate)
    keep = (spectrum_values.frequency_Hz > 0) & (spectrum_values.frequency_Hz <= signals.spectrum_maximum_Hz)
    every = max(1, round(rate / signals.time_history_rate_Hz))
    labels = {
        "profile": run.indices.profile,
        "speed_km_per_h": run.indices.speed_km_per_h,
        "strategy": run.indices.strategy,
    }
    return {
        "moving_sperling": pandas.DataFrame({**labels, "time_s": moving.centre_time_s, "sperling": moving.sperling}),
        "spectra": pandas.DataFrame(
            {
                **labels,
                "frequency_Hz": spectrum_values.frequency_Hz[keep],
                "amplitude_m_per_s2": spectrum_values.amplitude[keep],
            }
        ),
        "time_histories": pandas.DataFrame(
            {**labels, "time_s": run.evaluated_time_s[::every], "acceleration_m_per_s2": acceleration[::every]}
        ),
    }


@dataclass(frozen=True)
class CompareSettings:
    """Everything ``efclab compare`` computes.

    Attributes
    ----------
    conditions : (profile, speed km/h) pairs of the index table
    strategies : strategy names
    seed : irregularity (and noise) seed of the table, the same track for every strategy per condition
    evaluation : settings of each table run
    signals : what is kept for Figs. 18-19
    ramp : speed ramp settings, or None to skip it
    delay : delay study settings, or None to skip it
    table_seeds : seeds of the index table over several tracks (:func:`seed_table`: indices_by_seed.csv,
        indices_mean.csv, rankings.csv); () for none
    ramp_strategies, delay_strategies : of ``strategies``, those the speed ramp and the delay study run (the
        paper's Fig. 12 shows all but PDD, Fig. 13 the semi-active ones)
    controllers : tuned EFC settings (:class:`~efclab.simulate.tuned_controllers.TunedController`), each an extra
        column ``efc:<label>`` of the tables, the seed table, the spectra and the moving Sperling (not of the ramp
        and delay studies), on the same tracks
    """

    conditions: tuple[tuple[str, float], ...]
    strategies: tuple[str, ...]
    seed: int
    evaluation: EvaluationSettings
    signals: SignalSettings
    ramp: SpeedRampSettings | None
    delay: DelayStudySettings | None
    table_seeds: tuple[int, ...] = ()
    ramp_strategies: tuple[str, ...] = ("soft", "hard", "sh", "add", "shadd", "efc")
    delay_strategies: tuple[str, ...] = ("sh", "add", "shadd", "efc")
    controllers: tuple[TunedController, ...] = ()

    @classmethod
    def paper(
        cls, seed: int = 0, strategies: Sequence[str] = STRATEGY_ORDER, evaluation: EvaluationSettings | None = None
    ) -> CompareSettings:
        """The paper's work: 20 s evaluations, the 1000 s ramp, delays 0-100 ms in 10 ms steps over 100 s sweeps."""
        from efclab.simulate.evaluation_settings import PAPER_CONDITIONS

        return cls(
            PAPER_CONDITIONS,
            tuple(strategies),
            seed,
            evaluation if evaluation is not None else EvaluationSettings(),
            SignalSettings(),
            SpeedRampSettings(),
            DelayStudySettings(),
        )

    @classmethod
    def quick(
        cls, seed: int = 0, strategies: Sequence[str] = STRATEGY_ORDER, evaluation: EvaluationSettings | None = None
    ) -> CompareSettings:
        """Reduced: 10 s evaluations, the ramp 5x faster (200 s from 0 to 140 km/h), the delay study's trend at 0, 50
        and 100 ms over 20 s sweeps."""
        from efclab.simulate.evaluation_settings import PAPER_CONDITIONS

        evaluation = evaluation if evaluation is not None else EvaluationSettings()
        return cls(
            PAPER_CONDITIONS,
            tuple(strategies),
            seed,
            dataclasses.replace(evaluation, duration_s=10.0),
            SignalSettings(),
            SpeedRampSettings(paper_ramp_s=200.0, hold_s=10.0),
            DelayStudySettings(delays_ms=(0.0, 50.0, 100.0), sweep_s=20.0, hold_s=10.0),
        )

    def as_dict(self) -> dict[str, Any]:
        return {
            "conditions": [list(condition) for condition in self.conditions],
            "strategies": list(self.strategies),
            "seed": self.seed,
            "evaluation": self.evaluation.as_dict(),
            "signals": dataclasses.asdict(self.signals),
            "ramp": dataclasses.asdict(self.ramp) if self.ramp else None,
            "delay": dataclasses.asdict(self.delay) if self.delay else None,
            "table_seeds": list(self.table_seeds),
            "ramp_strategies": list(self.ramp_strategies),
            "delay_strategies": list(self.delay_strategies),
            "controllers": [controller.as_dict() for controller in self.controllers],
        }


@dataclass(frozen=True)
class CompareResult:
    """The tables and curves of ``efclab compare`` (each a DataFrame in its compare/*.csv format, or None)."""

    table: IndexTable
    moving_sperling: Any
    spectra: Any
    time_histories: Any
    speed_ramp: Any
    delay: Any
    seed_table: Any = None


def _table_run(
    profile: str,
    speed_km_per_h: float,
    name: str,
    seed: int,
    damper: DamperModel,
    settings: CompareSettings,
    controller: TunedController | None = None,
) -> tuple[Any, dict[str, Any]]:
    """One table run and its signals (module-level: runs in worker processes); a tuned ``controller`` runs EFC
    with its parameters under its own name."""
    from efclab.errors import EfclabError

    try:
        if controller is not None:
            run = run_tuned(controller, profile, speed_km_per_h, seed, damper, settings.evaluation)
        else:
            run = run_evaluation(profile, speed_km_per_h, name, None, seed, damper, settings.evaluation)
    except EfclabError as error:
        # Re-raised as a plain EfclabError: it crosses a process boundary intact (SimulationDivergedError's own
        # constructor does not survive unpickling) and names the run.
        raise EfclabError(f"{profile} {speed_km_per_h:g} km/h {name}: {error}") from None
    return run.indices, condition_signals(run, settings.signals)


def _study_run(kind: str, name: str, damper: DamperModel, settings: CompareSettings):
    """One strategy's speed ramp or delay study, a DataFrame (module-level: runs in worker processes)."""
    from efclab.errors import EfclabError

    try:
        if kind == "ramp":
            return speed_ramp([name], settings.ramp, damper, settings.evaluation, settings.seed)
        return delay_study([name], settings.delay, damper, settings.evaluation, settings.seed)
    except EfclabError as error:
        raise EfclabError(f"{kind} of {name}: {error}") from None


def run_compare(
    settings: CompareSettings,
    damper: DamperModel | None = None,
    progress: Callable[[str], None] | None = None,
    executor: Executor | None = None,
) -> CompareResult:
    """The index table with its signals, then the speed ramp and the delay study.

    With an ``executor`` (a process pool of :mod:`efclab.parallel`), every table run and every strategy's ramp and
    delay study is one task; results are read back in submission order, so they equal the serial ones.
    """
    import pandas

    damper = damper if damper is not None else load_damper(None)
    for profile, speed in settings.conditions:
        check_condition(profile, speed)
    for name in settings.strategies:
        check_strategy(name)
    table_tasks = [
        (profile, speed, name, None) for profile, speed in settings.conditions for name in settings.strategies
    ]
    table_tasks += [
        (profile, speed, controller.strategy, controller)
        for profile, speed in settings.conditions
        for controller in settings.controllers
    ]
    study_tasks = []
    if settings.ramp is not None:
        study_tasks += [("ramp", name) for name in settings.strategies if name in settings.ramp_strategies]
    if settings.delay is not None:
        study_tasks += [("delay", name) for name in settings.strategies if name in settings.delay_strategies]
    total = len(table_tasks) + len(study_tasks)
    done = 0

    def finished(what: str) -> None:
        nonlocal done
        done += 1
        if progress is not None:
            progress(f"{what} {done}/{total}")

    if executor is None:
        tables = []
        for profile, speed, name, controller in table_tasks:
            tables.append(_table_run(profile, speed, name, settings.seed, damper, settings, controller))
            finished("table")
        studies = []
        for kind, name in study_tasks:
            studies.append(_study_run(kind, name, damper, settings))
            finished(kind)
    else:
        # The long ramps and delay sweeps go first, so that the workers finish together.
        study_futures = [executor.submit(_study_run, kind, name, damper, settings) for kind, name in study_tasks]
        table_futures = [
            executor.submit(_table_run, profile, speed, name, settings.seed, damper, settings, controller)
            for profile, speed, name, controller in table_tasks
        ]
        tables = []
        for future in table_futures:
            tables.append(future.result())
            finished("table")
        studies = []
        for (kind, _), future in zip(study_tasks, study_futures, strict=True):
            studies.append(future.result())
            finished(kind)
    parts = {key: [signals[key] for _, signals in tables] for key in ("moving_sperling", "spectra", "time_histories")}
    frames = {
        kind: [frame for (k, _), frame in zip(study_tasks, studies, strict=True) if k == kind]
        for kind in ("ramp", "delay")
    }
    seeds_frame = None
    if settings.table_seeds:
        seeds_frame = seed_table(
            settings.conditions,
            settings.strategies,
            settings.table_seeds,
            damper,
            settings.evaluation,
            progress=(lambda count, _total: progress(f"seed table {count}/{_total}")) if progress else None,
            controllers=settings.controllers,
            executor=executor,
            known={settings.seed: [indices for indices, _ in tables]},  # the same runs, row for row
        )
    return CompareResult(
        table=IndexTable(tuple(indices for indices, _ in tables)),
        moving_sperling=pandas.concat(parts["moving_sperling"], ignore_index=True),
        spectra=pandas.concat(parts["spectra"], ignore_index=True),
        time_histories=pandas.concat(parts["time_histories"], ignore_index=True),
        speed_ramp=pandas.concat(frames["ramp"], ignore_index=True) if frames["ramp"] else None,
        delay=pandas.concat(frames["delay"], ignore_index=True) if frames["delay"] else None,
        seed_table=seeds_frame,
    )


INDEX_COLUMNS = ("sperling", "jerk_rms_m_per_s3", "deflection_rms_mm", "track_shift_force_max_kN")


def _seed_row(
    profile: str,
    speed_km_per_h: float,
    name: str,
    seed: int,
    damper: DamperModel,
    settings: EvaluationSettings | None,
    controller: TunedController | None,
):
    """One row of the seed table (module-level: runs in worker processes)."""
    if controller is not None:
        return run_tuned(controller, profile, speed_km_per_h, seed, damper, settings).indices
    return run_evaluation(profile, speed_km_per_h, name, None, seed, damper, settings).indices


def seed_table(
    conditions: Sequence[tuple[str, float]],
    strategies: Sequence[str],
    seeds: Sequence[int],
    damper: DamperModel | None = None,
    settings: EvaluationSettings | None = None,
    progress: Callable[[int, int], None] | None = None,
    controllers: Sequence[TunedController] = (),
    executor: Executor | None = None,
    known: Mapping[int, Sequence[EvaluationIndices]] | None = None,
):
    """The index table on each seed's track: one row per (seed, profile, speed, strategy) (indices_by_seed.csv).

    Every strategy of a seed and condition runs on the same track (common random numbers), so differences between
    strategies are not blurred by the track scatter between seeds. Tuned ``controllers`` add rows ``efc:<label>``.
    ``executor`` runs the rows (one task each; the table is the same, row for row, as in one process). ``known``:
    rows already computed, per seed in the table's order (compare's own table on its seed: not run again).
    """
    import pandas

    damper = damper if damper is not None else load_damper(None)
    seeds = tuple(int(seed) for seed in seeds)
    for profile, speed in conditions:
        check_condition(profile, speed)
    # per seed: the strategies condition by condition, then the tuned controllers condition by condition
    tasks = [
        (seed, [(profile, speed, name, None) for profile, speed in conditions for name in strategies]) for seed in seeds
    ]
    tasks = [
        (seed, rows + [(profile, speed, "efc", c) for profile, speed in conditions for c in controllers])
        for seed, rows in tasks
    ]
    known = dict(known or {})
    for seed, rows in tasks:
        if seed in known and len(known[seed]) != len(rows):
            raise ValueError(f"seed_table: {len(known[seed])} known rows for seed {seed}, its table has {len(rows)}")
    flat = [(seed, row) for seed, rows in tasks if seed not in known for row in rows]
    if executor is None:  # computed as they are read (the progress follows)
        computed = (_seed_row(p, s, n, seed, damper, settings, c) for seed, (p, s, n, c) in flat)
    else:
        futures = [executor.submit(_seed_row, p, s, n, seed, damper, settings, c) for seed, (p, s, n, c) in flat]
        computed = (future.result() for future in futures)

    def in_table_order():
        for seed, rows in tasks:
            yield from known[seed] if seed in known else (next(computed) for _ in rows)

    total = sum(len(rows) for _, rows in tasks)
    rows_done = []
    for outcome in in_table_order():
        rows_done.append(outcome)
        if progress is not None:
            progress(len(rows_done), total)
    frames, first = [], 0
    for seed, rows in tasks:
        frame = IndexTable(tuple(rows_done[first : first + len(rows)])).to_pandas()
        frame.insert(0, "seed", seed)
        frames.append(frame)
        first += len(rows)
    return pandas.concat(frames, ignore_index=True)


def seed_means(frame):
    """Mean and standard deviation over the seeds per (profile, speed, strategy), and the change of the means
    against soft in % (positive: better), as in Tables 2-4 (indices_mean.csv)."""
    import pandas

    keys = ["profile", "speed_km_per_h", "strategy"]
    grouped = frame.groupby(keys, sort=False)[list(INDEX_COLUMNS)]
    means = grouped.mean()
    deviations = grouped.std(ddof=1).add_suffix("_std")
    table = pandas.concat([means, deviations], axis=1).reset_index()
    for name in INDEX_COLUMNS:
        soft = table.loc[table["strategy"] == "soft"].set_index(["profile", "speed_km_per_h"])[name]
        conditions = zip(table["profile"], table["speed_km_per_h"], strict=True)
        reference = np.array([soft.get(condition, math.nan) for condition in conditions])
        table[f"{name}_change_percent"] = change_against_reference_percent(table[name].to_numpy(), reference)
    table["seeds"] = grouped.size().to_numpy()
    return table


def seed_rankings(frame):
    """How often each strategy is lowest (or highest) in an index over the runs (seed x condition) of a seed table
    (rankings.csv: criterion, strategy, runs, of_runs).

    Criteria: ``lowest <index>`` among all strategies of the table, ``lowest <index>, paper's strategies`` (no
    PDD), ``lowest jerk, paper's semi-active`` (SH, ADD, SH-ADD, EFC), ``highest deflection, paper's strategies``.
    """
    import pandas

    criteria: list[tuple[str, Sequence[str] | None, str, bool]] = []
    for name in INDEX_COLUMNS:
        criteria.append((f"lowest {name}", None, name, False))
        criteria.append((f"lowest {name}, paper's strategies", PAPER_STRATEGIES, name, False))
    criteria.append(("lowest jerk_rms_m_per_s3, paper's semi-active", PAPER_SEMI_ACTIVE, "jerk_rms_m_per_s3", False))
    criteria.append(("highest deflection_rms_mm, paper's strategies", PAPER_STRATEGIES, "deflection_rms_mm", True))
    rows = []
    runs = list(frame.groupby(["seed", "profile", "speed_km_per_h"], sort=False))
    for label, subset, name, highest in criteria:
        counts: dict[str, int] = {}
        counted = 0
        for _, run in runs:
            candidates = run if subset is None else run[run["strategy"].isin(subset)]
            if candidates.empty:
                continue
            index = candidates[name].idxmax() if highest else candidates[name].idxmin()
            winner = str(candidates.loc[index, "strategy"])
            counts[winner] = counts.get(winner, 0) + 1
            counted += 1
        for strategy, count in sorted(counts.items(), key=lambda item: -item[1]):
            rows.append({"criterion": label, "strategy": strategy, "runs": count, "of_runs": counted})
    return pandas.DataFrame(rows, columns=["criterion", "strategy", "runs", "of_runs"])


COMPARE_FILES = {
    "indices": "indices.csv",
    "moving_sperling": "moving_sperling.csv",
    "spectra": "spectra.csv",
    "time_histories": "time_histories.csv",
    "speed_ramp": "speed_ramp.csv",
    "delay": "delay.csv",
    "indices_by_seed": "indices_by_seed.csv",
    "indices_mean": "indices_mean.csv",
    "rankings": "rankings.csv",
    "paired_differences": "paired_differences.csv",
    "condition_rankings": "condition_rankings.csv",
}


def write_compare(result: CompareResult, folder, figures: bool = True) -> list:
    """Write ``folder``/indices.csv and the other compare/*.csv (the formats of efclab.reports.sections.compare),
    and with ``figures`` a PNG beside each; returns the written paths."""
    from pathlib import Path

    from efclab.fileio import write_csv_atomic

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    frames = {
        "indices": result.table.to_pandas(),
        "moving_sperling": result.moving_sperling,
        "spectra": result.spectra,
        "time_histories": result.time_histories,
        "speed_ramp": result.speed_ramp,
        "delay": result.delay,
        "indices_by_seed": result.seed_table,
        "indices_mean": None if result.seed_table is None else seed_means(result.seed_table),
        "rankings": None if result.seed_table is None else seed_rankings(result.seed_table),
        "paired_differences": None if result.seed_table is None else paired_differences(result.seed_table),
        "condition_rankings": None
        if result.seed_table is None
        else condition_rankings(result.seed_table, ranking_groups(list(result.seed_table["strategy"].unique()))),
    }
    written = []
    for key, frame in frames.items():
        if frame is None:
            continue
        path = folder / COMPARE_FILES[key]
        write_csv_atomic(path, frame)
        written.append(path)
    if figures:
        written += plot_compare(frames, folder)
    return written
