"""The ``export`` verb: a config for a strategy, C code or an FMI 2.0 FMU of its 1 ms controller step.

A thin wrapper over :mod:`efclab.export`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    export = subparsers.add_parser(
        "export",
        help="controller config, C code or FMI 2.0 co-simulation FMU of the 1 ms controller step",
        description="Export a controller: from a config (efclab tune --out, or --strategy below), write C code "
        "(--c-code) or an FMU (--fmu). With --strategy NAME --write-config OUT.toml, first write the config of "
        "that strategy with its default settings for a damper (default: the identified MR damper).",
    )
    export.add_argument("config", nargs="?", metavar="CONFIG.toml", help="controller config (efclab tune --out)")
    export.add_argument("--strategy", metavar="NAME", help="soft, hard, sh, add, pdd, shadd or efc (defaults)")
    export.add_argument("--write-config", metavar="OUT.toml", help="with --strategy: the config file to write")
    export.add_argument("--damper", metavar="DAMPER.toml|json", help="with --strategy: damper file (default: MR)")
    export.add_argument("--c-code", metavar="DIR", help="folder for the generated C sources")
    export.add_argument("--fmu", metavar="OUT.fmu", help="FMI 2.0 co-simulation FMU to write")
    export.add_argument("--json", action="store_true", help="print what was written as JSON")
    export.set_defaults(handler=run_export)
    _extend_evaluate(subparsers)


def _extend_evaluate(subparsers: argparse._SubParsersAction) -> None:
    """``efclab evaluate ... --controller EFC.toml|EFC.fmu``: the option lives here, not in simulate's verb,
    because running an exported controller is export's layer (simulate must not import export)."""
    evaluate = subparsers.choices.get("evaluate")
    if evaluate is None:
        return
    evaluate.add_argument(
        "--controller",
        metavar="EFC.toml|EFC.fmu",
        help="run the exported controller (a config, as its compiled C code, or an FMU) in the loop instead of "
        "the in-graph strategies; prints its indices beside the in-graph run of the same strategy",
    )
    in_graph = evaluate.get_default("handler")

    def handler(arguments: argparse.Namespace) -> int:
        if arguments.controller:
            return run_evaluate_exported(arguments)
        return in_graph(arguments)

    evaluate.set_defaults(handler=handler)


def _controller_parameters(path) -> dict[str, float]:
    """The strategy parameters an exported controller runs with (for the in-graph run beside it)."""
    from pathlib import Path

    from efclab.export.config import ControllerConfig

    path = Path(path)
    if path.suffix == ".fmu":
        from fmpy import read_model_description

        return {
            variable.name: float(variable.start)
            for variable in read_model_description(str(path)).modelVariables
            if variable.causality == "parameter" and not variable.name.startswith("command_")
        }
    return dict(ControllerConfig.read(path).strategy.tunable_parameters())


def run_evaluate_exported(arguments: argparse.Namespace) -> int:
    from efclab.errors import check_range, check_seed
    from efclab.export.closed_loop import run_exported_evaluation
    from efclab.fileio import json_text
    from efclab.simulate.conditions import check_condition
    from efclab.simulate.damper_choice import describe_damper, load_damper
    from efclab.simulate.evaluation_commands import MAXIMUM_DURATION_S, settings_from_arguments
    from efclab.simulate.full_vehicle_runs import run_evaluation

    check_condition(arguments.profile, arguments.speed)
    check_range(arguments.duration, "--duration", 0.0, MAXIMUM_DURATION_S, "s", low_open=True)
    seed = check_seed(arguments.seed)
    settings = settings_from_arguments(arguments, arguments.duration)
    damper = load_damper(arguments.damper)
    exported, info = run_exported_evaluation(
        arguments.profile, arguments.speed, arguments.controller, seed, damper, settings
    )
    strategy = exported.indices.strategy
    parameters = {
        name: value for name, value in _controller_parameters(arguments.controller).items() if name != "level"
    }
    in_graph = run_evaluation(arguments.profile, arguments.speed, strategy, parameters, seed, damper, settings)
    names = ("sperling", "jerk_rms_m_per_s3", "deflection_rms_mm", "track_shift_force_max_kN")
    difference = {
        name: abs(exported.indices.index(name) - in_graph.indices.index(name)) / abs(in_graph.indices.index(name))
        for name in names
    }
    if arguments.json:
        payload = {
            "controller": str(arguments.controller),
            "exported": exported.indices.as_dict(),
            "in_graph": in_graph.indices.as_dict(),
            "relative_difference": difference,
            "steps": info.steps,
            "controller_seconds": info.controller_seconds,
            "damper": describe_damper(damper),
            "settings": settings.as_dict(),
        }
        print(json_text(payload, indent=2))
        return 0
    print(
        f"{arguments.profile} wheel, {arguments.speed:g} km/h, seed {seed}, {settings.duration_s:g} s; "
        f"exported {strategy} controller {arguments.controller} ({info.controller}) against the in-graph {strategy}"
    )
    print(f"{'index':<26}{'exported':>14}{'in-graph':>14}{'relative difference':>22}")
    for name in names:
        print(
            f"{name:<26}{exported.indices.index(name):>14.6f}{in_graph.indices.index(name):>14.6f}"
            f"{difference[name]:>22.2e}"
        )
    return 0


def write_strategy_config(strategy_name: str, path: str, damper_file: str | None = None):
    """The config of a strategy with its default settings, for a damper file (default: the default damper)."""
    from efclab.control.strategies import make_strategy
    from efclab.errors import InputError
    from efclab.export.config import IdealDamperCommand, MRInverseCommand, config_for_strategy
    from efclab.models.damper.ideal_damper import IdealDamper
    from efclab.simulate.damper_choice import load_damper
    from efclab.simulate.evaluation_settings import EvaluationSettings, check_strategy

    check_strategy(strategy_name)
    settings = EvaluationSettings()
    damper = load_damper(damper_file)
    if isinstance(damper, IdealDamper):
        command = IdealDamperCommand(damper.minimum_damping_Ns_per_m, damper.maximum_damping_Ns_per_m)
    elif type(damper).__name__ == "MRDamperModel":
        command = MRInverseCommand.of(damper)
    else:
        raise InputError(f"exporting a controller for a {type(damper).__name__} is not supported")
    strategy = make_strategy(strategy_name, sample_time_s=settings.control_step_s) if strategy_name == "efc" else None
    config = config_for_strategy(
        strategy or make_strategy(strategy_name),
        damper_command=command,
        sensing=settings.sensing_settings(include_noise=False),
        provenance={"damper_file": damper_file or "default", "settings": "strategy defaults"},
    )
    config.write(path)
    return config


def check_parameter_ranges(config_path: str) -> None:
    """Refuse a config whose tunable settings lie outside :data:`PARAMETER_RANGES` (e.g. c_sky = 1e30)."""
    from efclab.errors import InputError, check_range
    from efclab.export.config import PARAMETER_RANGES, ControllerConfig

    for name, value in ControllerConfig.read(config_path).strategy.tunable_parameters().items():
        if name in PARAMETER_RANGES:
            low, high, unit = PARAMETER_RANGES[name]
            try:
                check_range(value, name, low, high, unit)
            except InputError as error:
                raise InputError(f"{config_path}: [strategy] {error}") from None


def run_export(arguments: argparse.Namespace) -> int:
    from efclab.errors import InputError
    from efclab.fileio import check_output_file, check_output_folder, manifest, write_json_atomic

    # Every output checked before anything is written (a bad --fmu must not leave the C code behind).
    if arguments.c_code:
        check_output_folder(arguments.c_code, "--c-code")
    if arguments.fmu:
        check_output_file(arguments.fmu, "--fmu", (".fmu",))
    if arguments.write_config:
        check_output_file(arguments.write_config, "--write-config", (".toml",))
    if arguments.config:
        check_parameter_ranges(arguments.config)
    written: list[str] = []
    config = arguments.config
    if arguments.strategy:
        if not arguments.write_config:
            raise InputError("--strategy needs --write-config OUT.toml")
        write_strategy_config(arguments.strategy, arguments.write_config, arguments.damper)
        written.append(arguments.write_config)
        config = config or arguments.write_config
    elif arguments.write_config or arguments.damper:
        raise InputError("--write-config and --damper go with --strategy")
    if config is None:
        raise InputError("give a CONFIG.toml or --strategy NAME --write-config OUT.toml")
    if not (arguments.c_code or arguments.fmu or arguments.strategy):
        raise InputError("nothing to export: give --c-code DIR and/or --fmu OUT.fmu")
    if arguments.c_code:
        from efclab.export.c_code import generate_c_code

        written += [str(path) for path in generate_c_code(config, arguments.c_code)]
    if arguments.fmu:
        from efclab.export.fmu import build_fmu

        written.append(str(build_fmu(config, arguments.fmu)))
    # the manifest beside the first output (C folder, else the FMU or the config)
    beside = Path(arguments.c_code) if arguments.c_code else Path(written[0]).parent
    write_json_atomic(beside / "export.manifest.json", manifest("efclab export", {"files": written}, [config]))
    if arguments.json:
        print(json.dumps({"files": written}))
    else:
        print(f"wrote {', '.join(written)}")
    return 0
