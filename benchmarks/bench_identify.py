"""Benchmark: the joint Bouc–Wen fit of the shipped sine tests, IPOPT (multiple shooting) against SciPy.

Both fit the same model (same law, parameterisation, bounds, data window, source-smoothing measurement model,
compiled RK4 sample function) from the same data-based start:

- efclab: IPOPT on the multiple-shooting NLP with a Gauss–Newton Hessian from CasADi derivatives, ``--starts``
  starts (the identify default: 2), the default model (``--model``, default the choice of ``--model auto``);
- reference: ``scipy.optimize.least_squares`` (trust-region reflective, bounds) on the single-shooting
  residuals, Jacobian by finite differences, one start.

Prints the wall time (and the process's CPU time, less sensitive to other load on the machine) and the
worst/mean in-sample fit % of each, and their ratio, measured in one run::

    python benchmarks/bench_identify.py [--starts 2] [--model eq34-thinning]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def scipy_fit(problem, theta0: np.ndarray, max_evaluations: int) -> tuple[np.ndarray, int]:
    """Single-shooting least squares on the same residuals as the IPOPT problem (finite-difference Jacobian)."""
    import casadi
    from scipy.optimize import least_squares

    from efclab.identify.problem import pack, rest_state
    from efclab.identify.smoothing import moving_average_matrix

    interval = problem.settings.shooting_interval
    evaluators = []
    for block in problem.blocks:
        samples = block.intervals * interval
        motion = block.motion(interval)
        x = motion[0]
        matrix = moving_average_matrix(block.scored_rows, block.prepared.moving_average_samples, samples)
        measured = block.prepared.test.force_N[block.start + 1 + block.scored_rows]
        chain = problem.sample_function.mapaccum(samples)
        evaluators.append((block, rest_state(x[0]), motion, matrix, measured, chain, samples))

    def residuals(theta: np.ndarray) -> np.ndarray:
        parts = []
        for block, rest, motion, matrix, measured, chain, samples in evaluators:
            packed = np.asarray(pack(problem.law_map.parameters_at(theta, block.prepared.current_A)), float)
            _, forces = chain(rest, motion, np.tile(packed, (1, samples)))
            simulated = np.asarray(forces, dtype=float).ravel()
            if not np.all(np.isfinite(simulated)):
                simulated = np.full(samples, 1e6)
            parts.append(block.weight * (matrix @ simulated - measured))
        return np.concatenate(parts)

    del casadi
    lower, upper = problem.law_map.bounds()
    result = least_squares(
        residuals,
        np.clip(theta0, lower + 1e-6, upper - 1e-6),
        bounds=(lower, upper),
        max_nfev=max_evaluations,
        x_scale=1.0,
    )
    return result.x, int(result.nfev)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=2)
    parser.add_argument("--model", default=None, help="member of the model family (default: identify's default)")
    parser.add_argument("--scipy-evaluations", type=int, default=60)
    parser.add_argument(
        "--smallest", action="store_true", help="seconds: one start, 0.5 s of each test, 5 iterations (a smoke test)"
    )
    arguments = parser.parse_args()
    if arguments.smallest:
        arguments.starts, arguments.scipy_evaluations = 1, 3

    from efclab.identify.measurements import read_test_csv
    from efclab.identify.multistart import draw_starts, law_model
    from efclab.identify.parameterisation import HysteresisFitSettings, model_settings
    from efclab.identify.pipeline import DEFAULT_MODEL, shipped_tests
    from efclab.identify.problem import HysteresisProblem
    from efclab.identify.scoring import prepare_test, score_model

    fit_paths, _, _ = shipped_tests()
    tests = [read_test_csv(path) for path in fit_paths]
    model = arguments.model or DEFAULT_MODEL
    settings = model_settings(model, HysteresisFitSettings(starts=arguments.starts))
    if arguments.smallest:
        import dataclasses

        settings = dataclasses.replace(settings, fit_duration_s=0.5, max_iterations=5)

    began, cpu_began = time.perf_counter(), time.process_time()
    prepared = [prepare_test(test, settings.warm_up_s) for test in tests]
    problem = HysteresisProblem(prepared, settings)
    setup_s, setup_cpu_s = time.perf_counter() - began, time.process_time() - cpu_began
    rng = np.random.default_rng(2025)
    starts = draw_starts(problem, settings, rng)

    began, cpu_began = time.perf_counter(), time.process_time()
    results = [problem.solve(theta, k) for k, theta in enumerate(starts)]
    ipopt_s, ipopt_cpu_s = time.perf_counter() - began, time.process_time() - cpu_began
    best = min((r for r in results if np.isfinite(r.objective)), key=lambda r: (not r.success, r.objective))
    ipopt_fits = [score_model(law_model(problem.law_map.law(best.theta)), t).fit_percent for t in tests]

    began = time.perf_counter()
    theta, evaluations = scipy_fit(problem, starts[0], arguments.scipy_evaluations)
    scipy_s = time.perf_counter() - began
    scipy_fits = [score_model(law_model(problem.law_map.law(theta)), t).fit_percent for t in tests]

    single = results[0].seconds
    print(f"shipped sine tests: {len(tests)} tests, model {model}, {settings.fit_duration_s:g} s of each in the fit")
    print(f"setup (smoothing inverse, NLP build, cached compile): {setup_s:6.1f} s")
    print(
        f"IPOPT multiple shooting, {len(starts)} starts:  {ipopt_s:6.1f} s  (first start {single:.1f} s, "
        f"{results[0].iterations} iterations)  fit worst {min(ipopt_fits):.2f} %  mean {np.mean(ipopt_fits):.2f} %"
    )
    for r in results:
        print(
            f"    start {r.start_index}: {r.status}, objective {r.objective:.5g}, {r.iterations} it, {r.seconds:.1f} s"
        )
    print(
        f"SciPy least_squares (FD Jacobian), 1 start: {scipy_s:6.1f} s  ({evaluations} evaluations)  "
        f"fit worst {min(scipy_fits):.2f} %  mean {np.mean(scipy_fits):.2f} %"
    )
    print(f"time ratio SciPy one start / IPOPT one start: {scipy_s / single:.1f}")
    print(
        f"joint fit with {len(starts)} starts in series incl. setup: {setup_s + ipopt_s:.1f} s wall, "
        f"{setup_cpu_s + ipopt_cpu_s:.1f} s CPU; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )


if __name__ == "__main__":
    main()
