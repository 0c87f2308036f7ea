"""Benchmark: one 20 s closed-loop full-vehicle simulation with EFC on both bogies (paper HIL settings).

Prints, measured in this one run on one core:

- the real-time factor of the compiled simulator (simulated time / wall time, and / CPU time of the process, which
  a shared machine does not inflate; target >= 200x),
- its speed-up over the plain NumPy reference implementation of the same closed loop (target >= 50x),
- the largest difference between the two on the span the reference ran (they are the same model).

The closed loop is the evaluation's (efclab.simulate.full_vehicle_runs, loop_cache): LM wheel, 80 km/h, the calibrated random track,
30 Hz Butterworth sensing chain, 1 ms control step, RK4 substeps chosen by the stability rule. The damper is the
evaluation's default, the identified MR damper (Bouc-Wen, current lag, x5 force scale, inverse model);
``--damper FILE`` runs another (``data/damper/ideal_damper.toml``: the ideal variable damper).
The reference is slow (a Python loop per step), so by default it runs 2 s of the same run and its time is scaled
to 20 s (its cost per step is constant); ``--reference-seconds 20`` runs all of it.

    python benchmarks/bench_full_vehicle.py [--damper FILE] [--repeats 5] [--reference-seconds 2]
"""

from __future__ import annotations

import os

for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")  # one core: no BLAS threads

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from efclab.simulate import conditions, damper_choice, evaluation_settings, loop_cache  # noqa: E402
from efclab.simulate.reference import simulate_reference  # noqa: E402

SIMULATED_S = 20.0
REAL_TIME_TARGET = 200.0
REFERENCE_TARGET = 50.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--damper", help="damper file (.json MR, .toml ideal); default: the evaluation's default")
    parser.add_argument("--repeats", type=int, default=5, help="timed repetitions of the compiled run (best kept)")
    parser.add_argument("--reference-seconds", type=float, default=2.0, help="simulated time of the reference run")
    arguments = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # pin to one core

    damper = damper_choice.load_damper(arguments.damper)
    settings = dataclasses.replace(
        evaluation_settings.EvaluationSettings(), duration_s=SIMULATED_S, lead_in_s=0.0, fade_in_s=0.0
    )
    started = time.perf_counter()
    compiled = loop_cache.compiled_condition("lm", 80.0, "efc", damper, settings)
    build_s = time.perf_counter() - started
    track = conditions.condition_track_inputs(compiled.vehicle, 0, settings).values
    steps = track.shape[0] - 1

    times, cpu_times = [], []
    for _ in range(max(1, arguments.repeats)):
        started, cpu_started = time.perf_counter(), time.process_time()
        result = compiled.simulator.simulate(track)
        times.append(time.perf_counter() - started)
        cpu_times.append(time.process_time() - cpu_started)
    best, best_cpu = min(times), min(cpu_times)

    reference_steps = min(steps, round(arguments.reference_seconds / settings.control_step_s))
    started = time.perf_counter()
    reference = simulate_reference(compiled.loop, track[: reference_steps + 1])
    reference_s = time.perf_counter() - started
    reference_per_run_s = reference_s * steps / reference_steps
    name = evaluation_settings.FRONT_FLOOR_ACCELERATION
    scale = np.max(np.abs(reference[name]))
    difference = np.max(np.abs(result[name][:reference_steps] - reference[name])) / scale

    real_time = SIMULATED_S / best
    real_time_cpu = SIMULATED_S / best_cpu
    ratio = reference_per_run_s / best
    print(f"damper: {damper_choice.describe_damper(damper)}")
    print(
        f"closed loop: full vehicle (21 DOF), EFC on both bogies, {steps} steps of "
        f"{settings.control_step_s * 1e3:g} ms, RK4 x {compiled.loop.settings.substeps}, "
        f"{compiled.loop.state_size} states"
    )
    peak = conditions.peak_deflection_rate_m_per_s(result)
    print(
        f"substeps: chosen for {conditions.SUBSTEP_DEFLECTION_RATE_M_PER_S:g} m/s deflection rate; this run peaks at "
        f"{peak:.3f} m/s, which needs {conditions.stable_substeps('lm', 80.0, damper, 1e-3, 1.25 * peak)} "
        "(an evaluation reruns a run whose peak needs more)"
    )
    print(f"build + compile (or load from the disk cache): {build_s:.2f} s")
    print(
        f"compiled: {SIMULATED_S:g} s simulated in {best * 1e3:.1f} ms (best of {len(times)}; median "
        f"{statistics.median(times) * 1e3:.1f} ms): {real_time:.0f}x real time (target >= {REAL_TIME_TARGET:g}x: "
        f"{'met' if real_time >= REAL_TIME_TARGET else 'NOT met'})"
    )
    print(
        f"compiled, CPU time of this process (what one core spends, whatever else the machine runs): "
        f"{best_cpu * 1e3:.1f} ms: {real_time_cpu:.0f}x real time (target >= {REAL_TIME_TARGET:g}x: "
        f"{'met' if real_time_cpu >= REAL_TIME_TARGET else 'NOT met'})"
    )
    print(f"machine load average (1 min): {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print(
        f"reference: {reference_steps * settings.control_step_s:g} s simulated in {reference_s:.2f} s, "
        f"{reference_per_run_s:.1f} s for {SIMULATED_S:g} s"
    )
    print(
        f"compiled vs reference: {ratio:.0f}x faster (target >= {REFERENCE_TARGET:g}x: "
        f"{'met' if ratio >= REFERENCE_TARGET else 'NOT met'}); largest difference of the front-floor acceleration "
        f"{difference:.1e} of its peak"
    )


if __name__ == "__main__":
    main()
