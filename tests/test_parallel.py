"""The executors: a pool caps BLAS threads, Dask runs the same search to the same result, bad input is one line."""

import os

import pytest

from efclab.errors import InputError
from efclab.parallel import SerialExecutor, open_executor, process_pool
from efclab.tune.optimise import OptimiserSettings, optimise
from efclab.tune.synthetic import SyntheticObjective


def test_pool_workers_run_with_one_blas_thread():
    with process_pool(2) as pool:
        values = {pool.submit(os.getenv, "OPENBLAS_NUM_THREADS").result() for _ in range(4)}
    assert values == {"1"}


def test_pool_workers_start_with_one_blas_thread_whatever_the_parent_imported(monkeypatch):
    """A spawned worker imports its parent's main module, NumPy with it, before the pool's initializer runs: the
    cap must be in the environment the worker starts with (/proc/PID/environ: the environment at its start)."""
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
        monkeypatch.delenv(name, raising=False)
    with process_pool(1) as pool:
        pid = pool.submit(os.getpid).result()
        with open(f"/proc/{pid}/environ") as environ:
            start = dict(entry.split("=", 1) for entry in environ.read().split("\0") if "=" in entry)
    assert start.get("OPENBLAS_NUM_THREADS") == "1" and start.get("OMP_NUM_THREADS") == "1"


def test_the_dask_path_gives_exactly_the_local_result():
    distributed = pytest.importorskip("distributed")
    objective = SyntheticObjective(profiles=("lm", "worn"), fail_above_c_sky_Ns_per_m=2.5e5)
    settings = OptimiserSettings(budget=20, seed=3, starts=2)
    local = optimise(objective, settings, SerialExecutor())
    with (
        distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as cluster,
        open_executor(scheduler=cluster.scheduler_address) as executor,
    ):
        remote = optimise(objective, settings, executor)
    assert remote.same_outcome(local)


def test_a_bad_scheduler_address_is_an_input_error():
    with pytest.raises(InputError, match="--scheduler nonsense"), open_executor(scheduler="nonsense"):
        pass


def test_workers_must_be_positive_and_one_means_in_process():
    with pytest.raises(InputError, match="--workers"), open_executor(workers=0):
        pass
    with open_executor(workers=1) as executor:
        assert isinstance(executor, SerialExecutor)


def test_the_command_line_caps_blas_threads_but_keeps_a_users_choice(monkeypatch):
    from efclab.parallel import THREAD_VARIABLES, cap_threads

    for name in THREAD_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "3")
    cap_threads(keep_set=True)
    assert os.environ["OPENBLAS_NUM_THREADS"] == "3"
    assert all(os.environ[name] == "1" for name in THREAD_VARIABLES if name != "OPENBLAS_NUM_THREADS")
    cap_threads()  # a worker: every variable capped
    assert all(os.environ[name] == "1" for name in THREAD_VARIABLES)
