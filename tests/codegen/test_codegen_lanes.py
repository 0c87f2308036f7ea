"""The lanes' loop (efclab.codegen.lanes) against the single linear-stepper loop it batches.

A small step with every construct the rewrites touch (constants, comparisons, negation, if_else_zero, fmin/fmax,
exp, sqrt, tanh, fabs) and a dense linear part: each lane must be the single loop's run of its own constants and
inputs (to rounding), whatever its companions; a lane that becomes implausible is reported at the single loop's
row while the others run on; without the C++ compiler the runs go one by one through the single loop.
"""

from __future__ import annotations

import shutil

import casadi
import numpy as np
import pytest

from efclab.codegen import CompilerSettings, ImplausibleStateError, compile_linear_stepper
from efclab.codegen.lanes import LANES, LaneCompilerSettings, compile_lane_stepper

needs_cxx = pytest.mark.skipif(shutil.which("g++") is None, reason="the lanes' loop needs g++")

LINEAR, LINEAR_INPUTS, STEPS = 2, 1, 400


def _step() -> casadi.Function:
    """(x, u, q, f) -> (s, y, r): an oscillator (the linear part) driving a nonlinear first-order state z = x[2]."""
    x, u = casadi.SX.sym("x", 3), casadi.SX.sym("u", 2)
    q, f = casadi.SX.sym("q", 4), casadi.SX.sym("f", 3)
    z = x[2]
    pulse = casadi.if_else(f[2] > 0.0, casadi.exp(-(f[2] ** 2)), 0.0)
    gate = casadi.logic_not(z < -0.5)
    growth = q[3] * z
    z_next = z + 1e-2 * (q[0] * casadi.tanh(f[1]) - q[1] * casadi.fabs(z) * z) + 1e-3 * pulse * gate + growth
    z_next = casadi.fmin(casadi.fmax(z_next, -2.0), 1e6)
    s = casadi.vertcat(f[0], f[1], z_next)
    y = casadi.vertcat(casadi.fmax(z, f[0]), casadi.sqrt(z**2 + 1.0), f[2] * u[1], casadi.fmin(z, 0.25))
    r = casadi.vertcat(q[2] * z_next)
    return casadi.Function("toy_step", [x, u, q, f], [s, y, r])


def _constants(q: np.ndarray) -> np.ndarray:
    """q, then T (3 x 2), G (3 x 1) and H (2 x 1), column-major: a lightly damped rotation and its input."""
    angle, decay = 0.05, 0.999
    transition = decay * np.array([[np.cos(angle), np.sin(angle)], [-np.sin(angle), np.cos(angle)], [1.0, -0.5]])
    input_gain = np.array([[0.0], [0.01], [0.3]])
    coupling = np.array([[0.0], [0.02]])
    return np.concatenate([q, *(matrix.ravel(order="F") for matrix in (transition, input_gain, coupling))])


def _runs(count: int, rng: np.random.Generator):
    x0 = rng.normal(scale=0.3, size=(3, count))
    inputs = rng.normal(size=(STEPS, 2, count))
    q = np.stack([[1.0 + 0.2 * lane, 0.5, 1.0 - 0.1 * lane, 0.0] for lane in range(count)], axis=-1)
    constants = np.stack([_constants(q[:, lane]) for lane in range(count)], axis=-1)
    return np.ascontiguousarray(x0), np.ascontiguousarray(inputs), np.ascontiguousarray(constants)


@pytest.fixture(scope="module")
def steppers():
    step = _step()
    single = compile_linear_stepper(step, LINEAR, LINEAR_INPUTS)
    return step, single, compile_lane_stepper(step, single, LINEAR, LINEAR_INPUTS)


def _run(lanes, x0, inputs, constants, bound=None, stopped=None):
    """(states, outputs) as steps x entries x runs, and the runs' stopped rows."""
    count = x0.shape[1]
    states = [np.empty((STEPS, 3)) for _ in range(count)]
    outputs = [np.empty((STEPS, 4)) for _ in range(count)]
    stopped = lanes.run(x0, inputs, constants, states, outputs, bound, stopped)
    return np.stack(states, axis=-1), np.stack(outputs, axis=-1), stopped


def _single(single, x0, inputs, constants, lane, bound=None):
    return single.run(x0[:, lane], inputs[:, :, lane], constants[:, lane], bound=bound)


@needs_cxx
@pytest.mark.parametrize("count", [2, 3, LANES])
def test_each_lane_is_the_single_loop_run(steppers, count):
    _, single, lanes = steppers
    assert lanes.compiled
    x0, inputs, constants = _runs(count, np.random.default_rng(count))
    states, outputs, stopped = _run(lanes, x0, inputs, constants)
    assert np.all(stopped == -1)
    for lane in range(count):
        reference_states, reference_outputs = _single(single, x0, inputs, constants, lane)
        for got, reference in ((states[:, :, lane], reference_states), (outputs[:, :, lane], reference_outputs)):
            scale = np.max(np.abs(reference), axis=0) + 1e-300
            assert np.max(np.abs(got - reference) / scale) < 1e-12


@needs_cxx
def test_a_run_does_not_depend_on_its_companions_or_its_lane(steppers):
    _, _, lanes = steppers
    x0, inputs, constants = _runs(LANES, np.random.default_rng(7))
    states, outputs, _ = _run(lanes, x0, inputs, constants)
    order = [2, 0, 3, 1]
    states_shuffled, outputs_shuffled, _ = _run(
        lanes, *(np.ascontiguousarray(array[..., order]) for array in (x0, inputs, constants))
    )
    for position, lane in enumerate(order):
        assert np.array_equal(states_shuffled[:, :, position], states[:, :, lane])
        assert np.array_equal(outputs_shuffled[:, :, position], outputs[:, :, lane])
    pair = [3, 1]
    _, outputs_pair, _ = _run(lanes, *(np.ascontiguousarray(array[..., pair]) for array in (x0, inputs, constants)))
    assert np.array_equal(outputs_pair[:, :, 0], outputs[:, :, 3])


@needs_cxx
def test_inputs_shared_by_every_run_are_broadcast(steppers):
    _, _, lanes = steppers
    x0, inputs, constants = _runs(3, np.random.default_rng(11))
    shared = np.ascontiguousarray(inputs[:, :, 0])
    _, outputs_shared, _ = _run(lanes, x0, shared, constants)
    _, outputs_given, _ = _run(lanes, x0, np.ascontiguousarray(np.repeat(shared[:, :, None], 3, axis=2)), constants)
    assert np.array_equal(outputs_shared, outputs_given)


@needs_cxx
def test_an_implausible_lane_stops_alone_at_the_single_loops_row(steppers):
    _, single, lanes = steppers
    x0, inputs, constants = _runs(3, np.random.default_rng(3))
    constants[1, 1], constants[3, 1] = 0.0, 0.05  # undamped z grows 5 % a step: its force drives x beyond the bound
    x0[2, 1] = 0.5
    bound = (LINEAR, 50.0)
    states, outputs, stopped = _run(lanes, x0, inputs, constants, bound)
    with pytest.raises(ImplausibleStateError) as raised:
        _single(single, x0, inputs, constants, 1, bound)
    assert stopped[1] == raised.value.row > 0
    assert stopped[0] == stopped[2] == -1
    for lane in (0, 2):
        _, reference = _single(single, x0, inputs, constants, lane, bound)
        assert np.max(np.abs(outputs[:, :, lane] - reference)) < 1e-12 * np.max(np.abs(reference))
    # a later chunk of the same runs: the stopped lane keeps its row, the others are checked as before
    again = _run(lanes, states[-1].copy(), inputs, constants, bound, stopped)[2]
    assert list(again) == list(stopped)


@needs_cxx
def test_the_runs_must_share_one_linear_part(steppers):
    _, _, lanes = steppers
    x0, inputs, constants = _runs(2, np.random.default_rng(1))
    constants[-1, 1] += 1.0  # another H
    with pytest.raises(ValueError, match="linear parts differ"):
        _run(lanes, x0, inputs, constants)


def test_without_the_compiler_the_runs_go_one_by_one(steppers):
    step, single, _ = steppers
    missing = LaneCompilerSettings(command="efclab-no-such-compiler")
    lanes = compile_lane_stepper(step, single, LINEAR, LINEAR_INPUTS, CompilerSettings(), missing)
    assert not lanes.compiled and lanes.name == "single"
    x0, inputs, constants = _runs(3, np.random.default_rng(5))
    states, outputs, stopped = _run(lanes, x0, inputs, constants)
    assert np.all(stopped == -1)
    for lane in range(3):
        reference_states, reference_outputs = _single(single, x0, inputs, constants, lane)
        assert np.array_equal(states[:, :, lane], reference_states)
        assert np.array_equal(outputs[:, :, lane], reference_outputs)


@needs_cxx
def test_an_optional_library_the_compiler_rejects_is_remembered_and_not_compiled_again(tmp_path, monkeypatch):
    from efclab import codegen

    monkeypatch.setenv("EFCLAB_CACHE", str(tmp_path))
    settings = CompilerSettings(command="g++")
    broken = "int PLACEHOLDER_lanes( { this is not C++"
    assert codegen.cached_library(broken, settings, placeholder="PLACEHOLDER", fallback=None) is None
    (marker,) = tmp_path.glob("*.failed")
    assert "error" in marker.read_text(encoding="utf-8")
    calls = []
    monkeypatch.setattr(codegen, "compile_library", lambda *arguments: calls.append(arguments))
    assert codegen.cached_library(broken, settings, placeholder="PLACEHOLDER", fallback=None) is None
    assert calls == []  # the marker answered
