"""The software rig: datagrams, a lockstep run against the offline loop, faults survived, the child process."""

import math
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from efclab.errors import InputError
from efclab.rig import datagram

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


def free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_datagrams_round_trip_and_malformed_ones_are_named():
    data = datagram.encode(datagram.MEASUREMENT, 7, 0.007, [0.1, -0.2, 3e-3, 4.0])
    assert len(data) == datagram.HEADER.size + 32 and data[:4] == b"EFCR"
    assert data[4:6] == (1).to_bytes(2, "little") and data[8:12] == (7).to_bytes(4, "little")  # little-endian
    message = datagram.decode(data)
    assert (message.kind, message.sequence, message.time_s, message.values) == (1, 7, 0.007, (0.1, -0.2, 3e-3, 4.0))
    for bad, reason in (
        (data[:10], "short"),
        (b"XXXX" + data[4:], "magic"),
        (data[:4] + (2).to_bytes(2, "little") + data[6:], "version"),
        (data[:-8], "bytes for"),
        (data[:6] + (9).to_bytes(2, "little") + data[8:], "kind"),
    ):
        with pytest.raises(datagram.MalformedDatagram, match=reason):
            datagram.decode(bad)
    assert not datagram.decode(datagram.encode(datagram.COMMAND, 1, 0.0, [math.nan])).finite


@pytest.fixture(scope="module")
def configs(tmp_path_factory):
    from efclab.export.commands import write_strategy_config

    folder = tmp_path_factory.mktemp("rig")
    paths = {}
    for name in ("efc", "sh"):
        paths[name] = folder / f"{name}.toml"
        write_strategy_config(name, str(paths[name]))  # the default (identified MR) damper
    return paths


@pytest.fixture(scope="module")
def settings():
    from efclab.simulate.evaluation_settings import settings_for

    return settings_for(duration_s=5.0, lead_in_s=1.0, fade_in_s=0.5, noise=True)


@needs_gcc
def test_lockstep_rig_equals_the_offline_loop_with_one_step_of_transport_delay(configs, settings):
    from efclab.rig.plant import RigSettings, run_rig

    report = run_rig(configs["efc"], "lm", 80.0, 2, None, settings, RigSettings(port=free_port()))
    counters = report["counters"]
    assert counters["steps"] == 6000
    assert all(counters[name] == 0 for name in ("lost", "duplicated", "malformed", "nan", "controller_restarts"))
    for name, difference in report["relative_difference"].items():
        assert difference <= 1e-9, name
    latency = report["latency"]
    assert 0 < latency["p50_ms"] <= latency["p99_ms"] <= latency["max_ms"]
    assert sum(report["latency_histogram_ms"]["counts"]) == 6000


@needs_gcc
def test_the_rig_survives_and_counts_faults_and_a_killed_controller(configs, settings):
    from efclab.rig.plant import RigSettings, run_rig

    faults = "malformed@100,short@200,duplicate@300,reorder@400,nan@500,exit@1500"
    rig = RigSettings(port=free_port(), faults=faults, reply_timeout_s=0.1)
    report = run_rig(configs["sh"], "lm", 80.0, 0, None, settings, rig, offline=False)
    counters = report["counters"]
    assert counters["steps"] == 6000
    assert counters["malformed"] == 2  # the foreign and the short datagram
    assert counters["duplicated"] == 1 and counters["reordered"] == 1 and counters["nan"] == 1
    assert counters["controller_restarts"] == 1 and counters["resends"] >= 1
    assert all(math.isfinite(value) for value in report["indices"].values())


@needs_gcc
def test_a_port_in_use_is_one_line_and_exit_status_2(configs, tmp_path, capsys):
    from efclab.cli import main

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        command = ["rig", "--controller", str(configs["sh"]), "--duration", "5", "--port", str(port)]
        assert main([*command, "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err.strip()
    assert error.count("\n") == 0 and f"port {port}" in error and "in use" in error
    assert not (tmp_path / "out" / "rig_lockstep.json").exists()


def test_bad_rig_settings_are_input_errors():
    from efclab.rig.plant import RigSettings

    with pytest.raises(InputError, match="--mode"):
        RigSettings(mode="fast")
    with pytest.raises(InputError, match="KIND@STEP"):
        RigSettings(faults="explode@3")


def _children(pid):
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(child) for child in path.read_text().split()] if path.exists() else []


@needs_gcc
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses /proc and PR_SET_PDEATHSIG")
def test_the_controller_process_dies_with_the_plant(configs):
    script = (
        "from efclab.rig.plant import RigSettings, run_rig\n"
        "from efclab.simulate.evaluation_settings import settings_for\n"
        f"run_rig({str(configs['sh'])!r}, settings=settings_for(duration_s=600.0), "
        f"rig=RigSettings(port={free_port()}), offline=False)\n"
    )
    plant = subprocess.Popen([sys.executable, "-c", script], stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        children = []
        while time.monotonic() < deadline and not children:
            time.sleep(0.2)
            children = _children(plant.pid)
        assert children, "the plant never started its controller"
        time.sleep(1.0)
        plant.send_signal(signal.SIGKILL)
        plant.wait()
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(_is_running(child) for child in children):
            time.sleep(0.1)
        alive = [child for child in children if _is_running(child)]
        assert not alive
    finally:
        if plant.poll() is None:
            plant.kill()


def _is_running(pid):
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split()[2]
    except FileNotFoundError:
        return False
    return state not in ("Z", "X")  # a zombie has exited


def test_the_report_page_is_drawn_from_a_report(tmp_path):
    from efclab.rig.page import write_rig_page

    indices = {"sperling": 2.1, "jerk_rms_m_per_s3": 2.9, "deflection_rms_mm": 4.8, "track_shift_force_max_kN": 12}
    report = {
        "latency_histogram_ms": {"edges_ms": [0.0, 0.01, 0.02], "counts": [5, 90, 5]},
        "latency": {"p50_ms": 0.015, "p99_ms": 0.025, "max_ms": 0.03},
        "control_step_s": 1e-3,
        "counters": {"steps": 3000, "deadline_misses": 2},
        "deadline_miss_steps": [10, 2500],
        "mode": "realtime",
        "indices": dict(indices),
        "offline_indices": dict(indices),
        "strategy": "efc",
        "profile": "lm",
        "speed_km_per_h": 80.0,
    }
    page = write_rig_page(report, tmp_path / "rig.png")
    assert page.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [path.name for path in tmp_path.iterdir()] == ["rig.png"]  # nothing half-written beside it


@needs_gcc
def test_the_controller_process_ignores_bad_measurements_and_answers_a_resent_step_from_its_cache(configs):
    from efclab.export.closed_loop import compile_c_library

    library = compile_c_library(configs["sh"])
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as plant:
        plant.bind(("127.0.0.1", 0))
        plant.settimeout(60)
        port = free_port()
        command = [sys.executable, "-m", "efclab.rig.controller", "--controller", str(configs["sh"])]
        command += ["--library", str(library), "--port", str(port), "--reply-port", str(plant.getsockname()[1])]
        controller = subprocess.Popen([*command, "--dampers", "1", "--idle-timeout", "30"])
        try:
            assert datagram.decode(plant.recvfrom(1024)[0]).kind == datagram.HELLO
            address = ("127.0.0.1", port)
            moving = [0.2, 0.02, 0.003, 0.01]  # v_c * v_cf > 0: skyhook asks for the hard end, 1 A
            plant.sendto(b"junk", address)
            plant.sendto(datagram.encode(datagram.MEASUREMENT, 0, 0.0, moving)[:20], address)
            plant.sendto(datagram.encode(datagram.MEASUREMENT, 0, 0.0, moving[:3]), address)  # wrong count
            plant.sendto(datagram.encode(datagram.MEASUREMENT, 0, 0.0, moving), address)
            first = plant.recvfrom(1024)[0]
            reply = datagram.decode(first)
            assert (reply.kind, reply.sequence, reply.values) == (datagram.COMMAND, 0, (1.0,))
            plant.sendto(datagram.encode(datagram.MEASUREMENT, 0, 0.0, moving), address)  # resent
            assert plant.recvfrom(1024)[0] == first
            plant.sendto(datagram.encode(datagram.MEASUREMENT, 1, 1e-3, [math.nan] * 4), address)
            held = datagram.decode(plant.recvfrom(1024)[0])
            assert (held.sequence, held.values) == (1, (1.0,))  # NaN in: the previous command held
        finally:
            controller.terminate()
            controller.wait(timeout=10)
