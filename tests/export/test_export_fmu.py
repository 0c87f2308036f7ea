"""The controller FMU (FMI 2.0 co-simulation) against the Python controller, through FMPy."""

import shutil
import subprocess
import zipfile

import numpy as np
import pytest

from efclab.backend import NUMPY
from efclab.control.sensing import SIGNAL_NAMES, SensingSettings
from efclab.control.strategies import make_strategy
from efclab.export.config import ControllerConfig, ExportedController, config_for_strategy, controller_config_for

fmpy = pytest.importorskip("fmpy")
from fmpy.fmi2 import FMU2Slave  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


def recorded_inputs(steps=1500, seed=1):
    """Sensor signals on the 1 ms grid (SI): sines with white noise, so that every branch of the laws is met."""
    generator = np.random.default_rng(seed)
    time_s = np.arange(steps) * 1e-3
    return np.column_stack(
        [
            0.3 * np.sin(2 * np.pi * 1.1 * time_s) + 0.05 * generator.standard_normal(steps),
            0.03 * np.sin(2 * np.pi * 0.9 * time_s + 0.3) + 0.003 * generator.standard_normal(steps),
            0.004 * np.sin(2 * np.pi * 1.3 * time_s),
            0.033 * np.cos(2 * np.pi * 1.3 * time_s) + 0.002 * generator.standard_normal(steps),
        ]
    )


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """EFC and SH FMUs on the shipped ideal damper's range (built once for the module)."""
    from efclab.export.fmu import build_fmu

    folder = tmp_path_factory.mktemp("fmu")
    paths = {}
    from test_export_config import hand_built_mr_damper  # tests/export is on the path (rootdir imports)

    from efclab.export.config import MRInverseCommand

    mr_command = MRInverseCommand.of(hand_built_mr_damper())  # the inverse table inside the FMU
    delayed = SensingSettings(delay_s=2e-3)
    for name, config in (
        ("efc", controller_config_for(1.1e5, 0.2, 20.0)),
        ("sh", config_for_strategy(make_strategy("sh"))),
        # with an extra 2 ms delay in its sensing chain
        ("efc_mr", controller_config_for(0.9e5, 0.3, 25.0, damper_command=mr_command, sensing=delayed)),
    ):
        config_path = folder / f"{name}.toml"
        config.write(config_path)
        paths[name] = (config_path, build_fmu(config_path, folder / f"{name}.fmu"))
    return paths


def output_names(fmu_path):
    description = fmpy.read_model_description(str(fmu_path))
    return [variable.name for variable in description.modelVariables if variable.causality == "output"]


def python_outputs(config_path, raw, parameters=None):
    controller = ExportedController(ControllerConfig.read(config_path))
    state = controller.initial_state()
    rows = []
    for row in raw:
        state, command, demand, allocation = controller.step(NUMPY, state, row, parameters)
        rows.append([float(command), float(demand), float(allocation)])
    return np.asarray(rows)


def assert_close(actual, expected, tolerance=1e-12):
    scale = np.maximum(np.max(np.abs(expected), axis=0), 1e-300)
    assert np.all(np.max(np.abs(actual - expected), axis=0) <= tolerance * scale)


@pytest.mark.parametrize("name", ["efc", "sh", "efc_mr"])
def test_fmu_validates_and_simulates_as_the_python_controller(built, name):
    config_path, fmu_path = built[name]
    assert validate_fmu(str(fmu_path)) == []
    raw = recorded_inputs()
    time_s = np.arange(len(raw)) * 1e-3
    signal = np.array(
        [(t, *row) for t, row in zip(time_s, raw, strict=True)],
        dtype=[("time", float)] + [(signal, float) for signal in SIGNAL_NAMES],
    )
    outputs = output_names(fmu_path)
    result = fmpy.simulate_fmu(
        str(fmu_path),
        stop_time=time_s[-1],
        step_size=1e-3,
        output_interval=1e-3,
        input=signal,
        output=outputs,
    )
    expected = python_outputs(config_path, raw)[:, : len(outputs)]
    # fmi2DoStep(t_k, h) computes the step of the inputs at t_k: its outputs are recorded at t_k + h.
    simulated = np.column_stack([result[output] for output in outputs])
    assert np.allclose(result["time"][1:], time_s[1:], atol=1e-12)
    assert_close(simulated[1:], expected[:-1])
    assert np.all(simulated[0] == 0.0)


def slave(fmu_path, unzipped, instance_name="controller", guid=None):
    description = fmpy.read_model_description(str(fmu_path))
    fmu = FMU2Slave(
        guid=guid or description.guid,
        unzipDirectory=str(unzipped),
        modelIdentifier=description.coSimulation.modelIdentifier,
        instanceName=instance_name,
    )
    references = {variable.name: variable.valueReference for variable in description.modelVariables}
    return fmu, references


@pytest.fixture(scope="module")
def unzipped(built, tmp_path_factory):
    folder = tmp_path_factory.mktemp("efc_fmu")
    with zipfile.ZipFile(built["efc"][1]) as archive:
        archive.extractall(folder)
    return folder


def run_slave(fmu, references, raw, parameters=None, step_s=1e-3):
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    for name, value in (parameters or {}).items():
        fmu.setReal([references[name]], [value])
    fmu.exitInitializationMode()
    inputs = [references[name] for name in SIGNAL_NAMES]
    outputs = [references[name] for name in ("damping", "desired_force", "allocation")]
    rows = []
    for index, row in enumerate(raw):
        fmu.setReal(inputs, list(row))
        fmu.doStep(index * step_s, step_s)
        rows.append(fmu.getReal(outputs))
    return np.asarray(rows)


def test_wrong_guid_is_refused(built, unzipped):
    fmu, _ = slave(built["efc"][1], unzipped, guid="{00000000-0000-4000-8000-000000000000}")
    with pytest.raises(Exception, match="Failed to instantiate"):
        fmu.instantiate()
    assert not fmu.component


def test_out_of_order_calls_and_wrong_steps_are_refused_and_the_instance_goes_on(built, unzipped):
    from fmpy.fmi1 import FMICallException

    fmu, references = slave(built["efc"][1], unzipped)
    fmu.instantiate()
    try:
        with pytest.raises(FMICallException):
            fmu.doStep(0.0, 1e-3)  # before initialisation
        fmu.setupExperiment(startTime=0.0)
        with pytest.raises(FMICallException):
            fmu.exitInitializationMode()  # not entered
        fmu.enterInitializationMode()
        with pytest.raises(FMICallException):
            fmu.enterInitializationMode()  # twice
        fmu.exitInitializationMode()
        with pytest.raises(FMICallException):
            fmu.setReal([references["c_sky_Ns_per_m"]], [2e5])  # a fixed parameter after initialisation
        with pytest.raises(FMICallException):
            fmu.setReal([references["damping"]], [1.0])  # an output
        with pytest.raises(FMICallException):
            fmu.setReal([references["carbody_velocity"]], [float("nan")])
        for wrong in (1.5e-3, 0.5e-3, 0.0, -1e-3):
            with pytest.raises(FMICallException):
                fmu.doStep(0.0, wrong)
        with pytest.raises(FMICallException):
            fmu.doStep(5e-3, 1e-3)  # not where the last step ended
        fmu.doStep(0.0, 3e-3)  # three controller steps in one communication step
        fmu.doStep(3e-3, 1e-3)
        assert fmu.getRealStatus(2) == pytest.approx(4e-3)  # fmi2LastSuccessfulTime
        fmu.terminate()
        fmu.reset()  # back to instantiated, defaults restored
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setReal([references["fractional_order"]], [1.5])  # outside (-1, 1): refused when initialisation ends
        with pytest.raises(FMICallException):
            fmu.exitInitializationMode()
        fmu.setReal([references["fractional_order"]], [0.3])
        fmu.exitInitializationMode()
        fmu.doStep(0.0, 1e-3)
    finally:
        fmu.freeInstance()


def test_a_multiple_step_holds_the_inputs_over_its_controller_steps(built, unzipped):
    raw = recorded_inputs(steps=60)
    held = np.repeat(raw[::3], 3, axis=0)
    expected = python_outputs(built["efc"][0], held)[2::3]
    fmu, references = slave(built["efc"][1], unzipped)
    fmu.instantiate()
    try:
        actual = run_slave(fmu, references, raw[::3], step_s=3e-3)
    finally:
        fmu.freeInstance()
    assert_close(actual, expected)


def test_two_instances_are_independent_and_parameters_are_set_before_initialisation(built, unzipped):
    raw = recorded_inputs(steps=800, seed=2)
    other = recorded_inputs(steps=800, seed=3)
    first, references = slave(built["efc"][1], unzipped, "front")
    second, _ = slave(built["efc"][1], unzipped, "rear")
    first.instantiate()
    second.instantiate()
    try:
        changed = {"c_sky_Ns_per_m": 0.7e5, "fractional_order": 0.35, "beta_s_per_m": 12.0}
        for fmu, parameters in ((first, None), (second, changed)):
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            for name, value in (parameters or {}).items():
                fmu.setReal([references[name]], [value])
            fmu.exitInitializationMode()
        inputs = [references[name] for name in SIGNAL_NAMES]
        outputs = [references[name] for name in ("damping", "desired_force", "allocation")]
        rows = {"front": [], "rear": []}
        for index in range(len(raw)):  # interleaved calls
            for fmu, record, label in ((first, raw, "front"), (second, other, "rear")):
                fmu.setReal(inputs, list(record[index]))
                fmu.doStep(index * 1e-3, 1e-3)
                rows[label].append(fmu.getReal(outputs))
    finally:
        first.freeInstance()
        second.freeInstance()
    assert_close(np.asarray(rows["front"]), python_outputs(built["efc"][0], raw))
    assert_close(np.asarray(rows["rear"]), python_outputs(built["efc"][0], other, changed))


def test_the_fmu_rebuilds_from_its_sources_and_still_matches(built, tmp_path):
    folder = tmp_path / "rebuilt"
    with zipfile.ZipFile(built["efc"][1]) as archive:
        archive.extractall(folder)
    description = fmpy.read_model_description(str(folder))
    identifier = description.coSimulation.modelIdentifier
    listed = description.buildConfigurations[0].sourceFileSets[0].sourceFiles
    assert sorted(listed) == ["efclab_fmu.c", "efclab_model_functions.c"]
    binary = folder / "binaries" / "linux64" / f"{identifier}.so"
    binary.unlink()
    # the build a user would run for another target: the listed sources, the headers beside them
    sources = [str(folder / "sources" / name) for name in listed]
    command = ["gcc", "-O1", "-fPIC", "-shared", "-I", str(folder / "sources"), *sources, "-lm", "-o", str(binary)]
    subprocess.run(command, check=True)
    fmu, references = slave(built["efc"][1], folder)
    fmu.instantiate()
    raw = recorded_inputs(steps=500, seed=4)
    try:
        actual = run_slave(fmu, references, raw)
    finally:
        fmu.freeInstance()
    assert_close(actual, python_outputs(built["efc"][0], raw))


def test_the_guid_follows_the_generated_code(built, tmp_path):
    from efclab.export.fmu import build_fmu

    again = build_fmu(built["efc"][0], tmp_path / "again.fmu")
    assert fmpy.read_model_description(str(again)).guid == fmpy.read_model_description(str(built["efc"][1])).guid
    other = tmp_path / "other.toml"
    controller_config_for(1.1e5, 0.3, 20.0).write(other)
    changed = build_fmu(other, tmp_path / "other.fmu")
    assert fmpy.read_model_description(str(changed)).guid != fmpy.read_model_description(str(again)).guid


def test_export_verb_writes_a_strategy_config_and_its_fmu_and_refuses_a_bad_target(tmp_path, capsys):
    import json

    from efclab.cli import main

    config, fmu = tmp_path / "pdd.toml", tmp_path / "pdd.fmu"
    assert main(["export", "--strategy", "pdd", "--write-config", str(config), "--fmu", str(fmu), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["files"] == [str(config), str(fmu)]
    assert validate_fmu(str(fmu)) == []
    names = [variable.name for variable in fmpy.read_model_description(str(fmu)).modelVariables]
    assert names[4:6] == ["current", "desired_force"] and "secondary_stiffness_N_per_m" in names
    for bad in (tmp_path / "missing" / "x.fmu", tmp_path / "x.zip"):
        assert main(["export", str(config), "--fmu", str(bad)]) == 2
        assert "--fmu" in capsys.readouterr().err
    written = sorted(path.name for path in tmp_path.iterdir())
    assert {"pdd.fmu", "pdd.toml"} <= set(written) and not any(name.startswith(".") for name in written)
    assert not (tmp_path / "x.zip").exists() and not (tmp_path / "missing").exists()
