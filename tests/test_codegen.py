"""The disk cache of built symbolic functions (efclab.codegen.fingerprint, cached_functions)."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import casadi
import numpy as np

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
