"""Benchmark of the half-vehicle simulator and the 7-strategy sweep (700 simulations); prints measured ratios.

    /work/venv/bin/python benchmarks/bench_sweep.py [--quick] [--cold]

1. One simulation (SH and EFC, half-vehicle, ideal damper, 1 ms control step, RK4 4 x 0.25 ms): the compiled
   simulator against the plain NumPy reference on the same simulation; real-time factors.
2. The whole sweep (7 strategies x 100 frequencies, each to steady state) on each executor: a pool of 2 processes,
   CasADi's thread map on 2 threads, and serial; wall time and real-time factor.

``--cold`` first empties a private compile cache, to show the one-off compilation cost. The numbers depend on
what else the machine runs: the load average is printed with them. Ratios are measured in this one run.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time


def _best_of(repeats: int, function):
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        function()
        times.append(time.perf_counter() - started)
    return min(times)


def single_simulation(quick: bool) -> None:
    from efclab.control.strategies import make_strategy
    from efclab.models.damper.ideal_damper import IdealDamper
    from efclab.models.vehicle.half_vehicle import half_vehicle
    from efclab.simulate import (
        ClosedLoop,
        CompiledSimulator,
        control_grid,
        delayed_track_inputs,
        simulate_reference,
        sinusoidal_input,
    )

    vehicle, damper = half_vehicle(), IdealDamper.from_file()
    duration = 2.0 if quick else 10.0
    track = delayed_track_inputs(vehicle, sinusoidal_input(0.004, 1.0), control_grid(duration, 1e-3))
    print(f"1. one simulation of {duration:g} s (1 ms control step, RK4 4 x 0.25 ms)")
    print(
        f"   {'strategy':8s} {'build+load s':>12s} {'compiled s':>11s} {'reference s':>12s} {'ratio':>8s} "
        f"{'real time (compiled)':>21s} {'real time (reference)':>22s}"
    )
    for name in ("sh", "efc"):
        loop = ClosedLoop(vehicle, [damper], [make_strategy(name)])
        started = time.perf_counter()
        simulator = CompiledSimulator(loop)
        build = time.perf_counter() - started
        compiled = _best_of(5, lambda simulator=simulator: simulator.simulate(track))
        reference = _best_of(1, lambda loop=loop: simulate_reference(loop, track))
        print(
            f"   {name:8s} {build:12.3f} {compiled:11.4f} {reference:12.2f} {reference / compiled:7.0f}x "
            f"{duration / compiled:20.0f}x {duration / reference:21.2f}x"
        )


def whole_sweep(quick: bool) -> None:
    from efclab.control.strategies import STRATEGY_NAMES
    from efclab.simulate.sweep import DEFAULT_FREQUENCIES_HZ, SweepSettings, run_sweep

    frequencies = DEFAULT_FREQUENCIES_HZ[::25] if quick else DEFAULT_FREQUENCIES_HZ
    print(f"2. the sweep: {len(STRATEGY_NAMES)} strategies x {len(frequencies)} frequencies")
    rows = []
    for executor, workers, label in (
        ("process", 2, "process pool, 2 workers"),
        ("map", 2, "casadi map, 2 threads"),
        ("serial", 1, "serial"),
    ):
        settings = SweepSettings(frequencies_Hz=frequencies, executor=executor, workers=workers)
        rows.append((executor, label, run_sweep(STRATEGY_NAMES, settings)))
    serial = rows[-1][2].elapsed_s
    print(f"   {'executor':24s} {'wall s':>8s} {'simulated s':>12s} {'real time':>10s} {'vs serial':>10s}")
    for _, label, result in rows:
        print(
            f"   {label:24s} {result.elapsed_s:8.2f} {result.simulated_s:12.0f} {result.real_time_factor:9.0f}x "
            f"{serial / result.elapsed_s:9.2f}x"
        )
    executor, label, fastest = min(rows, key=lambda row: row[2].elapsed_s)
    print(f"   fastest: {label} ({fastest.elapsed_s:.2f} s for {len(fastest.points)} simulations)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", "--smallest", dest="quick", action="store_true", help="shorter runs (a smoke test of this script)"
    )
    parser.add_argument("--cold", action="store_true", help="start from an empty compile cache")
    arguments = parser.parse_args()
    load = os.getloadavg()
    print(f"machine: {os.cpu_count()} CPUs, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    if arguments.cold:
        with tempfile.TemporaryDirectory(prefix="efclab-bench-cache-") as cache:
            os.environ["EFCLAB_CACHE"] = cache  # the sweep's worker processes inherit it
            single_simulation(arguments.quick)
            whole_sweep(arguments.quick)
    else:
        single_simulation(arguments.quick)
        whole_sweep(arguments.quick)


if __name__ == "__main__":
    main()
