"""The main job, ``efclab run``: identify -> sweep -> tune -> compare -> export -> report, into one results folder.

Each stage is a few lines that call the library functions the verbs call (``efclab identify``, ``sweep``,
``compare``, ``tune``, ``export``, ``report``) with the run's budgets, and write the files of the results folder
(docs/results.md, names in :mod:`efclab.layout`). No stage computes anything a verb does not. A stage that fails
is recorded with its error and the later stages run on what exists; the report says what is absent. The manifest
is written before the report (so the title page shows it) and again at the end.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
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
    """How much work each stage does; ``QUICK`` for a first look, ``FULL`` otherwise.

    Attributes
    ----------
    sweep_frequencies_Hz : excitation frequencies of the half-vehicle sweep, Hz
    sweep_betas : weighting coefficients of EFC's beta study (Fig. 6), s/m; empty: no beta study
    identify_starts : starts of the damper identification; 0: use the shipped identified damper (no fit)
    quick_compare : the compare stage with ``CompareSettings.quick`` (10 s runs, shorter ramp and delay study)
        instead of ``CompareSettings.paper`` (20 s runs, the paper's ramp and delay study)
    tune_budget : evaluations of the EFC tuning
    tune_starts : starts of the tuning
    tune_recheck_seeds : fresh irregularity seeds the winner is re-checked on
    grid : whether to evaluate the paper's 15 x 11 grid study
    table_seeds : irregularity seeds of the compare stage's index tables (means, paired 95 % intervals against
        soft, rankings marked unresolved where the intervals overlap); 0: the run's seed only
    sweep_strategies : strategies of the sweep (default: all seven)
    """

    sweep_frequencies_Hz: tuple[float, ...]
    sweep_betas: tuple[float, ...]
    identify_starts: int
    quick_compare: bool
    tune_budget: int
    tune_starts: int
    tune_recheck_seeds: int
    grid: bool
    table_seeds: int
    sweep_strategies: tuple[str, ...] = ("soft", "hard", "sh", "add", "pdd", "shadd", "efc")

    def __post_init__(self) -> None:
        if not self.sweep_frequencies_Hz or min(self.sweep_frequencies_Hz) <= 0:
            raise ValueError("Budgets.sweep_frequencies_Hz must be positive frequencies")
        if (
            min(self.identify_starts, self.tune_recheck_seeds, self.table_seeds) < 0
            or min(self.tune_budget, self.tune_starts) < 1
        ):
            raise ValueError("Budgets: budgets and tuning starts must be at least 1, starts and seeds at least 0")
        if not self.sweep_strategies:
            raise ValueError("Budgets.sweep_strategies must name at least one strategy")

    @property
    def evaluation_duration_s(self) -> float:
        """Simulated time of each full-vehicle evaluation (compare and tune), s."""
        return 10.0 if self.quick_compare else 20.0

    def as_dict(self) -> dict[str, Any]:
        return {
            "sweep_frequencies_Hz": [min(self.sweep_frequencies_Hz), max(self.sweep_frequencies_Hz)],
            "sweep_frequency_count": len(self.sweep_frequencies_Hz),
            "sweep_strategies": list(self.sweep_strategies),
            "sweep_betas": list(self.sweep_betas),
            "identify_starts": self.identify_starts,
            "evaluation_duration_s": self.evaluation_duration_s,
            "quick_compare": self.quick_compare,
            "tune_budget": self.tune_budget,
            "tune_starts": self.tune_starts,
            "tune_recheck_seeds": self.tune_recheck_seeds,
            "grid": self.grid,
            "table_seeds": self.table_seeds,
        }


def _frequencies(first: float, last: float, step: float) -> tuple[float, ...]:
    count = int(round((last - first) / step)) + 1
    return tuple(round(first + index * step, 6) for index in range(count))


# The full sweep: 0.1-10 Hz in 0.1 Hz steps. Quick: 0.2 Hz steps up to 5 Hz then 1 Hz steps (30 points).
FULL = Budgets(
    sweep_frequencies_Hz=_frequencies(0.1, 10.0, 0.1),
    sweep_betas=(0.0, 5.0, 10.0, 20.0, 40.0),
    # HysteresisFitSettings.starts, the identify default (the data-based start and one drawn from the run's seed)
    identify_starts=2,
    quick_compare=False,
    tune_budget=100,
    tune_starts=4,
    tune_recheck_seeds=2,
    grid=True,
    table_seeds=8,
)
QUICK = Budgets(
    sweep_frequencies_Hz=_frequencies(0.2, 5.0, 0.2) + (6.0, 7.0, 8.0, 9.0, 10.0),
    sweep_betas=(),
    identify_starts=0,
    quick_compare=True,
    tune_budget=16,
    tune_starts=2,
    tune_recheck_seeds=0,
    grid=False,
    table_seeds=3,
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


class StageSkipped(EfclabError):
    """A stage has nothing to work on (e.g. export without a tuned config); skipped, not failed."""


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
        """A file of the results folder (its sub-folder created)."""
        path = self.directory / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        return path

    @property
    def damper_file(self) -> str | None:
        return self.outputs.get("damper_file")


@dataclass(frozen=True)
class StageOutcome:
    """How a stage ended: ``done``, ``skipped`` or ``failed`` (with the error), and its wall time."""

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


# --- the stages ---------------------------------------------------------------------------------------------
# Each takes the context, writes its results into the folder, and returns a one-line detail for the log.


def stage_identify(context: RunContext) -> str:
    """``efclab identify`` on the shipped sine and step tests -> identify/ (damper file and the report's files).

    With no identification starts (``--quick``) the shipped identified damper is validated on the shipped tests
    instead of refitted. Either way that damper drives the full-vehicle stages.
    """
    from efclab.identify.pipeline import IdentificationSettings, identify_damper
    from efclab.layout import IDENTIFY_DAMPER

    if context.budgets.identify_starts == 0:
        return _shipped_damper(context)
    settings = IdentificationSettings(seed=context.settings.seed)
    settings = dataclasses.replace(
        settings, hysteresis=dataclasses.replace(settings.hysteresis, starts=context.budgets.identify_starts)
    )
    context.status("Bouc-Wen and lag fits")
    result = identify_damper(settings=settings, command="efclab run", workers=context.workers)
    damper_file = result.write(context.path(IDENTIFY_DAMPER))
    result.write_report_files(damper_file.parent)
    context.input_files += [Path(name) for name in result.input_files]
    context.outputs["damper_file"] = str(damper_file)
    worst = min(figure.fit_percent for figure in result.validation)
    return f"identified from the shipped tests; {len(result.validation)} tests, worst fit {worst:.1f} %"


def _shipped_damper(context: RunContext) -> str:
    """--quick: the shipped identified damper, validated on the shipped tests for the report (no fit)."""
    from efclab.fileio import write_text_atomic
    from efclab.identify.measurements import read_test_csv
    from efclab.identify.pipeline import shipped_tests
    from efclab.identify.results import save_identification_results
    from efclab.layout import IDENTIFY_DAMPER
    from efclab.models.damper.mr_damper import default_damper_file, load_damper_file

    source = default_damper_file()
    fit_paths, validation_paths, step_paths = shipped_tests()
    paths = [*fit_paths, *validation_paths, *step_paths]
    tests = [read_test_csv(path) for path in paths]
    damper_file = context.path(IDENTIFY_DAMPER)
    write_text_atomic(damper_file, Path(source).read_text(encoding="utf-8"))
    fitted = {Path(path).stem for path in fit_paths}
    save_identification_results(
        context.directory, load_damper_file(source), tests, fitted={t.name for t in tests if t.name in fitted}
    )
    context.input_files += [Path(source), *map(Path, paths)]
    context.outputs["damper_file"] = str(damper_file)
    return f"shipped damper {Path(source).name} on {len(tests)} shipped tests (not refitted: --quick)"


def stage_sweep(context: RunContext) -> str:
    """``efclab sweep`` of the sweep strategies (and the beta study of a full run) -> sweep/."""
    from efclab.fileio import data_file
    from efclab.layout import SWEEP_BETA_STUDY, SWEEP_TABLE
    from efclab.simulate.sweep import SweepSettings, beta_study, run_sweep, write_sweep_csv

    budgets = context.budgets
    settings = SweepSettings(frequencies_Hz=budgets.sweep_frequencies_Hz, workers=context.workers)
    context.input_files += [data_file("vehicle", "half_vehicle.toml"), data_file("damper", "ideal_damper.toml")]
    result = run_sweep(
        budgets.sweep_strategies, settings, progress=lambda done, total: context.status(f"sweep {done}/{total}")
    )
    write_sweep_csv(result.to_pandas(), context.path(SWEEP_TABLE))
    detail = f"{len(result.points)} points, {result.real_time_factor:.0f}x real time"
    if budgets.sweep_betas:
        context.status("beta study")
        frame, _ = beta_study(budgets.sweep_betas, settings)
        write_sweep_csv(frame, context.path(SWEEP_BETA_STUDY))
        detail += f"; beta study at {len(budgets.sweep_betas)} betas"
    return detail


def stage_tune(context: RunContext) -> str:
    """``efclab tune`` on both profiles (and ``efclab grid`` in a full run) -> tune/."""
    from efclab.layout import TUNE_CONFIG, TUNE_GRID
    from efclab.parallel import open_executor
    from efclab.tune.full_vehicle import full_vehicle_objective
    from efclab.tune.grid import GridSettings, run_grid
    from efclab.tune.objective import prepared
    from efclab.tune.optimise import OptimiserSettings
    from efclab.tune.tuning import tune_and_save

    budgets, seed = context.budgets, context.settings.seed
    objective = full_vehicle_objective(
        profiles=("lm", "worn"),
        damper_file=context.damper_file,
        seed=seed,
        duration_s=budgets.evaluation_duration_s,
    )
    settings = OptimiserSettings(budget=budgets.tune_budget, starts=budgets.tune_starts, seed=seed)
    recheck = [seed + offset for offset in range(1, budgets.tune_recheck_seeds + 1)]
    detail = ""
    counter = {"done": 0}

    def tune_progress(finished: int) -> None:
        counter["done"] += finished
        context.status(f"evaluation {counter['done']}/{settings.budget}")

    with open_executor(context.workers) as executor:
        objective = prepared(objective, executor)
        result = tune_and_save(
            objective,
            settings,
            executor,
            context.path(TUNE_CONFIG),
            progress=tune_progress,
            recheck_seeds=recheck,
            damper_file=context.damper_file,
        )
        if budgets.grid:
            grid_settings = GridSettings.paper()
            total = grid_settings.shape[0] * grid_settings.shape[1]
            counter["done"] = 0

            def grid_progress(finished: int) -> None:
                counter["done"] += finished
                context.status(f"grid point {counter['done']}/{total}")

            study = run_grid(objective, grid_settings, executor, grid_progress)
            study.save(context.path(TUNE_GRID))
            detail = f"; grid of {total} points, best L_tos {study.best('L_tos')['L_tos']:.4f}"
    if context.damper_file is not None:
        context.input_files.append(Path(context.damper_file))
    context.outputs["controller_config"] = context.path(TUNE_CONFIG)
    best = result.best_summary()
    return (
        f"best L_tos {best['L_tos']:.4f} at c_sky {best['c_sky_Ns_per_m']:.4g} N s/m, alpha {best['alpha']:.3f}, "
        f"beta {best['beta']:.2f} s/m ({result.evaluations} evaluations){detail}"
    )


def stage_compare(context: RunContext) -> str:
    """``efclab compare [--quick] --table-seeds N --controller tuned=tune/efc.toml`` -> compare/ (Tables 2-4 with
    the run's tuned EFC beside the paper's, paired intervals over the seeds, Figs. 12, 13, 18, 19)."""
    from efclab.fileio import data_file
    from efclab.layout import COMPARE_FOLDER
    from efclab.parallel import open_executor
    from efclab.simulate.compare import CompareSettings, run_compare, write_compare
    from efclab.simulate.damper_choice import load_damper
    from efclab.simulate.tuned_controllers import read_tuned_controller

    settings = (CompareSettings.quick if context.budgets.quick_compare else CompareSettings.paper)(
        context.settings.seed
    )
    tuned = context.outputs.get("controller_config")
    settings = dataclasses.replace(
        settings,
        table_seeds=tuple(range(context.budgets.table_seeds)),
        controllers=(read_tuned_controller(f"tuned={tuned}"),) if tuned is not None else (),
    )
    damper = load_damper(context.damper_file)
    context.input_files += [data_file("vehicle", "full_vehicle.toml"), data_file("track", "calibrated_track.toml")]
    with open_executor(context.workers) as executor:
        result = run_compare(settings, damper, progress=context.status, executor=executor)
    write_compare(result, context.directory / COMPARE_FOLDER, figures=False)
    changes = [
        f"{row.profile} {row.speed_km_per_h:g} km/h {row.strategy} "
        f"{result.table.change_against_soft(row, 'sperling'):+.1f} %"
        for row in result.table.rows
        if row.strategy.startswith("efc")
    ]
    seeds = f", {len(settings.table_seeds)} table seeds" if settings.table_seeds else ""
    return f"{len(result.table.rows)} evaluations{seeds}; Sperling below soft: {', '.join(changes)}"


def stage_export(context: RunContext) -> str:
    """``efclab export`` of the tuned config -> tune/c/ (the config tune/efc.toml is written by tune)."""
    from efclab.export.c_code import generate_c_code
    from efclab.layout import TUNE_C_CODE

    config = context.outputs.get("controller_config")
    if config is None:
        raise StageSkipped("no tuned controller config (the tune stage did not run)")
    written = generate_c_code(config, context.directory / TUNE_C_CODE)
    return f"{len(written)} C files in {TUNE_C_CODE}/"


def stage_report(context: RunContext) -> str:
    """``efclab report all`` of everything saved so far -> report.pdf."""
    from efclab.layout import REPORT
    from efclab.reports.document import build_report
    from efclab.reports.results import MissingResultsError

    try:
        summary = build_report(context.directory, context.directory / REPORT, ["all"])
    except MissingResultsError as error:
        raise StageSkipped(f"nothing to report yet ({error})") from None
    context.outputs["report"] = summary.path
    absent = f"; absent: {', '.join(summary.absent)}" if summary.absent else ""
    return f"{summary.page_count} pages ({', '.join(summary.included)}{absent})"


STAGES: tuple[tuple[str, Callable[[RunContext], str]], ...] = (
    ("identify", stage_identify),
    ("sweep", stage_sweep),
    ("tune", stage_tune),
    ("compare", stage_compare),
    ("export", stage_export),
    ("report", stage_report),
)
STAGE_NAMES = tuple(name for name, _ in STAGES)


def _prepare_folder(directory: Path, command: str, seed: int, partial: bool, replace: bool) -> dict[str, Any]:
    """Make ``directory`` hold this run only (docs/results.md, "The manifest").

    A folder holding another run (another command or seed, or results without a run manifest) is refused unless
    ``replace`` (``--force``); then, as for a full rerun of the same run, the results entries are removed first, so
    no file of the earlier run survives beside the new ones. A partial rerun (``stages``) of the same run keeps the
    other stages' results; returns the earlier manifest's stage records for them.
    """
    import shutil

    from efclab.fileio import read_json_file
    from efclab.layout import COMPARE_FOLDER, IDENTIFY_FOLDER, MANIFEST, REPORT, SWEEP_FOLDER, TUNE_FOLDER

    if directory.exists() and not directory.is_dir():
        raise InputError(f"{directory}: exists and is not a folder")
    held = [directory / name for name in (IDENTIFY_FOLDER, SWEEP_FOLDER, COMPARE_FOLDER, TUNE_FOLDER, MANIFEST, REPORT)]
    held = [path for path in held if path.exists()]
    if not held:
        return {}
    previous: dict[str, Any] = {}
    if (directory / MANIFEST).is_file():
        with contextlib.suppress(InputError):
            loaded = read_json_file(directory / MANIFEST, "run manifest")
            previous = loaded if isinstance(loaded, dict) else {}
    same = previous.get("command") == command and previous.get("seed") == seed
    if not same and not replace:
        what = f"'{previous['command']}' with seed {previous.get('seed')}" if "command" in previous else "no manifest"
        raise InputError(
            f"{directory}: holds the results of another run ({what}); use --force to replace them, or another --out"
        )
    if same and partial and not replace:
        stages = previous.get("settings", {}).get("stages", [])
        digests = previous.get("files") if isinstance(previous.get("files"), dict) else {}
        return {
            entry["name"]: {
                **entry,
                "files": {name: digests[name] for name in entry.get("files", []) if name in digests},
            }
            for entry in stages
            if isinstance(entry, dict) and entry.get("status") == "done"
        }
    for path in held:
        shutil.rmtree(path) if path.is_dir() else path.unlink()
    return {}


def run_main_job(directory: str | Path, settings: RunSettings | None = None, replace: bool = False) -> RunOutcome:
    """Run the main job into ``directory`` (created if needed) and return how each stage ended.

    The manifest (command, settings, budgets, seed, versions, input-file hashes, stage outcomes and the files each
    finished stage wrote, with their sha256) is written before each stage (which it marks ``started``) and after
    it; so an interrupted run says which stage it stopped in, and the report draws only what finished stages
    wrote. ``replace``: a folder holding another run is emptied first instead of refused (``--force``).
    """
    from tqdm import tqdm
    from tqdm.contrib.logging import logging_redirect_tqdm

    from efclab.fileio import folder_state, manifest, sha256_of_file, write_json_atomic
    from efclab.layout import MANIFEST, REPORT

    settings = settings or RunSettings()
    directory = Path(directory)
    command = "efclab run" + (" --quick" if settings.quick else "")
    kept = _prepare_folder(directory, command, settings.seed, bool(settings.stages), replace)
    directory.mkdir(parents=True, exist_ok=True)
    context = RunContext(directory=directory, settings=settings)
    selected = [(name, stage) for name, stage in STAGES if not settings.stages or name in settings.stages]
    outcomes: list[StageOutcome] = []
    # the files each finished stage wrote (new or changed), relative path -> sha256; the report's own PDF is not
    # listed (efclab report rewrites it)
    # a partial rerun carries the other finished stages over (not an earlier report: it was drawn from older files)
    carried = {name: entry for name, entry in kept.items() if name not in dict(selected) and name != "report"}
    stage_files: dict[str, dict[str, str]] = {name: dict(entry.get("files", {})) for name, entry in carried.items()}

    def write_manifest() -> None:
        records = [{**entry, "files": sorted(entry.get("files", {}))} for entry in carried.values()]
        records += [{**outcome.as_dict(), "files": sorted(stage_files.get(outcome.name, {}))} for outcome in outcomes]
        run_settings = {"quick": settings.quick, "budgets": settings.budgets.as_dict(), "stages": records}
        unique_inputs = list(dict.fromkeys(context.input_files))
        payload = manifest(command, run_settings, unique_inputs, seed=settings.seed)
        payload["files"] = {
            relative: digest
            for record in records
            if record["status"] == "done"
            for relative, digest in stage_files.get(record["name"], {}).items()
        }
        write_json_atomic(directory / MANIFEST, payload)

    progress = tqdm(
        total=len(selected), desc="efclab run", unit="stage", file=sys.stderr, disable=not settings.progress
    )
    # Log lines go through tqdm.write while the bar is shown, so they do not tear it.
    redirect = logging_redirect_tqdm() if settings.progress else contextlib.nullcontext()
    with progress, redirect:
        for name, stage in selected:
            progress.set_postfix_str(name)
            context.status = lambda text, name=name: progress.set_postfix_str(f"{name}: {text}")
            before = folder_state(directory, exclude=(MANIFEST, REPORT))
            outcomes.append(StageOutcome(name, "started", "", 0.0))
            write_manifest()  # marked started before it writes: an interrupted stage stays "started"
            started = time.perf_counter()
            try:
                detail = stage(context)
                status = "done"
                LOGGER.info("stage %s done: %s", name, detail)
            except StageSkipped as reason:
                status, detail = "skipped", str(reason)
                LOGGER.warning("stage %s skipped: %s", name, reason)
            except (EfclabError, ValueError, RuntimeError, OSError, KeyError) as error:
                status, detail = "failed", f"{type(error).__name__}: {error}"
                LOGGER.error("stage %s failed: %s", name, detail)
            except KeyboardInterrupt:  # Ctrl-C or SIGTERM (efclab.cli): say so in the manifest, then stop
                outcomes[-1] = StageOutcome(name, "interrupted", "interrupted", time.perf_counter() - started)
                write_manifest()
                raise
            after = folder_state(directory, exclude=(MANIFEST, REPORT))
            written = [relative for relative, state in after.items() if before.get(relative) != state]
            stage_files[name] = {relative: sha256_of_file(directory / relative) for relative in written}
            outcomes[-1] = StageOutcome(name, status, detail, time.perf_counter() - started)
            progress.update(1)
    write_manifest()
    return RunOutcome(directory=directory, stages=tuple(outcomes), report=context.outputs.get("report"))


# --- the verb -----------------------------------------------------------------------------------------------


def register(subparsers: argparse._SubParsersAction) -> None:
    run = subparsers.add_parser(
        "run",
        help="the main job on the shipped data: identify, sweep, compare, tune, export, report",
        description="Run the whole pipeline on the shipped data and write every result, a manifest and the "
        "PDF report into one results folder (docs/results.md).",
    )
    run.add_argument("--out", type=Path, default=Path("results"), help="results folder (default: ./results)")
    run.add_argument("--quick", action="store_true", help="reduced budgets for a first look (a few minutes)")
    run.add_argument("--seed", type=int, default=20240601, help="seed of every random input (default: 20240601)")
    run.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    run.add_argument(
        "--force", action="store_true", help="replace the results of another run in --out (default: refuse them)"
    )
    run.set_defaults(handler=run_command)


def run_command(arguments: argparse.Namespace) -> int:
    from efclab.errors import check_seed
    from efclab.fileio import check_output_folder

    check_seed(arguments.seed)
    check_output_folder(arguments.out, "--out")  # before any stage: a read-only --out fails now, not at the end
    try:
        settings = RunSettings(quick=arguments.quick, seed=arguments.seed, progress=not arguments.no_progress)
    except ValueError as error:
        raise InputError(f"--seed: {error}") from None
    outcome = run_main_job(arguments.out, settings, replace=arguments.force)
    for stage in outcome.stages:
        print(f"{stage.name:10s} {stage.status:8s} {stage.detail}")
    if outcome.report is not None:
        print(f"{outcome.report}: report written")
    if outcome.failed:
        print(
            f"efclab run: {len(outcome.failed)} stage(s) failed: {', '.join(s.name for s in outcome.failed)}",
            file=sys.stderr,
        )
        return 1
    return 0
