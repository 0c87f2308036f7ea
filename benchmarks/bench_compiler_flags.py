"""Benchmark: the compiled closed loops' gcc flags, compile time and run time, the defaults against alternatives.

For the exponential and the RK4 EFC loop of the evaluation (LM 80 km/h, both bogies, the identified MR damper)
and the speed ramp's loop (speed-varying, RK4, 3 substeps; its code is over ``CompilerSettings.large_code_bytes``),
each flag set compiles the same generated code into an empty cache folder (gcc's wall time, one core) and runs the
same 10 s of track; the runs are interleaved round by round and each round's time is divided by the reference
flag set's of the same round (the median of those ratios is the figure least moved by the machine's load).
Prints the flags of :class:`efclab.codegen.CompilerSettings` beside plain ``-O3`` and ``-O1`` and whether their
outputs agree with plain ``-O3`` to 1e-9 of each output's peak (they differ in the last bits: gcc fuses other
products into FMAs).

    python benchmarks/bench_compiler_flags.py [--rounds 15] [--smallest]
"""

from __future__ import annotations

import os

for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")  # one core: no BLAS threads

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from efclab.codegen import CompilerSettings, generated_code  # noqa: E402
from efclab.simulate import conditions, damper_choice, evaluation_settings, loop_cache, speed_varying  # noqa: E402
from efclab.simulate.closed_loop import ClosedLoop, CompiledSimulator  # noqa: E402

REFERENCE = ("-O3", "-march=native")


def flag_sets(template: ClosedLoop) -> dict[str, tuple[str, ...]]:
    """Plain -O3, -O1 and the flags CompilerSettings gives this loop's code (the step's C decides)."""
    chosen = CompilerSettings().flags_for(generated_code(template.step_functions()[0]))
    return {"plain -O3": REFERENCE, "-O1": ("-O1", "-march=native"), "default": chosen}


def measure(label: str, template: ClosedLoop, track: np.ndarray, state: np.ndarray | None, rounds: int) -> None:
    simulators, compile_s = {}, {}
    for name, flags in flag_sets(template).items():
        compiler = dataclasses.replace(template.settings.compiler, flags=flags, large_code_flags=flags)
        settings = dataclasses.replace(template.settings, compiler=compiler)
        loop = ClosedLoop(template.vehicle, template.dampers, template.strategies, template.sensing, settings)
        loop.step_functions()  # the symbolic step first: only gcc is timed
        shared = os.environ["EFCLAB_CACHE"]
        os.environ["EFCLAB_CACHE"] = tempfile.mkdtemp(dir=Path(shared).parent)  # nothing compiled yet
        started = time.perf_counter()
        simulators[name] = CompiledSimulator(loop)
        compile_s[name] = time.perf_counter() - started
        os.environ["EFCLAB_CACHE"] = shared
    results = {name: simulator.simulate(track, initial_state=state) for name, simulator in simulators.items()}
    times: dict[str, list[float]] = {name: [] for name in simulators}
    for _ in range(rounds):
        for name, simulator in simulators.items():
            started = time.process_time()
            simulator.simulate(track, initial_state=state, keep_states=False)
            times[name].append(time.process_time() - started)
    simulated_s = (track.shape[0] - 1) * template.settings.control_step_s
    print(f"{label}: {simulated_s:g} s simulated, {rounds} interleaved rounds")
    reference = results["plain -O3"]
    for name, flags in flag_sets(template).items():
        ratios = [mine / theirs for mine, theirs in zip(times[name], times["plain -O3"], strict=True)]
        agree = all(
            np.max(np.abs(results[name][key] - reference[key])) <= 1e-9 * max(np.max(np.abs(reference[key])), 1e-300)
            for key in reference.outputs
        )
        print(
            f"  {name:>9} ({' '.join(flags)}): gcc {compile_s[name]:.2f} s, run {min(times[name]) * 1e3:.1f} ms best, "
            f"{statistics.median(ratios):.3f} x plain -O3's time (median of paired rounds), "
            f"{simulated_s / min(times[name]):.0f}x real time; outputs {'agree' if agree else 'DIFFER'}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--smallest", action="store_true", help="one loop, 1 s, 2 rounds: a smoke test")
    arguments = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="efclab-bench-flags-") as work:
        os.environ["EFCLAB_CACHE"] = str(Path(work) / "shared")  # the loops' symbolic steps; gcc's in folders beside
        run(arguments)


def run(arguments: argparse.Namespace) -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    print(f"machine load average (1 min) at the start: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    damper = damper_choice.load_damper(None)
    seconds, rounds = (1.0, 2) if arguments.smallest else (10.0, arguments.rounds)
    for integrator in ("exponential",) if arguments.smallest else ("exponential", "rk4"):
        settings = dataclasses.replace(evaluation_settings.EvaluationSettings(), integrator=integrator)
        template = loop_cache.compiled_condition("lm", 80.0, "efc", damper, settings).loop
        track = conditions.condition_track_inputs(template.vehicle, 0, settings).values
        steps = round(seconds / settings.control_step_s)
        label = f"EFC, {integrator}, {template.settings.substeps} substeps"
        measure(label, template, track[: steps + 1], None, rounds)
    if not arguments.smallest:
        settings = evaluation_settings.EvaluationSettings()
        entry = speed_varying.speed_varying_loop("lm", "efc", damper, settings, 10.0)
        vehicle = conditions.condition_vehicle("lm", 80.0)
        track = conditions.condition_track_inputs(vehicle, 0, settings).values[: round(seconds * 1000) + 1]
        state = speed_varying.set_speed(entry, entry.loop.initial_state(), 80.0 / 3.6, 0.0)
        measure("speed ramp's loop, EFC at 80 km/h", entry.loop, track, state, rounds)
    print(f"machine load average (1 min) at the end: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
