"""Benchmark: the exported controller's round trip, in-graph vs C library vs FMU vs rig, measured in one run.

Prints, with CPU time beside wall time and the machine load (``os.getloadavg``):

1. per controller step (one damper), the cost of the step alone: the Python controller (NumPy,
   ExportedController.step), the exported C library through ctypes, the FMU through FMPy's low-level API
   (setReal, doStep, getReal); ratios against the C library;
2. the full-vehicle closed loop (EFC, lm 80 km/h, MR damper, two dampers) of ``--seconds`` simulated: the in-graph
   compiled loop (controller inside the generated C), the compiled plant with the C library, with the FMU; the
   real-time factor of each (simulated / wall seconds) and the ratio to the in-graph loop;
3. ``--realtime SECONDS`` (default 60): the rig in realtime mode at 1 ms (plant and C-library controller in two
   processes over UDP): round-trip p50 / p99 / max and deadline misses over that many simulated seconds.

    python benchmarks/bench_controller.py [--seconds 20] [--realtime 60] [--steps 20000]
"""

from __future__ import annotations

import os

for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402


def timed(function, *arguments):
    started, cpu_started = time.perf_counter(), time.process_time()
    value = function(*arguments)
    return time.perf_counter() - started, time.process_time() - cpu_started, value


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} / {five:.2f} / {fifteen:.2f} on {os.cpu_count()} CPUs"


def step_costs(config: Path, fmu: Path, steps: int) -> None:
    from efclab.backend import NUMPY
    from efclab.export.closed_loop import CLibrary, CLibraryController, FMUController
    from efclab.export.config import ControllerConfig, ExportedController

    generator = np.random.default_rng(0)
    raw = generator.standard_normal((steps, 4)) * np.array([0.3, 0.03, 0.004, 0.03])
    controller = ExportedController(ControllerConfig.read(config))

    python_steps = max(steps // 10, 100)  # the NumPy controller is slow: fewer steps, per-step cost reported

    def python_loop():
        state = controller.initial_state()
        for row in raw[:python_steps]:
            state, _, _, _ = controller.step(NUMPY, state, row)

    def run(instance):
        for row in raw:
            instance.step(row)

    library = CLibraryController(CLibrary(config))
    fmu_instance = FMUController(fmu, "benchmark")
    results = {}
    for label, function, count in (
        ("Python (NumPy) controller", python_loop, python_steps),
        ("C library (ctypes)", lambda: run(library), steps),
        ("FMU (FMPy setReal/doStep/getReal)", lambda: run(fmu_instance), steps),
    ):
        wall, cpu, _ = timed(function)
        results[label] = (wall / count, cpu / count)
    fmu_instance.close()
    reference = results["C library (ctypes)"][0]
    print(f"1. one controller step (one damper), {steps} steps ({python_steps} for Python); {load()}")
    for label, (wall, cpu) in results.items():
        print(f"   {label:<36} {wall * 1e6:9.2f} us wall  {cpu * 1e6:9.2f} us CPU   x{wall / reference:7.2f}")


def closed_loops(config: Path, fmu: Path, seconds: float) -> None:
    from efclab.export.closed_loop import run_exported_evaluation
    from efclab.simulate.evaluation_settings import settings_for
    from efclab.simulate.full_vehicle_runs import run_evaluation

    settings = settings_for(duration_s=max(seconds - 1.0, 5.0), lead_in_s=1.0, fade_in_s=0.5)
    simulated = settings.total_s
    # warm the caches (compilation) outside the timing
    run_evaluation("lm", 80.0, "efc", settings=settings)
    run_exported_evaluation("lm", 80.0, config, settings=settings)
    rows = []
    wall, cpu, in_graph = timed(run_evaluation, "lm", 80.0, "efc", None, 0, None, settings)
    rows.append(("in-graph compiled loop", wall, cpu, None, in_graph.indices))
    for label, path in (("compiled plant + C library", config), ("compiled plant + FMU", fmu)):
        wall, cpu, (run, info) = timed(run_exported_evaluation, "lm", 80.0, path, 0, None, settings)
        rows.append((label, wall, cpu, info, run.indices))
    base = rows[0][1]
    print(f"2. full-vehicle closed loop, EFC, lm 80 km/h, {simulated:g} s simulated, 2 dampers; {load()}")
    for label, wall, cpu, info, indices in rows:
        difference = max(
            abs(indices.index(name) - in_graph.indices.index(name)) / abs(in_graph.indices.index(name))
            for name in ("sperling", "jerk_rms_m_per_s3", "deflection_rms_mm", "track_shift_force_max_kN")
        )
        extra = ""
        if info is not None:
            per_step = info.controller_seconds / info.steps * 1e6
            extra = f"  controller {per_step:6.1f} us/step (2 dampers), plant reruns {info.plant_reruns}"
        print(
            f"   {label:<28} {wall:7.2f} s wall {cpu:7.2f} s CPU  {simulated / wall:8.1f}x real time  "
            f"x{wall / base:6.1f} the in-graph  max index difference {difference:.1e}{extra}"
        )


def realtime(config: Path, seconds: float) -> None:
    from efclab.rig.plant import RigSettings, run_rig
    from efclab.simulate.evaluation_settings import settings_for

    settings = settings_for(duration_s=max(seconds - 1.0, 5.0), lead_in_s=1.0, fade_in_s=0.5, noise=True)
    before = load()
    wall, cpu, report = timed(run_rig, config, "lm", 80.0, 0, None, settings, RigSettings(mode="realtime"), False)
    counters, latency = report["counters"], report["latency"]
    print(f"3. rig, realtime at 1 ms, {settings.total_s:g} s simulated (C library controller); before: {before}")
    print(
        f"   round trip p50 {latency['p50_ms']:.3f} ms, p99 {latency['p99_ms']:.3f} ms, max {latency['max_ms']:.3f} ms;"
        f" deadline misses {counters['deadline_misses']} of {counters['steps']} "
        f"({100 * counters['deadline_misses'] / counters['steps']:.2f} %), late {counters['late']}, lost "
        f"{counters['lost']}, plant overruns {counters['plant_overruns']}; wall {wall:.1f} s, plant CPU {cpu:.1f} s;"
        f" after: {load()}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds of the closed loops")
    parser.add_argument("--realtime", type=float, default=60.0, help="simulated seconds of the realtime rig (0: skip)")
    parser.add_argument("--steps", type=int, default=20000, help="controller steps of the step-cost part")
    parser.add_argument("--smallest", action="store_true", help="seconds: 0.5 s loops, 500 steps, no realtime rig")
    arguments = parser.parse_args()
    if arguments.smallest:
        arguments.seconds, arguments.realtime, arguments.steps = 0.5, 0.0, 500
    from efclab.export.commands import write_strategy_config
    from efclab.export.fmu import build_fmu

    with tempfile.TemporaryDirectory(prefix="efclab-bench-controller-") as folder:
        config = Path(folder) / "efc.toml"
        write_strategy_config("efc", str(config))
        wall, cpu, fmu = timed(build_fmu, config, Path(folder) / "efc.fmu")
        print(f"FMU: {fmu.stat().st_size} bytes, built in {wall:.2f} s wall ({cpu:.2f} s CPU of this process)")
        step_costs(config, fmu, arguments.steps)
        closed_loops(config, fmu, arguments.seconds)
        if arguments.realtime > 0:
            realtime(config, arguments.realtime)


if __name__ == "__main__":
    main()
