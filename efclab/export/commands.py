"""The ``export`` verb: C code for the 1 ms controller step of a config (a thin wrapper over :mod:`efclab.export`)."""

from __future__ import annotations

import argparse
import json


def register(subparsers: argparse._SubParsersAction) -> None:
    export = subparsers.add_parser("export", help="generate C code for the 1 ms controller step of a config")
    export.add_argument("config", metavar="EFC.toml", help="controller config written by 'efclab tune'")
    export.add_argument("--c-code", required=True, metavar="DIR", help="folder for the generated C sources")
    export.add_argument("--json", action="store_true", help="print what was written as JSON")
    export.set_defaults(handler=run_export)


def run_export(arguments: argparse.Namespace) -> int:
    from efclab.export.c_code import generate_c_code

    written = generate_c_code(arguments.config, arguments.c_code)
    if arguments.json:
        print(json.dumps({"files": [str(path) for path in written]}))
    else:
        print(f"wrote {', '.join(str(path) for path in written)}")
    return 0
