"""CasADi -> C -> shared library: compile generated code once and cache it on disk by a hash of the code.

Part of the ground floor (imports nothing of efclab): the simulator's compiled loops, the identification's
sample function and the exported controller are all built here.

The generated code is hashed together with the compiler command, so a changed model, controller or flag gives
a new library and an unchanged one is loaded from the cache (``$EFCLAB_CACHE``, else ``~/.cache/efclab``). When
the C compiler is missing or fails, the function runs on CasADi's virtual machine instead (about 7x slower,
same numbers) and a warning says so.

:func:`compile_stepper` compiles a time-stepping loop in C around a step function
``(x, u, q) -> (x_next, y)``: the state is chained from step to step, the inputs are one
row per step and ``q`` (constants of a run) is passed once — no per-step copies of the constants, one call for
a whole chunk of steps, the GIL released during it (ctypes), so threads run simulations in parallel.
:func:`compile_linear_stepper` is the same loop for a step whose dense linear part (the exponential integrator's
vehicle) is done by plain C loops around the step function, its matrices numbers passed with the constants.
"""

from __future__ import annotations

import ctypes
import dataclasses
import functools
import gzip
import hashlib
import json
import logging
import math
import os
import platform
import re
import shutil
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path

import casadi
import numpy as np

logger = logging.getLogger(__name__)

PLACEHOLDER_NAME = "efclab_compiled_function"


@dataclasses.dataclass(frozen=True)
class DelayLine:
    """A tapped delay line in a stepper's state, shifted and tapped by the loop (O(1) of arithmetic a step: done
    inside a symbolic step, a tap chosen at run time costs a product per age and signal, and the shift a copy per
    register: the delay study's 100-step line made the loop 3.3x slower).

    Absolute state indices: ``tap`` (the age picked, a whole number 0..length, constant over a run), ``started``
    (0 before the first step, 1 after), ``picked`` (``signals`` entries) and ``registers`` (``signals`` blocks of
    ``length``: the samples from 1 .. length steps ago, newest first), the registers at the end of the state: the
    step gives the state without them, and writes this step's samples into ``picked``. After each step the loop
    (:meth:`after_step`, the same in the compiled C) shifts the registers and puts those samples in front (on the
    first step, ``started`` = 0 in the step's state, it fills every register with them: the line starts in the
    steady state), then writes the samples of age ``tap`` for the next step into ``picked`` (tap >= 1; the step
    reads them once started, its own samples otherwise).
    """

    tap: int
    started: int
    picked: int
    registers: int
    length: int
    signals: int

    @property
    def size(self) -> int:
        """Number of registers."""
        return self.signals * self.length

    def after_step(self, state: np.ndarray, next_state: np.ndarray) -> None:
        """The loop's work after a step from ``state`` to ``next_state`` (its registers written here, in place)."""
        registers = slice(self.registers, self.registers + self.size)
        blocks = next_state[registers].reshape(self.signals, self.length)
        newest = next_state[self.picked : self.picked + self.signals]
        if state[self.started] > 0.5:
            blocks[:, 1:] = state[registers].reshape(self.signals, self.length)[:, :-1]
            blocks[:, 0] = newest
        else:
            blocks[:] = newest[:, None]
        tap = _line_tap(state[self.tap], self.length)
        if tap >= 1:
            next_state[self.picked : self.picked + self.signals] = blocks[:, tap - 1]

    def code(self) -> str:
        """:meth:`after_step` in C, with ``x`` the step's state and ``x_next`` its result (int ``a``, ``s``, long
        ``tap`` declared, string.h included); a tap outside 0..length sets ``flag`` 3 and leaves the loop."""
        registers, length, signals, picked = self.registers, self.length, self.signals, self.picked
        return f"""
      for (s = 0; s < {signals}; ++s) {{
        casadi_real* block = x_next + {registers} + s * {length};
        if (x[{self.started}] > 0.5)
          memcpy(block + 1, x + {registers} + s * {length}, sizeof(casadi_real) * {length - 1});
        else
          for (a = 1; a < {length}; ++a) block[a] = x_next[{picked} + s];
        block[0] = x_next[{picked} + s];
      }}
      tap = lround(x[{self.tap}]);
      if (tap < 0 || tap > {length}) {{
        flag = 3;
        break;
      }}
      if (tap >= 1)
        for (s = 0; s < {signals}; ++s) x_next[{picked} + s] = x_next[{registers} + s * {length} + tap - 1];"""


def _line_tap(value: float, length: int) -> int:
    tap = int(round(float(value)))
    if not 0 <= tap <= length:
        raise ValueError(f"delay-line tap {value} outside 0..{length}")
    return tap


@dataclasses.dataclass(frozen=True)
class CompilerSettings:
    """How to compile generated code.

    Attributes
    ----------
    enabled : compile to native code; False runs CasADi's virtual machine
    command : the C compiler
    flags : optimisation flags; ``-march=native`` is safe because the cache belongs to this machine. Without
        gcc's global CSE, partial-redundancy elimination and CSE after register allocation (``-fno-gcse
        -fno-tree-pre -fno-gcse-after-reload``): CasADi's code is one long basic block, already CSE'd, where these
        passes cost compile time and lengthen live ranges (register allocation is most of gcc's time on it).
        Measured on this 2-core machine, paired runs against plain -O3 (benchmarks/bench_compiler_flags.py): the
        exponential EFC loop runs 4.5-8.5 % faster, the RK4 EFC loop 3-4 %; gcc takes 0.75 x plain -O3's time on the
        RK4 EFC loop's 286 kB of C (the numbers move in the last bits: gcc fuses other products into FMAs, 1e-13
        of the outputs)
    large_code_bytes, large_code_flags : code longer than this is compiled with these flags instead. gcc's time
        at -O3 grows faster than the code: the delay study's closed loop with its line in the symbolic step (918
        states, 382 kB of C) took 24 s of CPU at -O3 and 5 s at -O1 (the line is now the loop's,
        :class:`DelayLine`: 186 kB). The speed-varying loops (ramp, delay study: 220-245 kB): -O2 without the
        passes compiles in 2.9 s (-O1 2.6 s, -O3 4.9 s) and runs within 6 % of -O3 (-O1: 27 % slower)
    libraries : linker arguments after the source (e.g. ``("-lmvec", "-lm")``)
    """

    enabled: bool = True
    command: str = "gcc"
    flags: tuple[str, ...] = ("-O3", "-fno-gcse", "-fno-tree-pre", "-fno-gcse-after-reload", "-march=native")
    large_code_bytes: int = 200_000
    large_code_flags: tuple[str, ...] = ("-O2", "-fno-gcse", "-fno-tree-pre", "-fno-gcse-after-reload", "-march=native")
    libraries: tuple[str, ...] = ()

    def flags_for(self, code: str) -> tuple[str, ...]:
        """The flags this code is compiled with."""
        return self.large_code_flags if len(code) > self.large_code_bytes else self.flags


def cache_directory() -> Path:
    """Folder of compiled libraries: ``$EFCLAB_CACHE``, else ``~/.cache/efclab``."""
    override = os.environ.get("EFCLAB_CACHE")
    return Path(override) if override else Path.home() / ".cache" / "efclab"


# --- symbolic functions cached on disk ------------------------------------------------------------------------
# Building a closed loop's symbolic step in Python (the expression graph, CSE) costs 0.1-1 s a strategy, and
# every worker process of a compare or a tuning built every loop again (20 % of a quick compare in one process).
# The built functions are cached as CasADi's serialization under a fingerprint of what they are built from.


class _NoCanonicalForm(TypeError):
    """A value :func:`fingerprint` cannot describe exactly (then nothing is cached)."""


def _canonical(value):
    """An exact, process-independent description of a settings-like value (floats by their hex form)."""
    if value is None or isinstance(value, bool | int | str | bytes):
        return value
    if isinstance(value, float):
        return ("float", value.hex())
    if isinstance(value, np.generic):
        return _canonical(value.item())
    if isinstance(value, np.ndarray):
        data = np.ascontiguousarray(value)
        return ("array", str(data.dtype), data.shape, hashlib.sha256(data.tobytes()).hexdigest())
    if isinstance(value, tuple | list):
        return (type(value).__name__, tuple(_canonical(item) for item in value))
    if isinstance(value, dict):
        return ("dict", tuple(sorted((repr(_canonical(key)), _canonical(item)) for key, item in value.items())))
    kind = f"{type(value).__module__}.{type(value).__qualname__}"
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return (kind, tuple((f.name, _canonical(getattr(value, f.name))) for f in dataclasses.fields(value)))
    if type(value).__module__.split(".")[0] == "efclab" and hasattr(value, "__dict__"):
        # a plain efclab object (e.g. a sensing chain): its attributes; cached properties would only cause a miss
        return (kind, tuple(sorted((name, _canonical(item)) for name, item in vars(value).items())))
    raise _NoCanonicalForm(kind)


@functools.lru_cache(maxsize=1)
def source_fingerprint() -> str:
    """sha256 of efclab's Python source and the versions of CasADi, NumPy and SciPy: what builds the functions."""
    import scipy

    digest = hashlib.sha256("\n".join([casadi.__version__, np.__version__, scipy.__version__]).encode())
    package = Path(__file__).resolve().parent.parent  # efclab/, this file being efclab/codegen/__init__.py
    for path in sorted(package.rglob("*.py")):
        digest.update(str(path.relative_to(package)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def fingerprint(value) -> str | None:
    """sha256 of ``value``'s canonical form (dataclasses by their fields, NumPy arrays by their bytes, floats
    exactly) and of :func:`source_fingerprint`; None if some part of it has no canonical form."""
    try:
        description = repr(_canonical(value))
    except _NoCanonicalForm:
        return None
    return hashlib.sha256(f"{source_fingerprint()}\n{description}".encode()).hexdigest()[:32]


def cached_functions(key: str | None, build: Callable[[], tuple[casadi.Function, ...]]) -> tuple[casadi.Function, ...]:
    """The functions ``build`` returns, read from the cache if built before under ``key`` (None: always built).

    Stored as CasADi's serialization (gzip), written to a temporary file and renamed (another process may write
    the same key); an unreadable entry is built and written again.
    """
    if key is None:
        return tuple(build())
    path = cache_directory() / "functions" / f"{key}.casadi.gz"
    if path.exists():
        try:
            texts = json.loads(gzip.decompress(path.read_bytes()).decode("utf-8"))
            return tuple(casadi.Function.deserialize(text) for text in texts)
        except (OSError, ValueError, RuntimeError, EOFError) as error:
            logger.warning("cached functions %s unreadable (%s): built again", path.name, error)
    functions = tuple(build())
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, staged = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
        with os.fdopen(handle, "wb") as stream:
            stream.write(gzip.compress(json.dumps([f.serialize() for f in functions]).encode("utf-8"), 6))
        os.replace(staged, path)
    except OSError as error:  # a read-only cache: the functions are still good
        logger.warning("could not cache functions in %s: %s", path.parent, error)
    return functions


# CasADi's helpers (casadi_fmax, casadi_fmin, casadi_fabs, casadi_sq, ...) are global functions, so in a shared
# library gcc calls them rather than inlining them, and casadi_fmin/fmax call libm's fmin/fmax, which gcc inlines
# only under -ffinite-math-only: a closed-loop step made ~250 such calls through the PLT (measured: the exponential
# EFC loop 17 % faster without them). Here they are static (gcc inlines them) and fmin/fmax are comparisons, one
# minsd/maxsd each, the same numbers; when an argument is NaN they return the second one where libm's ignore the
# NaN: a NaN in x is lost exactly as with libm, a NaN in y now propagates.
_HELPER_DEFINITION = re.compile(r"^casadi_real (casadi_\w+)\(", re.MULTILINE)
_COMPARISONS = (("  return fmax(x, y);", "  return x>y ? x : y;"), ("  return fmin(x, y);", "  return x<y ? x : y;"))


def generated_code(function: casadi.Function) -> str:
    """C source of ``function`` (renamed to a fixed placeholder, so the code depends only on the maths), its
    helpers inline and fmin/fmax as comparisons (see :data:`_HELPER_DEFINITION`; CasADi's text otherwise)."""
    generator = casadi.CodeGenerator(f"{PLACEHOLDER_NAME}.c", {"with_header": False})
    generator.add(_renamed(function, PLACEHOLDER_NAME))
    code = _HELPER_DEFINITION.sub(r"static inline casadi_real \1(", generator.dump())
    for original, comparison in _COMPARISONS:
        code = code.replace(original, comparison, 1)
    return code


def _renamed(function: casadi.Function, name: str) -> casadi.Function:
    """The same function under another name (the same SX graph, or a thin MX wrapper of any other function)."""
    if function.is_a("SXFunction"):
        inputs = function.sx_in()
        return casadi.Function(name, inputs, function.call(inputs), function.name_in(), function.name_out())
    inputs = [casadi.MX.sym(f"i{index}", function.sparsity_in(index)) for index in range(function.n_in())]
    return casadi.Function(name, inputs, function.call(inputs), function.name_in(), function.name_out())


def cached_library(
    code: str,
    settings: CompilerSettings,
    placeholder: str = PLACEHOLDER_NAME,
    prefix: str = "efclab",
    fallback: str | None = "using CasADi's virtual machine instead",
) -> tuple[str, Path] | None:
    """Compile ``code`` (written with ``placeholder`` as its name) into the cache; (exported name, library) or None.

    The name is ``prefix`` and a hash of the compiler, its flags and libraries, the machine, CasADi's version and
    the code. A failure is logged as a warning naming ``fallback``; with ``fallback`` None it is an optional
    library: the failure is logged at debug level and remembered in the cache (``<name>.failed``), so other
    processes do not try again (a missing compiler is not remembered).
    """
    settings = dataclasses.replace(settings, flags=settings.flags_for(code))
    identity = "\n".join(
        [settings.command, *settings.flags, *settings.libraries, platform.machine(), casadi.__version__, code]
    )
    digest = hashlib.sha256(identity.encode("utf-8")).hexdigest()[:20]
    name = f"{prefix}_{digest}"
    library = cache_directory() / f"{name}.so"
    failed = library.with_suffix(".failed")
    if fallback is None and failed.exists():
        return None
    if not library.exists():
        try:
            compile_library(code.replace(placeholder, name), library, settings)
        except (OSError, subprocess.CalledProcessError) as error:
            detail = str(getattr(error, "stderr", "") or error)
            if fallback is not None:
                logger.warning("C compilation failed, %s: %s", fallback, detail[:300])
                return None
            logger.debug("optional library %s not compiled: %s", name, detail[:300])
            if isinstance(error, subprocess.CalledProcessError):
                try:
                    failed.write_text(detail[-2000:], encoding="utf-8")
                except OSError:
                    pass
            return None
    return name, library


# Shared by both loops: a state row is implausible if an entry is not finite or one of its first ``bounded`` entries
# exceeds ``bound`` in magnitude. Step k checks row k - 1, stored a whole step earlier (a vector load of the row
# the step has just written scalar would stall on store forwarding); the last row is checked after the loop.
_PLAUSIBILITY_CHECK = """
#include <math.h>
static int PLACEHOLDER_implausible(const casadi_real* x, long long bounded, casadi_real bound) {
  int bad = 0;
  long long i;
  for (i = 0; i < bounded; ++i) bad |= !(fabs(x[i]) <= bound);
  for (i = bounded; i < STATE_SIZE; ++i) bad |= !(x[i] - x[i] == 0.0);
  return bad;
}
"""
_RUN_ARGUMENTS = """(const casadi_real* x0, const casadi_real* inputs,
                                         const casadi_real* constants, casadi_real* states, casadi_real* outputs,
                                         long long steps, long long bounded, casadi_real bound, long long* stopped)"""
_CHECK_ROW = """
    if (bounded >= 0 && k > 0
        && PLACEHOLDER_implausible(states + (k - 1) * STATE_SIZE, bounded, bound)) {
      *stopped = k - 1;
      flag = 2;
      break;
    }"""
_CHECK_LAST_ROW = """
  if (!flag && bounded >= 0 && steps > 0
      && PLACEHOLDER_implausible(states + (steps - 1) * STATE_SIZE, bounded, bound)) {
    *stopped = steps - 1;
    flag = 2;
  }"""

# The loop of compile_stepper: step k reads the state row k - 1 (x0 for k = 0) and writes row k. Returns 0, 1 if the
# step function failed, 2 if a state row was implausible (its index in *stopped; bounded < 0: no check), -1 if out
# of memory.
_STEPPER_LOOP = """
#include <stdlib.h>
CASADI_SYMBOL_EXPORT int PLACEHOLDER_runRUN_ARGUMENTS {
  const casadi_real* arg[ARGUMENTS];
  casadi_real* res[RESULTS];
  casadi_int* iw = (casadi_int*) malloc(sizeof(casadi_int) * (INTEGER_WORK + 1));
  casadi_real* w = (casadi_real*) malloc(sizeof(casadi_real) * (REAL_WORK + 1));
  long long k;
  int flag = 0;
  if (!iw || !w) {
    free(iw);
    free(w);
    return -1;
  }
  for (k = 0; k < steps; ++k) {
CHECK_ROW
    arg[0] = k == 0 ? x0 : states + (k - 1) * STATE_SIZE;
    arg[1] = inputs + k * INPUT_SIZE;
    arg[2] = constants;
    res[0] = states + k * STATE_SIZE;
    res[1] = outputs + k * OUTPUT_SIZE;
    if (PLACEHOLDER(arg, res, iw, w, 0)) {
      flag = 1;
      break;
    }
DELAY_LINES
  }
CHECK_LAST_ROW
  free(iw);
  free(w);
  return flag;
}
"""


def _delay_lines_code(lines: tuple[DelayLine, ...]) -> str:
    if not lines:
        return ""
    body = "".join(line.code() for line in lines)
    return f"""    {{
      const casadi_real* x = arg[0];
      casadi_real* x_next = res[0];
      int a, s;
      long tap;{body}
    }}
"""


class ImplausibleStateError(ArithmeticError):
    """A stepper's state became implausible (see ``bound`` of :meth:`Stepper.run`).

    Attributes
    ----------
    row : the index of the first implausible row of the states (the state after step ``row``)
    """

    def __init__(self, row: int):
        super().__init__(f"implausible state after step {row}")
        self.row = row


def first_implausible_row(states: np.ndarray, bound: tuple[int, float]) -> int | None:
    """The first row of ``states`` with an entry not finite or one of its first bound[0] beyond bound[1] in
    magnitude, or None: the compiled loops' check (:data:`_PLAUSIBILITY_CHECK`) in NumPy."""
    bounded, limit = bound
    with np.errstate(invalid="ignore", over="ignore"):
        # One pass each: a sum is finite iff every entry is (or it overflowed: then the exact check below runs).
        if np.isfinite(states.sum()) and (bounded == 0 or np.abs(states[:, :bounded]).max() <= limit):
            return None
        bad = ~np.all(np.isfinite(states), axis=1) | ~np.all(np.abs(states[:, :bounded]) <= limit, axis=1)
    return int(np.argmax(bad)) if np.any(bad) else None


class Stepper:
    """Runs a step function ``(x, u, q) -> (x_next, y)`` over many steps (see :func:`compile_stepper`).

    Attributes
    ----------
    name : the compiled library's exported name (``efclab_<hash>``), or ``"virtual-machine"``
    state_size, input_size, constant_size, output_size : the step function's dimensions
    """

    def __init__(self, function: casadi.Function, name: str, run: object | None, lines: tuple[DelayLine, ...] = ()):
        self.function = function
        self.name = name
        self._run = run
        self.lines = lines
        self.state_size = int(function.numel_in(0))
        self.input_size = int(function.numel_in(1))
        self.constant_size = int(function.numel_in(2))
        self.output_size = int(function.numel_out(1))
        self._accumulated: dict[int, casadi.Function] = {}

    def run(
        self,
        x0: np.ndarray,
        inputs: np.ndarray,
        constants: np.ndarray,
        states: np.ndarray | None = None,
        outputs: np.ndarray | None = None,
        bound: tuple[int, float] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """States after each step (steps x state_size) and outputs of each step (steps x output_size).

        ``inputs``: steps x input_size, one row per step; ``constants``: the q of every step. ``states`` and
        ``outputs``, if given, are C-contiguous float arrays of those shapes that receive the results (no copy).
        ``bound`` = (size, limit): stop at the first state with an entry not finite or one of its first ``size``
        entries beyond ``limit`` in magnitude, raising :class:`ImplausibleStateError` (checked in the compiled
        loop as it runs, where the state is in cache; the rows after that one are then undefined).
        """
        x0 = np.ascontiguousarray(x0, dtype=float)
        inputs = np.ascontiguousarray(inputs, dtype=float)
        constants = np.ascontiguousarray(constants, dtype=float)
        steps = inputs.shape[0]
        if x0.shape != (self.state_size,) or inputs.shape != (steps, self.input_size):
            raise ValueError(f"stepper {self.name}: shapes {x0.shape}, {inputs.shape} do not fit the step function")
        if constants.shape != (self.constant_size,):
            raise ValueError(f"stepper {self.name}: {constants.shape[0]} constants, expected {self.constant_size}")
        targets = []
        for given, size in ((states, self.state_size), (outputs, self.output_size)):
            if given is None:
                given = np.empty((steps, size))
            elif given.shape != (steps, size) or given.dtype != np.float64 or not given.flags.c_contiguous:
                raise ValueError(f"stepper {self.name}: an output array must be C-contiguous float64 {(steps, size)}")
            targets.append(given)
        states, outputs = targets
        if bound is not None and not (0 <= bound[0] <= self.state_size):
            raise ValueError(f"stepper {self.name}: a bound on {bound[0]} of {self.state_size} state entries")
        if self._run is None:
            states[...], outputs[...] = self._run_on_virtual_machine(x0, inputs, constants)
            row = None if bound is None else first_implausible_row(states, bound)
            if row is not None:
                raise ImplausibleStateError(row)
            return states, outputs
        bounded, limit = (-1, math.inf) if bound is None else (int(bound[0]), float(bound[1]))
        stopped = ctypes.c_longlong(-1)
        flag = self._run(
            x0.ctypes.data,
            inputs.ctypes.data,
            constants.ctypes.data,
            states.ctypes.data,
            outputs.ctypes.data,
            steps,
            bounded,
            limit,
            ctypes.byref(stopped),
        )
        if flag == 2:
            raise ImplausibleStateError(int(stopped.value))
        if flag == 3:
            raise ValueError(f"stepper {self.name}: a delay-line tap outside its line")
        if flag != 0:
            raise RuntimeError(f"compiled stepper {self.name} failed (code {flag})")
        return states, outputs

    def _run_on_virtual_machine(self, x0, inputs, constants) -> tuple[np.ndarray, np.ndarray]:
        steps = inputs.shape[0]
        if self.lines:  # the loop's work between steps: one step at a time
            states, outputs = np.empty((steps, self.state_size)), np.empty((steps, self.output_size))
            state = x0
            stepped = int(self.function.numel_out(0))
            for k in range(steps):
                next_state, output = self.function(state, inputs[k], constants)
                states[k, :stepped], outputs[k] = np.asarray(next_state).ravel(), np.asarray(output).ravel()
                for line in self.lines:
                    line.after_step(state, states[k])
                state = states[k]
            return states, outputs
        if steps not in self._accumulated:
            self._accumulated[steps] = self.function.mapaccum("stepper", steps)
        states, outputs = self._accumulated[steps](x0, inputs.T, np.tile(constants[:, None], (1, steps)))
        return np.array(states).T, np.array(outputs).T


def _require_dense_columns(function: casadi.Function, caller: str) -> None:
    """ValueError unless every input and output of ``function`` is a dense column (the loops' memory layout)."""
    for kind, count, sparsity, columns in (
        ("input", function.n_in(), function.sparsity_in, function.size2_in),
        ("output", function.n_out(), function.sparsity_out, function.size2_out),
    ):
        for index in range(count):
            if not sparsity(index).is_dense() or columns(index) != 1:
                raise ValueError(f"{caller}: {kind} {index} of {function.name()} must be a dense column")


def compile_stepper(
    function: casadi.Function, settings: CompilerSettings | None = None, lines: tuple[DelayLine, ...] = ()
) -> Stepper:
    """A compiled (cached) loop in C around ``function`` ``(x, u, q) -> (x_next, y)``, all dense vectors, with the
    taps of the state's delay ``lines`` picked after each step (:class:`DelayLine`).

    Without a working C compiler the same loop runs on CasADi's virtual machine (a warning says so).
    """
    settings = settings if settings is not None else CompilerSettings()
    if function.n_in() != 3 or function.n_out() != 2:
        raise ValueError("compile_stepper needs a function (x, u, q) -> (x_next, y)")
    _require_dense_columns(function, "compile_stepper")
    lines = tuple(lines)
    stepped = function.numel_in(0) - sum(line.size for line in lines)
    if function.numel_out(0) != stepped:
        raise ValueError("compile_stepper: x_next must have the size of x (less the delay lines' registers)")
    for line in lines:
        if not (
            0 <= min(line.tap, line.started, line.picked)
            and max(line.tap, line.started, line.picked + line.signals - 1) < stepped
        ):
            raise ValueError("compile_stepper: a delay line's tap, flag or picked samples outside the stepped state")
    end = stepped
    for registers, size in sorted((line.registers, line.size) for line in lines):
        if registers != end:
            raise ValueError("compile_stepper: the delay lines' registers must fill the end of the state, in turn")
        end += size
    if not settings.enabled:
        return Stepper(function, "virtual-machine", None, lines)
    sizes = {
        "ARGUMENTS": function.sz_arg(),
        "RESULTS": function.sz_res(),
        "INTEGER_WORK": function.sz_iw(),
        "REAL_WORK": function.sz_w(),
        "STATE_SIZE": function.numel_in(0),
        "INPUT_SIZE": function.numel_in(1),
        "OUTPUT_SIZE": function.numel_out(1),
    }
    # without lines the loop's code is what it was before they existed (the libraries already cached stay valid)
    loop = _STEPPER_LOOP.replace("DELAY_LINES\n", _delay_lines_code(lines))
    loop = _loop_code("#include <string.h>" + loop if lines else loop)
    for key, value in sizes.items():
        loop = loop.replace(key, str(int(value)))
    return _loaded_stepper(function, cached_library(generated_code(function) + loop, settings), lines)


# The loop of compile_linear_stepper. The dense linear update is plain C: the matrices are copied once per call into
# zero-padded blocks of BLOCK rows, and each block of the result is accumulated in registers over all columns (gcc
# vectorises the fixed-size inner loops without reassociating sums: each row's sum keeps its order). gcc leaves the
# feedback H r scalar (its partial last block); vectorising it through a padded buffer made the loop 15 % slower:
# the step writes x_next scalar and a vector load of it cannot be forwarded from those stores.
_LINEAR_STEPPER_LOOP = """
#include <stdlib.h>
#include <string.h>
CASADI_SYMBOL_EXPORT int PLACEHOLDER_runRUN_ARGUMENTS {
  const casadi_real* arg[ARGUMENTS];
  casadi_real* res[RESULTS];
  const casadi_real* transition = constants + STEP_CONSTANTS;
  const casadi_real* input_gain = transition + FREE_SIZE * LINEAR_SIZE;
  const casadi_real* coupling_gain = input_gain + FREE_SIZE * LINEAR_INPUTS;
  casadi_real free_response[FREE_ROWS];
  casadi_real stacked[LINEAR_SIZE + LINEAR_INPUTS];
  casadi_real coupling[COUPLING_SIZE + 1];
  casadi_int* iw = (casadi_int*) malloc(sizeof(casadi_int) * (INTEGER_WORK + 1));
  casadi_real* w = (casadi_real*) malloc(sizeof(casadi_real) * (REAL_WORK + 1));
  casadi_real* free_gain = (casadi_real*) calloc(FREE_ROWS * (LINEAR_SIZE + LINEAR_INPUTS), sizeof(casadi_real));
  casadi_real* back_gain = (casadi_real*) calloc(LINEAR_ROWS * COUPLING_SIZE + 1, sizeof(casadi_real));
  long long k;
  int b, i, j, flag = 0;
  if (!iw || !w || !free_gain || !back_gain) {
    free(iw);
    free(w);
    free(free_gain);
    free(back_gain);
    return -1;
  }
  for (j = 0; j < LINEAR_SIZE; ++j)
    memcpy(free_gain + j * FREE_ROWS, transition + j * FREE_SIZE, sizeof(casadi_real) * FREE_SIZE);
  for (j = 0; j < LINEAR_INPUTS; ++j)
    memcpy(free_gain + (LINEAR_SIZE + j) * FREE_ROWS, input_gain + j * FREE_SIZE, sizeof(casadi_real) * FREE_SIZE);
  for (j = 0; j < COUPLING_SIZE; ++j)
    memcpy(back_gain + j * LINEAR_ROWS, coupling_gain + j * LINEAR_SIZE, sizeof(casadi_real) * LINEAR_SIZE);
  for (k = 0; k < steps; ++k) {
CHECK_ROW
    const casadi_real* x = k == 0 ? x0 : states + (k - 1) * STATE_SIZE;
    const casadi_real* u = inputs + k * INPUT_SIZE;
    casadi_real* x_next = states + k * STATE_SIZE;
    for (j = 0; j < LINEAR_SIZE; ++j) stacked[j] = x[j];
    for (j = 0; j < LINEAR_INPUTS; ++j) stacked[LINEAR_SIZE + j] = u[j];
    for (b = 0; b < FREE_ROWS; b += BLOCK) {
      casadi_real sum[BLOCK];
      for (i = 0; i < BLOCK; ++i) sum[i] = 0.0;
      for (j = 0; j < LINEAR_SIZE + LINEAR_INPUTS; ++j) {
        const casadi_real value = stacked[j];
        const casadi_real* column = free_gain + j * FREE_ROWS + b;
        for (i = 0; i < BLOCK; ++i) sum[i] += column[i] * value;
      }
      for (i = 0; i < BLOCK; ++i) free_response[b + i] = sum[i];
    }
    arg[0] = x;
    arg[1] = u;
    arg[2] = constants;
    arg[3] = free_response;
    res[0] = x_next;
    res[1] = outputs + k * OUTPUT_SIZE;
    res[2] = coupling;
    if (PLACEHOLDER(arg, res, iw, w, 0)) {
      flag = 1;
      break;
    }
    for (b = 0; b < LINEAR_ROWS; b += BLOCK) {
      casadi_real sum[BLOCK];
      const int rows = LINEAR_SIZE - b < BLOCK ? LINEAR_SIZE - b : BLOCK;
      for (i = 0; i < BLOCK; ++i) sum[i] = 0.0;
      for (j = 0; j < COUPLING_SIZE; ++j) {
        const casadi_real value = coupling[j];
        const casadi_real* column = back_gain + j * LINEAR_ROWS + b;
        for (i = 0; i < BLOCK; ++i) sum[i] += column[i] * value;
      }
      for (i = 0; i < rows; ++i) x_next[b + i] += sum[i];
    }
  }
CHECK_LAST_ROW
  free(iw);
  free(w);
  free(free_gain);
  free(back_gain);
  return flag;
}
"""
# Rows of a block of the dense update: 8 AVX2 registers of accumulators. Each column adds one FMA to every
# accumulator, so a block of 16 rows waited on the FMA latency: the 63 x 58 free response alone took 0.37 us a step,
# 0.25 us with 32 rows (64: the same; the EFC loop 4 % faster, measured in C on this machine).
LINEAR_BLOCK_ROWS = 32


def linear_stepper_function(step: casadi.Function, linear_size: int, linear_inputs: int) -> casadi.Function:
    """The step ``(x, u, c) -> (x_next, y)`` of :func:`compile_linear_stepper` as one CasADi function.

    ``c`` = (q, T, G, H), the matrices column-major: x_next = s + (H r, 0) with ``(s, y, r) = step(x, u, q, f)``
    and the free response f = T x[:L] + G u[:W] (F rows, F >= L: rows past L are further linear outputs the step
    reads). It is the virtual machine's form of the compiled loop and the definition that loop is tested against.
    """
    x = casadi.MX.sym("x", step.numel_in(0))
    u = casadi.MX.sym("u", step.numel_in(1))
    q_size, free_size, coupling_size = step.numel_in(2), step.numel_in(3), step.numel_out(2)
    c = casadi.MX.sym("c", q_size + free_size * (linear_size + linear_inputs) + linear_size * coupling_size)
    offset = q_size
    matrices = []
    for rows, columns in ((free_size, linear_size), (free_size, linear_inputs), (linear_size, coupling_size)):
        matrices.append(casadi.reshape(c[offset : offset + rows * columns], rows, columns))
        offset += rows * columns
    transition, input_gain, coupling_gain = matrices
    free_response = casadi.mtimes(transition, x[:linear_size]) + casadi.mtimes(input_gain, u[:linear_inputs])
    x_next, y, coupling = step(x, u, c[:q_size], free_response)
    x_next = casadi.vertcat(x_next[:linear_size] + casadi.mtimes(coupling_gain, coupling), x_next[linear_size:])
    return casadi.Function(f"{step.name()}_linear", [x, u, c], [x_next, y], ["x", "u", "c"], ["x_next", "y"])


def compile_linear_stepper(
    step: casadi.Function, linear_size: int, linear_inputs: int, settings: CompilerSettings | None = None
) -> Stepper:
    """A compiled (cached) loop around a step that splits into a dense linear part and the rest.

    ``step (x, u, q, f) -> (s, y, r)``: f is the free response T x[:L] + G u[:W] of the linear part (computed
    in the loop's C; its first L rows the linear state after the step, any further rows linear outputs), s the
    next state with its first L entries = f[:L] (the step passes them through), r the coupling inputs of the
    step, added as H r. The loop runs :func:`linear_stepper_function`: its constants are (q, T, G, H), the
    matrices column-major, numbers of the run, so the compiled code holds none of them.
    Without a working C compiler that function runs on CasADi's virtual machine (a warning says so).
    """
    settings = settings if settings is not None else CompilerSettings()
    if step.n_in() != 4 or step.n_out() != 3:
        raise ValueError("compile_linear_stepper needs a function (x, u, q, f) -> (x_next, y, r)")
    _require_dense_columns(step, "compile_linear_stepper")
    if step.numel_out(0) != step.numel_in(0) or step.numel_in(3) < linear_size:
        raise ValueError("compile_linear_stepper: x_next must have the size of x, f at least the linear part's")
    if not (0 < linear_size <= step.numel_in(0) and 0 <= linear_inputs <= step.numel_in(1)):
        raise ValueError("compile_linear_stepper: the linear part must fit in the state and the inputs")
    function = linear_stepper_function(step, linear_size, linear_inputs)
    if not settings.enabled:
        return Stepper(function, "virtual-machine", None)
    sizes = linear_step_sizes(step, linear_size, linear_inputs) | {
        "FREE_ROWS": -(-step.numel_in(3) // LINEAR_BLOCK_ROWS) * LINEAR_BLOCK_ROWS,
        "LINEAR_ROWS": -(-linear_size // LINEAR_BLOCK_ROWS) * LINEAR_BLOCK_ROWS,
        "BLOCK": LINEAR_BLOCK_ROWS,
    }
    loop = _loop_code(_LINEAR_STEPPER_LOOP)
    for key, value in sizes.items():
        loop = loop.replace(key, str(int(value)))
    return _loaded_stepper(function, cached_library(generated_code(step) + loop, settings))


def linear_step_sizes(step: casadi.Function, linear_size: int, linear_inputs: int) -> dict[str, int]:
    """The sizes a linear stepper's loop is written for (its C's placeholders): the step's work arrays, inputs and
    outputs, and the linear part's."""
    return {
        "ARGUMENTS": int(step.sz_arg()),
        "RESULTS": int(step.sz_res()),
        "INTEGER_WORK": int(step.sz_iw()),
        "REAL_WORK": int(step.sz_w()),
        "STATE_SIZE": int(step.numel_in(0)),
        "INPUT_SIZE": int(step.numel_in(1)),
        "OUTPUT_SIZE": int(step.numel_out(1)),
        "STEP_CONSTANTS": int(step.numel_in(2)),
        "FREE_SIZE": int(step.numel_in(3)),
        "LINEAR_SIZE": int(linear_size),
        "LINEAR_INPUTS": int(linear_inputs),
        "COUPLING_SIZE": int(step.numel_out(2)),
    }


def _loop_code(loop: str) -> str:
    """A loop's C with the plausibility check and the shared signature in place (sizes still to substitute)."""
    loop = loop.replace("RUN_ARGUMENTS", _RUN_ARGUMENTS).replace("CHECK_LAST_ROW", _CHECK_LAST_ROW)
    return (_PLAUSIBILITY_CHECK + loop.replace("CHECK_ROW", _CHECK_ROW)).replace("PLACEHOLDER", PLACEHOLDER_NAME)


def _loaded_stepper(
    function: casadi.Function, built: tuple[str, Path] | None, lines: tuple[DelayLine, ...] = ()
) -> Stepper:
    """The Stepper of a compiled library's ``<name>_run``, or of the virtual machine if there is none."""
    if built is None:
        return Stepper(function, "virtual-machine", None, lines)
    name, library = built
    try:
        run = getattr(ctypes.CDLL(str(library)), f"{name}_run")
    except (OSError, AttributeError) as error:
        logger.warning("loading %s failed, using CasADi's virtual machine instead: %s", library, error)
        return Stepper(function, "virtual-machine", None, lines)
    run.restype = ctypes.c_int
    run.argtypes = [ctypes.c_void_p] * 5 + [ctypes.c_longlong, ctypes.c_longlong, ctypes.c_double, ctypes.c_void_p]
    logger.debug("loaded compiled stepper %s", library)
    return Stepper(function, name, run, lines)


def compile_external(
    functions: list[casadi.Function], settings: CompilerSettings, prefix: str = "efclab"
) -> casadi.Function | None:
    """The first of ``functions`` (all generated into one C file, e.g. a function and its Jacobian) compiled,
    cached and loaded with ``casadi.external``; None when compiling or loading fails (a warning says why).

    The first function must be named ``efclab_compiled_function``; the others keep the names CasADi gave them.
    """
    generator = casadi.CodeGenerator(f"{PLACEHOLDER_NAME}.c", {"with_header": False})
    for function in functions:
        generator.add(function)
    built = cached_library(generator.dump(), settings, prefix=prefix)
    if built is None:
        return None
    name, library = built
    try:
        return casadi.external(name, str(library))
    except RuntimeError as error:
        logger.warning("loading %s failed, using CasADi's virtual machine instead: %s", library, error)
        return None


def compile_library(code: str, library: Path, settings: CompilerSettings) -> None:
    """Compile C ``code`` into the shared library ``library`` (staged beside it, then renamed: atomic)."""
    if shutil.which(settings.command) is None:
        raise OSError(f"C compiler '{settings.command}' not found")
    library.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="efclab-compile-") as work:
        source = Path(work) / "code.c"
        source.write_text(code, encoding="utf-8")
        temporary_library = Path(work) / "code.so"
        command = [settings.command, *settings.flags, "-fPIC", "-shared", str(source), "-o", str(temporary_library)]
        command += settings.libraries
        logger.info("compiling %s", " ".join(command))
        subprocess.run(command, check=True, capture_output=True, text=True)
        # Copy beside the destination, then rename: another process may be compiling the same code.
        handle, staged = tempfile.mkstemp(prefix=f".{library.name}.", dir=library.parent)
        os.close(handle)
        try:
            shutil.copyfile(temporary_library, staged)
            os.replace(staged, library)
        finally:
            if os.path.exists(staged):
                os.unlink(staged)
