"""Where parallel work runs: any ``concurrent.futures.Executor``; the one pool factory of efclab.

Part of the ground floor (imports nothing of efclab but its errors): the tuner, the grid, the sweep, the
identification's starts and the run pipeline all take their pools from here.

- ``workers == 1``: :class:`SerialExecutor`, in this process (no start-up cost, easiest to debug);
- ``workers > 1``: a local process pool (spawned processes, BLAS/OpenMP capped to one thread in each, since the
  parallelism is across evaluations);
- ``scheduler="tcp://host:8786"``: the executor of a ``dask.distributed.Client`` connected to an existing cluster
  (its nannies already cap BLAS/OpenMP threads to one by default, ``distributed.nanny.pre-spawn-environ``).

The search code never depends on which one runs: it submits a batch, then reads the results in submission order.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import logging
import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from typing import Any

from efclab.errors import InputError

logger = logging.getLogger(__name__)

THREAD_VARIABLES = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)


def cap_threads(keep_set: bool = False) -> None:
    """Limit BLAS/OpenMP to one thread: the parallelism is across tasks, one per worker process.

    Runs in the parent before it spawns a pool (the workers inherit it: a spawned worker imports the parent's main
    module, and with it NumPy, before the pool's initializer runs), in the initializer, and in the command line's
    process before anything imports NumPy (``keep_set``: a variable the user set stays): there
    BLAS threads only contend with the workers, and they slow the small products of the indices (a 20001 x 42
    by 42 x 4 product: 24 ms on two threads, 4 ms on one, measured on the 2-core machine).
    """
    for name in THREAD_VARIABLES:
        if not (keep_set and name in os.environ):
            os.environ[name] = "1"


# glibc's mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
RETAINED_ALLOCATION_BYTES = 256 << 20


@functools.cache
def retain_freed_memory() -> bool:
    """Let glibc keep freed memory for the next allocation instead of giving it back to the kernel; True if set.

    A 20 s closed-loop run allocates ~27 MB of states and outputs, 4 runs in the SIMD lanes ~110 MB; glibc maps
    allocations over 32 MB (and, after a trim, smaller ones) fresh from the kernel, and faulting in and zeroing those
    pages cost 14-25 ms per 110 MB (measured on this machine: as much as a quarter of the 4 runs' loop). With
    allocations up to RETAINED_ALLOCATION_BYTES taken from the heap, and the heap trimmed only beyond twice that,
    the next run reuses the pages (the process keeps up to ~0.5 GB it no longer uses). Once per process; nothing
    is changed where the user set a ``MALLOC_*`` variable, or outside glibc.
    """
    if any(name.startswith("MALLOC_") for name in os.environ) or not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return mallopt(_M_MMAP_THRESHOLD, RETAINED_ALLOCATION_BYTES) == 1 and (
        mallopt(_M_TRIM_THRESHOLD, 2 * RETAINED_ALLOCATION_BYTES) == 1
    )


# How often a worker looks whether its parent is still there, s: an orphan ends within this time.
PARENT_CHECK_INTERVAL_S = 0.5
# How long a terminated worker may take to unwind its task (remove its temporary folders), s.
UNWIND_S = 0.5


def _kill_children(psutil) -> None:
    """Kill this process's descendants (gcc and its cc1 compiling a loop): they would outlive a stopped worker.

    ``psutil`` (it comes with dask's distributed) or None: then only the task's own clean-up runs (subprocess.run
    kills its direct child).
    """
    if psutil is None:  # pragma: no cover
        return
    for child in psutil.Process().children(recursive=True):
        try:
            child.kill()
        except psutil.Error:
            pass


def start_worker(parent_pid: int) -> None:
    """The pool's initializer: cap the threads, ignore Ctrl-C, end the worker cleanly on SIGTERM or orphaning.

    Ctrl-C reaches the whole process group; the parent alone answers it (and stops the pool), so a worker
    ignores SIGINT instead of printing a traceback per task. SIGTERM (the pool's terminate) unwinds the running
    task like an exception, so that its own children (gcc compiling a loop) are killed and its temporary folders
    removed, and the worker then exits. A parent killed by SIGKILL cannot stop its pool: a daemon thread sees
    the parent change (the worker was re-parented) and terminates the worker the same way, which also lets the
    pool's resource tracker end (its last user is gone).
    """
    import signal
    import threading

    cap_threads()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    terminating = threading.Event()
    try:  # imported now: not inside the signal handler
        import psutil
    except ImportError:  # pragma: no cover - distributed depends on psutil
        psutil = None

    def unwind(signal_number: int, frame: object) -> None:
        if terminating.is_set():
            return  # a second SIGTERM while unwinding
        terminating.set()
        # A stopped worker has nothing to say: the exception may surface anywhere (in an import, the pool's queue),
        # and its traceback would only bury the parent's one line.
        os.dup2(os.open(os.devnull, os.O_WRONLY), 2)
        _kill_children(psutil)
        raise SystemExit(128 + signal_number)

    signal.signal(signal.SIGTERM, unwind)

    def exit_with_parent() -> None:
        while os.getppid() == parent_pid and not terminating.is_set():
            terminating.wait(PARENT_CHECK_INTERVAL_S)
        if not terminating.is_set():
            os.kill(os.getpid(), signal.SIGTERM)  # orphaned: unwind as if the pool had terminated us
        time.sleep(UNWIND_S)
        os._exit(1)  # the task (or the pool's loop) swallowed the SystemExit: end regardless

    threading.Thread(target=exit_with_parent, name="efclab-parent-watch", daemon=True).start()


class SerialExecutor(Executor):
    """Runs each submitted call at once, in the calling process; the returned future is already done."""

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as error:  # delivered through the future, as a pool would
            future.set_exception(error)
        return future


def available_cpus() -> int:
    """CPUs this process may use (its affinity mask where the platform has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def process_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes with BLAS/OpenMP capped to one thread each.

    Spawned rather than forked: the parent may run threads (Dask, progress bars, the optimisers' adapters), and
    forking a threaded process can deadlock.
    """
    if workers < 1:
        raise InputError(f"--workers must be at least 1, got {workers}")
    # inherited by the workers from their start: a script that imported NumPy before making the pool had two
    # OpenBLAS threads in each worker (the tuning's indices 22 % of its time instead of 8 %)
    cap_threads(keep_set=True)
    return ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=start_worker,
        initargs=(os.getpid(),),
    )


@contextlib.contextmanager
def dask_executor(address: str, connect_timeout_s: float = 10.0) -> Iterator[Executor]:
    """The executor of a Dask distributed client connected to the scheduler at ``address``."""
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - distributed is a dependency
        raise InputError("--scheduler needs the 'distributed' package (pip install 'dask[distributed]')") from None
    try:
        client = Client(address, timeout=connect_timeout_s)
    except (OSError, ValueError, TypeError) as error:
        raise InputError(f"--scheduler {address}: cannot connect ({error})") from None
    try:
        logger.info("evaluating on the Dask cluster at %s", address)
        yield client.get_executor()
    finally:
        client.close()


@contextlib.contextmanager
def open_executor(workers: int | None = None, scheduler: str | None = None) -> Iterator[Executor]:
    """The executor the ``--workers`` and ``--scheduler`` options ask for; closed on exit.

    Parameters
    ----------
    workers : local worker processes; None means one per available CPU; 1 runs in this process
    scheduler : address of a Dask scheduler; when given, ``workers`` is ignored
    """
    if scheduler:
        with dask_executor(scheduler) as executor:
            yield executor
        return
    count = available_cpus() if workers is None else workers
    if count < 1:
        raise InputError(f"--workers must be at least 1, got {count}")
    if count == 1:
        yield SerialExecutor()
        return
    pool = process_pool(count)
    try:
        yield pool
    except BaseException:
        # Interrupted (Ctrl-C, SIGTERM via efclab.cli) or failed: do not wait for the running tasks, which may take
        # minutes; end the workers now. ProcessPoolExecutor has no public terminate before Python 3.14.
        for process in list(getattr(pool, "_processes", {}).values()):
            process.terminate()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
