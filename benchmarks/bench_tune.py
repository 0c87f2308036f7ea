"""Benchmarks of the tuning machinery; every number printed is measured in this run.

Sections (``--section``, default all that can run here):

- ``methods``: the four optimisers on L_tos-like test objectives with a known optimum (efclab.tune.synthetic),
  random optima, budget 100: the gap to the optimum and how often the search is no worse than the paper's
  15 x 11 grid and within 0.5 % of the grid twice as fine. The evidence behind the default method.
- ``executors``: evaluations per second on 1 and 2 worker processes (an objective that burns ``--cost`` s of
  CPU per evaluation, or the real objective with ``--real``), and the ratio.
- ``c-step``: the exported controller's C step, timed per call in a C loop, against the Python controller.
- ``studies``: robustness (+-4e4 N*s/m, +-0.1) and cross-profile degradation, for the saved grids and tuned optima.
- ``real``: a tuning run on one profile of the full-vehicle L_tos objective with a budget of 100 on 2 workers
  (target: within 5 minutes on 2 cores), with the paper's grid best for comparison (``--grid``).

Run: ``python benchmarks/bench_tune.py [--section methods executors c-step real]``.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def bench_methods(trials: int, budget: int) -> None:
    from efclab.tune.grid import GridSettings, run_grid
    from efclab.tune.optimise import OptimiserSettings, optimise
    from efclab.tune.space import ParameterPoint
    from efclab.tune.synthetic import SyntheticObjective

    logging.disable(logging.WARNING)  # the failing variant logs every failed evaluation
    variants = {
        "smooth bowl": {"ripple_amplitude": 0.0, "kink": 0.0},
        "bowl + ripple + kink": {},
        "rugged (ripple 0.01, 8 cycles, kink 0.02)": {"ripple_amplitude": 0.01, "ripple_cycles": 8.0, "kink": 0.02},
        "failures above 2.2e5 N*s/m": {"fail_above_c_sky_Ns_per_m": 2.2e5},
    }
    configurations = [
        ("nelder-mead", 2, {}),
        ("nelder-mead", 1, {}),
        ("nelder-mead", 4, {}),
        ("cma", 1, {}),
        ("cma", 2, {}),
        ("differential-evolution", 1, {}),
        ("direct", 1, {}),
    ]
    generator = np.random.default_rng(2024)
    optima = [
        ParameterPoint(
            math.exp(generator.uniform(math.log(5e4), math.log(2e5))),
            generator.uniform(-0.1, 0.4),
            generator.uniform(5.0, 45.0),
        )
        for _ in range(trials)
    ]
    print(f"== methods: {trials} random optima (c_sky 5e4-2e5 log-uniform, alpha -0.1-0.4, beta 5-45), budget {budget}")
    totals: dict[str, list[float]] = {}
    for variant, options in variants.items():
        objectives = [SyntheticObjective(profiles=("lm",), optima=(optimum,), **options) for optimum in optima]
        best_values = [objective.profile_value("lm", objective.optimum("lm")) for objective in objectives]
        grid = [run_grid(objective).best()["L_tos"] for objective in objectives]
        fine = [run_grid(objective, GridSettings.paper(2)).best()["L_tos"] for objective in objectives]
        print(
            f"-- {variant}: paper grid gap to optimum median {np.median(np.subtract(grid, best_values)):.4f}, "
            f"fine grid {np.median(np.subtract(fine, best_values)):.4f}"
        )
        for method, starts, extra in configurations:
            gaps, beats, within = [], 0, 0
            started = time.perf_counter()
            for trial, objective in enumerate(objectives):
                settings = OptimiserSettings(
                    method=method, starts=starts, budget=budget, seed=trial, space=objective.space, **extra
                )
                value = optimise(objective, settings).best_summary()["L_tos"]
                gaps.append(value - best_values[trial])
                beats += value <= grid[trial]
                within += value <= 1.005 * fine[trial]
            label = f"{method} x{starts}"
            totals.setdefault(label, []).extend([beats, within])
            print(
                f"   {label:26s} gap median {np.median(gaps):.4f} max {np.max(gaps):.4f} | <= paper grid "
                f"{beats}/{trials} | within 0.5 % of fine grid {within}/{trials} | "
                f"{(time.perf_counter() - started) / trials * 1e3:.0f} ms/search"
            )
    print("-- all variants: (<= paper grid, within 0.5 % of fine grid) out of", len(variants) * trials)
    for label, counts in totals.items():
        print(f"   {label:26s} {sum(counts[0::2])}, {sum(counts[1::2])}")
    logging.disable(logging.NOTSET)


def bench_executors(cost_s: float, evaluations: int, real: bool, profile: str) -> None:
    from efclab.parallel import SerialExecutor, process_pool
    from efclab.tune.evaluation import Evaluator
    from efclab.tune.space import SearchSpace
    from efclab.tune.synthetic import SyntheticObjective

    if real:
        from efclab.tune.full_vehicle import full_vehicle_objective

        objective = full_vehicle_objective(profiles=(profile,))
        label = f"full-vehicle L_tos ({profile})"
    else:
        objective = SyntheticObjective(cost_s=cost_s)
        label = f"synthetic objective burning {cost_s} s CPU"
    generator = np.random.default_rng(0)
    points = [SearchSpace().from_unit(generator.random(3)) for _ in range(evaluations)]
    print(f"== executors: {evaluations} evaluations of the {label}")
    print(f"   load average before: {', '.join(f'{value:.2f}' for value in os.getloadavg())} (the machine is shared)")
    rates = {}
    for workers in (1, 2):
        executor = SerialExecutor() if workers == 1 else process_pool(workers)
        cpu_before = os.times()
        try:
            prepared = objective.prepare(executor) if hasattr(objective, "prepare") else objective
            # warm-up: start the workers and load the compiled loops in each (a few points per worker)
            Evaluator(prepared, executor).evaluate(points[: 3 * workers])
            started = time.perf_counter()
            Evaluator(prepared, executor).evaluate(points)
            elapsed = time.perf_counter() - started
        finally:
            executor.shutdown()  # joins the workers, so their CPU time is counted below
        cpu_after = os.times()
        own = (cpu_after.user - cpu_before.user) + (cpu_after.system - cpu_before.system)
        children = (cpu_after.children_user - cpu_before.children_user) + (
            cpu_after.children_system - cpu_before.children_system
        )
        cpu_s = own if workers == 1 else children
        counted = evaluations + 3 * workers  # the CPU time includes the warm-up and the set-up
        rates[workers] = evaluations / elapsed
        print(
            f"   {workers} worker(s): {rates[workers]:.3f} evaluations/s ({elapsed:.2f} s); CPU "
            f"{cpu_s / counted:.3f} s per evaluation (incl. set-up), i.e. {cpu_s / counted * rates[workers]:.2f} "
            "cores busy"
        )
    print(f"   speed-up 2 vs 1 workers: {rates[2] / rates[1]:.2f}x")
    print(f"   load average after: {', '.join(f'{value:.2f}' for value in os.getloadavg())}")


_C_BENCH = r"""
#include <stdio.h>
#include <time.h>
#include <math.h>
#include "efclab_controller.h"
int main(void) {
  double state[EFCLAB_STATE_SIZE] = {0}, next[EFCLAB_STATE_SIZE], raw[4], out[3], sink = 0;
  const long steps = 2000000;
  struct timespec t0, t1;
  clock_gettime(CLOCK_MONOTONIC, &t0);
  for (long k = 0; k < steps; ++k) {
    double t = k * 1e-3;
    raw[0] = 0.3 * sin(6.9 * t); raw[1] = 0.03 * sin(5.7 * t); raw[2] = 0.004 * sin(8.2 * t);
    raw[3] = 0.033 * cos(8.2 * t);
    efclab_controller(state, raw, next, out);
    for (int i = 0; i < EFCLAB_STATE_SIZE; ++i) state[i] = next[i];
    sink += out[0];
  }
  clock_gettime(CLOCK_MONOTONIC, &t1);
  double seconds = (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec);
  printf("%.6e %.17g\n", seconds / steps, sink);
  return 0;
}
"""


def bench_c_step() -> None:
    from efclab.export.c_code import generate_c_code
    from efclab.export.config import ControllerConfig, ExportedController, controller_config_for

    if shutil.which("gcc") is None:
        print("== c-step: skipped (no gcc)")
        return
    with tempfile.TemporaryDirectory() as folder:
        folder_path = Path(folder)
        config_path = folder_path / "efc.toml"
        controller_config_for(1.1e5, 0.2, 20.0).write(config_path)
        generate_c_code(config_path, folder_path)
        (folder_path / "bench.c").write_text(_C_BENCH)
        sources = [str(folder_path / name) for name in ("bench.c", "efclab_controller.c", "efclab_controller_step.c")]
        binary = folder_path / "bench"
        subprocess.run(["gcc", "-O2", "-o", str(binary), *sources, "-lm"], check=True)
        seconds_per_step_c = float(
            subprocess.run([str(binary)], check=True, capture_output=True, text=True).stdout.split()[0]
        )
        controller = ExportedController(ControllerConfig.read(config_path))
        steps = 2000
        time_s = np.arange(steps) * 1e-3
        raw = np.column_stack(
            [
                0.3 * np.sin(6.9 * time_s),
                0.03 * np.sin(5.7 * time_s),
                0.004 * np.sin(8.2 * time_s),
                0.033 * np.cos(8.2 * time_s),
            ]
        )
        started = time.perf_counter()
        controller.run(raw)
        seconds_per_step_python = (time.perf_counter() - started) / steps
    print("== c-step: exported EFC controller step (30 Hz Butterworth x4, 7 Oustaloup sections, semi-active command)")
    print(
        f"   C (gcc -O2): {seconds_per_step_c * 1e9:.0f} ns per step = "
        f"{seconds_per_step_c / 1e-3 * 100:.4f} % of the 1 ms step"
    )
    print(f"   Python controller (NumPy): {seconds_per_step_python * 1e6:.0f} us per step")
    print(f"   ratio Python / C: {seconds_per_step_python / seconds_per_step_c:.0f}x")


def bench_real(
    profiles: list[str],
    budget: int,
    workers: int,
    grid: bool,
    methods: list[str],
    save: str | None,
    fix_beta: float | None = None,
) -> None:
    from efclab.parallel import open_executor
    from efclab.tune.full_vehicle import full_vehicle_objective
    from efclab.tune.grid import GridResult, GridSettings, run_grid
    from efclab.tune.optimise import OptimiserSettings, optimise
    from efclab.tune.space import SearchSpace

    space = SearchSpace() if fix_beta is None else SearchSpace(beta_bounds=(fix_beta, fix_beta))

    folder = Path(save) if save else None
    for profile in profiles:
        objective = full_vehicle_objective(profiles=(profile,))
        print(f"== real: full-vehicle L_tos ({profile}), budget {budget}, {workers} workers")
        with open_executor(workers) as executor:
            started = time.perf_counter()
            prepared = objective.prepare(executor)
            print(f"   set-up (soft references, loading the compiled loops) {time.perf_counter() - started:.1f} s")
            grids = {}
            if grid:
                for refinement in (1, 2):
                    started = time.perf_counter()
                    saved = None if folder is None else folder / f"grid_{profile}_x{refinement}.json"
                    if saved is not None and saved.exists():
                        study = GridResult.load(saved)  # same objective and seed: evaluated by an earlier run
                    else:
                        study = run_grid(prepared, GridSettings.paper(refinement), executor)
                    grids[refinement] = best_grid = study.best()
                    variation = study.robustness()["relative_variation"]
                    if saved is not None and not saved.exists():
                        study.save(saved.with_suffix(".csv"))
                    print(
                        f"   grid x{refinement} ({len(study.log)} points, {time.perf_counter() - started:.0f} s): "
                        f"best L_tos {best_grid['L_tos']:.5f} at c_sky {best_grid['c_sky_Ns_per_m']:.4g}, "
                        f"alpha {best_grid['alpha']:.3g}; robustness (+-4e4, +-0.1) {variation:.4f}"
                    )
            for method in methods:
                started = time.perf_counter()
                settings = OptimiserSettings(method=method, budget=budget, seed=0, space=space)
                result = optimise(prepared, settings, executor)
                elapsed = time.perf_counter() - started
                best = result.best_summary()
                if folder is not None:
                    name = f"tune_{profile}_{method}" + ("" if fix_beta is None else f"_beta{fix_beta:g}")
                    result.save(folder / f"{name}.json", folder / f"{name}.csv")
                versus = ""
                if grids:
                    versus = (
                        f"; / paper grid {best['L_tos'] / grids[1]['L_tos']:.5f}, "
                        f"/ fine grid {best['L_tos'] / grids[2]['L_tos']:.5f}"
                    )
                label = method if fix_beta is None else f"{method} (beta = {fix_beta:g})"
                print(
                    f"   {label:24s} {elapsed:6.1f} s ({elapsed / 60:.2f} min, target 5 min), "
                    f"{result.evaluations / elapsed:.2f} evaluations/s: L_tos {best['L_tos']:.5f} at c_sky "
                    f"{best['c_sky_Ns_per_m']:.4g}, alpha {best['alpha']:.3f}, beta {best['beta']:.2f}{versus}"
                )
                sys.stdout.flush()


def bench_studies(save: str, workers: int) -> None:
    """Robustness and cross-profile studies from the saved real runs (``--section real --save DIR`` first)."""
    from efclab.parallel import open_executor
    from efclab.tune.full_vehicle import full_vehicle_objective
    from efclab.tune.grid import GridResult, cross_profile_study, robustness_study
    from efclab.tune.optimise import TuningResult

    folder = Path(save)
    print(f"== studies from {folder}")
    grids = {profile: GridResult.load(folder / f"grid_{profile}_x1.json") for profile in ("lm", "worn")}
    optima_grid = {}
    for profile, study in grids.items():
        best = study.best()
        optima_grid[profile] = best
        print(
            f"   paper grid, {profile}: best L_tos {best['L_tos']:.5f} at c_sky {best['c_sky_Ns_per_m']:.4g}, alpha "
            f"{best['alpha']:.3g}; within +-4e4 N*s/m and +-0.1 L_tos varies by at most "
            f"{100 * study.robustness()['relative_variation']:.2f} %"
        )
    for used, other in (("lm", "worn"), ("worn", "lm")):
        surface = grids[other].surface("L_tos").ravel()
        index = int(np.argmin(grids[used].surface("L_tos")))
        print(
            f"   paper grid: {used}'s optimum on {other} costs "
            f"{100 * (surface[index] / surface.min() - 1):.2f} % of {other}'s minimum"
        )
    tuned = {
        profile: TuningResult.load(folder / f"tune_{profile}_nelder-mead.json").best_point for profile in ("lm", "worn")
    }
    with open_executor(workers) as executor:
        for profile, point in tuned.items():
            objective = full_vehicle_objective(profiles=(profile,)).prepare(executor)
            study = robustness_study(objective, point, executor)
            print(
                f"   tuned {profile} optimum {point}: within +-4e4 N*s/m and +-0.1 (beta held) L_tos varies by "
                f"{100 * study['relative_variation']:.2f} % at most; "
                f"best neighbour {100 * study['relative_minimum']:+.2f} %"
            )
        both = full_vehicle_objective(profiles=("lm", "worn")).prepare(executor)
        degradation = cross_profile_study(both, tuned, executor)
        for used, others in degradation.items():
            for other, value in others.items():
                print(f"   tuned: {used}'s optimum on {other} costs {100 * value:.2f} % of {other}'s tuned L_tos")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--section",
        nargs="+",
        default=["methods", "executors", "c-step"],
        choices=["methods", "executors", "c-step", "real", "studies"],
    )
    parser.add_argument("--trials", type=int, default=12, help="random optima per variant (methods)")
    parser.add_argument("--budget", type=int, default=100)
    parser.add_argument("--cost", type=float, default=0.05, help="CPU seconds per synthetic evaluation (executors)")
    parser.add_argument("--evaluations", type=int, default=40, help="evaluations timed (executors)")
    parser.add_argument("--real", action="store_true", help="time the executors on the full-vehicle objective")
    parser.add_argument("--profile", default="worn", choices=["lm", "worn"])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--grid", action="store_true", help="also evaluate the paper's grid and the fine grid (real)")
    parser.add_argument("--profiles", nargs="+", default=["worn"], choices=["lm", "worn"], help="profiles (real)")
    parser.add_argument("--methods", nargs="+", default=["nelder-mead"], help="optimisers to run (real)")
    parser.add_argument(
        "--save", help="folder to save the real runs' results and grids in (grids found there are reused)"
    )
    parser.add_argument("--fix-beta", type=float, help="hold beta at this value in the real runs")
    parser.add_argument(
        "--smallest", action="store_true", help="seconds: every default section on tiny budgets (a smoke test)"
    )
    arguments = parser.parse_args(argv)
    if arguments.smallest:
        arguments.trials, arguments.budget, arguments.cost, arguments.evaluations = 2, 12, 0.005, 4
    for section in arguments.section:
        if section == "methods":
            bench_methods(arguments.trials, arguments.budget)
        elif section == "executors":
            bench_executors(arguments.cost, arguments.evaluations, arguments.real, arguments.profile)
        elif section == "c-step":
            bench_c_step()
        elif section == "real":
            bench_real(
                arguments.profiles,
                arguments.budget,
                arguments.workers,
                arguments.grid,
                arguments.methods,
                arguments.save,
                arguments.fix_beta,
            )
        elif section == "studies":
            if not arguments.save:
                parser.error("--section studies needs --save DIR of an earlier real run")
            bench_studies(arguments.save, arguments.workers)
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
