"""The rig's controller process: the exported controller behind a UDP port (``python -m efclab.rig.controller``).

It answers each measurement datagram (step k) with a command datagram carrying the same sequence number, one
controller instance per damper (the C library of a config through ctypes, or the FMU through FMPy). A
measurement that repeats the last sequence number (the plant resent it) is answered from the cache, so a
resent step is never computed twice; sequence number 0 restarts the controllers from their initial state.
A measurement with NaN or an infinite value is answered with the previous commands (held).

It exits when nothing arrives for ``--idle-timeout`` seconds, and when its parent dies (Linux: the parent asks
the kernel for SIGTERM then). ``--faults`` injects faults for tests: ``kind@step`` items, kind one of
``malformed`` (a foreign datagram before the reply), ``short`` (a truncated one before it), ``duplicate`` (the
reply twice), ``reorder`` (the previous step's reply again after this one), ``nan`` (a NaN command instead of
the reply), ``exit`` (the process dies without replying).
"""

from __future__ import annotations

import argparse
import os
import socket
import sys
from pathlib import Path

from efclab.rig import datagram

FAULT_KINDS = ("malformed", "short", "duplicate", "reorder", "nan", "exit")
LOCALHOST = "127.0.0.1"


def parse_faults(text: str) -> dict[int, str]:
    """``"nan@120,exit@900"`` -> {120: "nan", 900: "exit"}."""
    faults: dict[int, str] = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        kind, _, step = item.partition("@")
        if kind not in FAULT_KINDS or not step.isdigit():
            raise ValueError(f"fault {item!r}: expected KIND@STEP with KIND one of {', '.join(FAULT_KINDS)}")
        faults[int(step)] = kind
    return faults


def _controllers(arguments: argparse.Namespace):
    from efclab.export.closed_loop import CLibrary, CLibraryController, FMUController

    path = Path(arguments.controller)
    if path.suffix == ".fmu":
        first = FMUController(path, "controller_1", arguments.unzipped)
        return [first] + [first.instance(f"controller_{index + 1}") for index in range(1, arguments.dampers)]
    library = CLibrary(path, Path(arguments.library) if arguments.library else None)
    return [CLibraryController(library) for _ in range(arguments.dampers)]


def serve(arguments: argparse.Namespace) -> int:
    faults = parse_faults(arguments.faults)
    endpoint = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        endpoint.bind((LOCALHOST, arguments.port))
    except OSError as error:
        print(f"efclab rig controller: port {arguments.port} on {LOCALHOST}: {error.strerror}", file=sys.stderr)
        return 2
    controllers = _controllers(arguments)
    plant = (LOCALHOST, arguments.reply_port)
    endpoint.sendto(datagram.encode(datagram.HELLO, 0, 0.0, [os.getpid()]), plant)
    endpoint.settimeout(arguments.idle_timeout)
    count = arguments.dampers
    last_sequence: int | None = None
    last_reply = previous_reply = b""
    commands = [0.0] * count
    try:
        while True:
            try:
                data, address = endpoint.recvfrom(datagram.MAXIMUM_SIZE)
            except TimeoutError:
                return 0
            try:
                message = datagram.decode(data)
            except datagram.MalformedDatagram:
                continue
            if message.kind != datagram.MEASUREMENT or len(message.values) != 4 * count:
                continue
            if message.sequence == last_sequence:
                endpoint.sendto(last_reply, address)  # the plant resent this step: same answer, not a new step
                continue
            if message.sequence == 0:
                for controller in controllers:
                    controller.reset()
                commands = [0.0] * count
            if message.finite:
                commands = [
                    controller.step(message.values[4 * index : 4 * index + 4])
                    for index, controller in enumerate(controllers)
                ]
            reply = datagram.encode(datagram.COMMAND, message.sequence, message.time_s, commands)
            fault = faults.get(message.sequence)
            if fault == "exit":
                os._exit(1)
            if fault == "malformed":
                endpoint.sendto(b"XXXX" + reply[4:], address)
            elif fault == "short":
                endpoint.sendto(reply[:10], address)
            if fault == "nan":
                reply = datagram.encode(datagram.COMMAND, message.sequence, message.time_s, [float("nan")] * count)
            endpoint.sendto(reply, address)
            if fault == "duplicate":
                endpoint.sendto(reply, address)
            elif fault == "reorder" and previous_reply:
                endpoint.sendto(previous_reply, address)
            last_sequence, previous_reply, last_reply = message.sequence, reply, reply
    finally:
        for controller in controllers:
            controller.close()
        endpoint.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m efclab.rig.controller", description=__doc__.splitlines()[0])
    parser.add_argument("--controller", required=True, help="controller config (.toml) or FMU (.fmu)")
    parser.add_argument("--library", help="the config's compiled C library (default: compile it)")
    parser.add_argument("--unzipped", help="the FMU's extracted folder (default: extract it)")
    parser.add_argument("--port", type=int, required=True, help="UDP port to listen on (127.0.0.1)")
    parser.add_argument("--reply-port", type=int, required=True, help="the plant's UDP port, for the hello")
    parser.add_argument("--dampers", type=int, default=2, help="controller instances (one per damper)")
    parser.add_argument("--idle-timeout", type=float, default=20.0, help="exit after this many idle seconds")
    parser.add_argument("--faults", default="", help="faults to inject, KIND@STEP,... (tests)")
    return serve(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
