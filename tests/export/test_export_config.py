"""The exported controller: config round trip, generated C compiled and checked against the Python controller."""

import ctypes
import shutil
import subprocess

import numpy as np
import pytest

from efclab.backend import NUMPY
from efclab.control.sensing import SensingChain
from efclab.errors import InputError
from efclab.export.c_code import generate_c_code
from efclab.export.config import ControllerConfig, ExportedController, controller_config_for
from efclab.models.damper.base import Measurement


def recorded_sequence(path, steps=2500, seed=0):
    """A sensor record written to CSV and read back: multi-sine signals plus white noise, SI units."""
    generator = np.random.default_rng(seed)
    time_s = np.arange(steps) * 1e-3
    signals = np.column_stack(
        [
            0.3 * np.sin(2 * np.pi * 1.1 * time_s) + 0.05 * generator.standard_normal(steps),
            0.03 * np.sin(2 * np.pi * 0.9 * time_s + 0.3) + 0.003 * generator.standard_normal(steps),
            0.004 * np.sin(2 * np.pi * 1.3 * time_s),
            0.033 * np.cos(2 * np.pi * 1.3 * time_s) + 0.002 * generator.standard_normal(steps),
        ]
    )
    header = "carbody_acceleration_m_per_s2,carbody_velocity_m_per_s,deflection_m,deflection_rate_m_per_s"
    np.savetxt(path, signals, delimiter=",", header=header, comments="")
    return np.loadtxt(path, delimiter=",", skiprows=1)


@pytest.fixture
def config_file(tmp_path):
    config = controller_config_for(1.1e5, 0.2, 20.0, provenance={"objective_value": {"L_tos": 2.2}, "seed": 3})
    path = tmp_path / "efc.toml"
    config.write(path)
    return path


def test_config_reads_back_into_the_same_controller(config_file):
    config = ControllerConfig.read(config_file)
    strategy = config.strategy
    assert (strategy.c_sky_Ns_per_m, strategy.fractional_order, strategy.beta_s_per_m) == (1.1e5, 0.2, 20.0)
    assert strategy.isolation_stiffness_N_per_m == 3.8e5 and strategy.sample_time_s == 1e-3
    assert config.sensing.cutoff_Hz == 30.0
    assert config.provenance["seed"] == 3
    assert len(strategy.fractional_operator.cascade.numerator_0) == 7  # 2N + 1 first-order sections


def test_an_edited_coefficient_is_caught(config_file):
    text = config_file.read_text()
    edited = text.replace("band_high_rad_per_s = 100.0", "band_high_rad_per_s = 90.0")
    assert edited != text
    config_file.write_text(edited)
    with pytest.raises(InputError, match="fractional_operator.gain does not match"):
        ControllerConfig.read(config_file)


def test_the_python_controller_is_the_sensing_chain_then_efc_then_the_semi_active_command(config_file, tmp_path):
    controller = ExportedController(ControllerConfig.read(config_file))
    raw = recorded_sequence(tmp_path / "record.csv", steps=800)
    outputs = controller.run(raw)
    # independent composition of the same library parts
    chain = SensingChain(controller.config.sensing)
    strategy = controller.config.strategy
    chain_state, strategy_state = chain.initial_state(), strategy.initial_state()
    low, high = controller.config.damper_command.limits
    for index, row in enumerate(raw):
        chain_state, measured = chain.step(NUMPY, chain_state, Measurement(*row), None)
        output = strategy.step(NUMPY, strategy_state, measured)
        strategy_state = output.state
        force, rate = float(output.value), float(measured.deflection_rate)
        expected = np.clip(-force / rate, low, high) if force * rate < 0 else low
        assert outputs["force_N"][index] == pytest.approx(force, rel=1e-12, abs=1e-12)
        assert outputs["command"][index] == pytest.approx(expected, rel=1e-9)
    assert np.all((outputs["allocation"] >= 0) & (outputs["allocation"] <= 1))


def compiled_and_python_runs(config_file, tmp_path, steps=2500):
    """Generate, compile (gcc) and run the C step through ctypes on a record; also run the Python controller."""
    written = generate_c_code(config_file, tmp_path / "c")
    names = sorted(path.name for path in written)
    assert names == [
        "efclab_controller.c",
        "efclab_controller.h",
        "efclab_controller_step.c",
        "efclab_controller_step.h",
    ]
    library = tmp_path / "libcontroller.so"
    sources = [str(tmp_path / "c" / "efclab_controller.c"), str(tmp_path / "c" / "efclab_controller_step.c")]
    subprocess.run(["gcc", "-O2", "-shared", "-fPIC", "-o", str(library), *sources, "-lm"], check=True)
    step = ctypes.CDLL(str(library)).efclab_controller
    pointer = ctypes.POINTER(ctypes.c_double)
    step.argtypes = [pointer, pointer, pointer, pointer]
    step.restype = ctypes.c_int
    controller = ExportedController(ControllerConfig.read(config_file))
    raw = recorded_sequence(tmp_path / "record.csv", steps=steps)
    python = controller.run(raw)
    state = np.zeros(controller.state_size)
    next_state = np.zeros_like(state)
    output = np.zeros(3)
    compiled = np.zeros((len(raw), 3))
    for index, row in enumerate(raw):
        row = np.ascontiguousarray(row)
        status = step(*(array.ctypes.data_as(pointer) for array in (state, row, next_state, output)))
        assert status == 0
        state[:] = next_state
        compiled[index] = output
    python["compiled_final_state"] = state
    return compiled, python


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_generated_c_matches_the_python_controller(config_file, tmp_path):
    compiled, python = compiled_and_python_runs(config_file, tmp_path)
    header = (tmp_path / "c" / "efclab_controller.h").read_text()
    assert "int efclab_controller(const double* state" in header and "#define EFCLAB_STATE_SIZE 17" in header
    for column, name in enumerate(("command", "force_N", "allocation")):
        scale = np.max(np.abs(python[name]))
        assert np.max(np.abs(compiled[:, column] - python[name])) <= 1e-9 * scale, name
    final = python["final_state"]
    assert np.max(np.abs(python["compiled_final_state"] - final)) <= 1e-9 * np.max(np.abs(final))
    # the record exercises both branches of the semi-active realisation
    assert 0.05 < np.mean(python["command"] > 15e3 + 1) < 0.95


def hand_built_mr_damper():
    """An MR damper model with plausible lab-scale numbers (not identified): enough to exercise the export."""
    mr = pytest.importorskip("efclab.models.damper.mr_damper")
    law = mr.CurrentLaw(
        alpha_N_per_m=(2e4, 8e4), gamma_per_m2=(3e6,), xi_per_m2=(1e6,), c0_Ns_per_m=(2e3, 6e3), c1_Ns_per_m=(5e4,)
    )
    lag = mr.CurrentLag((0.0034, 0.0097, 0.0098), 0.008, 0.002)
    table = mr.InverseTable(
        velocity_m_per_s=(0.0, 0.02, 0.05, 0.1, 0.2),
        current_A=(0.0, 0.5, 1.0),
        force_N=((10, 200, 400, 600, 900), (20, 500, 900, 1300, 1800), (30, 900, 1500, 2000, 2600)),
    )
    return mr.MRDamperModel(law=law, lag=lag, inverse_table=table)


@pytest.fixture(scope="module")
def mr_command():
    from efclab.export.config import MRInverseCommand

    return MRInverseCommand.of(hand_built_mr_damper())  # once: the damper's to_json is slow


def test_mr_inverse_model_is_exported_and_runs_as_the_damper_commands_it(tmp_path, mr_command):
    damper = mr_command.model
    path = tmp_path / "efc_mr.toml"
    controller_config_for(1.1e5, 0.2, 20.0, damper_command=mr_command).write(path)
    text = path.read_text()
    assert 'kind = "mr"' in text and "[damper_command.inverse_table]" in text
    controller = ExportedController(ControllerConfig.read(path))
    assert controller.config.damper_command.limits == (0.0, 1.0)
    raw = recorded_sequence(tmp_path / "record.csv", steps=600)
    outputs = controller.run(raw)
    chain = SensingChain(controller.config.sensing)
    strategy = controller.config.strategy
    chain_state, strategy_state = chain.initial_state(), strategy.initial_state()
    for index, row in enumerate(raw):
        chain_state, measured = chain.step(NUMPY, chain_state, Measurement(*row), None)
        output = strategy.step(NUMPY, strategy_state, measured)
        strategy_state = output.state
        expected = float(damper.command_for(NUMPY, strategy.demand, output.value, measured))
        assert outputs["command"][index] == pytest.approx(expected, rel=1e-12, abs=1e-15)
    assert 0 < np.count_nonzero(outputs["command"]) < len(raw)  # both feasible and infeasible demands met
    assert np.all((outputs["command"] >= 0) & (outputs["command"] <= 1))
    edited = text.replace("force_scale = 5.0", "force_scale = 4.0", 1)
    assert edited != text
    path.write_text(edited)
    with pytest.raises(InputError, match="force_scale does not match"):
        ControllerConfig.read(path)


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_generated_c_of_the_mr_controller_matches_python(tmp_path, mr_command):
    path = tmp_path / "efc_mr.toml"
    controller_config_for(0.9e5, 0.3, 25.0, damper_command=mr_command).write(path)
    compiled, python = compiled_and_python_runs(path, tmp_path, steps=1500)
    for column, name in enumerate(("command", "force_N", "allocation")):
        scale = np.max(np.abs(python[name]))
        assert np.max(np.abs(compiled[:, column] - python[name])) <= 1e-9 * scale, name


@pytest.mark.parametrize("name", ["soft", "hard", "sh", "add", "pdd", "shadd", "efc"])
def test_every_strategy_exports_reads_back_and_runs_as_the_library_parts(name, tmp_path):
    from efclab.control.strategies import make_strategy
    from efclab.export.config import config_for_strategy

    strategy = make_strategy(name)
    path = tmp_path / f"{name}.toml"
    config_for_strategy(strategy).write(path)
    config = ControllerConfig.read(path)
    assert config.strategy == strategy
    controller = ExportedController(config)
    raw = recorded_sequence(tmp_path / "record.csv", steps=400)
    outputs = controller.run(raw)
    chain = SensingChain(config.sensing)
    chain_state, strategy_state = chain.initial_state(), strategy.initial_state()
    low, high = config.damper_command.limits
    for index, row in enumerate(raw):
        chain_state, measured = chain.step(NUMPY, chain_state, Measurement(*row), None)
        output = strategy.step(NUMPY, strategy_state, measured)
        strategy_state = output.state
        expected = config.damper_command.command(NUMPY, strategy.demand, output.value, measured)
        assert outputs["command"][index] == pytest.approx(float(np.clip(expected, low, high)), rel=1e-12)
    # the parametric step (parameters as inputs, as in an FMU) is the same controller
    step, constants = controller.parametric_functions()
    q = np.asarray(constants(list(controller.parameters().values()))).ravel()
    state = controller.initial_state()
    for index, row in enumerate(raw[:200]):
        state, command, _, _ = (np.asarray(value).ravel() for value in step(state, row, q))
        assert command[0] == pytest.approx(outputs["command"][index], rel=1e-12, abs=1e-12)


def test_an_unknown_strategy_setting_names_the_file(tmp_path):
    from efclab.control.strategies import make_strategy
    from efclab.export.config import config_for_strategy

    path = tmp_path / "pdd.toml"
    config_for_strategy(make_strategy("pdd")).write(path)
    path.write_text(path.read_text().replace("secondary_stiffness_N_per_m", "stiffness_N_per_m", 1))
    with pytest.raises(InputError, match=r"pdd\.toml.*unknown setting"):
        ControllerConfig.read(path)
