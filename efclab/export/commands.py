"""The ``export`` verb: a config for a strategy, C code or an FMI 2.0 FMU of its 1 ms controller step.

A thin wrapper over :mod:`efclab.export`.
"""

from __future__ import annotations

import argparse
import json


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


def run_export(arguments: argparse.Namespace) -> int:
    from efclab.errors import InputError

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
    if arguments.json:
        print(json.dumps({"files": written}))
    else:
        print(f"wrote {', '.join(written)}")
    return 0
