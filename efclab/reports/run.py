"""The main job, ``efclab run``: identify -> sweep -> evaluate -> tune -> export -> report, into one results folder.

An orchestrator over library functions (never the command line). Each stage looks for the library it needs
and is skipped with a log line when that library is not present, so the job works with what exists and grows
as the pipeline does. Every stage writes into the results folder laid out in docs/results.md; the manifest
and the PDF come last. A stage that fails is recorded (with its error) and the stages after it still run on
what exists; the report says what is absent.
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from efclab.errors import EfclabError, InputError

LOGGER = logging.getLogger(__name__)


@dataclass(frozen=True)
class Budgets:
    """How much work each stage does; ``QUICK`` for a first look (under 3 minutes on 2 cores), ``FULL`` otherwise.

    Attributes
    ----------
    sweep_frequencies_Hz : excitation frequencies of the half-vehicle sweep, Hz
    sweep_strategies : strategies of the sweep (default: all seven)
    sweep_betas : weighting coefficients of EFC's beta study (Fig. 6), s/m; empty: no beta study
    identify_starts : starts of the damper identification
    evaluation_duration_s : simulated time of each full-vehicle evaluation, s
    tune_budget : evaluations of the EFC tuning
    tune_starts : starts of the tuning
    grid : whether to evaluate the paper's 15 x 11 grid study
    """

    sweep_frequencies_Hz: tuple[float, ...]
    sweep_betas: tuple[float, ...]
    identify_starts: int
    evaluation_duration_s: float
    tune_budget: int
    tune_starts: int
    grid: bool
    sweep_strategies: tuple[str, ...] = ("soft", "hard", "sh", "add", "pdd", "shadd", "efc")

    def __post_init__(self) -> None:
        if not self.sweep_frequencies_Hz or min(self.sweep_frequencies_Hz) <= 0:
            raise ValueError("Budgets.sweep_frequencies_Hz must be positive frequencies")
        if self.identify_starts < 1 or self.tune_budget < 1 or self.tune_starts < 1:
            raise ValueError("Budgets: starts and budgets must be at least 1")
        if self.evaluation_duration_s <= 0:
            raise ValueError("Budgets.evaluation_duration_s must be positive")
        if not self.sweep_strategies:
            raise ValueError("Budgets.sweep_strategies must name at least one strategy")

    def as_dict(self) -> dict[str, Any]:
        return {
            "sweep_frequencies_Hz": [min(self.sweep_frequencies_Hz), max(self.sweep_frequencies_Hz)],
            "sweep_frequency_count": len(self.sweep_frequencies_Hz),
            "sweep_strategies": list(self.sweep_strategies),
            "sweep_betas": list(self.sweep_betas),
            "identify_starts": self.identify_starts,
            "evaluation_duration_s": self.evaluation_duration_s,
            "tune_budget": self.tune_budget,
            "tune_starts": self.tune_starts,
            "grid": self.grid,
        }


def _frequencies(first: float, last: float, step: float) -> tuple[float, ...]:
    count = int(round((last - first) / step)) + 1
    return tuple(round(first + index * step, 6) for index in range(count))


# The sweep: 0.1-10 Hz in 0.1 Hz steps. Quick: 0.2 Hz steps up to 5 Hz then 1 Hz steps (~30 points).
FULL = Budgets(
    sweep_frequencies_Hz=_frequencies(0.1, 10.0, 0.1),
    sweep_betas=(0.0, 5.0, 10.0, 20.0, 40.0),
    identify_starts=4,
    evaluation_duration_s=20.0,
    tune_budget=100,
    tune_starts=4,
    grid=True,
)
QUICK = Budgets(
    sweep_frequencies_Hz=_frequencies(0.2, 5.0, 0.2) + (6.0, 7.0, 8.0, 9.0, 10.0),
    sweep_betas=(),
    identify_starts=1,
    evaluation_duration_s=10.0,
    tune_budget=16,
    tune_starts=2,
    grid=False,
)


@dataclass(frozen=True)
class RunSettings:
    """Options of ``efclab run``: quick or full budgets, the seed of every random input, the progress bar."""

    quick: bool = False
    seed: int = 20240601
    progress: bool = True
    stages: tuple[str, ...] = ()  # only these stages (empty: all); for tests and reruns

    def __post_init__(self) -> None:
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"RunSettings.seed must be a non-negative integer, got {self.seed!r}")
        unknown = set(self.stages) - set(STAGE_NAMES)
        if unknown:
            raise ValueError(f"RunSettings.stages: unknown stage(s) {', '.join(sorted(unknown))}")

    @property
    def budgets(self) -> Budgets:
        return QUICK if self.quick else FULL


class StageUnavailable(EfclabError):
    """A stage's library is not present (yet); the stage is skipped, not failed."""


@dataclass
class RunContext:
    """What the stages share: the results folder, the settings, the inputs they read, the outputs so far."""

    directory: Path
    settings: RunSettings
    input_files: list[Path] = field(default_factory=list)
    outputs: dict[str, Any] = field(default_factory=dict)
    status: Callable[[str], None] = lambda text: None  # shows a stage's own progress beside the bar

    @property
    def workers(self) -> int:
        """Worker processes for the parallel stages: every CPU this process may use."""
        from efclab.parallel import available_cpus

        return available_cpus()

    @property
    def budgets(self) -> Budgets:
        return self.settings.budgets

    def path(self, relative: str) -> Path:
        path = self.directory / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        return path


@dataclass(frozen=True)
class StageOutcome:
    """How a stage ended: ``done``, ``skipped`` (library absent) or ``failed`` (with the error), and its wall time."""

    name: str
    status: str
    detail: str
    wall_time_s: float

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, "status": self.status, "detail": self.detail, "wall_time_s": self.wall_time_s}


@dataclass(frozen=True)
class RunOutcome:
    directory: Path
    stages: tuple[StageOutcome, ...]
    report: Path | None

    @property
    def failed(self) -> tuple[StageOutcome, ...]:
        return tuple(stage for stage in self.stages if stage.status == "failed")


def require(module_name: str, *attributes: str) -> Any:
    """Import ``module_name`` and check it offers ``attributes``; StageUnavailable when it does not (yet)."""
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        if error.name and (module_name == error.name or module_name.startswith(error.name + ".")):
            raise StageUnavailable(f"{module_name} not present yet") from None
        raise
    missing = [name for name in attributes if not hasattr(module, name)]
    if missing:
        raise StageUnavailable(f"{module_name} has no {', '.join(missing)} yet")
    return module


# --- the stages ---------------------------------------------------------------------------------------------
# Each takes the context, writes its results into the folder, and returns a one-line detail for the log.


def stage_identify(context: RunContext) -> str:
    """Identify the MR damper from the shipped sine and step tests -> identify/damper.json and the report's files.

    ``--quick`` does not fit (a joint Bouc-Wen fit takes minutes): it validates the shipped identified damper on
    the shipped tests instead. Either way the damper then drives the full-vehicle stages (compare, tune).
    """
    pipeline = require("efclab.identify.pipeline", "identify_damper", "IdentificationSettings", "shipped_tests")
    if context.settings.quick:
        return _shipped_damper(context, pipeline)
    import dataclasses

    from efclab.layout import IDENTIFY_DAMPER

    settings = pipeline.IdentificationSettings(seed=context.settings.seed)
    settings = dataclasses.replace(
        settings, hysteresis=dataclasses.replace(settings.hysteresis, starts=context.budgets.identify_starts)
    )
    context.status("Bouc-Wen and lag fits")
    result = pipeline.identify_damper(settings=settings, command="efclab run")
    damper_file = result.write(context.path(IDENTIFY_DAMPER))
    result.write_report_files(damper_file.parent)
    context.input_files += [Path(name) for name in result.input_files]
    context.outputs["damper_file"] = str(damper_file)
    fitted = [figure for figure in result.validation if figure.used_in_fit]
    held_out = [figure for figure in result.validation if not figure.used_in_fit]
    detail = f"{len(result.validation)} tests; fit % min {min(f.fit_percent for f in fitted):.1f} in the fit"
    if held_out:
        detail += f", {min(f.fit_percent for f in held_out):.1f} held out"
    return detail


def _shipped_damper(context: RunContext, pipeline: Any) -> str:
    """--quick: the shipped identified damper, simulated on the shipped tests for the report (no fit)."""
    mr_damper = require("efclab.models.damper.mr_damper", "load_damper_file", "default_damper_file")
    from efclab.fileio import write_text_atomic
    from efclab.identify.measurements import read_test_csv
    from efclab.layout import IDENTIFY_DAMPER
    from efclab.reports.identify_results import save_identification_results

    try:
        source = mr_damper.default_damper_file()
    except InputError:
        raise StageUnavailable("--quick uses the shipped identified damper, which is not shipped yet") from None
    fit_paths, validation_paths, step_paths = pipeline.shipped_tests()
    paths = [*fit_paths, *validation_paths, *step_paths]
    tests = [read_test_csv(path) for path in paths]
    model = mr_damper.load_damper_file(source)
    damper_file = context.path(IDENTIFY_DAMPER)
    write_text_atomic(damper_file, Path(source).read_text(encoding="utf-8"))
    fitted = {Path(path).stem for path in fit_paths}
    save_identification_results(context.directory, model, tests, fitted={t.name for t in tests if t.name in fitted})
    context.input_files += [Path(source), *map(Path, paths)]
    context.outputs["damper_file"] = str(damper_file)
    return f"shipped damper {Path(source).name} on {len(tests)} shipped tests (not re-identified: --quick)"


def write_csv(frame, path: Path) -> None:
    """A DataFrame to CSV atomically (NaN as an empty cell, full float precision)."""
    from efclab.fileio import atomic_path

    with atomic_path(path) as temporary:
        frame.to_csv(temporary, index=False, float_format="%.10g")


def stage_sweep(context: RunContext) -> str:
    """The half-vehicle frequency sweep of all seven strategies -> sweep/sweep.csv (+ beta study)."""
    sweep = require("efclab.simulate.sweep", "run_sweep", "SweepSettings", "beta_study")
    from efclab.fileio import data_file
    from efclab.layout import SWEEP_BETA_STUDY, SWEEP_TABLE

    budgets = context.budgets
    settings = sweep.SweepSettings(frequencies_Hz=budgets.sweep_frequencies_Hz, workers=context.workers)
    context.input_files += [data_file("vehicle", "half_vehicle.toml"), data_file("damper", "ideal_damper.toml")]
    strategies = budgets.sweep_strategies
    result = sweep.run_sweep(strategies, settings, progress=lambda done, total: context.status(f"sweep {done}/{total}"))
    write_csv(result.to_pandas(), context.path(SWEEP_TABLE))
    context.outputs["sweep"] = result.summary()
    detail = (
        f"{len(result.points)} points ({len(strategies)} strategies x {len(settings.frequencies_Hz)} "
        f"frequencies), {result.real_time_factor:.0f}x real time"
    )
    if budgets.sweep_betas:
        context.status("beta study")
        frame, _ = sweep.beta_study(budgets.sweep_betas, settings)
        write_csv(frame, context.path(SWEEP_BETA_STUDY))
        detail += f"; beta study at {len(budgets.sweep_betas)} betas"
    return detail


# What compare/ keeps of each evaluation's front-floor acceleration (docs/results.md).
HISTORY_RATE_HZ = 200.0  # time histories resampled for the CSV (the 30 Hz content stays visible)
HISTORY_LENGTH_S = 10.0  # the first seconds of the evaluation window
SPECTRUM_MAX_HZ = 20.0
MOVING_WINDOW_S = 4.0  # paper Fig. 18b
MOVING_STEP_S = 0.5


@dataclass(frozen=True)
class _CompareTask:
    profile: str
    speed_km_per_h: float
    strategy: str
    seed: int
    damper_file: str | None
    duration_s: float


def _compare_task(task: _CompareTask) -> dict[str, Any]:
    """One full-vehicle evaluation, reduced to what compare/ stores (module-level: runs in worker processes)."""
    import dataclasses

    from efclab.metrics.spectra import amplitude_spectrum
    from efclab.metrics.sperling import moving_sperling
    from efclab.simulate import evaluation

    settings = dataclasses.replace(evaluation.EvaluationSettings(), duration_s=task.duration_s)
    try:
        run = evaluation.run_evaluation(
            task.profile, task.speed_km_per_h, task.strategy, None, task.seed, task.damper_file, settings
        )
    except EfclabError as error:
        # Re-raised as a plain EfclabError: it crosses the process boundary intact (SimulationDivergedError's
        # own constructor does not survive unpickling) and names the run.
        raise EfclabError(f"{task.profile} {task.speed_km_per_h:g} km/h {task.strategy}: {error}") from None
    rate = 1.0 / settings.control_step_s
    acceleration = run.evaluated(evaluation.FRONT_FLOOR_ACCELERATION)
    time = run.evaluated_time_s
    moving = moving_sperling(acceleration, rate, window_s=MOVING_WINDOW_S, step_s=MOVING_STEP_S)
    spectrum = amplitude_spectrum(acceleration, rate)
    keep = (spectrum.frequency_Hz > 0) & (spectrum.frequency_Hz <= SPECTRUM_MAX_HZ)
    every = max(1, int(round(rate / HISTORY_RATE_HZ)))
    shown = time < HISTORY_LENGTH_S
    return {
        "indices": run.indices,
        "moving": (moving.centre_time_s, moving.sperling),
        "spectrum": (spectrum.frequency_Hz[keep], spectrum.amplitude[keep]),
        "history": (time[shown][::every], acceleration[shown][::every]),
    }


# The strategies the paper shows in the speed ramp (Fig. 12) and the delay study (Fig. 13; semi-active only).
RAMP_STRATEGIES = ("soft", "hard", "sh", "add", "shadd", "efc")
DELAY_STRATEGIES = ("sh", "add", "shadd", "efc")
QUICK_DELAYS_MS = (0.0, 50.0, 100.0)  # --quick: the trend at three delays instead of eleven


@dataclass(frozen=True)
class _ExperimentTask:
    kind: str  # "ramp" (Fig. 12) or "delay" (Fig. 13)
    strategy: str
    seed: int
    damper_file: str | None
    quick: bool


def _experiment_task(task: _ExperimentTask):
    """One strategy's speed ramp or delay study (module-level: runs in worker processes); a DataFrame."""
    import dataclasses

    from efclab.simulate import evaluation, experiments

    settings = (experiments.CompareSettings.quick if task.quick else experiments.CompareSettings.paper)(task.seed)
    if task.quick:
        settings = dataclasses.replace(settings, delay=dataclasses.replace(settings.delay, delays_ms=QUICK_DELAYS_MS))
    damper = evaluation.load_damper(task.damper_file)
    try:
        if task.kind == "ramp":
            return experiments.speed_ramp([task.strategy], settings.ramp, damper, settings.evaluation, task.seed)
        return experiments.delay_study([task.strategy], settings.delay, damper, settings.evaluation, task.seed)
    except EfclabError as error:
        raise EfclabError(f"{task.kind} of {task.strategy}: {error}") from None


def stage_compare(context: RunContext) -> str:
    """Full-vehicle evaluation of the four conditions x seven strategies -> compare/*.csv (Tables 2-4, Figs. 18-19)."""
    evaluation = require(
        "efclab.simulate.evaluation", "run_evaluation", "IndexTable", "PAPER_CONDITIONS", "STRATEGY_ORDER"
    )
    import pandas

    from efclab.fileio import data_file
    from efclab.layout import (
        COMPARE_DELAY,
        COMPARE_INDICES,
        COMPARE_MOVING_SPERLING,
        COMPARE_SPECTRA,
        COMPARE_SPEED_RAMP,
        COMPARE_TIME_HISTORIES,
    )
    from efclab.parallel import process_pool

    damper = context.outputs.get("damper_file")
    tasks = [
        _CompareTask(
            profile, float(speed), strategy, context.settings.seed, damper, context.budgets.evaluation_duration_s
        )
        for profile, speed in evaluation.PAPER_CONDITIONS
        for strategy in evaluation.STRATEGY_ORDER
    ]
    if damper is not None:
        context.input_files.append(Path(damper))
    for parts in (("vehicle", "full_vehicle.toml"), ("track", "calibrated_track.toml")):
        try:
            context.input_files.append(data_file(*parts))
        except InputError:
            LOGGER.info("compare: shipped file %s not found, not listed in the manifest", "/".join(parts))
    experiments = []
    try:
        require("efclab.simulate.experiments", "speed_ramp", "delay_study", "CompareSettings")
        quick = context.settings.quick
        experiments = [
            _ExperimentTask("ramp", name, context.settings.seed, damper, quick)
            for name in RAMP_STRATEGIES
            if name in tasks_strategies(tasks)
        ]
        experiments += [
            _ExperimentTask("delay", name, context.settings.seed, damper, quick)
            for name in DELAY_STRATEGIES
            if name in tasks_strategies(tasks)
        ]
    except StageUnavailable as reason:
        LOGGER.warning("compare: no speed ramp or delay study (%s)", reason)
    total = len(tasks) + len(experiments)
    done = 0

    def finished() -> None:
        nonlocal done
        done += 1
        context.status(f"run {done}/{total}")

    results: list[dict[str, Any]] = []
    experiment_frames: dict[str, list] = {"ramp": [], "delay": []}
    if context.workers == 1:
        for task in tasks:
            results.append(_compare_task(task))
            finished()
        for experiment in experiments:
            experiment_frames[experiment.kind].append(_experiment_task(experiment))
            finished()
    else:
        # Each run compiles its closed loop once (disk-cached); the long ramps and delay sweeps go first so the two
        # processes finish together.
        with process_pool(context.workers) as pool:
            experiment_futures = [pool.submit(_experiment_task, experiment) for experiment in experiments]
            table_futures = [pool.submit(_compare_task, task) for task in tasks]
            for future in table_futures:
                results.append(future.result())
                finished()
            for experiment, future in zip(experiments, experiment_futures, strict=True):
                experiment_frames[experiment.kind].append(future.result())
                finished()
    table = evaluation.IndexTable(tuple(result["indices"] for result in results))
    write_csv(table.to_pandas(), context.path(COMPARE_INDICES))
    key = ["profile", "speed_km_per_h", "strategy"]
    for relative, name, columns in (
        (COMPARE_MOVING_SPERLING, "moving", ["time_s", "sperling"]),
        (COMPARE_SPECTRA, "spectrum", ["frequency_Hz", "amplitude_m_per_s2"]),
        (COMPARE_TIME_HISTORIES, "history", ["time_s", "acceleration_m_per_s2"]),
    ):
        frames = []
        for task, result in zip(tasks, results, strict=True):
            x, y = result[name]
            frame = pandas.DataFrame({columns[0]: x, columns[1]: y})
            frame.insert(0, "strategy", task.strategy)
            frame.insert(0, "speed_km_per_h", task.speed_km_per_h)
            frame.insert(0, "profile", task.profile)
            frames.append(frame)
        write_csv(pandas.concat(frames, ignore_index=True)[key + columns], context.path(relative))
    for kind, relative in (("ramp", COMPARE_SPEED_RAMP), ("delay", COMPARE_DELAY)):
        if experiment_frames[kind]:
            write_csv(pandas.concat(experiment_frames[kind], ignore_index=True), context.path(relative))
    soft = {(row.profile, row.speed_km_per_h): row.sperling for row in table.rows if row.strategy == "soft"}
    changes = []
    for row in table.rows:
        reference = soft.get((row.profile, row.speed_km_per_h))
        if row.strategy == "efc" and reference:
            changes.append(
                f"{row.profile} {row.speed_km_per_h:g} km/h {100 * (reference - row.sperling) / reference:+.1f} %"
            )
    extra = f", speed ramp and delay study ({len(experiments)} runs)" if experiments else ""
    return (
        f"{len(tasks)} evaluations of {context.budgets.evaluation_duration_s:g} s{extra}; EFC's Sperling against "
        "soft: " + ", ".join(changes)
    )


def tasks_strategies(tasks) -> list[str]:
    """The strategies of the table tasks, in order, once each."""
    return list(dict.fromkeys(task.strategy for task in tasks))


def _objective_options(function: Callable[..., Any], context: RunContext) -> dict[str, Any]:
    """Options of the full-vehicle objective that the budgets set, where its signature offers them."""
    import inspect

    accepted = inspect.signature(function).parameters
    options: dict[str, Any] = {}
    if "duration_s" in accepted:
        options["duration_s"] = context.budgets.evaluation_duration_s
    return options


def stage_tune(context: RunContext) -> str:
    """Multi-start tuning of EFC on L_tos, both profiles (and the grid study in a full run) -> tune/."""
    full_vehicle = require("efclab.tune.full_vehicle", "full_vehicle_objective")
    from efclab.export.config import write_controller_config
    from efclab.layout import TUNE_CONFIG, TUNE_EVALUATIONS, TUNE_GRID, TUNE_RESULT
    from efclab.parallel import open_executor
    from efclab.tune.grid import GridSettings, run_grid
    from efclab.tune.objective import prepared
    from efclab.tune.optimise import OptimiserSettings, optimise, recheck_on_fresh_seeds

    budgets, seed = context.budgets, context.settings.seed
    damper = context.outputs.get("damper_file")
    objective = full_vehicle.full_vehicle_objective(
        profiles=("lm", "worn"),
        damper_file=damper,
        seed=seed,
        **_objective_options(full_vehicle.full_vehicle_objective, context),
    )
    settings = OptimiserSettings(budget=budgets.tune_budget, starts=budgets.tune_starts, seed=seed)
    counter = {"done": 0}

    def progress(finished: int, what: str, total: int) -> None:
        counter["done"] += finished
        context.status(f"{what} {counter['done']}/{total}")

    with open_executor(context.workers, None) as executor:
        objective = prepared(objective, executor)
        result = optimise(objective, settings, executor, lambda n: progress(n, "evaluation", settings.budget))
        if not context.settings.quick and result.best_point is not None and hasattr(objective, "with_seed"):
            context.status("re-check on fresh seeds")
            result = recheck_on_fresh_seeds(objective, result, [seed + 1, seed + 2], executor)
        detail_grid = ""
        if budgets.grid:
            grid_settings = GridSettings.paper()
            counter["done"] = 0
            total = grid_settings.shape[0] * grid_settings.shape[1]
            study = run_grid(objective, grid_settings, executor, lambda n: progress(n, "grid point", total))
            study.save(context.path(TUNE_GRID))
            detail_grid = f"; grid of {total} points, best L_tos {study.best('L_tos')['L_tos']:.4f}"
    result.save(context.path(TUNE_RESULT), context.path(TUNE_EVALUATIONS))
    if damper is not None:
        context.input_files.append(Path(damper))
    best = result.best_summary()
    if best is None:
        raise EfclabError(f"every one of the {result.evaluations} tuning evaluations failed")
    write_controller_config(context.path(TUNE_CONFIG), result=result, objective=objective, damper_file=damper)
    context.outputs["controller_config"] = context.path(TUNE_CONFIG)
    return (
        f"best L_tos {best['L_tos']:.4f} at c_sky {best['c_sky_Ns_per_m']:.4g} N s/m, alpha {best['alpha']:.3f}, "
        f"beta {best['beta']:.2f} s/m ({result.evaluations} evaluations){detail_grid}"
    )


def stage_export(context: RunContext) -> str:
    """C code of the tuned controller's 1 ms step -> tune/c/ (the config tune/efc.toml is written by tune)."""
    export = require("efclab.export.c_code", "generate_c_code")
    from efclab.layout import TUNE_C_CODE

    config = context.outputs.get("controller_config")
    if config is None:
        raise StageUnavailable("no tuned controller config (the tune stage did not run)")
    written = export.generate_c_code(config, context.directory / TUNE_C_CODE)
    return f"{len(written)} C files in {TUNE_C_CODE}/"


def stage_report(context: RunContext) -> str:
    """The PDF of everything saved so far -> report.pdf."""
    from efclab.layout import REPORT
    from efclab.reports.document import build_report
    from efclab.reports.results import MissingResultsError

    try:
        summary = build_report(context.directory, context.directory / REPORT, ["all"])
    except MissingResultsError as error:
        raise StageUnavailable(f"nothing to report yet ({error})") from None
    context.outputs["report"] = summary.path
    absent = f"; absent: {', '.join(summary.absent)}" if summary.absent else ""
    return f"{summary.page_count} pages ({', '.join(summary.included)}{absent})"


STAGES: tuple[tuple[str, Callable[[RunContext], str]], ...] = (
    ("identify", stage_identify),
    ("sweep", stage_sweep),
    ("compare", stage_compare),
    ("tune", stage_tune),
    ("export", stage_export),
    ("report", stage_report),
)
STAGE_NAMES = tuple(name for name, _ in STAGES)


def run_main_job(directory: str | Path, settings: RunSettings | None = None) -> RunOutcome:
    """Run the main job into ``directory`` (created if needed) and return how each stage ended.

    The manifest (command, settings, budgets, seed, versions, input-file hashes, stage outcomes) is written
    before the report, so the report's title page shows it, and rewritten at the end with the report's outcome.
    """
    from tqdm import tqdm
    from tqdm.contrib.logging import logging_redirect_tqdm

    from efclab.fileio import manifest, write_json_atomic
    from efclab.layout import MANIFEST

    settings = settings or RunSettings()
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise InputError(f"{directory}: exists and is not a folder")
    directory.mkdir(parents=True, exist_ok=True)
    context = RunContext(directory=directory, settings=settings)
    selected = [(name, stage) for name, stage in STAGES if not settings.stages or name in settings.stages]
    outcomes: list[StageOutcome] = []

    def write_manifest() -> None:
        run_settings = {
            "quick": settings.quick,
            "budgets": settings.budgets.as_dict(),
            "stages": [outcome.as_dict() for outcome in outcomes],
        }
        command = "efclab run" + (" --quick" if settings.quick else "")
        unique_inputs = list(dict.fromkeys(context.input_files))
        write_json_atomic(directory / MANIFEST, manifest(command, run_settings, unique_inputs, seed=settings.seed))

    progress = tqdm(
        total=len(selected), desc="efclab run", unit="stage", file=sys.stderr, disable=not settings.progress
    )
    # Log lines go through tqdm.write while the bar is shown, so they do not tear it.
    redirect = logging_redirect_tqdm() if settings.progress else contextlib.nullcontext()
    with progress, redirect:
        for name, stage in selected:
            progress.set_postfix_str(name)
            context.status = lambda text, name=name: progress.set_postfix_str(f"{name}: {text}")
            if name == "report":
                write_manifest()
            started = time.perf_counter()
            try:
                detail = stage(context)
                status = "done"
                LOGGER.info("stage %s done: %s", name, detail)
            except StageUnavailable as reason:
                status, detail = "skipped", str(reason)
                LOGGER.warning("stage %s skipped: %s", name, reason)
            except (EfclabError, ValueError, RuntimeError, OSError, KeyError) as error:
                status, detail = "failed", f"{type(error).__name__}: {error}"
                LOGGER.error("stage %s failed: %s", name, detail)
            outcomes.append(StageOutcome(name, status, detail, time.perf_counter() - started))
            progress.update(1)
    write_manifest()
    report = context.outputs.get("report")
    return RunOutcome(directory=directory, stages=tuple(outcomes), report=report)
