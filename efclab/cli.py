"""The ``efclab`` command line: a thin layer over the library.

Each subpackage that offers verbs has a ``commands`` module with ``register(subparsers)``; it adds its
parsers and sets ``handler`` to a function ``handler(arguments) -> int``. Heavy imports stay inside handlers
so that ``efclab --help`` is fast.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from efclab import __version__
from efclab.errors import EfclabError, InputError, SimulationDivergedError

# Subpackages whose ``commands`` module adds verbs, in the order they appear in ``--help``.
COMMAND_MODULES = (
    "efclab.identify.commands",
    "efclab.simulate.commands",
    "efclab.simulate.evaluation_commands",
    "efclab.metrics.commands",
    "efclab.models.commands",
    "efclab.tune.commands",
    "efclab.export.commands",
    "efclab.reports.commands",
)


class _OneLineParser(argparse.ArgumentParser):
    """argparse prints the usage and then the error; we print one line and exit with status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(prog="efclab", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"efclab {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="log progress (-vv: debug)")
    subparsers = parser.add_subparsers(dest="command", metavar="VERB", parser_class=_OneLineParser)
    for module_name in COMMAND_MODULES:
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as error:
            if error.name and (module_name + ".").startswith(error.name + "."):
                continue  # that subpackage (or its commands module) is not there: it offers no verbs
            raise
        module.register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    arguments = parser.parse_args(argv)
    logging.basicConfig(
        level=[logging.WARNING, logging.INFO, logging.DEBUG][min(arguments.verbose, 2)],
        format="%(levelname)s %(name)s: %(message)s",
    )
    if not getattr(arguments, "handler", None):
        parser.print_help()
        return 2
    try:
        return int(arguments.handler(arguments) or 0)
    except InputError as error:
        print(f"efclab {arguments.command}: error: {error}", file=sys.stderr)
        return 2
    except SimulationDivergedError as error:
        print(f"efclab {arguments.command}: simulation diverged: {error}", file=sys.stderr)
        return 3
    except EfclabError as error:
        print(f"efclab {arguments.command}: error: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"efclab {arguments.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
