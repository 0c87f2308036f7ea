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

# Modules that add verbs, in the order they appear in ``--help``.
COMMAND_MODULES = (
    "efclab.identify.commands",
    "efclab.simulate.commands",
    "efclab.simulate.evaluation_commands",
    "efclab.metrics.commands",
    "efclab.models.commands",
    "efclab.tune.commands",
    "efclab.export.commands",
    "efclab.rig.commands",
    "efclab.reports.commands",
    "efclab.pipeline",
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
        importlib.import_module(module_name).register(subparsers)
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread: a KeyboardInterrupt, so the same clean-up runs as for Ctrl-C
    (temporary files removed by :func:`efclab.fileio.atomic_path`, worker processes stopped by the pool)."""


def _raise_terminated(signal_number: int, frame: object) -> None:
    raise Terminated()


def install_signal_handlers() -> None:
    """SIGTERM unwinds like Ctrl-C (:class:`Terminated`) instead of killing the process mid-write; a caller that
    chose to ignore SIGTERM, or set its own handler, keeps it. Only from the main thread (where Python runs
    signal handlers)."""
    import signal
    import threading

    if threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _raise_terminated)


def main(argv: list[str] | None = None) -> int:
    import signal

    from efclab.parallel import cap_threads

    cap_threads(keep_set=True)  # before NumPy loads: the verbs' parallelism is across processes
    install_signal_handlers()
    try:
        status = _main(argv)
        sys.stdout.flush()  # inside the try: a closed pipe shows here, not in the interpreter's exit
        return status
    except BrokenPipeError:
        # The reader of stdout went away (`efclab modes --json | head`): stop quietly, as other Unix tools do.
        # Point stdout at /dev/null so that the interpreter's final flush does not fail again.
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 128 + signal.SIGPIPE


def _main(argv: list[str] | None) -> int:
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
    except Terminated:
        print(f"efclab {arguments.command}: terminated", file=sys.stderr)
        return 128 + 15
    except KeyboardInterrupt:
        print(f"efclab {arguments.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        raise  # handled in main: no message, stdout's reader is gone
    except OSError as error:
        # A file the verb reads or writes: read-only or immutable folder, a folder where a file was meant, a disk
        # that filled up. The verbs check their outputs before the work; this catches what they cannot foresee.
        print(f"efclab {arguments.command}: error: {_describe_os_error(error)}", file=sys.stderr)
        return 2
    except MemoryError:
        print(
            f"efclab {arguments.command}: error: not enough memory for this run (reduce --duration, the seeds "
            "or the grid)",
            file=sys.stderr,
        )
        return 2


def _describe_os_error(error: OSError) -> str:
    """One line: the file(s) and the system's reason, without the errno."""
    reason = error.strerror or str(error)
    names = [name for name in (error.filename, error.filename2) if name is not None]
    return f"{' -> '.join(str(name) for name in names)}: {reason}" if names else reason


if __name__ == "__main__":
    sys.exit(main())
