"""Hostile input through the command line (issue 13): every class refused with exit status 2 (3 for divergence),
exactly one line on stderr, no traceback, and nothing new or changed in the output location.

The ordinary cases run through ``efclab.cli.main`` in *one* subprocess (``RUNNER``): each case gets its own stdout
and stderr, and the runner hashes every file of the work folder before and after the case, so a half-written or
left-behind file shows. An exception escaping ``main`` is reported with its traceback. The cases whose subject is
the process itself (a closed pipe, signals, orphaned workers) run the real ``efclab`` entry point each in its own
process.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest
import tomli_w

from efclab.fileio import data_file

RUNNER = r"""
import contextlib, hashlib, io, json, logging, os, sys, traceback
from efclab.cli import main

def snapshot(root):
    state = {}
    for folder, folders, files in os.walk(root):
        for name in folders:
            state[os.path.relpath(os.path.join(folder, name), root)] = "folder"
        for name in files:
            path = os.path.join(folder, name)
            with open(path, "rb") as stream:
                state[os.path.relpath(path, root)] = hashlib.sha256(stream.read()).hexdigest()
    return state

root, cases = json.load(sys.stdin)
os.chdir(root)
results = []
for argv in cases:
    logging.root.handlers.clear()  # main's basicConfig then logs to this case's stderr
    before = snapshot(root)
    out, err = io.StringIO(), io.StringIO()
    escaped = None
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            status = main(argv)
        except SystemExit as exit:
            status = exit.code if isinstance(exit.code, int) else 1
        except BaseException:
            status, escaped = None, traceback.format_exc()
    after = snapshot(root)
    changed = sorted(key for key in before.keys() | after.keys() if before.get(key) != after.get(key))
    results.append({"status": status, "stdout": out.getvalue(), "stderr": err.getvalue(), "escaped": escaped,
                    "changed": changed})
    if status == 143:  # SIGTERM reached this runner (main answered it): stop, as the CLI would
        sys.exit(143)
sys.stdout.write(json.dumps(results))
"""


def run_cases(root: Path, cases: list[list[str]], timeout_s: float = 300.0) -> list[dict]:
    """Run each argv through efclab.cli.main in one fresh interpreter; see RUNNER."""
    completed = subprocess.run(
        [sys.executable, "-c", RUNNER],
        input=json.dumps([str(root), cases]),
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )
    assert completed.returncode == 0, completed.stderr
    return json.loads(completed.stdout)


def write_sine_test(path: Path, sample_rate_Hz: float = 1000.0, amplitude_m: float = 0.005, current_A: float = 0.0):
    """A synthetic constant-current sine test in the efclab CSV schema (3 Hz, 2 s)."""
    lines = ["time_s,displacement_m,velocity_m_per_s,force_N,current_A"]
    count = int(2.0 * sample_rate_Hz)
    for index in range(count):
        time_s = index / sample_rate_Hz
        phase = 2 * math.pi * 3.0 * time_s
        velocity = amplitude_m * 2 * math.pi * 3.0 * math.cos(phase)
        lines.append(
            f"{time_s:.6f},{amplitude_m * math.sin(phase):.9g},{velocity:.9g},{2.0e4 * velocity:.9g},{current_A}"
        )
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def write_acceleration(path: Path, amplitude_m_per_s2: float) -> None:
    lines = ["time_s,acceleration_m_per_s2"]
    lines += [f"{k * 0.01:.2f},{amplitude_m_per_s2 * math.sin(2 * math.pi * k * 0.01):.6g}" for k in range(1500)]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def write_source_text(path: Path, rows: int) -> None:
    """The source's 4-column text format (time s, displacement mm, velocity mm/s, force N)."""
    lines = []
    for index in range(rows):
        time_s = index * 1e-3
        phase = 2 * math.pi * 3.0 * time_s
        lines.append(f"{time_s:.3f} {5 * math.sin(phase):.6f} {94.2 * math.cos(phase):.6f} {500 * math.cos(phase):.4f}")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    """The hostile inputs, and output locations that already exist (a folder, a file)."""
    root = tmp_path_factory.mktemp("hostile")
    half = data_file("vehicle", "half_vehicle.toml").read_text(encoding="utf-8")
    track = data_file("track", "calibrated_track.toml").read_text(encoding="utf-8")
    (root / "binary.toml").write_bytes(bytes(range(256)) * 8)
    (root / "utf16.toml").write_bytes(half.encode("utf-16"))
    (root / "folder.toml").mkdir()
    (root / "existing_folder.json").mkdir()
    (root / "out").mkdir()
    (root / "a_file").write_text("a file, not a folder\n", encoding="utf-8")
    (root / "string_value.toml").write_text(half.replace("value = 20.0e3", 'value = "heavy"', 1), encoding="utf-8")
    no_factor = tomllib.loads(track)
    del no_factor["track"]["amplitude_factor"]
    (root / "no_factor.toml").write_text(tomli_w.dumps(no_factor), encoding="utf-8")
    write_sine_test(root / "sine_0A.csv")
    write_sine_test(root / "sine_100Hz.csv", sample_rate_Hz=100.0)
    write_sine_test(root / "still.csv", amplitude_m=0.0)
    (root / "bom.csv").write_bytes(b"\xef\xbb\xbf" + (root / "sine_0A.csv").read_bytes())
    write_acceleration(root / "accel_mm.csv", 300.0)  # 0.3 m/s^2 written in mm/s^2
    write_acceleration(root / "accel.csv", 0.3)
    (root / "accel_bom.csv").write_bytes(b"\xef\xbb\xbf" + (root / "accel.csv").read_bytes())
    write_source_text(root / "one_row" / "5mm3Hz0A.txt", 1)
    write_source_text(root / "three_rows" / "10mm1Hz0A.txt", 3)
    write_source_text(root / "source" / "5mm3Hz0A.txt", 2000)
    # an ideal damper whose series stiffness was given in N/mm as N/m (x1e6)
    damper = data_file("damper", "ideal_damper.toml").read_text(encoding="utf-8")
    (root / "stiff_damper.toml").write_text(damper.replace("value = 20.0e6", "value = 20.0e12"), encoding="utf-8")
    from efclab.export.commands import write_strategy_config

    write_strategy_config("efc", str(root / "efc.toml"))
    config = (root / "efc.toml").read_text(encoding="utf-8")
    assert "c_sky_Ns_per_m = 110000.0" in config
    (root / "c_sky_1e30.toml").write_text(config.replace("c_sky_Ns_per_m = 110000.0", "c_sky_Ns_per_m = 1e30"))
    sweep = root / "bad_sweep" / "sweep"
    sweep.mkdir(parents=True)
    sweep_rows = ["strategy,frequency_Hz,transmissibility,hc_max_J,lambda_mean"]
    sweep_rows += [f"{name},{f},1.0,2.0," for name in ("soft", "lqr") for f in (1.0, 2.0)]
    (sweep / "sweep.csv").write_text("\n".join(sweep_rows) + "\n", encoding="utf-8")
    return root


DAMPER = str(data_file("damper", "mr_damper.json"))
EVALUATE = ["evaluate", "--profile", "lm", "--speed", "80"]
TUNE = ["tune", "--objective", "synthetic"]
GRID = ["grid", "--objective", "synthetic"]
IDENTIFY = ["identify", "sine_0A.csv", "--out", "out/d.json"]
# (case id, argv, expected message fragment); each must exit 2 with one line and change nothing.
REFUSED = [
    ("parameters binary", ["modes", "--parameters", "binary.toml"], "binary file"),
    ("parameters UTF-16", ["modes", "--parameters", "utf16.toml"], "UTF-16"),
    ("parameters folder", ["modes", "--parameters", "folder.toml"], "is a folder"),
    ("vehicle string value", ["linear-response", "--vehicle", "string_value.toml", "--out", "out/x.csv"], "'heavy'"),
    ("vehicle binary", ["linear-response", "--vehicle", "binary.toml", "--out", "out/x.csv"], "binary file"),
    ("out under a file", ["linear-response", "--out", "a_file/x.csv"], "is a file, not a folder"),
    ("out is a folder", ["linear-response", "--out", "out"], "is a folder"),
    ("plot extension", ["linear-response", "--out", "out/x.csv", "--plot", "out/x.xyz"], "'.xyz'"),
    ("sweep plot extension", ["sweep", "--out", "out/s.csv", "--plot", "out/s.docx"], "'.docx'"),
    ("track binary", [*EVALUATE, "--track", "binary.toml"], "binary file"),
    ("track folder", [*EVALUATE, "--track", "folder.toml"], "is a folder"),
    (
        "track without factor",
        [*EVALUATE, "--track", "no_factor.toml"],
        "amplitude_factor",
    ),
    ("compare track UTF-16", ["compare", "--out", "out", "--track", "utf16.toml"], "UTF-16"),
    ("export binary", ["export", "binary.toml", "--c-code", "out/c"], "binary file"),
    ("export folder", ["export", "folder.toml", "--c-code", "out/c"], "is a folder"),
    ("export c_sky 1e30", ["export", "c_sky_1e30.toml", "--c-code", "out/c"], "valid [0, 1e+07] N*s/m"),
    ("export fmu extension", ["export", "efc.toml", "--c-code", "out/c", "--fmu", "out/x.zip"], "'.zip'"),
    ("report out is a folder", ["report", "sweep", "--from", "bad_sweep", "--out", "out"], "is a folder"),
    ("report out extension", ["report", "sweep", "--from", "bad_sweep", "--out", "out/r.png"], "'.png'"),
    ("evaluate speed 1e-300", ["evaluate", "--profile", "lm", "--speed", "1e-300"], "valid [5, 400] km/h"),
    ("run seed 1e20", ["run", "--seed", "99999999999999999999", "--out", "out/run"], "valid [0, 4294967295]"),
    ("evaluate stiff damper", [*EVALUATE, "--strategies", "soft", "--damper", "stiff_damper.toml"], "substeps"),
    ("modes damping 1e12", ["modes", "--damping", "1e12"], "valid [0, 1e+07]"),
    ("modes speed 1e6", ["modes", "--speed", "1e6"], "valid [1, 400]"),
    ("modes speed 1e-300", ["modes", "--speed", "1e-300"], "valid [1, 400]"),
    ("linear-response damping 1e300", ["linear-response", "--damping", "1e300", "--out", "out/x.csv"], "1e+07"),
    ("identify seed -1", [*IDENTIFY, "--seed", "-1"], "--seed"),
    ("identify starts 1e5", [*IDENTIFY, "--starts", "100000"], "--starts"),
    ("identify out folder", ["identify", "sine_0A.csv", "--out", "existing_folder.json"], "is a folder"),
    ("identify out under file", ["identify", "sine_0A.csv", "--out", "a_file/d.json"], "is a file"),
    (
        "identify plots under file",
        [*IDENTIFY, "--plots", "a_file/p"],
        "is a file",
    ),
    ("identify 100 Hz", ["identify", "sine_100Hz.csv", "--out", "out/d.json"], "valid 500-20000 Hz"),
    ("identify still piston", ["identify", "still.csv", "--out", "out/d.json"], "barely moves"),
    ("identify one current", ["identify", "sine_0A.csv", "bom.csv", "--out", "out/d.json"], "two currents"),
    ("validate 100 Hz", ["validate", DAMPER, "sine_100Hz.csv"], "valid 500-20000 Hz"),
    ("validate --json still", ["validate", "--json", DAMPER, "still.csv"], "barely moves"),
    ("convert one row", ["convert", "one_row/5mm3Hz0A.txt", "--out", "out/converted"], "only 1 data rows"),
    ("convert three rows", ["convert", "three_rows/10mm1Hz0A.txt", "--out", "out/converted"], "only 3 data rows"),
    ("convert onto a file", ["convert", "source/5mm3Hz0A.txt", "--out", "a_file"], "not a folder"),
    ("ride in mm/s^2", ["ride", "accel_mm.csv"], "implausible"),
    (
        "report unknown strategy",
        ["report", "sweep", "--from", "bad_sweep", "--out", "out/r.pdf"],
        "'lqr'",
    ),
    (
        "evaluate duration 1e9",
        [*EVALUATE, "--duration", "1e9"],
        "valid (0, 600] s",
    ),
    (
        "evaluate delay 1e5 ms",
        [*EVALUATE, "--delay-ms", "100000"],
        "valid [0, 100] ms",
    ),
    ("compare table seeds 1e9", ["compare", "--out", "out", "--table-seeds", "1000000000"], "--table-seeds"),
    ("calibrate seeds 1e9", ["calibrate-track", "--out", "out/t.toml", "--seeds", "1000000000"], "--seeds"),
    (
        "grid refinement 1e9",
        [*GRID, "--refinement", "1000000000", "--out", "out/g.csv"],
        "valid [1, 4]",
    ),
    (
        "tune budget 1e9",
        [*TUNE, "--budget", "1000000000", "--out", "out/e.toml"],
        "--budget",
    ),
    (
        "tune workers 1e5",
        [*TUNE, "--workers", "100000", "--out", "out/e.toml"],
        "--workers",
    ),
    (
        "tune duration 1e9",
        [*TUNE, "--duration", "1e9", "--out", "out/e.toml"],
        "--duration",
    ),
    (
        "sweep frequencies 5e10",
        ["sweep", "--frequencies", "0.001:49:1e-9", "--out", "out/s.csv"],
        "number of frequencies",
    ),
    ("sweep settling 1e9", ["sweep", "--settling-time", "1e9", "--out", "out/s.csv"], "--settling-time"),
]


@pytest.fixture(scope="module")
def refused(work) -> dict[str, dict]:
    results = run_cases(work, [argv for _, argv, _ in REFUSED])
    return {case: result for (case, _, _), result in zip(REFUSED, results, strict=True)}


@pytest.mark.parametrize(("case", "message"), [(case, message) for case, _, message in REFUSED])
def test_refused_in_one_line_with_status_2_and_nothing_written(refused, case, message):
    result = refused[case]
    assert result["escaped"] is None, result["escaped"]
    assert "Traceback" not in result["stderr"]
    assert result["status"] == 2, result["stderr"]
    assert len(result["stderr"].splitlines()) == 1, result["stderr"]
    assert message in result["stderr"]
    assert result["changed"] == [], f"{case} changed {result['changed']}"


def test_a_diverging_simulation_says_so_with_status_3(work):
    sweep = ["sweep", "--damper", "stiff_damper.toml", "--strategies", "soft", "--frequencies", "1", "--workers", "1"]
    (result,) = run_cases(work, [[*sweep, "--settling-time", "1", "--out", "out/s.csv"]])
    assert result["escaped"] is None and result["status"] == 3, result["stderr"]
    assert len(result["stderr"].splitlines()) == 1 and "simulation diverged" in result["stderr"]
    assert "diverged at t = " in result["stderr"] and result["changed"] == []


@pytest.fixture(scope="module")
def accepted(work) -> list[dict]:
    """What must work: BOM-prefixed CSVs, converting with a manifest, strict JSON (no NaN or Infinity)."""
    cases = [
        ["ride", "accel_bom.csv"],
        ["ride", "--json", "accel.csv"],
        ["validate", "--json", DAMPER, "bom.csv"],
        ["convert", "source/5mm3Hz0A.txt", "--out", "converted"],
    ]
    return run_cases(work, cases)


def _strict_json(text: str):
    def refuse(constant: str):
        raise AssertionError(f"not JSON: {constant}")

    return json.loads(text, parse_constant=refuse)


def test_bom_prefixed_csv_is_read_by_ride_and_validate(accepted):
    ride, _, validate, _ = accepted
    assert ride["status"] == 0 and ride["stderr"] == "", ride["stderr"]
    assert validate["status"] == 0, validate["stderr"]
    assert _strict_json(validate["stdout"])["tests"]


def test_json_outputs_are_standard_json(accepted):
    assert accepted[1]["status"] == 0
    assert _strict_json(accepted[1]["stdout"])["sperling"] > 0


def test_convert_writes_the_csv_and_its_manifest_and_nothing_else(accepted, work):
    result = accepted[3]
    assert result["status"] == 0, result["stderr"]
    assert sorted(result["changed"]) == ["converted", "converted/5mm3Hz0A.csv", "converted/convert.manifest.json"]
    manifest = json.loads((work / "converted" / "convert.manifest.json").read_text(encoding="utf-8"))
    assert manifest["command"] == "efclab convert" and manifest["inputs"][0]["file"].endswith("5mm3Hz0A.txt")


@pytest.fixture
def read_only_folder(tmp_path):
    """A folder nobody may write into, also root (chattr +i), or the test is skipped where that cannot be made."""
    folder = tmp_path / "read_only"
    folder.mkdir()
    if os.geteuid() == 0:
        if shutil.which("chattr") is None or subprocess.run(["chattr", "+i", str(folder)]).returncode != 0:
            pytest.skip("cannot make an immutable folder here")
    else:
        folder.chmod(0o555)
    try:
        (folder / "probe").touch()
    except OSError:
        pass
    else:
        pytest.skip("the folder stays writable here")
    yield folder
    if os.geteuid() == 0:
        subprocess.run(["chattr", "-i", str(folder)])
    folder.chmod(0o755)


def test_unwritable_outputs_are_refused_before_any_work(read_only_folder):
    cases = [
        ["linear-response", "--out", "read_only/x.csv"],
        ["identify", "--out", "read_only/d.json"],  # the shipped data: would fit for minutes
        [*TUNE, "--out", "read_only/e.toml"],
        [*GRID, "--out", "read_only/g.csv"],
        ["compare", "--out", "read_only"],
        ["export", "--strategy", "soft", "--write-config", "read_only/soft.toml"],
        ["convert", "x.txt", "--out", "read_only"],
        ["calibrate-track", "--out", "read_only/t.toml"],
        ["sweep", "--out", "read_only/s.csv"],
        ["linear-response", "--out", "x.csv", "--plot", "read_only/x.png"],
        ["report", "--from", "results", "--out", "read_only/r.pdf"],
        ["run", "--quick", "--out", "read_only"],
    ]
    started = time.monotonic()
    for argv, result in zip(cases, run_cases(read_only_folder.parent, cases), strict=True):
        assert result["escaped"] is None, result["escaped"]
        assert result["status"] == 2 and len(result["stderr"].splitlines()) == 1, (argv, result["stderr"])
        assert "cannot write in" in result["stderr"] and result["changed"] == []
    assert time.monotonic() - started < 120  # nothing was fitted or simulated


def _efclab(*arguments: str) -> list[str]:
    return [sys.executable, "-m", "efclab.cli", *arguments]


def test_a_closed_pipe_ends_quietly():
    process = subprocess.Popen(_efclab("modes", "--json"), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    process.stdout.close()  # the reader is gone before the verb writes
    with process.stderr:
        stderr = process.stderr.read().decode()
    assert process.wait(timeout=120) == 128 + signal.SIGPIPE
    assert stderr == ""


def _processes_of_group(group: int) -> list[str]:
    """Live (not zombie) processes of a process group, from /proc."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if fields[0] != "Z" and int(fields[2]) == group:
            found.append(f"{entry.name} {command[:100]}")
    return found


def _wait_for_workers(group: int, count: int, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if sum("spawn_main" in line for line in _processes_of_group(group)) >= count:
            return
        time.sleep(0.1)
    raise AssertionError(f"the workers did not start: {_processes_of_group(group)}")


def _ctrl_c_at_its_default() -> None:
    """In the child before exec: SIGINT at its default action, so that Python installs its Ctrl-C handler. A test
    run started as a background job (``pytest &`` in a script) has SIGINT ignored, every child inherits that, and
    the tuning run would rightly ignore the test's Ctrl-C."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads process groups from /proc")
@pytest.mark.parametrize(("sent", "status"), [(signal.SIGTERM, 143), (signal.SIGINT, 130), (signal.SIGKILL, -9)])
def test_no_process_of_a_tuning_run_outlives_it(tmp_path, sent, status):
    """SIGTERM, Ctrl-C or SIGKILL of ``efclab tune``: within 5 s no worker and no resource tracker is left."""
    process = subprocess.Popen(
        # 0.05 s of CPU per evaluation: the search cannot finish (or converge) before the signal arrives.
        _efclab(
            "tune",
            "--objective",
            "synthetic",
            "--synthetic-cost",
            "0.05",
            "--budget",
            "10000",
            "--workers",
            "2",
            "--out",
            "out/e.toml",
        ),
        cwd=tmp_path,
        start_new_session=True,  # its own process group: the workers and the tracker are found by it
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        preexec_fn=_ctrl_c_at_its_default,
    )
    try:
        _wait_for_workers(process.pid, 2)
        signalled = time.monotonic()
        os.kill(process.pid, sent)
        stderr = process.communicate(timeout=30)[1].decode()
        assert time.monotonic() - signalled < 5
        assert process.returncode == status
        if sent != signal.SIGKILL:
            assert len(stderr.splitlines()) == 1 and "Traceback" not in stderr, stderr
        deadline = time.monotonic() + 5
        while _processes_of_group(process.pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _processes_of_group(process.pid) == []
        assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())
    finally:
        for line in _processes_of_group(process.pid):
            os.kill(int(line.split()[0]), signal.SIGKILL)
        process.communicate(timeout=10)  # reaped and its pipe closed: a failure here stays this test's


SIGTERM_DURING_A_WRITE = r"""
import sys, time
from efclab.cli import install_signal_handlers
from efclab.fileio import atomic_path
install_signal_handlers()
try:
    with atomic_path(sys.argv[1]) as temporary:
        temporary.write_text("half of a file")
        print("writing", flush=True)
        time.sleep(60)
except KeyboardInterrupt:
    sys.exit(143)
"""


def test_sigterm_during_a_write_leaves_no_temporary_file(tmp_path):
    destination = tmp_path / "report.pdf"
    process = subprocess.Popen(
        [sys.executable, "-c", SIGTERM_DURING_A_WRITE, str(destination)], stdout=subprocess.PIPE, text=True
    )
    with process.stdout:
        assert process.stdout.readline().strip() == "writing"
        assert len(list(tmp_path.iterdir())) == 1  # the temporary file is there
        process.terminate()
        assert process.wait(timeout=10) == 143
    assert list(tmp_path.iterdir()) == []


RUN_COMPARE_STAGE = r"""
import sys
from efclab.cli import install_signal_handlers
from efclab.pipeline import RunSettings, run_main_job

if __name__ == "__main__":
    install_signal_handlers()
    try:
        run_main_job(sys.argv[1], RunSettings(quick=True, progress=False, stages=("compare",)))
    except KeyboardInterrupt:
        sys.exit(130)
"""


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads process groups from /proc")
def test_ctrl_c_during_the_runs_compare_stage_is_answered_within_two_seconds(tmp_path):
    script = tmp_path / "run_compare.py"
    script.write_text(RUN_COMPARE_STAGE, encoding="utf-8")
    process = subprocess.Popen(
        [sys.executable, str(script), str(tmp_path / "results")], start_new_session=True, stderr=subprocess.PIPE
    )
    try:
        _wait_for_workers(process.pid, 2)
        time.sleep(5)  # into the simulations (or their compilation)
        signalled = time.monotonic()
        os.kill(process.pid, signal.SIGINT)
        process.communicate(timeout=30)
        assert process.returncode == 130 and time.monotonic() - signalled < 2.5
        deadline = time.monotonic() + 5
        while _processes_of_group(process.pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _processes_of_group(process.pid) == []
        manifest = json.loads((tmp_path / "results" / "manifest.json").read_text(encoding="utf-8"))
        assert manifest["settings"]["stages"][-1]["status"] == "interrupted" and manifest["files"] == {}
    finally:
        for line in _processes_of_group(process.pid):
            os.kill(int(line.split()[0]), signal.SIGKILL)
