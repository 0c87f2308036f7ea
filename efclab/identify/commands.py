"""Verbs ``convert``, ``identify`` and ``validate`` (thin: the work is in the library)."""

from __future__ import annotations

import argparse
import math

# Starts of the Bouc-Wen fit: each is one IPOPT solve of up to its iteration limit (the shipped fit: 2).
MAXIMUM_STARTS = 64


def register(subparsers: argparse._SubParsersAction) -> None:
    convert = subparsers.add_parser(
        "convert",
        help="convert the source's 4-column damper test files (mm, mm/s) to efclab CSV (SI)",
        description="Convert <amplitude>mm<frequency>Hz<current>A.txt files (time s, displacement mm, velocity "
        "mm/s, force N; 'x' for the decimal point) to the efclab test CSV schema. Every file is checked "
        "before any is written.",
    )
    convert.add_argument("sources", nargs="+", metavar="SRC.txt")
    convert.add_argument("--out", required=True, metavar="DIR", help="output folder")
    convert.set_defaults(handler=_convert)

    identify = subparsers.add_parser(
        "identify",
        help="identify the MR damper (Bouc-Wen + current lag + inverse table) from test CSVs",
        description="Fit the modified Bouc-Wen model (paper Eq. 34) jointly to sine tests at several currents "
        "(IPOPT, multiple shooting), the current-to-force lag G(s) (Eq. 35) to current-step tests, build the "
        "inverse model (Eqs. 36-38) and write the damper JSON. With no test files, the shipped data is used.",
    )
    identify.add_argument("sweeps", nargs="*", metavar="SWEEP.csv", help="constant-current sine tests to fit")
    identify.add_argument("--step", nargs="+", default=[], metavar="STEP.csv", help="current-step tests (lag fit)")
    identify.add_argument(
        "--validate", nargs="+", default=[], metavar="TEST.csv", help="sine tests held out of the fit"
    )
    identify.add_argument("--out", required=True, metavar="damper.json", help="damper file to write")
    identify.add_argument("--plots", metavar="DIR", help="write figures (PNG) into DIR")
    identify.add_argument(
        "--model",
        default=None,
        metavar="auto|NAME",
        help="hysteresis model: auto (chosen by leave-one-series-out cross-validation over the fitted series) or "
        "one of the family (eq34, eq34-thinning, eq34-polynomial, narrow-thinning); default: the "
        "choice of auto on the shipped data",
    )
    identify.add_argument(
        "--hysteresis-from",
        metavar="damper.json",
        help="take the hysteresis (law, fit record, model choice and its cross-validation table) from this damper "
        "file, made on the same sine tests (checked by their sha256), and fit only the lag",
    )
    identify.add_argument("--starts", type=int, default=2, help="starts of the Bouc-Wen fit (default 2)")
    identify.add_argument(
        "--workers", type=int, default=None, help="processes for the starts and fits (default: one per CPU)"
    )
    identify.add_argument("--seed", type=int, default=2025, help="seed of the start points (default 2025)")
    identify.add_argument(
        "--warm-up-s",
        type=float,
        default=None,
        help="seconds of each sine test simulated but not scored (default: one period of the test's sine)",
    )
    identify.add_argument(
        "--fit-duration-s",
        type=float,
        default=3.0,
        help="seconds of each sine test (after the warm-up) in the fit; 0: all of it (default 3.0)",
    )
    identify.add_argument("--force-scale", type=float, default=5.0, help="lab -> vehicle force factor (5)")
    identify.set_defaults(handler=_identify)

    validate = subparsers.add_parser(
        "validate",
        help="simulate an identified damper on tests and print fit %% and RMSE per test",
        description="Simulate the damper of damper.json (hysteresis and current lag) on each test's motion and "
        "commanded current and compare with the measured force: fit %% and RMSE after the test's warm-up (one "
        "period of a sine, the start-up stroke of a step test), and per |v| band.",
    )
    validate.add_argument("damper", metavar="damper.json")
    validate.add_argument("tests", nargs="+", metavar="TEST.csv")
    validate.add_argument("--json", action="store_true", help='print {"tests": [...]} as JSON (with the bands)')
    validate.set_defaults(handler=_validate)


# Sampling rates the damper model is simulated at without losing the hysteresis (RK4, 4 substeps per sample, the z
# equation's rate ~2|v|/z_y): measured on 5mm3Hz0A resampled, validate's fit is 88 % at 500 Hz (1 kHz: the shipped
# rate), 57 % at 200 Hz and the simulation diverges at 125 Hz. Above 20 kHz a 10 s test is 200 000 samples per start.
SAMPLING_RATE_RANGE_HZ = (500.0, 20_000.0)
# Below this piston displacement range a sine test holds no hysteresis to fit (the shipped tests: 5 and 10 mm).
MINIMUM_DISPLACEMENT_RANGE_M = 1.0e-4


def check_tests_for_the_model(tests) -> None:
    """Refuse tests the damper model cannot be fitted to or scored on: a sampling rate outside
    :data:`SAMPLING_RATE_RANGE_HZ`, a piston that does not move, a force that does not vary (fit % undefined)."""
    import numpy as np

    from efclab.errors import InputError

    low, high = SAMPLING_RATE_RANGE_HZ
    for test in tests:
        rate = 1.0 / test.sample_time_s
        if not low <= rate <= high:
            raise InputError(
                f"{test.source}: column time_s: sampling rate {rate:g} Hz is out of range for the damper model "
                f"(valid {low:g}-{high:g} Hz)"
            )
        if test.constant_current and np.ptp(test.displacement_m) < MINIMUM_DISPLACEMENT_RANGE_M:
            raise InputError(
                f"{test.source}: column displacement_m: the piston barely moves (range "
                f"{np.ptp(test.displacement_m):g} m, need at least {MINIMUM_DISPLACEMENT_RANGE_M:g} m)"
            )
        if np.ptp(test.force_N) == 0.0:
            raise InputError(f"{test.source}: column force_N: the force does not vary (fit % undefined)")


def _convert(arguments: argparse.Namespace) -> int:
    from efclab.fileio import check_output_folder, manifest, write_json_atomic
    from efclab.identify.convert import convert_files

    folder = check_output_folder(arguments.out, "--out")
    written = convert_files(arguments.sources, folder)
    settings = {"files": [str(path) for path in written]}
    write_json_atomic(folder / "convert.manifest.json", manifest("efclab convert", settings, arguments.sources))
    for path in written:
        print(path)
    return 0


def _identify(arguments: argparse.Namespace) -> int:
    from efclab.errors import InputError, check_range, check_seed
    from efclab.fileio import check_output_file, check_output_folder
    from efclab.identify.measurements import read_test_csv
    from efclab.identify.parameterisation import MODEL_FAMILY, HysteresisFitSettings
    from efclab.identify.pipeline import DEFAULT_MODEL, IdentificationSettings, identify_damper
    from efclab.parallel import available_cpus

    check_range(arguments.starts, "--starts", 1, MAXIMUM_STARTS)
    check_seed(arguments.seed)
    if arguments.warm_up_s is not None and not (math.isfinite(arguments.warm_up_s) and arguments.warm_up_s >= 0):
        raise InputError("--warm-up-s must be >= 0")
    # with --hysteresis-from the model is the file's (recorded in model_selection); "auto" stands for it here
    model = arguments.model or ("auto" if arguments.hysteresis_from else DEFAULT_MODEL)
    if model != "auto" and model not in MODEL_FAMILY:
        raise InputError(f"--model {model}: unknown (expected auto or one of {', '.join(MODEL_FAMILY)})")
    workers = available_cpus() if arguments.workers is None else arguments.workers
    check_range(workers, "--workers", 1, 64)
    check_range(arguments.fit_duration_s, "--fit-duration-s", 0.0, 3600.0, "s")  # 0: all of each test
    check_range(arguments.force_scale, "--force-scale", 0.0, 1000.0, low_open=True)  # lab to vehicle; paper: 5
    if arguments.sweeps == [] and (arguments.step or arguments.validate):
        raise InputError("identify: --step/--validate given without SWEEP.csv files to fit")
    # Outputs first: a fit of minutes must not end in an unwritable --out or --plots.
    output = check_output_file(arguments.out, "--out", (".json",))
    if arguments.plots:
        check_output_folder(arguments.plots, "--plots")
    sweeps = [read_test_csv(path) for path in arguments.sweeps]
    check_tests_for_the_model([*sweeps, *(read_test_csv(path) for path in [*arguments.validate, *arguments.step])])
    currents = {round(test.mean_current_A, 6) for test in sweeps if test.constant_current}
    if sweeps and len(currents) < 2:
        raise InputError(
            f"identify: the sine tests are all at {', '.join(f'{c:g} A' for c in currents) or 'a varying current'}; "
            "the current law and the inverse table need sine tests at two currents at least"
        )
    if arguments.hysteresis_from and arguments.model:
        raise InputError("--hysteresis-from takes the model from its file: give no --model")
    settings = IdentificationSettings(
        model=model,
        hysteresis=HysteresisFitSettings(
            starts=arguments.starts, warm_up_s=arguments.warm_up_s, fit_duration_s=arguments.fit_duration_s or None
        ),
        force_scale=arguments.force_scale,
        seed=arguments.seed,
    )
    result = identify_damper(
        arguments.sweeps,
        arguments.step,
        arguments.validate,
        settings,
        command="efclab identify",
        workers=workers,
        hysteresis_from=arguments.hysteresis_from,
    )
    result.write(output)
    if arguments.plots:
        from efclab.identify.plots import write_plots

        write_plots(result, arguments.plots)
    for figure in result.validation:
        step = math.isnan(figure.current_A)
        role = "lag fit" if step else ("fit" if figure.used_in_fit else "held out")
        current = "step" if step else f"{figure.current_A:g} A"
        print(_figure_line(figure.name, current, role, figure))
    print(f"model: {result.selection['chosen']} ({result.selection['by']})")
    if result.lag is not None:
        print(f"lag: {result.lag.chosen.order} order, t90 = {result.model.lag.time_to_fraction_s(0.9) * 1e3:.1f} ms")
    times = ", ".join(f"{name} {seconds:.1f} s" for name, seconds in result.seconds.items())
    print(f"wall time ({workers} worker{'s' if workers > 1 else ''}): {times}")
    print(output)
    return 0


def _validate(arguments: argparse.Namespace) -> int:
    from efclab.fileio import json_text
    from efclab.identify.measurements import read_test_csv
    from efclab.identify.scoring import FIT_DEFINITION, figures_json, validate_damper
    from efclab.models.damper.mr_damper import load_damper_file

    model = load_damper_file(arguments.damper)
    tests = [read_test_csv(path) for path in arguments.tests]
    check_tests_for_the_model(tests)
    figures = validate_damper(model, tests)
    if arguments.json:
        print(json_text(figures_json(figures), indent=2))
        return 0
    print(f"fit: {FIT_DEFINITION}")
    for figure in figures:
        current = "step" if math.isnan(figure.current_A) else f"{figure.current_A:g} A"
        print(_figure_line(figure.source, current, f"warm-up {figure.scored_from_s:.3g} s", figure))
    return 0


def _figure_line(name: str, current: str, role: str, figure) -> str:
    """One test's figures: whole test, then per |v| band (fit %, or '-' for a band of too few samples)."""
    bands = "  ".join(
        f"{band.lower_m_per_s:g}-{'' if math.isinf(band.upper_m_per_s) else f'{band.upper_m_per_s:g}'} m/s "
        + ("-" if band.fit_percent is None else f"{band.fit_percent:.1f} %")
        for band in figure.bands
    )
    return (
        f"{name:40s} {current:>7s} {role:16s} fit {figure.fit_percent:6.2f} %  RMSE {figure.rmse_N:7.1f} N  | {bands}"
    )
