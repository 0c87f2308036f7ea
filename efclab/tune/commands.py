"""The ``tune`` and ``grid`` verbs: thin wrappers over :mod:`efclab.tune`.

``efclab tune --out DIR/efc.toml`` writes the controller config there and, beside it, ``tune.json`` (the result:
best point, per-start results, stop reason, best-so-far curve), ``evaluations.csv`` (every evaluation) and
``tune.manifest.json``. ``efclab grid --out DIR/grid.csv`` writes the grid's evaluation log there and its summary
as ``grid.json`` beside it. Nothing is written when the input is bad (exit status 2).
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from efclab.errors import EfclabError, InputError, check_range, check_seed
from efclab.fileio import check_output_file, json_text

PROFILE_CHOICES = ("lm", "worn", "both")
OBJECTIVE_CHOICES = ("full-vehicle", "synthetic")


def profiles_of(choice: str) -> tuple[str, ...]:
    """The wheel profiles a ``--profile`` choice stands for."""
    if choice not in PROFILE_CHOICES:
        raise InputError(f"--profile {choice}: unknown profile; choose one of {', '.join(PROFILE_CHOICES)}")
    return ("lm", "worn") if choice == "both" else (choice,)


def _check_damper_file(path: str | None) -> Path | None:
    """The damper file must exist and parse (.json: an identified MR damper, .toml: an ideal damper).

    Its schema is checked by the objective that loads it.
    """
    if path is None:
        return None
    from efclab.fileio import read_json_file, read_toml_file

    damper = Path(path)
    if damper.suffix == ".toml":
        read_toml_file(damper, "damper file")
    else:
        read_json_file(damper, "damper file")
    return damper


def build_objective(
    kind: str, profile: str, damper: Path | None, seed: int, duration_s: float = 20.0, synthetic_cost_s: float = 0.0
) -> Any:
    """The objective a verb evaluates: the full-vehicle L_tos, or the synthetic test objective (which burns
    ``synthetic_cost_s`` of CPU per evaluation, to stand in for a simulation)."""
    profiles = profiles_of(profile)
    if kind == "synthetic":
        from efclab.tune.synthetic import SyntheticObjective

        return SyntheticObjective(profiles=profiles, seed=seed, cost_s=synthetic_cost_s)
    try:
        from efclab.tune.full_vehicle import full_vehicle_objective
    except ImportError as error:
        raise EfclabError(f"the full-vehicle L_tos objective is not available ({error})") from None
    return full_vehicle_objective(profiles=profiles, damper_file=damper, seed=seed, duration_s=duration_s)


def _objective_of(arguments: argparse.Namespace, damper: Path | None) -> Any:
    """The objective the common options of tune and grid ask for."""
    cost = check_range(arguments.synthetic_cost, "--synthetic-cost", 0.0, 10.0, "s")
    return build_objective(arguments.objective, arguments.profile, damper, arguments.seed, arguments.duration, cost)


@contextlib.contextmanager
def _progress(total: int, enabled: bool, description: str) -> Iterator[Callable[[int], None] | None]:
    """A tqdm bar on stderr when it is a terminal and the output is not JSON; otherwise no bar."""
    if not enabled or not sys.stderr.isatty():
        yield None
        return
    from tqdm import tqdm

    with tqdm(total=total, desc=description, unit="eval", file=sys.stderr, leave=False) as bar:
        yield bar.update


def _add_common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--profile", choices=PROFILE_CHOICES, default="both", help="wheel profile(s) (default both)")
    parser.add_argument(
        "--damper", metavar="DAMPER.json", help="identified MR damper .json, or ideal damper .toml (default: shipped)"
    )
    parser.add_argument("--workers", type=int, help="local worker processes (default: one per CPU; 1: in-process)")
    parser.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler address, e.g. tcp://host:8786")
    parser.add_argument(
        "--objective",
        choices=OBJECTIVE_CHOICES,
        default="full-vehicle",
        help="full-vehicle L_tos (default) or the synthetic test objective with a known optimum",
    )
    parser.add_argument(
        "--synthetic-cost",
        type=float,
        default=0.0,
        metavar="S",
        help="CPU seconds the synthetic objective burns per evaluation, as a simulation would (default 0; 0-10)",
    )
    parser.add_argument(
        "--duration", type=float, default=20.0, metavar="S", help="evaluated time per simulation, s (default 20)"
    )
    parser.add_argument("--json", action="store_true", help="print the result as JSON on stdout (no progress bar)")


def register(subparsers: argparse._SubParsersAction) -> None:
    from efclab.tune.optimise import DEFAULT_METHOD, METHODS

    tune = subparsers.add_parser("tune", help="multi-start tuning of EFC (c_sky, alpha, beta) on L_tos (Eq. 39)")
    _add_common(tune)
    tune.add_argument("--budget", type=int, default=100, help="hard limit on evaluations (default 100)")
    tune.add_argument("--starts", type=int, help="number of starts (default: the method's)")
    tune.add_argument("--seed", type=int, default=0, help="seed of the start points and irregularities (default 0)")
    tune.add_argument("--method", choices=METHODS, default=DEFAULT_METHOD, help=f"(default {DEFAULT_METHOD})")
    tune.add_argument(
        "--fix-beta",
        type=float,
        metavar="B",
        help="hold beta at B s/m instead of searching 0-3000 s/m on a log scale (the paper's grid holds 20)",
    )
    tune.add_argument(
        "--free",
        action="append",
        choices=("k_sc",),
        default=[],
        help="also search the isolation gain k_sc (0.1-10 k_s, log scale; default: held at k_s = 3.8e5 N/m)",
    )
    tune.add_argument(
        "--pareto",
        action="store_true",
        help="search the (W_tos, J_tos, D_tos) Pareto front with NSGA-II instead of minimising L_tos; writes "
        "pareto.json and pareto_front.csv beside --out, and the front's L_tos optimum as --out",
    )
    tune.add_argument("--population", type=int, default=20, help="NSGA-II population with --pareto (default 20)")
    tune.add_argument(
        "--recheck-seeds",
        type=int,
        default=2,
        metavar="N",
        help="re-evaluate each start's best point on N fresh irregularity seeds after the search (default 2)",
    )
    tune.add_argument("--out", required=True, metavar="EFC.toml", help="controller config to write")
    tune.set_defaults(handler=run_tune)

    grid = subparsers.add_parser("grid", help="the paper's 15 x 11 (c_sky, alpha) grid study at beta = 20")
    _add_common(grid)
    grid.add_argument("--seed", type=int, default=0, help="seed of the irregularities (default 0)")
    grid.add_argument("--refinement", type=int, default=1, help="divide both grid steps by this (2: twice as fine)")
    grid.add_argument("--out", required=True, metavar="GRID.csv", help="grid evaluation log to write")
    grid.set_defaults(handler=run_grid_study)


# Upper bounds of the size-like options: what finishes (each evaluation is two to four simulations of --duration;
# a simulated second of one strategy holds about 1.5 MB at its peak). A --budget of 10000 full-vehicle evaluations
# is about a day of CPU; the paper's grid with --refinement 4 is 2337 points.
MAXIMUM_WORKERS = 64
MAXIMUM_DURATION_S = 600.0
MAXIMUM_BUDGET = 10_000
MAXIMUM_STARTS = 100
MAXIMUM_RECHECK_SEEDS = 100
MAXIMUM_REFINEMENT = 4


def _check_common(arguments: argparse.Namespace) -> Path | None:
    profiles_of(arguments.profile)
    if arguments.workers is not None:
        check_range(arguments.workers, "--workers", 1, MAXIMUM_WORKERS)
    check_seed(arguments.seed)
    check_range(arguments.duration, "--duration", 0.0, MAXIMUM_DURATION_S, "s", low_open=True)
    return _check_damper_file(arguments.damper)


def run_tune(arguments: argparse.Namespace) -> int:
    from efclab.fileio import manifest, write_json_atomic
    from efclab.parallel import open_executor
    from efclab.tune.objective import prepared
    from efclab.tune.optimise import OptimiserSettings
    from efclab.tune.space import SearchSpace
    from efclab.tune.tuning import tune_and_save

    damper = _check_common(arguments)
    check_range(arguments.budget, "--budget", 1, MAXIMUM_BUDGET)
    if arguments.starts is not None:
        check_range(arguments.starts, "--starts", 1, MAXIMUM_STARTS)
    check_range(arguments.recheck_seeds, "--recheck-seeds", 0, MAXIMUM_RECHECK_SEEDS)
    out = check_output_file(arguments.out, "--out", (".toml",))
    for beside in ("tune.json", "evaluations.csv", "tune.manifest.json"):
        check_output_file(out.parent / beside, "--out")
    if arguments.pareto:
        return _run_pareto(arguments, damper, out)
    try:
        space = SearchSpace.default(free_k_sc="k_sc" in arguments.free, fix_beta=arguments.fix_beta)
        settings = OptimiserSettings(
            method=arguments.method, budget=arguments.budget, starts=arguments.starts, seed=arguments.seed, space=space
        )
    except ValueError as error:
        raise InputError(str(error)) from None
    objective = _objective_of(arguments, damper)
    with (
        open_executor(arguments.workers, arguments.scheduler) as executor,
        _progress(settings.budget, not arguments.json, "tune") as progress,
    ):
        objective = prepared(objective, executor)
        fresh = [arguments.seed + offset for offset in range(1, arguments.recheck_seeds + 1)]
        result = tune_and_save(objective, settings, executor, out, progress, fresh, damper)
    inputs = [damper] if damper is not None else []
    write_json_atomic(
        out.parent / "tune.manifest.json",
        manifest(
            "tune",
            {**settings.as_dict(), "profile": arguments.profile, "objective": arguments.objective},
            inputs,
            seed=arguments.seed,
        ),
    )
    summary = result.summary()
    if arguments.json:
        print(json_text(summary))
    else:
        described = _describe_best(summary["best"])
        print(f"best {described} ({result.evaluations} evaluations, {result.stop_reason}); wrote {out}")
        _print_on_bound(summary["on_bound_side"])
    return 0


def _describe_best(best: dict[str, float]) -> str:
    return (
        f"L_tos = {best['L_tos']:.5f} at c_sky = {best['c_sky_Ns_per_m']:.6g} N*s/m, alpha = {best['alpha']:.4f}, "
        f"beta = {best['beta']:.4g} s/m, k_sc = {best['k_sc_N_per_m']:.4g} N/m"
    )


def _print_on_bound(on_bound: dict[str, str]) -> None:
    if on_bound:
        sides = ", ".join(f"{name} at its {side} bound" for name, side in sorted(on_bound.items()))
        print(f"note: the best point lies on the search space's boundary ({sides})", file=sys.stderr)


def _run_pareto(arguments: argparse.Namespace, damper: Path | None, out: Path) -> int:
    """``tune --pareto``: the NSGA-II front, its files beside ``--out``, and the front's L_tos optimum as --out."""
    from efclab.export.config import write_controller_config
    from efclab.fileio import manifest, write_json_atomic
    from efclab.parallel import open_executor
    from efclab.tune.objective import prepared
    from efclab.tune.pareto import ParetoSettings, pareto_front
    from efclab.tune.space import SearchSpace

    for beside in ("pareto.json", "pareto_front.csv", "pareto_evaluations.csv", "pareto.manifest.json"):
        check_output_file(out.parent / beside, "--out")
    try:
        space = SearchSpace.default(free_k_sc="k_sc" in arguments.free, fix_beta=arguments.fix_beta)
        settings = ParetoSettings(
            budget=arguments.budget, population=arguments.population, seed=arguments.seed, space=space
        )
    except ValueError as error:
        raise InputError(str(error)) from None
    objective = _objective_of(arguments, damper)
    with (
        open_executor(arguments.workers, arguments.scheduler) as executor,
        _progress(settings.budget, not arguments.json, "pareto") as progress,
    ):
        objective = prepared(objective, executor)
        result = pareto_front(objective, settings, executor, progress)
    result.save(out.parent / "pareto.json", out.parent / "pareto_front.csv", out.parent / "pareto_evaluations.csv")
    if result.best_point is None:
        raise EfclabError(
            f"every one of the {result.evaluations} evaluations failed; see {out.parent}/pareto_evaluations.csv"
        )
    write_controller_config(out, result=result, objective=objective, damper_file=damper)
    write_json_atomic(
        out.parent / "pareto.manifest.json",
        manifest(
            "tune --pareto",
            {**settings.as_dict(), "profile": arguments.profile, "objective": arguments.objective},
            [damper] if damper is not None else [],
            seed=arguments.seed,
        ),
    )
    summary = result.summary()
    if arguments.json:
        print(json_text(summary))
    else:
        print(
            f"front of {len(summary['front'])} points from {result.evaluations} evaluations; L_tos optimum "
            f"{_describe_best(summary['L_tos_optimum'])}; wrote {out.parent / 'pareto_front.csv'} and {out}"
        )
        _print_on_bound(summary["on_bound_side"])
    return 0


def run_grid_study(arguments: argparse.Namespace) -> int:
    from efclab.fileio import manifest, write_json_atomic
    from efclab.parallel import open_executor
    from efclab.tune.grid import GridSettings, run_grid
    from efclab.tune.objective import prepared

    damper = _check_common(arguments)
    check_range(arguments.refinement, "--refinement", 1, MAXIMUM_REFINEMENT)
    out = check_output_file(arguments.out, "--out", (".csv",))
    for beside in (out.with_suffix(".json"), out.with_suffix(".manifest.json")):
        check_output_file(beside, "--out")
    settings = GridSettings.paper(refinement=arguments.refinement)
    objective = _objective_of(arguments, damper)
    total = settings.shape[0] * settings.shape[1]
    with (
        open_executor(arguments.workers, arguments.scheduler) as executor,
        _progress(total, not arguments.json, "grid") as progress,
    ):
        objective = prepared(objective, executor)
        study = run_grid(objective, settings, executor, progress)
    study.save(out)
    inputs = [damper] if damper is not None else []
    write_json_atomic(
        out.with_suffix(".manifest.json"),
        manifest(
            "grid",
            {**settings.as_dict(), "profile": arguments.profile, "objective": arguments.objective},
            inputs,
            seed=arguments.seed,
        ),
    )
    summary = study.summary()
    if arguments.json:
        print(json_text(summary))
    else:
        best = summary["best"]
        print(
            f"grid best L_tos = {best['L_tos']:.5f} at c_sky = {best['c_sky_Ns_per_m']:.6g} N*s/m, alpha = "
            f"{best['alpha']:.3g} ({summary['evaluations']} points, {summary['failed_evaluations']} failed); "
            f"wrote {out}"
        )
    return 0
