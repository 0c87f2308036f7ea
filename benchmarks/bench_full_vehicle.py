"""Benchmark: the full-vehicle closed loop, RK4 against the exponential integrator, speed and accuracy in one run.

Prints, measured in this one run on one core (CPU time of the process beside wall time, and the machine load):

- the real-time factor of one 20 s EFC run on both bogies (paper HIL settings) with today's RK4 loop (the
  substeps of the evaluation's rule) and with the exponential integrator (the vehicle exact over the step, the MR
  damper's Bouc-Wen states by RK4 substeps, its current lag exact; efclab.simulate.exponential), their ratio, and
  the target (>= 1000x real time per core);
- the batched rate per point: 4 EFC runs (c_sky 60-140 kN s/m) in one call of the exponential loop's SIMD lanes
  (efclab.codegen.lanes), timed in the same rounds, per point, against the single run; and how far the lanes'
  outputs are from the 4 runs one by one;
- the RK4 loop against the plain NumPy reference of the same closed loop (2 s of it, scaled: the same model);
- accuracy: every index (Sperling, jerk, deflection, track shift force) of the four paper conditions x seven
  strategies with each integrator against a 12-substep RK4 reference, the largest relative difference per index
  and integrator, the switching strategies ADD and SH-ADD and the on-off SH stated apart (their switching
  instants move with any change of the integration), against the target of 0.1 %.

The closed loop is the evaluation's (efclab.simulate.loop_cache, full_vehicle_runs): the calibrated random track
(seed 0), the 30 Hz Butterworth sensing chain, 1 ms control step, the identified MR damper (``--damper FILE`` for
another). ``--smallest`` runs it all in a few seconds (soft only, 2 s timed, one condition: a smoke test).

    python benchmarks/bench_full_vehicle.py [--smallest] [--damper FILE] [--repeats 5] [--skip-accuracy]
"""

from __future__ import annotations

import os

for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")  # one core: no BLAS threads

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from efclab.simulate import conditions, damper_choice, evaluation_settings, full_vehicle_runs, loop_cache  # noqa: E402
from efclab.simulate.reference import simulate_reference  # noqa: E402

REAL_TIME_TARGET = 1000.0
ACCURACY_TARGET = 1e-3
REFERENCE_SUBSTEPS = 12
# The on-off laws, stated apart: their switching instants move with any change of the integration. The issue
# names ADD and SH-ADD; SH (on-off skyhook, Eq. 10) is one too, and on the damper 655b3eb2 it shows it (3.9e-4
# with RK4 x 2, 2.7e-3 with the exponential loop, the same before and after the issue-15 speed work).
GROUPS = {"ADD, SH-ADD": ("add", "shadd"), "SH": ("sh",)}


def group_of(strategy: str) -> str:
    """The accuracy group of a strategy: an on-off group of :data:`GROUPS`, else the continuous laws."""
    return next((label for label, members in GROUPS.items() if strategy in members), "soft, hard, PDD, EFC")


INTEGRATORS = ("rk4", "exponential")
LANE_POINTS_C_SKY_NS_PER_M = (6.0e4, 8.0e4, 1.1e5, 1.4e5)


def speed(damper, simulated_s: float, repeats: int, reference_s: float, strategy: str = "efc") -> None:
    """Time one EFC run with each integrator (runs interleaved, best of ``repeats``); RK4 against NumPy."""
    base = dataclasses.replace(
        evaluation_settings.EvaluationSettings(), duration_s=max(simulated_s, 5.0), lead_in_s=0.0, fade_in_s=0.0
    )
    print(f"damper: {type(damper).__name__}; LM 80 km/h, {strategy} on both bogies, {simulated_s:g} s simulated")
    loops = {}
    for integrator in INTEGRATORS:
        settings = dataclasses.replace(base, integrator=integrator)
        started = time.perf_counter()
        compiled = loop_cache.compiled_condition("lm", 80.0, strategy, damper, settings)
        build_s = time.perf_counter() - started
        track = conditions.condition_track_inputs(compiled.vehicle, 0, settings).values
        loops[integrator] = (compiled, track[: round(simulated_s / settings.control_step_s) + 1], build_s)
    wall = {integrator: math.inf for integrator in INTEGRATORS}
    cpu = dict(wall)
    results = {}
    ratios = []
    lanes_compiled, lanes_track, _ = loops["exponential"]
    lane_points = [{"c_sky_Ns_per_m": value} for value in LANE_POINTS_C_SKY_NS_PER_M] if strategy == "efc" else None
    lane_count = len(LANE_POINTS_C_SKY_NS_PER_M)
    lanes_cpu = math.inf
    lanes_compiled.loop.lane_stepper()  # compiled (or loaded) before the rounds
    # Interleaved, so that a change of the machine's load between them does not favour either; the ratio of
    # each round's pair of CPU times is the figure least moved by other jobs.
    for _ in range(max(1, repeats)):
        spent = {}
        for integrator, (compiled, track, _) in loops.items():
            started, cpu_started = time.perf_counter(), time.process_time()
            results[integrator] = compiled.simulator.simulate(track)
            spent[integrator] = time.process_time() - cpu_started
            wall[integrator] = min(wall[integrator], time.perf_counter() - started)
            cpu[integrator] = min(cpu[integrator], spent[integrator])
        ratios.append(spent["rk4"] / spent["exponential"])
        cpu_started = time.process_time()
        lane_results = lanes_compiled.simulator.simulate_lanes(
            [lanes_track] * lane_count, parameters=lane_points, keep_states=True
        )
        lanes_cpu = min(lanes_cpu, time.process_time() - cpu_started)
    rates = {}
    for integrator, (compiled, _, build_s) in loops.items():
        rates[integrator] = (
            simulated_s / wall[integrator],
            simulated_s / cpu[integrator],
            wall[integrator],
            cpu[integrator],
        )
        print(
            f"  {integrator:>11}: {compiled.loop.settings.substeps} substeps, "
            f"{compiled.loop.step_functions()[0].n_instructions()} operations in the compiled step, build/load "
            f"{build_s:.2f} s; {wall[integrator] * 1e3:.1f} ms wall, {cpu[integrator] * 1e3:.1f} ms CPU (best of "
            f"{max(1, repeats)}): {rates[integrator][0]:.0f}x real time, "
            f"{rates[integrator][1]:.0f}x per core by CPU time"
        )
    results = {integrator: (loops[integrator][0], loops[integrator][1], results[integrator]) for integrator in loops}
    ratio_wall = rates["rk4"][2] / rates["exponential"][2]
    ratio_cpu = rates["rk4"][3] / rates["exponential"][3]
    best = rates["exponential"][1]
    quartiles = statistics.quantiles(ratios, n=4) if len(ratios) > 1 else ratios * 3
    print(
        f"  exponential vs RK4: {ratio_wall:.2f}x faster by best wall time, {ratio_cpu:.2f}x by best CPU time, "
        f"{statistics.median(ratios):.2f}x the median of {len(ratios)} rounds' CPU-time ratios (quartiles "
        f"{quartiles[0]:.2f}-{quartiles[2]:.2f}); "
        f"{best:.0f}x real time per core (target >= {REAL_TIME_TARGET:g}x: "
        f"{'met' if best >= REAL_TIME_TARGET else 'NOT met'})"
    )
    lane_difference = 0.0
    for lane, outcome in enumerate(lane_results):
        single = lanes_compiled.simulator.simulate(
            lanes_track, parameters=None if lane_points is None else lane_points[lane]
        )
        for name in lanes_compiled.loop.output_names:
            peak = max(float(np.max(np.abs(single[name]))), 1e-300)
            lane_difference = max(lane_difference, float(np.max(np.abs(outcome[name] - single[name]))) / peak)
    per_point = lane_count * simulated_s / lanes_cpu
    stepper = lanes_compiled.loop.lane_stepper()
    print(
        f"  batched, exponential: {lane_count} points in one call "
        f"({'SIMD lanes' if stepper.compiled else 'NO lanes library: one by one'}), {lanes_cpu * 1e3:.1f} ms CPU "
        f"(best of {max(1, repeats)}): {per_point:.0f}x real time per point per core, "
        f"{per_point / best:.2f}x the single run's rate; largest difference to the {lane_count} runs one by one "
        f"{lane_difference:.1e} of an output's peak"
    )
    compiled, track, result = results["rk4"]
    steps = track.shape[0] - 1
    reference_steps = min(steps, round(reference_s / compiled.loop.settings.control_step_s))
    started = time.perf_counter()
    reference = simulate_reference(compiled.loop, track[: reference_steps + 1])
    reference_run_s = (time.perf_counter() - started) * steps / reference_steps
    name = evaluation_settings.FRONT_FLOOR_ACCELERATION
    difference = np.max(np.abs(result[name][:reference_steps] - reference[name])) / np.max(np.abs(reference[name]))
    print(
        f"  NumPy reference of the RK4 loop: {reference_run_s:.1f} s per run (from {reference_steps} steps); "
        f"compiled RK4 {reference_run_s / rates['rk4'][2]:.0f}x faster, exponential "
        f"{reference_run_s / rates['exponential'][2]:.0f}x; largest difference RK4 vs reference {difference:.1e} "
        "of the front-floor acceleration's peak"
    )
    exponential = results["exponential"][2]
    difference = np.max(np.abs(exponential[name] - result[name])) / np.max(np.abs(result[name]))
    print(f"  largest difference exponential vs RK4 over the run: {difference:.1e} of the front-floor peak")


def operations(damper) -> None:
    """Where the exponential step's work goes, in operations of the symbolic step (load-independent)."""
    from efclab.simulate.closed_loop import ClosedLoop, SimulationSettings

    settings = dataclasses.replace(evaluation_settings.EvaluationSettings(), integrator="exponential")
    counts = {}
    for strategy, substeps in (("efc", 2), ("efc", 1), ("soft", 2)):
        template = loop_cache.compiled_condition("lm", 80.0, strategy, damper, settings).loop
        loop = ClosedLoop(
            template.vehicle,
            template.dampers,
            template.strategies,
            template.sensing,
            SimulationSettings(substeps=substeps, integrator="exponential"),
        )
        counts[(strategy, substeps)] = loop.step_functions()[0].n_instructions()
    total = counts[("efc", 2)]
    substep = counts[("efc", 2)] - counts[("efc", 1)]
    law = counts[("efc", 2)] - counts[("soft", 2)]
    print(
        f"  the exponential EFC step: {total} operations (plus the dense products in C); one damper substep of both "
        f"dampers {substep} ({substep / total:.0%} per substep), EFC's law and inverse model beyond soft's "
        f"{law} ({law / total:.0%})"
    )


def accuracy(damper, run_settings, condition_list, strategies) -> None:
    """Each integrator's indices against the 12-substep RK4 reference, the largest relative difference."""
    reference_settings = dataclasses.replace(run_settings, integrator="rk4", substeps=REFERENCE_SUBSTEPS)
    worst: dict[tuple[str, str, str], tuple[float, str]] = {}
    cpu: dict[str, float] = {name: 0.0 for name in (*INTEGRATORS, "reference")}
    for profile, speed_km_per_h in condition_list:
        for strategy in strategies:
            started = time.process_time()
            truth = full_vehicle_runs.run_evaluation(
                profile, speed_km_per_h, strategy, damper=damper, settings=reference_settings
            ).indices
            cpu["reference"] += time.process_time() - started
            for integrator in INTEGRATORS:
                settings = dataclasses.replace(run_settings, integrator=integrator)
                started = time.process_time()
                indices = full_vehicle_runs.run_evaluation(
                    profile, speed_km_per_h, strategy, damper=damper, settings=settings
                ).indices
                cpu[integrator] += time.process_time() - started
                for name in evaluation_settings.INDEX_NAMES:
                    error = abs(indices.index(name) / truth.index(name) - 1.0)
                    key = (integrator, group_of(strategy), name)
                    if error >= worst.get(key, (-1.0, ""))[0]:
                        worst[key] = (error, f"{strategy} {profile} {speed_km_per_h:g}")
    print(
        f"accuracy: largest |index / index of RK4 x {REFERENCE_SUBSTEPS} - 1| over {len(condition_list)} "
        f"condition(s) x {len(strategies)} strategies ({run_settings.lead_in_s:g} s lead-in + "
        f"{run_settings.duration_s:g} s evaluated; target {ACCURACY_TARGET:.1%}); CPU s of the runs (compiles "
        f"included): " + ", ".join(f"{name} {seconds:.1f}" for name, seconds in cpu.items())
    )
    for integrator in INTEGRATORS:
        for label in ("soft, hard, PDD, EFC", *GROUPS):
            group = [k for k in worst if k[0] == integrator and k[1] == label]
            if not group:
                continue
            cells = ", ".join(f"{k[2]} {worst[k][0]:.2e} ({worst[k][1]})" for k in group)
            largest = max(worst[k][0] for k in group)
            verdict = "met" if largest <= ACCURACY_TARGET else "NOT met"
            print(f"  {integrator:>11}, {label}: {cells} -> {verdict}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--damper", help="damper file (.json MR, .toml ideal); default: the evaluation's default")
    parser.add_argument("--repeats", type=int, default=15, help="timed rounds of the two runs (best kept)")
    parser.add_argument("--smallest", action="store_true", help="a few seconds: 2 s runs, one condition")
    parser.add_argument("--skip-accuracy", action="store_true", help="time only")
    arguments = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # pin to one core
    damper = damper_choice.load_damper(arguments.damper)
    print(f"machine load average (1 min) at the start: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    if arguments.smallest:
        speed(damper, 2.0, 1, 0.05, strategy="soft")  # its loops serve the accuracy check too
        run_settings = evaluation_settings.EvaluationSettings(duration_s=5.0, lead_in_s=1.0, fade_in_s=1.0)
        condition_list, strategies = (("lm", 80.0),), ("soft",)
    else:
        speed(damper, 20.0, arguments.repeats, 2.0)
        operations(damper)
        run_settings = evaluation_settings.EvaluationSettings()
        condition_list, strategies = evaluation_settings.PAPER_CONDITIONS, evaluation_settings.STRATEGY_ORDER
    if not arguments.skip_accuracy:
        accuracy(damper, run_settings, condition_list, strategies)
    print(f"machine load average (1 min) at the end: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
