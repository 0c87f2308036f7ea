"""The rig's plant side: the full vehicle on the compiled plant, its controller in another process over UDP.

The paper's HIL set-up (§6) in software: this process steps the vehicle, the MR damper and the sensors (with
the evaluation's measurement noise) every 1 ms of simulated time, sends the sensed signals of step k in a
measurement datagram (:mod:`efclab.rig.datagram`) and applies the command of the reply in step k + 1 (one step
of transport delay, as on a rig whose controller answers within the step).

Modes
-----
lockstep
    the plant waits for each reply (resending the measurement after ``reply_timeout_s``): deterministic, and
    equal to the offline closed loop with a one-step transport delay
    (:func:`efclab.export.closed_loop.run_exported_evaluation` with ``transport_delay_steps=1``).
realtime
    step k's measurement leaves at t0 + k*dt by the wall clock; a reply that has not arrived by t0 + (k+1)*dt
    is a deadline miss and the previous command is held.

Faults are counted, not fatal: malformed (undecodable, foreign, wrong count) and NaN replies, duplicated ones
(a sequence number already received), reordered ones (older than the newest received), late ones (realtime:
after their deadline), lost ones (never received), and controller restarts (the controller process found dead
is started again; after ``maximum_restarts`` the run stops with an error).
"""

from __future__ import annotations

import ctypes
import logging
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from efclab.errors import EfclabError, InputError
from efclab.rig import datagram
from efclab.rig.controller import LOCALHOST, parse_faults

logger = logging.getLogger(__name__)

MODES = ("lockstep", "realtime")
DEFAULT_PORT = 47800
INDEX_NAMES = ("sperling", "jerk_rms_m_per_s3", "deflection_rms_mm", "track_shift_force_max_kN")


@dataclass(frozen=True)
class RigSettings:
    """How the rig runs.

    Attributes
    ----------
    mode : "lockstep" or "realtime"
    port : the controller's UDP port on 127.0.0.1
    reply_timeout_s : lockstep: resend the measurement after this long without a reply, s
    maximum_resends : lockstep: resends of one step before the controller counts as gone
    maximum_restarts : controller restarts before the run stops
    start_timeout_s : how long a starting controller may take to say hello, s
    faults : faults the controller process injects (tests; see efclab.rig.controller)
    """

    mode: str = "lockstep"
    port: int = DEFAULT_PORT
    reply_timeout_s: float = 0.2
    maximum_resends: int = 25
    maximum_restarts: int = 3
    start_timeout_s: float = 60.0
    faults: str = ""

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InputError(f"--mode {self.mode}: valid modes are {', '.join(MODES)}")
        if not (isinstance(self.port, int) and 1024 <= self.port <= 65535):
            raise InputError(f"--port {self.port}: give a port in 1024-65535")
        try:
            parse_faults(self.faults)
        except ValueError as error:
            raise InputError(str(error)) from None


def _die_with_parent() -> None:
    """In the child, before exec: the kernel sends SIGTERM when the parent dies (Linux prctl PR_SET_PDEATHSIG)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)
    except OSError:
        pass


class ControllerProcess:
    """The controller process (``python -m efclab.rig.controller``), started, watched and restarted."""

    def __init__(self, controller: Path, artifact: dict[str, str], dampers: int, settings: RigSettings, socket_):
        self.controller = controller
        self.artifact = artifact
        self.dampers = dampers
        self.settings = settings
        self.socket = socket_
        self.process: subprocess.Popen | None = None
        self.starts = 0

    def start(self) -> None:
        reply_port = self.socket.getsockname()[1]
        command = [
            sys.executable,
            "-m",
            "efclab.rig.controller",
            "--controller",
            str(self.controller),
            "--port",
            str(self.settings.port),
            "--reply-port",
            str(reply_port),
            "--dampers",
            str(self.dampers),
        ]
        for option, value in self.artifact.items():
            command += [f"--{option}", value]
        if self.settings.faults and self.starts == 0:
            command += ["--faults", self.settings.faults]
        self.process = subprocess.Popen(
            command, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None,
        )  # fmt: skip
        self.starts += 1
        deadline = time.monotonic() + self.settings.start_timeout_s
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                message = self.process.stderr.read().decode(errors="replace").strip().splitlines()
                detail = message[-1] if message else f"exit status {self.process.returncode}"
                if self.process.returncode == 2:
                    raise InputError(detail.removeprefix("efclab rig controller: "))
                raise EfclabError(f"the rig's controller process failed to start: {detail}")
            self.socket.settimeout(0.05)
            try:
                data, _ = self.socket.recvfrom(datagram.MAXIMUM_SIZE)
            except TimeoutError:
                continue
            try:
                if datagram.decode(data).kind == datagram.HELLO:
                    return
            except datagram.MalformedDatagram:
                continue
        self.stop()
        raise EfclabError(f"the rig's controller did not start within {self.settings.start_timeout_s} s")

    @property
    def alive(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def stop(self) -> None:
        if self.process is None:
            return
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        if self.process.stderr:
            self.process.stderr.close()
        self.process = None


@dataclass
class LinkCounters:
    """What happened on the link during one run (counts of datagrams or steps)."""

    steps: int = 0
    deadline_misses: int = 0
    lost: int = 0
    duplicated: int = 0
    reordered: int = 0
    late: int = 0
    malformed: int = 0
    nan: int = 0
    resends: int = 0
    controller_restarts: int = 0
    plant_overruns: int = 0
    latencies_ns: list[int] = field(default_factory=list)
    miss_steps: list[int] = field(default_factory=list)


class RigLink:
    """The plant's end of the link: ``link(k, t_k, raw_rows) -> commands`` (the exchange of the closed loop)."""

    def __init__(self, process: ControllerProcess, dampers: int, rest_commands: list[float], settings: RigSettings):
        self.process = process
        self.socket = process.socket
        self.dampers = dampers
        self.rest = list(rest_commands)
        self.settings = settings
        self.counters = LinkCounters()
        self._reset_run()

    def _reset_run(self) -> None:
        self.counters = LinkCounters(controller_restarts=self.counters.controller_restarts)
        self.previous = list(self.rest)
        self.received: set[int] = set()
        self.newest = -1
        self.start_ns = None
        self._drain()

    def _drain(self) -> None:
        self.socket.setblocking(False)
        try:
            while True:
                self.socket.recvfrom(datagram.MAXIMUM_SIZE)
        except (BlockingIOError, InterruptedError):
            pass
        finally:
            self.socket.setblocking(True)

    def __call__(self, step: int, time_s: float, raw_rows: list[np.ndarray]) -> list[float]:
        if step == 0:
            self._reset_run()  # a new run (or the rerun with more substeps)
        payload = np.concatenate(raw_rows)
        message = datagram.encode(datagram.MEASUREMENT, step, time_s, payload)
        self.counters.steps += 1
        if self.settings.mode == "lockstep":
            return self._lockstep(step, message)
        return self._realtime(step, message)

    def _send(self, message: bytes) -> int:
        self.socket.sendto(message, (LOCALHOST, self.settings.port))
        return time.perf_counter_ns()

    def _classify(self, data: bytes, step: int):
        """The reply to ``step`` in ``data`` (its values), or None after counting what else it was."""
        counters = self.counters
        try:
            message = datagram.decode(data)
        except datagram.MalformedDatagram:
            counters.malformed += 1
            return None
        if message.kind == datagram.HELLO:
            return None  # a restarted controller saying it is ready
        if message.kind != datagram.COMMAND or len(message.values) != self.dampers or message.sequence > step:
            counters.malformed += 1
            return None
        sequence = message.sequence
        if sequence in self.received:
            if sequence < self.newest:
                counters.reordered += 1
            else:
                counters.duplicated += 1
            return None
        self.received.add(sequence)
        if sequence < self.newest:
            counters.reordered += 1
        self.newest = max(self.newest, sequence)
        if sequence < step:
            counters.late += 1
            return None
        if not message.finite:
            counters.nan += 1
            return self.previous  # hold
        return list(message.values)

    def _restart(self) -> None:
        if self.counters.controller_restarts >= self.settings.maximum_restarts:
            raise EfclabError(f"the rig's controller died {self.counters.controller_restarts + 1} times; stopping")
        logger.warning("the rig's controller process is gone; restarting it")
        self.process.stop()
        self.process.start()
        self.counters.controller_restarts += 1

    def _lockstep(self, step: int, message: bytes) -> list[float]:
        sent = self._send(message)
        resends = 0
        self.socket.settimeout(self.settings.reply_timeout_s)
        while True:
            try:
                data, _ = self.socket.recvfrom(datagram.MAXIMUM_SIZE)
            except TimeoutError:
                if not self.process.alive:
                    self._restart()
                    self.socket.settimeout(self.settings.reply_timeout_s)
                elif resends >= self.settings.maximum_resends:
                    self._restart()
                    self.socket.settimeout(self.settings.reply_timeout_s)
                    resends = 0
                resends += 1
                self.counters.resends += 1
                sent = self._send(message)
                continue
            values = self._classify(data, step)
            if values is not None:
                self.counters.latencies_ns.append(time.perf_counter_ns() - sent)
                self.previous = values
                return values

    def _realtime(self, step: int, message: bytes) -> list[float]:
        period_ns = int(round(self.process_step_s * 1e9))
        if self.start_ns is None:
            self.start_ns = time.perf_counter_ns()
        tick = self.start_ns + step * period_ns
        now = time.perf_counter_ns()
        if now > tick + period_ns:
            # The plant itself fell behind its schedule (this process was not scheduled in time): count it and
            # start the schedule again from now, so the controller's deadline stays one period after the send.
            self.counters.plant_overruns += 1
            self.start_ns += now - tick
            tick = now
        deadline = tick + period_ns
        while now < tick:  # sleep most of the wait, spin the rest (sleep overshoots by ~0.1 ms)
            remaining = tick - now
            if remaining > 300_000:
                time.sleep((remaining - 200_000) * 1e-9)
            now = time.perf_counter_ns()
        sent = self._send(message)
        while True:
            remaining = deadline - time.perf_counter_ns()
            if remaining <= 0:
                self.counters.deadline_misses += 1
                self.counters.miss_steps.append(step)
                if not self.process.alive:
                    self._restart()
                return self.previous
            self.socket.settimeout(remaining * 1e-9)
            try:
                data, _ = self.socket.recvfrom(datagram.MAXIMUM_SIZE)
            except TimeoutError:
                continue
            values = self._classify(data, step)
            if values is not None:
                self.counters.latencies_ns.append(time.perf_counter_ns() - sent)
                self.previous = values
                return values

    process_step_s = 1e-3

    def finish(self) -> None:
        """Count the steps whose reply never arrived."""
        self.counters.lost = self.counters.steps - len(self.received)


def controller_identity(path: Path) -> tuple[str, str]:
    """(strategy name, command name) of an exported controller: a config (.toml) or an FMU (.fmu)."""
    if path.suffix == ".fmu":
        from fmpy import read_model_description

        description = read_model_description(str(path))
        names = {variable.name for variable in description.modelVariables}
        command = "current_A" if "current" in names else "damping_Ns_per_m"
        return description.modelName.removeprefix("efclab_"), command
    from efclab.export.config import ControllerConfig

    config = ControllerConfig.read(path)
    return config.strategy.name, config.damper_command.command_name


def _prepare_artifact(path: Path, folder: Path) -> dict[str, str]:
    """Compile the config's C library (or extract the FMU) once, for every start of the controller process."""
    if path.suffix == ".fmu":
        from fmpy import extract

        return {"unzipped": str(extract(str(path), str(folder / "fmu")))}
    from efclab.export.closed_loop import compile_c_library

    return {"library": str(compile_c_library(path))}


def latency_summary(latencies_ns: list[int]) -> dict[str, float]:
    """Round-trip latency p50 / p99 / max, ms (NaN without replies)."""
    if not latencies_ns:
        return {"p50_ms": math.nan, "p99_ms": math.nan, "max_ms": math.nan}
    values = np.asarray(latencies_ns, dtype=float) * 1e-6
    return {
        "p50_ms": float(np.percentile(values, 50)),
        "p99_ms": float(np.percentile(values, 99)),
        "max_ms": float(np.max(values)),
    }


def run_rig(
    controller: str | Path,
    profile: str = "lm",
    speed_km_per_h: float = 80.0,
    seed: int = 0,
    damper: Any = None,
    settings: Any = None,
    rig: RigSettings | None = None,
    offline: bool = True,
) -> dict[str, Any]:
    """One rig run; returns its report (JSON-ready): counters, latency, indices, and the offline comparison.

    ``offline``: also run the offline closed loop with a one-step transport delay and report the relative
    difference of the indices (lockstep: equal to rounding).
    """
    from efclab.export.closed_loop import check_controller_path, run_exported_evaluation
    from efclab.models.damper.base import DamperModel
    from efclab.simulate.damper_choice import describe_damper, load_damper
    from efclab.simulate.evaluation_settings import EvaluationSettings

    rig = rig if rig is not None else RigSettings()
    settings = settings if settings is not None else EvaluationSettings()
    path = check_controller_path(controller)
    if not isinstance(damper, DamperModel):
        damper = load_damper(damper)
    strategy, command = controller_identity(path)
    if command != damper.command_name:
        raise InputError(f"--controller {path}: commands {command}, the damper takes {damper.command_name}")
    from efclab.simulate.conditions import condition_vehicle

    dampers = condition_vehicle(profile, float(speed_km_per_h)).damper_count
    endpoint = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    endpoint.bind((LOCALHOST, 0))
    started_wall, started_cpu = time.perf_counter(), time.process_time()
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="efclab-rig-") as folder:
        artifact = _prepare_artifact(path, Path(folder))
        process = ControllerProcess(path, artifact, dampers, rig, endpoint)
        try:
            process.start()
            link = RigLink(process, dampers, [damper.passive_command(0.0)] * dampers, rig)
            link.process_step_s = settings.control_step_s
            run, _ = run_exported_evaluation(
                profile, speed_km_per_h, path, seed, damper, settings, transport_delay_steps=1, exchange=link
            )
            link.finish()
        finally:
            process.stop()
            endpoint.close()
    wall, cpu = time.perf_counter() - started_wall, time.process_time() - started_cpu
    counters = asdict(link.counters)
    latencies = counters.pop("latencies_ns")
    miss_steps = counters.pop("miss_steps")
    report: dict[str, Any] = {
        "format": "efclab-rig-report",
        "version": 1,
        "mode": rig.mode,
        "controller": str(path),
        "profile": profile,
        "speed_km_per_h": float(speed_km_per_h),
        "seed": int(seed),
        "control_step_s": settings.control_step_s,
        "simulated_s": settings.total_s,
        "counters": counters,
        "latency": latency_summary(latencies),
        "latency_histogram_ms": _histogram(latencies),
        "deadline_miss_steps": miss_steps[:10000],
        "indices": {name: run.indices.index(name) for name in INDEX_NAMES},
        "wall_s": wall,
        "plant_cpu_s": cpu,
        "load_average_1min": [load_before[0], os.getloadavg()[0]],
        "damper": describe_damper(damper),
        "strategy": strategy,
    }
    if offline:
        reference, _ = run_exported_evaluation(profile, speed_km_per_h, path, seed, damper, settings, 1)
        report["offline_indices"] = {name: reference.indices.index(name) for name in INDEX_NAMES}
        report["relative_difference"] = {
            name: abs(report["indices"][name] - value) / abs(value) for name, value in report["offline_indices"].items()
        }
    return report


def _histogram(latencies_ns: list[int]) -> dict[str, list[float]]:
    """Counts of round-trip latencies in 0.01 ms bins up to 2 ms (the last bin holds everything above)."""
    if not latencies_ns:
        return {"edges_ms": [], "counts": []}
    edges = np.append(np.arange(0.0, 2.0 + 1e-9, 0.01), np.inf)
    counts, _ = np.histogram(np.asarray(latencies_ns, dtype=float) * 1e-6, bins=edges)
    return {"edges_ms": [float(edge) for edge in edges[:-1]], "counts": [int(count) for count in counts]}
