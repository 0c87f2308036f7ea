"""The ``rig`` verb: the plant and the exported controller in two processes over UDP (a thin wrapper).

``efclab rig --controller efc.toml|EFC.fmu --out DIR`` runs one condition and writes ``DIR/rig_<mode>.json``
(counters, latency p50/p99/max and histogram, deadline misses over time, indices, the offline comparison) and
its page ``DIR/rig_<mode>.png``;
``--table`` reruns Table 2/3's conditions for the seven strategies (configs written for the default damper)
through the rig in lockstep and writes ``DIR/rig_table.json`` and ``.csv`` with the difference to the in-graph
numbers of ``compare``.
"""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    rig = subparsers.add_parser(
        "rig", help="HIL rig in software: plant and exported controller in two processes, UDP every 1 ms"
    )
    rig.add_argument("--controller", metavar="EFC.toml|EFC.fmu", help="exported controller (not with --table)")
    rig.add_argument("--table", action="store_true", help="Table 2/3's conditions, seven strategies, lockstep")
    rig.add_argument("--mode", default="lockstep", help="lockstep (deterministic) or realtime (paced, 1 ms)")
    rig.add_argument("--profile", default="lm", help="wheel profile: lm or worn (default lm)")
    rig.add_argument("--speed", type=float, default=80.0, metavar="KMH", help="running speed, km/h (80)")
    rig.add_argument("--duration", type=float, default=20.0, metavar="SECONDS", help="evaluated time (20)")
    rig.add_argument("--seed", type=int, default=0, help="irregularity and noise seed (0)")
    rig.add_argument("--noise", action="store_true", help="measurement noise at the plant's sensors")
    rig.add_argument("--damper", metavar="DAMPER.toml|json", help="damper file (default: the default damper)")
    rig.add_argument("--port", type=int, default=47800, help="the controller's UDP port on 127.0.0.1 (47800)")
    rig.add_argument("--out", required=True, metavar="DIR", help="folder for the JSON report")
    rig.add_argument("--json", action="store_true", help="print the report as JSON")
    rig.set_defaults(handler=run_rig_command)


def run_rig_command(arguments: argparse.Namespace) -> int:
    from efclab.errors import InputError, check_range, check_seed
    from efclab.fileio import check_output_folder, json_text, write_json_atomic
    from efclab.rig.page import write_rig_page
    from efclab.rig.plant import RigSettings, run_rig
    from efclab.simulate.evaluation_commands import MAXIMUM_DURATION_S
    from efclab.simulate.evaluation_settings import settings_for

    out = check_output_folder(arguments.out)
    check_range(arguments.duration, "--duration", 0.0, MAXIMUM_DURATION_S, "s", low_open=True)
    seed = check_seed(arguments.seed)
    settings = settings_for(arguments.duration, noise=True) if arguments.noise else settings_for(arguments.duration)
    rig = RigSettings(mode=arguments.mode, port=arguments.port)
    if arguments.table:
        if arguments.controller or arguments.mode != "lockstep":
            raise InputError("--table runs its own seven controllers in lockstep: no --controller, no --mode")
        return _run_table(arguments, out, seed, settings, rig)
    if not arguments.controller:
        raise InputError("give --controller EFC.toml|EFC.fmu, or --table")
    report = run_rig(arguments.controller, arguments.profile, arguments.speed, seed, arguments.damper, settings, rig)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"rig_{rig.mode}.json"
    write_json_atomic(path, report)
    page = write_rig_page(report, out / f"rig_{rig.mode}.png")
    if arguments.json:
        print(json_text(report, indent=2))
        return 0
    counters, latency = report["counters"], report["latency"]
    print(
        f"rig {rig.mode}: {report['strategy']} ({arguments.controller}), {arguments.profile} {arguments.speed:g} km/h, "
        f"{counters['steps']} steps; round trip p50 {latency['p50_ms']:.3f} ms, p99 {latency['p99_ms']:.3f} ms, "
        f"max {latency['max_ms']:.3f} ms"
    )
    print(
        "  deadline misses {deadline_misses}, lost {lost}, duplicated {duplicated}, reordered {reordered}, late "
        "{late}, malformed {malformed}, NaN {nan}, resends {resends}, controller restarts {controller_restarts}, "
        "plant overruns {plant_overruns}".format(**counters)
    )
    for name, value in report["indices"].items():
        offline = report["offline_indices"][name]
        print(f"  {name:<26}{value:>12.6f}  offline {offline:>12.6f}  ({report['relative_difference'][name]:.1e})")
    print(f"wrote {path}, {page}")
    return 0


def _run_table(arguments, out, seed, settings, rig) -> int:
    import tempfile
    from pathlib import Path

    import pandas

    from efclab.export.commands import write_strategy_config
    from efclab.fileio import json_text, write_csv_atomic, write_json_atomic
    from efclab.progress import progress_bar
    from efclab.rig.plant import INDEX_NAMES, run_rig
    from efclab.simulate.evaluation_settings import PAPER_CONDITIONS, STRATEGY_ORDER
    from efclab.simulate.full_vehicle_runs import evaluate_conditions

    rows = []
    with progress_bar("rig table", unit="run", quiet=arguments.json) as progress:
        offline = evaluate_conditions(PAPER_CONDITIONS, STRATEGY_ORDER, seed, arguments.damper, settings)
        with tempfile.TemporaryDirectory(prefix="efclab-rig-table-") as folder:
            total = len(PAPER_CONDITIONS) * len(STRATEGY_ORDER)
            for strategy in STRATEGY_ORDER:
                config = Path(folder) / f"{strategy}.toml"
                write_strategy_config(strategy, str(config), arguments.damper)
                for profile, speed in PAPER_CONDITIONS:
                    report = run_rig(config, profile, speed, seed, arguments.damper, settings, rig, offline=False)
                    reference = offline.find(profile, speed, strategy)
                    row = {"strategy": strategy, "profile": profile, "speed_km_per_h": float(speed)}
                    for name in INDEX_NAMES:
                        value, expected = report["indices"][name], reference.index(name)
                        row |= {
                            f"rig_{name}": value,
                            f"offline_{name}": expected,
                            f"difference_{name}_percent": 100.0 * (value - expected) / expected,
                        }
                    row["round_trip_p99_ms"] = report["latency"]["p99_ms"]
                    rows.append(row)
                    if progress is not None:
                        progress(len(rows), total)
    out.mkdir(parents=True, exist_ok=True)
    frame = pandas.DataFrame(rows)
    write_csv_atomic(out / "rig_table.csv", frame)
    payload = {"rows": rows, "seed": seed, "settings": settings.as_dict(), "transport_delay_steps": 1}
    write_json_atomic(out / "rig_table.json", payload)
    if arguments.json:
        print(json_text(payload, indent=2))
        return 0
    print("rig (lockstep, one-step transport delay) against the in-graph run; difference in %")
    labels = ("Sperling", "jerk RMS / m/s^3", "deflection RMS / mm", "max track shift / kN")
    print(f"{'strategy':<9}{'condition':<13}" + "".join(f"{label:>30}" for label in labels))
    for row in rows:
        cells = "".join(
            f"{row[f'rig_{name}']:>14.3f} ({row[f'difference_{name}_percent']:+.2f}%)".rjust(30) for name in INDEX_NAMES
        )
        print(f"{row['strategy']:<9}{row['profile'] + ' ' + format(row['speed_km_per_h'], 'g'):<13}{cells}")
    print(f"wrote {out / 'rig_table.csv'}, {out / 'rig_table.json'}")
    return 0
