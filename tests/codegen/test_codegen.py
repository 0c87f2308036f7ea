"""The disk cache of built symbolic functions (efclab.codegen.fingerprint, cached_functions)."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import casadi
import numpy as np
import pytest

from efclab.codegen import cache_directory, cached_functions, fingerprint, generated_code


@dataclasses.dataclass(frozen=True)
class _Settings:
    gain: float
    table: tuple[float, ...]
    matrix: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(2))


def test_a_fingerprint_is_exact_and_process_independent():
    value = ("step", _Settings(0.1, (1.0, 2.0)), {"b": 2, "a": [1, 2.5]})
    assert fingerprint(value) == fingerprint(("step", _Settings(0.1, (1.0, 2.0)), {"a": [1, 2.5], "b": 2}))
    assert fingerprint(value) != fingerprint(("step", _Settings(math.nextafter(0.1, 1.0), (1.0, 2.0)), {}))
    changed = _Settings(0.1, (1.0, 2.0), np.array([[1.0, 0.0], [0.0, 1.0 + 1e-15]]))
    assert fingerprint(("step", changed)) != fingerprint(("step", _Settings(0.1, (1.0, 2.0))))
    assert fingerprint(casadi.SX.sym("x")) is None  # no exact description: nothing is cached
    # another interpreter (another hash seed) gives the same key
    code = (
        "import numpy as np; from efclab.codegen import fingerprint; "
        "print(fingerprint(('step', {'b': 2, 'a': [1, 2.5]}, np.arange(3.0))))"
    )
    other = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert other == fingerprint(("step", {"b": 2, "a": [1, 2.5]}, np.arange(3.0)))


def test_cached_functions_are_built_once_and_read_back_the_same(tmp_path, monkeypatch):
    monkeypatch.setenv("EFCLAB_CACHE", str(tmp_path / "cache"))
    calls = []

    def build():
        calls.append(1)
        x, p = casadi.SX.sym("x", 3), casadi.SX.sym("p")
        expression = casadi.cse(casadi.vertcat(casadi.exp(p * x[0]) * x[1], casadi.fmax(x[2], p) * x[0]))
        return (casadi.Function("step", [x, p], [expression]),)

    key = fingerprint(("test", 1.5))
    (built,) = cached_functions(key, build)
    (read,) = cached_functions(key, build)
    assert len(calls) == 1
    assert generated_code(read) == generated_code(built)  # the same maths: the same compiled library
    arguments = (np.array([0.3, -1.2, 0.7]), 0.9)
    np.testing.assert_array_equal(np.asarray(read(*arguments)), np.asarray(built(*arguments)))
    # an unreadable entry is built again (and replaced)
    (entry,) = (cache_directory() / "functions").glob(f"{key}.casadi.gz")
    entry.write_bytes(b"not gzip")
    (again,) = cached_functions(key, build)
    assert len(calls) == 2 and generated_code(again) == generated_code(built)
    cached_functions(key, build)
    assert len(calls) == 2
    cached_functions(None, build)  # no key: always built, nothing written
    assert len(calls) == 3 and len(list((cache_directory() / "functions").iterdir())) == 1


@pytest.mark.parametrize("enabled", [True, False])
def test_a_delay_line_is_shifted_and_tapped_by_the_loop(enabled):
    """A step that counts (samples 10 + k and -(10 + k) at step k) and sees the line's picked samples: with the tap at
    D it sees the samples of step max(k - D, 0) (the line starts filled with the first), compiled or on the virtual
    machine, in one run or in two; a tap beyond the line is refused; registers not at the end of the state too."""
    from efclab.codegen import CompilerSettings, DelayLine, compile_stepper

    length = 3
    x, u, q = casadi.SX.sym("x", 5 + 2 * length), casadi.SX.sym("u", 1), casadi.SX.sym("q", 1)
    count, tap, started = x[0], x[1], x[2]
    samples = casadi.vertcat(10.0 + count, -(10.0 + count))
    age = casadi.if_else(started > 0.5, tap, 0.0)
    seen = casadi.if_else(age > 0.5, x[3:5], samples)
    step = casadi.Function("counting", [x, u, q], [casadi.vertcat(count + 1.0, tap, 1.0, samples), seen])
    line = DelayLine(tap=1, started=2, picked=3, registers=5, length=length, signals=2)
    stepper = compile_stepper(step, CompilerSettings(enabled=enabled), (line,))
    steps = 8
    for delay in range(length + 1):
        start = np.zeros(x.numel())
        start[1] = delay
        _, outputs = stepper.run(start, np.zeros((steps, 1)), np.zeros(1))
        first = 10.0 + np.maximum(np.arange(steps) - delay, 0)
        np.testing.assert_array_equal(outputs, np.column_stack([first, -first]))
        states, head = stepper.run(start, np.zeros((5, 1)), np.zeros(1))
        _, rest = stepper.run(states[-1], np.zeros((steps - 5, 1)), np.zeros(1))
        np.testing.assert_array_equal(np.vstack([head, rest]), outputs)
    start[1] = length + 1
    with pytest.raises(ValueError, match="tap"):
        stepper.run(start, np.zeros((2, 1)), np.zeros(1))
    with pytest.raises(ValueError, match="end of the state"):
        compile_stepper(step, CompilerSettings(enabled=enabled), (dataclasses.replace(line, registers=4),))
