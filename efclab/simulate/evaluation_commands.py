"""The ``evaluate``, ``compare`` and ``calibrate-track`` verbs: thin wrappers over
:mod:`efclab.simulate.full_vehicle_runs`, :mod:`efclab.simulate.compare` and
:mod:`efclab.simulate.track_calibration`.

``efclab evaluate --profile lm --speed 80`` prints the paper's indices per strategy with the change against soft
(positive: better); ``--json`` prints ``{"results": [{"strategy", "sperling", "jerk_rms_m_per_s3",
"deflection_rms_mm", "track_shift_force_max_kN", ...}, ...], ...}``.

``efclab compare --out DIR`` writes DIR/compare/{indices, moving_sperling, spectra, time_histories, speed_ramp,
delay}.csv (the formats read by the report), a PNG beside each and compare.manifest.json; ``--quick`` reduces
the work (docs/evaluation.md); ``--table-seeds N`` adds the index table on seeds 0..N-1 (indices_by_seed.csv,
its means indices_mean.csv and rankings.csv).

``efclab calibrate-track --out TRACK.toml`` finds the amplitude factor of the track spectrum that gives the soft
suspension the paper's Sperling index on the LM wheel at 80 km/h and writes the track file with its provenance.

Bad input (unknown profile or strategy, speed <= 0 or above the critical speed, a damper file that fails its
schema, bad options) is one line on stderr and exit status 2, and nothing is written; a diverged simulation is
reported with the time it diverged (exit status 3).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from efclab.errors import InputError, check_range, check_seed
from efclab.fileio import check_output_file, check_output_folder, json_text
from efclab.layout import COMPARE_FOLDER
from efclab.progress import progress_bar


def _seed(value: int) -> int:
    return check_seed(value)


# Upper bounds of the size-like options: what finishes on a workstation. A simulated second of one strategy holds
# about 1.5 MB at its peak (measured: 170 MB at 10 s, 300 MB at 100 s), so 600 s stays under 1 GB; the paper's
# runs are 20 s. The delay study of the paper ends at 100 ms. A seed of the table is 28 simulations.
MAXIMUM_DURATION_S = 600.0
# Below walking pace the creep damping 2 f22 / v makes the loop so stiff that its substeps, and the time, grow as
# 1/v (measured, 5 s of soft on lm: 5 s of CPU at 5 km/h, 10 s at 1 km/h, over 2 minutes at 0.1 km/h).
MINIMUM_SPEED_KM_PER_H = 5.0
MAXIMUM_DELAY_MS = 100.0
MAXIMUM_TABLE_SEEDS = 100
MAXIMUM_CALIBRATION_SEEDS = 100


def _add_common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=int, default=0, help="irregularity (and noise) seed (default 0)")
    parser.add_argument(
        "--damper",
        metavar="DAMPER.toml|json",
        help="damper file: .toml ideal damper, .json identified MR damper (default: the shipped default damper)",
    )
    parser.add_argument("--noise", action="store_true", help="add measurement noise (docs/evaluation.md levels)")
    parser.add_argument("--delay-ms", type=float, default=0.0, help="extra delay in the sensing chain, ms")
    parser.add_argument("--track", metavar="TRACK.toml", help="track file (default: data/track/calibrated_track.toml)")


def register(subparsers: argparse._SubParsersAction) -> None:
    evaluate = subparsers.add_parser(
        "evaluate", help="full-vehicle closed loop on a random track: Sperling, jerk, deflection, track shift force"
    )
    evaluate.add_argument("--profile", required=True, help="wheel profile: lm (conicity 0.1) or worn (0.39)")
    evaluate.add_argument("--speed", required=True, type=float, metavar="KMH", help="running speed, km/h")
    evaluate.add_argument(
        "--strategies", default="soft,hard,sh,add,pdd,shadd,efc", help="comma-separated (default: all seven)"
    )
    evaluate.add_argument("--duration", type=float, default=20.0, metavar="SECONDS", help="evaluated time (20)")
    evaluate.add_argument("--json", action="store_true", help="print JSON instead of a table")
    _add_common(evaluate)
    evaluate.set_defaults(handler=run_evaluate_command)

    compare = subparsers.add_parser(
        "compare",
        help="Tables 2-4, moving Sperling, spectra, time histories, speed ramp and delay study -> DIR/compare/",
    )
    compare.add_argument("--out", required=True, metavar="DIR", help="results folder (writes DIR/compare/*)")
    compare.add_argument("--quick", action="store_true", help="reduced durations and delays (docs/evaluation.md)")
    compare.add_argument("--strategies", default="soft,hard,sh,add,pdd,shadd,efc", help="comma-separated")
    compare.add_argument("--skip", default="", metavar="ramp,delay", help="parts to leave out: ramp, delay")
    compare.add_argument("--no-figures", action="store_true", help="write the CSV files only")
    compare.add_argument(
        "--table-seeds",
        type=int,
        default=0,
        metavar="N",
        help="also the index table on seeds 0..N-1: indices_by_seed.csv, indices_mean.csv, rankings.csv, "
        "paired_differences.csv and condition_rankings.csv (95 %% t-intervals against soft) (default 0)",
    )
    compare.add_argument(
        "--controller",
        action="append",
        default=[],
        metavar="[LABEL=]EFC.toml",
        help="a tuned EFC config (efclab tune --out): an extra column efc:LABEL (default label: tuned) in the "
        "tables, bars, spectra and moving Sperling; repeatable",
    )
    compare.add_argument(
        "--workers",
        type=int,
        default=None,
        help="worker processes for the runs (default: one per CPU; 1: in this process, which a small job without "
        "the ramp and the delay study is faster in: a worker costs ~2 s to start; the same files with any number)",
    )
    compare.add_argument("--json", action="store_true", help="print a JSON summary")
    _add_common(compare)
    compare.set_defaults(handler=run_compare_command)

    calibrate = subparsers.add_parser(
        "calibrate-track", help="amplitude factor of the track spectrum for the paper's soft LM 80 km/h Sperling"
    )
    calibrate.add_argument("--out", required=True, metavar="TRACK.toml", help="track file to write")
    calibrate.add_argument("--target", type=float, default=2.29, help="Sperling index of soft (paper Table 3: 2.29)")
    calibrate.add_argument(
        "--seeds", type=int, help="seeds 0..N-1 averaged (default 8; with --indices 4, each point runs 16 simulations)"
    )
    calibrate.add_argument("--damper", metavar="DAMPER.toml|json", help="damper file (default: the default damper)")
    calibrate.add_argument("--track", metavar="TRACK.toml", help="starting track file (default: the shipped one)")
    calibrate.add_argument(
        "--indices",
        action="store_true",
        help="calibrate amplitude and shape (German Omega_c, Omega_r) so that soft matches the paper's soft "
        "Sperling, deflection and jerk in all four conditions (least squares on relative errors; --seeds default 4)",
    )
    calibrate.add_argument("--budget", type=int, default=30, help="with --indices: evaluated points (default 30)")
    calibrate.add_argument("--workers", type=int, help="with --indices: worker processes (default: one per CPU)")
    calibrate.add_argument("--json", action="store_true", help="print the calibration as JSON")
    calibrate.set_defaults(handler=run_calibrate_command)


def settings_from_arguments(arguments: argparse.Namespace, duration_s: float | None = None, **changes):
    """The evaluation settings the common options ask for (--track, --delay-ms, --noise ...), checked."""
    from efclab.simulate.evaluation_settings import read_track_settings, settings_for

    delay_ms = check_range(getattr(arguments, "delay_ms", 0.0), "--delay-ms", 0.0, MAXIMUM_DELAY_MS, "ms")
    if delay_ms:
        changes["delay_s"] = delay_ms * 1e-3
    if getattr(arguments, "noise", False):
        changes["noise"] = True
    if getattr(arguments, "track", None):
        changes["track"] = read_track_settings(arguments.track)
    return settings_for(duration_s, **changes)


def _input_files(arguments: argparse.Namespace) -> list[Path]:
    from efclab.fileio import data_file

    files = [data_file("vehicle", "full_vehicle.toml")]
    files.append(
        Path(arguments.track) if getattr(arguments, "track", None) else data_file("track", "calibrated_track.toml")
    )
    if getattr(arguments, "damper", None):
        files.append(Path(arguments.damper))
    return files


def _format_table(rows, soft) -> str:
    from efclab.simulate.full_vehicle_runs import change_against_soft_percent

    header = (
        f"{'strategy':<9}{'Sperling':>16}{'jerk RMS / m/s^3':>22}{'deflection RMS / mm':>24}"
        f"{'max track shift / kN':>25}"
    )
    lines = [header]
    for row in rows:
        cells = []
        for name, width in (
            ("sperling", 16),
            ("jerk_rms_m_per_s3", 22),
            ("deflection_rms_mm", 24),
            ("track_shift_force_max_kN", 25),
        ):
            value = row.index(name)
            text = f"{value:.3f}" if name != "track_shift_force_max_kN" else f"{value:.2f}"
            if soft is not None and row.strategy != "soft":
                text += f" ({change_against_soft_percent(value, soft.index(name)):+.1f}%)"
            cells.append(f"{text:>{width}}")
        lines.append(f"{row.strategy:<9}" + "".join(cells))
    return "\n".join(lines)


def run_evaluate_command(arguments: argparse.Namespace) -> int:
    from efclab.simulate.conditions import check_condition, critical_speed_km_per_h
    from efclab.simulate.damper_choice import describe_damper, load_damper
    from efclab.simulate.evaluation_settings import parse_strategies
    from efclab.simulate.full_vehicle_runs import change_against_soft_percent, evaluate_strategies

    names = parse_strategies(arguments.strategies)
    check_condition(arguments.profile, arguments.speed)
    check_range(arguments.speed, "--speed", MINIMUM_SPEED_KM_PER_H, 400.0, "km/h")
    check_range(arguments.duration, "--duration", 0.0, MAXIMUM_DURATION_S, "s", low_open=True)
    seed = _seed(arguments.seed)
    settings = settings_from_arguments(arguments, arguments.duration)
    damper = load_damper(arguments.damper)
    evaluated = names if "soft" in names else ("soft", *names)
    with progress_bar("evaluate", unit="run", quiet=arguments.json) as progress:
        table = evaluate_strategies(
            arguments.profile, arguments.speed, evaluated, seed, damper, settings, None, progress
        )
    soft = table.find(arguments.profile, arguments.speed, "soft")
    rows = [row for row in table.rows if row.strategy in names]
    if arguments.json:
        results = []
        for row in rows:
            entry = row.as_dict()
            entry["change_against_soft_percent"] = {
                name: change_against_soft_percent(row.index(name), soft.index(name))
                for name in ("sperling", "jerk_rms_m_per_s3", "deflection_rms_mm", "track_shift_force_max_kN")
            }
            results.append(entry)
        payload = {
            "results": results,
            "profile": arguments.profile,
            "speed_km_per_h": float(arguments.speed),
            "seed": seed,
            "duration_s": settings.duration_s,
            "critical_speed_km_per_h": critical_speed_km_per_h(arguments.profile),
            "damper": describe_damper(damper),
            "settings": settings.as_dict(),
        }
        print(json_text(payload, indent=2))
        return 0
    print(
        f"{arguments.profile} wheel, {arguments.speed:g} km/h, seed {seed}, {settings.duration_s:g} s after a "
        f"{settings.lead_in_s:g} s lead-in; damper {type(damper).__name__}; (change against soft, positive: better)"
    )
    print(_format_table(rows, soft))
    print(
        "Sperling: front floor, lateral, GB/T 5599-2019 frequency domain, 5 s segments, rect window, mean; jerk at "
        "the damper mounting points after a 30 Hz low-pass"
    )
    return 0


def run_compare_command(arguments: argparse.Namespace) -> int:
    import dataclasses

    from efclab.fileio import manifest, write_json_atomic
    from efclab.parallel import available_cpus, open_executor
    from efclab.simulate.compare import CompareSettings, run_compare, write_compare
    from efclab.simulate.conditions import check_condition
    from efclab.simulate.damper_choice import describe_damper, load_damper
    from efclab.simulate.evaluation_settings import parse_strategies
    from efclab.simulate.tuned_controllers import read_tuned_controllers

    names = parse_strategies(arguments.strategies)
    controllers = read_tuned_controllers(arguments.controller)
    skip = {item.strip() for item in arguments.skip.split(",") if item.strip()}
    unknown = skip - {"ramp", "delay"}
    if unknown:
        raise InputError(f"--skip: unknown part(s) {', '.join(sorted(unknown))} (ramp, delay)")
    seed = _seed(arguments.seed)
    out = Path(arguments.out)
    check_output_folder(out / "compare", "--out")
    base = settings_from_arguments(arguments)
    settings = (CompareSettings.quick if arguments.quick else CompareSettings.paper)(seed, names, base)
    check_range(arguments.table_seeds, "--table-seeds", 0, MAXIMUM_TABLE_SEEDS)
    settings = dataclasses.replace(
        settings,
        ramp=None if "ramp" in skip else settings.ramp,
        delay=None if "delay" in skip else settings.delay,
        table_seeds=tuple(range(arguments.table_seeds)),
        controllers=controllers,
    )
    for profile, speed in settings.conditions:
        check_condition(profile, speed)
    workers = available_cpus() if arguments.workers is None else check_range(arguments.workers, "--workers", 1, 64)
    damper = load_damper(arguments.damper)
    quiet = arguments.json or not sys.stderr.isatty()

    def status(text: str) -> None:
        if not quiet:
            print(f"\r{text:<40}", end="", file=sys.stderr, flush=True)

    with open_executor(workers) as executor:
        result = run_compare(settings, damper, progress=status, executor=executor)
    if not quiet:
        print(file=sys.stderr)
    folder = out / COMPARE_FOLDER
    written = write_compare(result, folder, figures=not arguments.no_figures)
    summary = {"settings": settings.as_dict(), "damper": describe_damper(damper), "quick": arguments.quick}
    write_json_atomic(
        folder / "compare.manifest.json",
        manifest(
            "efclab compare",
            summary,
            [*_input_files(arguments), *(Path(controller.source) for controller in controllers if controller.source)],
            seed,
        ),
    )
    if arguments.json:
        print(
            json_text(
                {"files": [str(path) for path in written], "results": [row.as_dict() for row in result.table.rows]},
                indent=2,
            )
        )
    else:
        print(f"wrote {len(written)} files to {folder}")
    return 0


def run_calibrate_command(arguments: argparse.Namespace) -> int:
    from efclab.fileio import manifest, write_json_atomic, write_text_atomic
    from efclab.simulate.damper_choice import load_damper
    from efclab.simulate.track_calibration import calibrate_track, track_file_text

    if arguments.indices:
        return _run_index_calibration(arguments)
    # Sperling's scale ends near 5 ("dangerous"); the paper's soft LM 80 km/h value is 2.29
    check_range(arguments.target, "--target", 0.0, 5.0, low_open=True)
    seeds = 8 if arguments.seeds is None else arguments.seeds
    check_range(seeds, "--seeds", 1, MAXIMUM_CALIBRATION_SEEDS)
    out = check_output_file(arguments.out, "--out")
    settings = settings_from_arguments(arguments)
    load_damper(arguments.damper)  # checks the file before the runs
    # the file, not the model: the calibration records the damper file and its sha256
    calibration = calibrate_track(arguments.target, range(seeds), damper=arguments.damper, settings=settings)
    write_text_atomic(out, track_file_text(calibration, settings))
    write_json_atomic(
        out.with_suffix(".manifest.json"),
        manifest("efclab calibrate-track", calibration.as_dict(), _input_files(arguments)),
    )
    if arguments.json:
        print(json_text(calibration.as_dict(), indent=2))
    else:
        print(
            f"amplitude factor {calibration.track.amplitude_factor:.4f}: soft LM 80 km/h Sperling "
            f"{calibration.mean_sperling:.4f} (target {calibration.target_sperling:g}, {len(calibration.seeds)} seeds) "
            f"-> {out}"
        )
    return 0


def _run_index_calibration(arguments: argparse.Namespace) -> int:
    """``calibrate-track --indices``: amplitude and shape on soft's three indices in the four conditions."""
    from efclab.fileio import manifest, write_json_atomic, write_text_atomic
    from efclab.parallel import open_executor
    from efclab.simulate.damper_choice import load_damper
    from efclab.simulate.track_calibration import calibrate_soft_indices, track_file_text

    seeds = 4 if arguments.seeds is None else arguments.seeds
    check_range(seeds, "--seeds", 1, MAXIMUM_CALIBRATION_SEEDS)
    check_range(arguments.budget, "--budget", 2, 1000)
    if arguments.workers is not None:
        check_range(arguments.workers, "--workers", 1, 64)
    out = check_output_file(arguments.out, "--out")
    settings = settings_from_arguments(arguments)
    load_damper(arguments.damper)
    with open_executor(arguments.workers) as executor:
        result = calibrate_soft_indices(
            range(seeds), damper=arguments.damper, settings=settings, budget=arguments.budget, executor=executor
        )
    after = result.after
    note = (
        f"calibrated (multi-index, efclab calibrate-track --indices): amplitude {after.amplitude_factor:.4f}, "
        f"Omega_c {after.cutoff_wavenumber_rad_per_m:.4f} rad/m, Omega_r {after.roll_off_wavenumber_rad_per_m:.5f} "
        f"rad/m by least squares on the relative errors of soft's Sperling, RMS deflection and RMS jerk against the "
        f"paper's Tables 2-3 in the four conditions, means over seeds {result.seeds[0]}-{result.seeds[-1]}; sum of "
        f"squares {result.cost_before:.4f} -> {result.cost_after:.4f} ({result.evaluations} evaluations)"
    )
    if result.damper_file:
        note += f"; damper {result.damper_file} (sha256 {result.damper_sha256})"
    write_text_atomic(out, track_file_text(result.calibration(settings), settings, shape_note=note, how=note))
    write_json_atomic(
        out.with_suffix(".manifest.json"),
        manifest("efclab calibrate-track --indices", result.as_dict(), _input_files(arguments)),
    )
    if arguments.json:
        print(json_text(result.as_dict(), indent=2))
    else:
        for row in result.rows():
            print(
                f"{row['profile']:4s} {row['speed_km_per_h']:5.0f} {row['index']:18s} paper {row['paper']:6.2f} "
                f"before {row['before']:6.2f} ({row['error_before_percent']:+6.1f} %) after {row['after']:6.2f} "
                f"({row['error_after_percent']:+6.1f} %)"
            )
        print(f"{note} -> {out}")
    return 0
