"""Several runs of one linear-stepper loop at once, one run per SIMD lane (4 doubles of an AVX register).

:func:`compile_lane_stepper` compiles the loop of :func:`efclab.codegen.compile_linear_stepper` for up to
:data:`LANES` runs side by side: runs with the same step function and the same dense linear part (one vehicle at
one speed) that differ in their constants q (the controller's parameters) and their inputs (track, noise) — the
tuner's population, a grid, a table of seeds. CasADi generates the step with ``casadi_real`` a GCC vector of 4
doubles; five mechanical rewrites of its text make it compile as C++ (:func:`vectorised_step_code`), and the dense
products of the loop take the runs' states as vector right-hand sides. Each lane does exactly the arithmetic of
one run, so a run's numbers do not depend on the other lanes (nor on which lane it is in); they are the single
loop's to rounding (~1e-13 of an output's peak: gcc contracts other products into FMAs, and glibc's vector exp
is not its scalar exp).

Measured on this 2-core machine (benchmarks/bench_full_vehicle.py): 4 EFC runs of 20 s on the MR damper in one
call take 0.65-0.70 x the time of the 4 runs one after the other (1408-1495x real time per run per core) — not
0.25 x, and 8 lanes (AVX-512) are no better: much of the step's time is latency (the dampers' RK4 chains, a
square root and a division per stage), not arithmetic the lanes could share.

Without ``g++``, or when it rejects the code (a construct the rewrites do not cover), the runs go one after the
other through the single loop (same API, same numbers to rounding); the reason is logged once at debug level and
remembered in the compile cache.
"""

from __future__ import annotations

import ctypes
import dataclasses
import logging
import re

import casadi
import numpy as np

from efclab.codegen import (
    CompilerSettings,
    ImplausibleStateError,
    Stepper,
    _renamed,
    cached_library,
    linear_step_sizes,
)

logger = logging.getLogger(__name__)

LANES = 4
# Rows of a register block of the dense products: 8 (free response) and 6 (the dampers' forces) accumulators of 4
# lanes each, with the broadcast column entry and the right-hand side, within AVX2's 16 registers.
FREE_BLOCK_ROWS, BACK_BLOCK_ROWS = 8, 6

# Vector helpers the rewritten code calls (LANE_COUNT doubles in a vreal). A vector comparison gives a mask of -1/0
# integers, VM makes it 1.0/0.0 (CasADi's value of a comparison); sqrt, tanh and fabs lane by lane (gcc makes the
# loops single instructions where the ISA has one); exp by glibc's vector exp (libmvec, -DLIBMVEC) when it links
# and the ISA gcc compiles for has the variant's instructions (AVX2 and FMA: _ZGVdN4v_exp; AVX-512: _ZGVeN8v_exp;
# calling one elsewhere would be an illegal instruction), else lane by lane.
_PRELUDE = r"""
#include <cmath>
#include <cstdlib>
#include <cstring>
#define LANE_COUNT LANES_HERE
typedef double vreal __attribute__((vector_size(8 * LANE_COUNT)));
typedef double vrealu __attribute__((vector_size(8 * LANE_COUNT), aligned(8)));
typedef long long vint __attribute__((vector_size(8 * LANE_COUNT)));
#define VZ ((vreal){})
#define VB(x) (VZ + (x))
#define VM(m) __builtin_convertvector(-(m), vreal)
#define VSEL(c, x) ((c) != 0. ? (x) : VZ)
#if defined(LIBMVEC) && LANE_COUNT == 4 && defined(__AVX2__) && defined(__FMA__)
extern "C" vreal _ZGVdN4v_exp(vreal);
static inline vreal exp(vreal x) { return _ZGVdN4v_exp(x); }
#elif defined(LIBMVEC) && LANE_COUNT == 8 && defined(__AVX512F__)
extern "C" vreal _ZGVeN8v_exp(vreal);
static inline vreal exp(vreal x) { return _ZGVeN8v_exp(x); }
#else
static inline vreal exp(vreal x) { vreal r; for (int i = 0; i < LANE_COUNT; ++i) r[i] = std::exp(x[i]); return r; }
#endif
static inline vreal sqrt(vreal x) { vreal r; for (int i = 0; i < LANE_COUNT; ++i) r[i] = std::sqrt(x[i]); return r; }
static inline vreal tanh(vreal x) { vreal r; for (int i = 0; i < LANE_COUNT; ++i) r[i] = std::tanh(x[i]); return r; }
static inline vreal fabs(vreal x) { vreal r; for (int i = 0; i < LANE_COUNT; ++i) r[i] = std::fabs(x[i]); return r; }
"""

# The loop: lane p of an input array is its last axis ([entry][lane]): x0 [S][4], q [Q][4], inputs [steps][U][4];
# each lane's states [steps][S] and outputs [steps][O] are its own arrays (states[p], outputs[p]: a run's results
# are laid out as the single loop's, and arrays of one run stay under glibc's mmap threshold, so that they reuse
# freed memory instead of faulting in new pages: 4 runs' interleaved states and outputs, 110 MB for 20 s, cost 17 ms
# of page faults a call); the matrices (T, G, H column-major, as the single loop's constants
# after q) are the same for every lane. stopped[p] is -1 while lane p runs; the first implausible state row of a
# lane (the single loop's check) is written there and the lane runs on (its numbers are then meaningless, the
# other lanes' unchanged); the loop stops when every lane has stopped. Returns 0, 1 if the step failed, -1 if out
# of memory.
_LOOP = r"""
extern "C" int PLACEHOLDER_lanes(const double* x0, const double* inputs, const double* q, const double* matrices,
                                 double* const* states, double* const* outputs, long long steps, long long bounded,
                                 double bound, long long* stopped, int shared_inputs) {
  const vreal* arg[ARGUMENTS];
  vreal* res[RESULTS];
  const double* transition = matrices;
  const double* input_gain = transition + FREE_SIZE * LINEAR_SIZE;
  const double* coupling_gain = input_gain + FREE_SIZE * LINEAR_INPUTS;
  const size_t vectors = STATE_SIZE * 2 + INPUT_SIZE + STEP_CONSTANTS + FREE_ROWS + OUTPUT_SIZE + COUPLING_SIZE + 1
                         + REAL_WORK + 1;
  vreal* memory = static_cast<vreal*>(aligned_alloc(sizeof(vreal), sizeof(vreal) * vectors));
  double* free_gain = static_cast<double*>(calloc(FREE_ROWS * (LINEAR_SIZE + LINEAR_INPUTS), sizeof(double)));
  double* back_gain = static_cast<double*>(calloc(BACK_ROWS * COUPLING_SIZE + 1, sizeof(double)));
  casadi_int* iw = static_cast<casadi_int*>(malloc(sizeof(casadi_int) * (INTEGER_WORK + 1)));
  if (!memory || !free_gain || !back_gain || !iw) {
    free(memory);
    free(free_gain);
    free(back_gain);
    free(iw);
    return -1;
  }
  vreal* x = memory;
  vreal* x_next = x + STATE_SIZE;
  vreal* u = x_next + STATE_SIZE;
  vreal* qq = u + INPUT_SIZE;
  vreal* f = qq + STEP_CONSTANTS;
  vreal* y = f + FREE_ROWS;
  vreal* r = y + OUTPUT_SIZE;
  vreal* w = r + COUPLING_SIZE + 1;
  for (int j = 0; j < LINEAR_SIZE; ++j)
    memcpy(free_gain + j * FREE_ROWS, transition + j * FREE_SIZE, sizeof(double) * FREE_SIZE);
  for (int j = 0; j < LINEAR_INPUTS; ++j)
    memcpy(free_gain + (LINEAR_SIZE + j) * FREE_ROWS, input_gain + j * FREE_SIZE, sizeof(double) * FREE_SIZE);
  for (int j = 0; j < COUPLING_SIZE; ++j)
    memcpy(back_gain + j * BACK_ROWS, coupling_gain + j * LINEAR_SIZE, sizeof(double) * LINEAR_SIZE);
  for (int i = 0; i < STATE_SIZE; ++i) x[i] = ((const vrealu*) x0)[i];
  for (int i = 0; i < STEP_CONSTANTS; ++i) qq[i] = ((const vrealu*) q)[i];
  int flag = 0;
  long long k;
  for (k = 0; k <= steps; ++k) {
    if (bounded >= 0 && k > 0) {  // the state after step k - 1, as the single loop checks it
      vint bad = {};
      for (long long i = 0; i < bounded; ++i) bad |= ~((x[i] <= VB(bound)) & (x[i] >= VB(-bound)));
      for (long long i = bounded; i < STATE_SIZE; ++i) bad |= ~(x[i] - x[i] == VZ);
      int running = 0;
      for (int p = 0; p < LANE_COUNT; ++p) {
        if (stopped[p] < 0 && bad[p]) stopped[p] = k - 1;
        running += stopped[p] < 0;
      }
      if (!running) break;
    }
    if (k == steps) break;
    if (shared_inputs) {
      const double* u_k = inputs + k * INPUT_SIZE;
      for (int i = 0; i < INPUT_SIZE; ++i) u[i] = VB(u_k[i]);
    } else {
      const vrealu* u_k = (const vrealu*) inputs + k * INPUT_SIZE;
      for (int i = 0; i < INPUT_SIZE; ++i) u[i] = u_k[i];
    }
    for (int b = 0; b < FREE_ROWS; b += FREE_BLOCK) {
      vreal sum[FREE_BLOCK];
      for (int i = 0; i < FREE_BLOCK; ++i) sum[i] = VZ;
      for (int j = 0; j < LINEAR_SIZE; ++j) {
        const vreal value = x[j];
        const double* column = free_gain + j * FREE_ROWS + b;
        for (int i = 0; i < FREE_BLOCK; ++i) sum[i] += column[i] * value;
      }
      for (int j = 0; j < LINEAR_INPUTS; ++j) {
        const vreal value = u[j];
        const double* column = free_gain + (LINEAR_SIZE + j) * FREE_ROWS + b;
        for (int i = 0; i < FREE_BLOCK; ++i) sum[i] += column[i] * value;
      }
      for (int i = 0; i < FREE_BLOCK; ++i) f[b + i] = sum[i];
    }
    arg[0] = x;
    arg[1] = u;
    arg[2] = qq;
    arg[3] = f;
    res[0] = x_next;
    res[1] = y;
    res[2] = r;
    if (STEP(arg, res, iw, w, 0)) {
      flag = 1;
      break;
    }
    for (int b = 0; b < BACK_ROWS; b += BACK_BLOCK) {
      vreal sum[BACK_BLOCK];
      const int rows = LINEAR_SIZE - b < BACK_BLOCK ? LINEAR_SIZE - b : BACK_BLOCK;
      for (int i = 0; i < BACK_BLOCK; ++i) sum[i] = VZ;
      for (int j = 0; j < COUPLING_SIZE; ++j) {
        const vreal value = r[j];
        const double* column = back_gain + j * BACK_ROWS + b;
        for (int i = 0; i < BACK_BLOCK; ++i) sum[i] += column[i] * value;
      }
      for (int i = 0; i < rows; ++i) x_next[b + i] += sum[i];
    }
    for (int i = 0; i < STATE_SIZE; ++i) x[i] = x_next[i];
    for (int p = 0; p < LANE_COUNT; ++p) {
      double* kept = states[p] + k * STATE_SIZE;
      double* out = outputs[p] + k * OUTPUT_SIZE;
      for (int i = 0; i < STATE_SIZE; ++i) kept[i] = x_next[i][p];
      for (int i = 0; i < OUTPUT_SIZE; ++i) out[i] = y[i][p];
    }
  }
  free(memory);
  free(free_gain);
  free(back_gain);
  free(iw);
  return flag;
}
"""

_HELPER_DEFINITION = re.compile(r"^casadi_real (casadi_\w+)\(", re.MULTILINE)


def vectorised_step_code(step: casadi.Function, name: str) -> tuple[str, str]:
    """CasADi's C of ``step`` with casadi_real = v4d, rewritten where a vector cannot stand for a scalar, up to its
    exported wrapper; and the name of the internal function the wrapper calls.

    The rewrites: an input is always given (``arg[i][k]``), a constant is broadcast, a comparison's mask and a
    negation become 1.0/0.0, ``if_else_zero`` picks lane by lane, fmin/fmax are comparisons. Anything else CasADi
    writes that is not valid for a vector (a scalar assignment, a logical and/or) fails to compile: no silent
    scalar meaning is given to a vector.
    """
    generator = casadi.CodeGenerator(f"{name}.c", {"with_header": False, "casadi_real": "vreal"})
    generator.add(_renamed(step, name))
    code = generator.dump()
    wrapper = re.search(rf"CASADI_SYMBOL_EXPORT int {name}\([^)]*\)\s*\{{\s*return (casadi_f\d+)\(", code)
    if wrapper is None:
        raise ValueError(f"no exported wrapper {name} in CasADi's code")
    code = code[: wrapper.start()]
    code = _HELPER_DEFINITION.sub(r"static inline casadi_real \1(", code)
    code = re.sub(r"arg\[(\d+)\]\? arg\[\1\]\[(\d+)\] : 0", r"arg[\1][\2]", code)
    code = re.sub(r"(a\d+)=(-?[0-9.]+(?:e[+-]?\d+)?);", r"\1=VB(\2);", code)
    code = re.sub(r"(a\d+)=\(([^;()]+?)(<=|<|==|!=|>=|>)([^;()]+?)\);", r"\1=VM(\2\3\4);", code)
    code = re.sub(r"(a\d+)=\(!(a\d+)\);", r"\1=VM(\2==0.);", code)
    code = re.sub(r"\((a\d+)\?(a\d+):0\)", r"VSEL(\1,\2)", code)
    code = code.replace("  return fmax(x, y);", "  return x>y ? x : y;").replace(
        "  return fmin(x, y);", "  return x<y ? x : y;"
    )
    return code, wrapper.group(1)


@dataclasses.dataclass(frozen=True)
class LaneCompilerSettings:
    """How the lanes' loop is compiled: ``g++`` (a vector condition may pick in ``?:`` only in C++), the single
    loops' flags and ``-fno-math-errno`` (sqrt without an errno branch: one instruction for 4 lanes); first with
    glibc's vector exp, then without it."""

    command: str = "g++"
    extra_flags: tuple[str, ...] = ("-fno-math-errno",)

    def attempts(self, settings: CompilerSettings) -> tuple[CompilerSettings, ...]:
        flags = (*settings.flags, *self.extra_flags)
        large = (*settings.large_code_flags, *self.extra_flags)
        base = dataclasses.replace(settings, command=self.command, flags=flags, large_code_flags=large)
        with_libmvec = dataclasses.replace(
            base,
            flags=(*flags, "-DLIBMVEC"),
            large_code_flags=(*large, "-DLIBMVEC"),
            libraries=("-lmvec", "-lm"),
        )
        return with_libmvec, dataclasses.replace(base, libraries=("-lm",))


class LaneStepper:
    """Up to :data:`LANES` runs of a linear stepper's loop at once (see :func:`compile_lane_stepper`).

    Attributes
    ----------
    single : the single loop (the runs go through it one by one when there is no lanes' library)
    name : the lanes' library's exported name, or ``"single"``

    ``LaneStepper(stepper, stepper.constant_size, "single", None)`` runs any :class:`Stepper`'s runs one by one
    through this interface (the RK4 loops: their steps are not split into a linear part and the rest).
    """

    lanes = LANES

    def __init__(self, single: Stepper, step_constants: int, name: str, run: object | None):
        self.single = single
        self.name = name
        self._run = run
        self.state_size = single.state_size
        self.input_size = single.input_size
        self.output_size = single.output_size
        self.constant_size = single.constant_size
        self.step_constants = int(step_constants)  # the constants' q; the linear part's matrices follow

    @property
    def compiled(self) -> bool:
        """True if the runs share the SIMD lanes; False: they run one after the other."""
        return self._run is not None

    def run(
        self,
        x0: np.ndarray,
        inputs: np.ndarray,
        constants: np.ndarray,
        states: list[np.ndarray],
        outputs: list[np.ndarray],
        bound: tuple[int, float] | None = None,
        stopped: np.ndarray | None = None,
    ) -> np.ndarray:
        """Run K <= LANES runs over ``steps`` steps; the first implausible state row of each run (-1: none).

        ``x0`` S x K, ``inputs`` steps x U x K (or steps x U: the same inputs for every run), ``constants`` C x K
        (the single loop's constants of each run, the matrices after q the same for all): the run is the last
        axis. ``states`` and ``outputs``: one array per run, steps x S and steps x O (C-contiguous float64), that
        receive its results. ``bound`` as :meth:`Stepper.run`, checked per run: a run that became implausible
        (its row in the result, its later rows meaningless) does not stop the others. ``stopped``: the result of
        an earlier call on the same runs (a chunk before): runs stopped there are not checked again (their index
        is kept).
        """
        count = x0.shape[-1]
        steps = inputs.shape[0]
        expected = [
            ("x0", x0, (self.state_size, count)),
            ("inputs", inputs, (steps, self.input_size) if inputs.ndim == 2 else (steps, self.input_size, count)),
            ("constants", constants, (self.constant_size, count)),
        ]
        if len(states) != count or len(outputs) != count:
            raise ValueError(f"lane stepper {self.name}: one states and one outputs array per run")
        expected += [("states", array, (steps, self.state_size)) for array in states]
        expected += [("outputs", array, (steps, self.output_size)) for array in outputs]
        for label, array, shape in expected:
            if array.shape != shape or array.dtype != np.float64 or not array.flags.c_contiguous:
                raise ValueError(f"lane stepper {self.name}: {label} must be C-contiguous float64 {shape}")
        if not 1 <= count <= LANES:
            raise ValueError(f"lane stepper {self.name}: 1 to {LANES} runs at once, got {count}")
        stopped = np.full(count, -1, dtype=np.int64) if stopped is None else np.array(stopped, dtype=np.int64)
        matrices = constants[self.step_constants :]
        if count > 1 and not np.array_equal(matrices, np.repeat(matrices[:, :1], count, axis=1)):
            raise ValueError(f"lane stepper {self.name}: the runs' linear parts differ (one vehicle per call)")
        if self._run is None or count == 1:
            return self._run_one_by_one(x0, inputs, constants, states, outputs, bound, stopped)
        shared_inputs = inputs.ndim == 2
        padded = [self._padded(array, count) for array in (x0, constants[: self.step_constants])]
        padded.insert(1, inputs if shared_inputs else self._padded(inputs, count))
        lanes_stopped = np.concatenate([stopped, np.full(LANES - count, -1, dtype=np.int64)])
        lanes_stopped[count:] = lanes_stopped[0]  # the padding lanes are run 0 again, written into its arrays
        runs = [lane if lane < count else 0 for lane in range(LANES)]
        state_rows = (ctypes.c_void_p * LANES)(*(states[run].ctypes.data for run in runs))
        output_rows = (ctypes.c_void_p * LANES)(*(outputs[run].ctypes.data for run in runs))
        bounded, limit = (-1, np.inf) if bound is None else (int(bound[0]), float(bound[1]))
        shared = np.ascontiguousarray(matrices[:, 0])  # held here: the call reads it by address
        flag = self._run(
            padded[0].ctypes.data,
            padded[1].ctypes.data,
            padded[2].ctypes.data,
            shared.ctypes.data,
            state_rows,
            output_rows,
            steps,
            bounded,
            limit,
            lanes_stopped.ctypes.data,
            int(shared_inputs),
        )
        if flag != 0:
            raise RuntimeError(f"compiled lane stepper {self.name} failed (code {flag})")
        return lanes_stopped[:count].copy()

    @staticmethod
    def _padded(array: np.ndarray, count: int) -> np.ndarray:
        """``array`` with LANES runs on its last axis: the missing ones copies of run 0 (their own lanes' work)."""
        if count == LANES:
            return array
        return np.ascontiguousarray(np.concatenate([array, np.repeat(array[..., :1], LANES - count, axis=-1)], -1))

    def _run_one_by_one(self, x0, inputs, constants, states, outputs, bound, stopped) -> np.ndarray:
        for lane in range(x0.shape[-1]):
            if stopped[lane] >= 0:
                continue
            try:
                lane_inputs = inputs if inputs.ndim == 2 else inputs[:, :, lane]
                self.single.run(x0[:, lane], lane_inputs, constants[:, lane], states[lane], outputs[lane], bound=bound)
            except ImplausibleStateError as error:
                stopped[lane] = error.row
        return stopped


def compile_lane_stepper(
    step: casadi.Function,
    single: Stepper,
    linear_size: int,
    linear_inputs: int,
    settings: CompilerSettings | None = None,
    lane_settings: LaneCompilerSettings | None = None,
) -> LaneStepper:
    """The lanes' loop of ``step`` (a step of :func:`efclab.codegen.compile_linear_stepper`, whose loop is
    ``single``), compiled and cached; without g++ (or when it fails) runs one by one through ``single``."""
    settings = settings if settings is not None else CompilerSettings()
    lane_settings = lane_settings if lane_settings is not None else LaneCompilerSettings()
    if not settings.enabled:
        return LaneStepper(single, step.numel_in(2), "single", None)
    name = "efclab_lanes_step"
    step_code, internal = vectorised_step_code(step, name)
    sizes = linear_step_sizes(step, linear_size, linear_inputs) | {
        "FREE_ROWS": -(-step.numel_in(3) // FREE_BLOCK_ROWS) * FREE_BLOCK_ROWS,
        "BACK_ROWS": -(-linear_size // BACK_BLOCK_ROWS) * BACK_BLOCK_ROWS,
        "FREE_BLOCK": FREE_BLOCK_ROWS,
        "BACK_BLOCK": BACK_BLOCK_ROWS,
        "STEP": internal,
    }
    loop = _LOOP
    for key in sorted(sizes, key=len, reverse=True):  # longest first: FREE_SIZE before a shorter key inside it
        loop = re.sub(rf"\b{key}\b", str(sizes[key]), loop)
    code = _PRELUDE.replace("LANES_HERE", str(LANES)) + step_code + loop
    for attempt in lane_settings.attempts(settings):
        built = cached_library(code, attempt, placeholder="PLACEHOLDER", prefix="efclab_lanes", fallback=None)
        if built is None:
            continue
        exported, library = built
        try:
            run = getattr(ctypes.CDLL(str(library)), f"{exported}_lanes")
        except (OSError, AttributeError) as error:
            logger.debug("loading %s failed: %s", library, error)
            continue
        run.restype = ctypes.c_int
        run.argtypes = [ctypes.c_void_p] * 6 + [ctypes.c_longlong, ctypes.c_longlong, ctypes.c_double, ctypes.c_void_p]
        run.argtypes += [ctypes.c_int]
        return LaneStepper(single, step.numel_in(2), exported, run)
    logger.debug("no lanes' library for %s: its runs go one by one", step.name())
    return LaneStepper(single, step.numel_in(2), "single", None)


__all__ = ["LANES", "LaneCompilerSettings", "LaneStepper", "compile_lane_stepper", "vectorised_step_code"]
