"""The ``sweep`` and ``linear-response`` verbs: thin wrappers over :mod:`efclab.simulate.sweep` and
:mod:`efclab.models.linearise`.

``efclab sweep --out DIR/sweep.csv`` writes one row per (strategy, frequency) with the columns
``strategy, frequency_Hz, transmissibility, hc_max_J, lambda_mean`` (lambda_mean empty except for efc) and
``sweep.manifest.json`` beside it; ``--plot`` adds a Fig. 5/6-like figure, ``--beta-study`` the Fig. 6 table
``beta, frequency_Hz, transmissibility, lambda_mean``. Bad input: one line, exit status 2, nothing written.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from efclab.errors import InputError, check_range
from efclab.progress import progress_bar

# Upper bounds of the size-like options (what finishes: each frequency of each strategy is one simulation of
# --settling-time plus the evaluated periods; the paper's sweep is 100 frequencies after 10 s).
MAXIMUM_FREQUENCIES = 10_000
MAXIMUM_BETAS = 50
MAXIMUM_WORKERS = 64
MAXIMUM_SETTLING_TIME_S = 600.0
MAXIMUM_AMPLITUDE_MM = 100.0
MAXIMUM_DAMPING_NS_PER_M = 1.0e7


def _number_list(text: str, option: str) -> list[float]:
    values = []
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        try:
            value = float(item)
        except ValueError:
            raise InputError(f"{option}: '{item}' is not a number") from None
        if not math.isfinite(value):
            raise InputError(f"{option}: '{item}' is not finite")
        values.append(value)
    if not values:
        raise InputError(f"{option}: no values given")
    return values


def _frequencies(text: str | None) -> tuple[float, ...] | None:
    """``START:STOP:STEP`` (inclusive, Hz) or a comma-separated list; None keeps the paper's 0.1:10:0.1."""
    if text is None:
        return None
    if ":" in text:
        parts = _number_list(text.replace(":", ","), "--frequencies")
        if len(parts) != 3 or parts[2] <= 0 or parts[1] < parts[0]:
            raise InputError("--frequencies: give START:STOP:STEP in Hz with STEP > 0 and STOP >= START")
        start, stop, step = parts
        count = int(math.floor((stop - start) / step + 1e-9)) + 1
        check_range(count, "--frequencies: the number of frequencies", 1, MAXIMUM_FREQUENCIES)
        return tuple(round(start + index * step, 10) for index in range(count))
    values = tuple(_number_list(text, "--frequencies"))
    check_range(len(values), "--frequencies: the number of frequencies", 1, MAXIMUM_FREQUENCIES)
    return values


def register(subparsers: argparse._SubParsersAction) -> None:
    sweep = subparsers.add_parser(
        "sweep", help="half-vehicle frequency sweep of the control strategies (paper Figs. 5-7)"
    )
    sweep.add_argument(
        "--strategies",
        default="soft,hard,sh,add,pdd,shadd,efc",
        help="comma-separated strategies (default: all seven)",
    )
    sweep.add_argument("--beta", type=float, help="EFC weighting coefficient beta, s/m (default 20)")
    sweep.add_argument("--out", required=True, metavar="SWEEP.csv", help="results table to write")
    sweep.add_argument("--plot", metavar="SWEEP.png", help="also draw transmissibility and H_c,max versus frequency")
    sweep.add_argument(
        "--frequencies", metavar="START:STOP:STEP", help="frequencies in Hz, or a list (default 0.1:10:0.1)"
    )
    sweep.add_argument("--amplitude-mm", type=float, default=4.0, help="track displacement amplitude (default 4)")
    sweep.add_argument(
        "--settling-time", type=float, default=10.0, metavar="SECONDS", help="time before evaluation (default 10)"
    )
    sweep.add_argument("--workers", type=int, default=2, help="worker processes (default 2; 1: in-process)")
    sweep.add_argument(
        "--beta-study",
        metavar="B1,B2,...",
        help="also sweep EFC at these betas (s/m) and write beta_study.csv beside --out (paper Fig. 6)",
    )
    sweep.add_argument("--vehicle", metavar="HALF_VEHICLE.toml", help="half-vehicle parameters (default: shipped)")
    sweep.add_argument("--damper", metavar="IDEAL_DAMPER.toml", help="ideal damper parameters (default: shipped)")
    sweep.set_defaults(handler=run_sweep_command)

    linear = subparsers.add_parser(
        "linear-response",
        help="half-vehicle linear characteristics at constant damping: phase dy_c/dy_cf and |dy_c/y_r| (Fig. 3)",
    )
    linear.add_argument(
        "--damping",
        default="15e3,45e3,85e3,115e3",
        metavar="C1,C2,...",
        help="constant damping coefficients, N*s/m (default: c_min, soft, hard, c_max of the shipped damper)",
    )
    linear.add_argument("--out", required=True, metavar="RESPONSE.csv", help="table to write")
    linear.add_argument("--plot", metavar="RESPONSE.png", help="also draw the two characteristics")
    linear.add_argument("--vehicle", metavar="HALF_VEHICLE.toml", help="half-vehicle parameters (default: shipped)")
    linear.add_argument("--damper", metavar="IDEAL_DAMPER.toml", help="ideal damper parameters (default: shipped)")
    linear.set_defaults(handler=run_linear_response_command)


def _models(arguments: argparse.Namespace):
    from efclab.models.damper.ideal_damper import IdealDamper
    from efclab.models.vehicle.half_vehicle import default_parameter_path, load_half_vehicle_parameters

    vehicle_path = Path(arguments.vehicle) if arguments.vehicle else default_parameter_path()
    damper_path = Path(arguments.damper) if arguments.damper else None
    parameters = load_half_vehicle_parameters(vehicle_path)
    damper = IdealDamper.from_file(damper_path)
    if damper_path is None:
        from efclab.fileio import data_file

        damper_path = data_file("damper", "ideal_damper.toml")
    return parameters, damper, [vehicle_path, damper_path]


def _check_outputs(out: str, plot: str | None) -> None:
    """Before any work: the table and the figure can be written (and the figure's extension is one matplotlib
    draws), so that a bad --plot never leaves a table without its manifest."""
    from efclab.fileio import check_output_file, check_plot_file

    check_output_file(out, "--out")
    check_plot_file(plot, "--plot")


def run_sweep_command(arguments: argparse.Namespace) -> int:
    from efclab.fileio import manifest, write_json_atomic
    from efclab.simulate.closed_loop import SimulationSettings
    from efclab.simulate.sweep import SweepSettings, beta_study, run_sweep, strategy_specs, write_sweep_csv

    names = [name.strip() for name in arguments.strategies.split(",") if name.strip()]
    if not names:
        raise InputError("--strategies: no strategy given")
    if arguments.beta is not None and not (math.isfinite(arguments.beta) and arguments.beta >= 0):
        raise InputError(f"--beta must be a finite number >= 0, got {arguments.beta}")
    specs = strategy_specs(names, beta_s_per_m=arguments.beta)
    betas = _number_list(arguments.beta_study, "--beta-study") if arguments.beta_study else None
    if betas is not None and any(value < 0 for value in betas):
        raise InputError("--beta-study: betas must be >= 0")
    if betas is not None:
        check_range(len(betas), "--beta-study: the number of betas", 1, MAXIMUM_BETAS)
    check_range(arguments.workers, "--workers", 1, MAXIMUM_WORKERS)
    check_range(arguments.settling_time, "--settling-time", 0.0, MAXIMUM_SETTLING_TIME_S, "s", low_open=True)
    check_range(arguments.amplitude_mm, "--amplitude-mm", 0.0, MAXIMUM_AMPLITUDE_MM, "mm", low_open=True)
    _check_outputs(arguments.out, arguments.plot)
    if betas is not None:
        from efclab.fileio import check_output_file

        check_output_file(Path(arguments.out).parent / "beta_study.csv", "--out")
    parameters, damper, input_files = _models(arguments)
    options = {
        "amplitude_m": arguments.amplitude_mm * 1e-3,
        "settling_time_s": arguments.settling_time,
        "workers": arguments.workers,
        "executor": "process" if arguments.workers > 1 else "serial",
        "simulation": SimulationSettings(),
    }
    frequencies = _frequencies(arguments.frequencies)
    if frequencies is not None:
        options["frequencies_Hz"] = frequencies
    try:
        settings = SweepSettings(**options)
    except ValueError as error:
        raise InputError(str(error)) from None

    with progress_bar("sweep") as progress:
        result = run_sweep(specs, settings, parameters, damper, progress=progress)
    out = Path(arguments.out)
    write_sweep_csv(result.to_pandas(), out)
    summary = result.summary()
    if betas is not None:
        frame, study = beta_study(betas, settings, parameters, damper)
        beta_path = out.parent / "beta_study.csv"
        write_sweep_csv(frame, beta_path)
        summary["beta_study"] = {"betas_s_per_m": betas, "file": str(beta_path), "elapsed_s": study.elapsed_s}
    if arguments.plot:
        from efclab.simulate.plotting import plot_sweep

        plot_sweep(result.to_pandas(), arguments.plot)
    write_json_atomic(out.with_suffix(".manifest.json"), manifest("efclab sweep", summary, input_files))
    return 0


def run_linear_response_command(arguments: argparse.Namespace) -> int:
    import numpy as np
    import pandas

    from efclab.fileio import manifest, write_json_atomic
    from efclab.models.linearise import linearise
    from efclab.models.vehicle.half_vehicle import half_vehicle
    from efclab.simulate.sweep import write_sweep_csv

    dampings = _number_list(arguments.damping, "--damping")
    for value in dampings:  # beyond 100 times the hard setting the secondary suspension is rigid
        check_range(value, "--damping", 0.0, MAXIMUM_DAMPING_NS_PER_M, "N*s/m", low_open=True)
    _check_outputs(arguments.out, arguments.plot)
    parameters, damper, input_files = _models(arguments)
    vehicle = half_vehicle(parameters)
    frequencies = np.round(np.arange(1, 1001) * 0.01, 10)  # 0.01-10 Hz
    rows, curves = [], {}
    for damping in dampings:
        response = linearise(vehicle, [damper], [damping]).frequency_response(frequencies)
        phase, magnitude = response.velocity_phase_deg(), response.velocity_magnitude_per_s()
        curves[f"c = {damping / 1e3:g} kN·s/m"] = (phase, magnitude)
        rows.append(
            pandas.DataFrame(
                {
                    "damping_Ns_per_m": damping,
                    "frequency_Hz": frequencies,
                    "velocity_phase_deg": phase,
                    "velocity_magnitude_per_s": magnitude,
                    "transmissibility": response.transmissibility(),
                }
            )
        )
    out = Path(arguments.out)
    write_sweep_csv(pandas.concat(rows, ignore_index=True), out)
    if arguments.plot:
        from efclab.simulate.plotting import plot_linear_characteristics

        plot_linear_characteristics(frequencies, curves, arguments.plot)
    settings = {"damping_Ns_per_m": dampings, "frequencies_Hz": [0.01, 10.0], "frequency_step_Hz": 0.01}
    write_json_atomic(out.with_suffix(".manifest.json"), manifest("efclab linear-response", settings, input_files))
    return 0
