"""Multi-start optimisation of the EFC parameters in normalised coordinates, with a hard evaluation budget.

How a search runs (after pyPESTO/PINTS):

1. All start points are drawn up front from one ``numpy.random.Generator(seed)``: a scrambled Sobol design over
   the unit cube (space-filling), and one integer seed per start for the method's own randomness (CMA-ES
   sampling, DE mutation, restart points). Each start is an immutable :class:`StartTask`.
2. Every start is an ask/tell state machine. The driver works in rounds: it asks each active start, in start
   order, for the points it wants next, submits them as one batch, reads the results in submission order and
   tells each start its values. The budget is shared: when the points asked for in a round exceed what is left,
   the earlier starts get theirs first and a start that cannot get all of its points is stopped ("budget").
   Nothing depends on timing, so the same seed gives the same log whatever the executor and its workers.
3. A failed evaluation is logged with L_tos = +inf; the method is told a finite penalty instead (the worst
   finite value that start has seen, plus 1), which keeps the methods' internal arithmetic finite.

Methods (all on the unit cube, all restart from a fresh point drawn from the start's generator when they meet
their own tolerance, until ``max_restarts``):

- ``cma``: CMA-ES (pycma) with IPOP restarts (population doubled at each restart), initial step ``sigma0``;
- ``nelder-mead``: bounded Nelder-Mead (scipy), each start at its Sobol point, initial simplex ``simplex_size``;
- ``differential-evolution``: scipy's DE, population ``population_factor`` x 3, start point in the population;
- ``direct``: scipy's DIRECT-L (locally biased DIRECT); deterministic, ignores start points: one start only.

scipy's methods call their function instead of asking; each runs in a thread whose function calls become the
start's asks (:class:`_ThreadedStart`), so the same driver serves all four.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import queue
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from efclab.fileio import package_versions, read_json_file, write_json_atomic
from efclab.parallel import SerialExecutor
from efclab.tune.evaluation import EvaluationLog, EvaluationRecord, Evaluator
from efclab.tune.objective import Objective
from efclab.tune.space import PARAMETER_NAMES, ParameterPoint, SearchSpace

logger = logging.getLogger(__name__)

METHODS = ("cma", "nelder-mead", "differential-evolution", "direct")
# Chosen on evidence (benchmarks/bench_tune.py --section methods, recorded in docs/tune.md).
DEFAULT_METHOD = "nelder-mead"
DEFAULT_STARTS = {"cma": 1, "nelder-mead": 2, "differential-evolution": 1, "direct": 1}

STOP_BUDGET = "budget"
STOP_TOLERANCE = "tolerance"
STOP_CONVERGED = "converged"  # the whole search: every start met its own criteria before the budget ran out
STOP_INTERRUPTED = "interrupted"

PENALTY_MARGIN = 1.0  # added to the worst finite value a start has seen, for a failed evaluation
PENALTY_WITHOUT_FINITE = 1.0e3  # when the start has seen no finite value yet (L_tos of soft is 2.4)


@dataclass(frozen=True)
class OptimiserSettings:
    """Settings of a multi-start search (all lengths in normalised coordinates, the unit cube).

    Attributes
    ----------
    method : one of :data:`METHODS`
    budget : hard limit on objective evaluations, all starts together (>= 1)
    starts : number of starts (None: the method's default in :data:`DEFAULT_STARTS`; ``direct`` allows 1)
    seed : seed of the generator that draws the start points and the starts' seeds
    space : bounds of the search
    sigma0 : CMA-ES initial step size
    simplex_size : Nelder-Mead initial simplex edge
    population_factor : DE population per dimension
    x_tolerance : stop a run when its steps fall below this (CMA tolx, Nelder-Mead xatol, DIRECT len_tol)
    f_tolerance : stop a run when its values agree within this, absolute L_tos (CMA tolfun, NM fatol, DE atol)
    max_restarts : restarts per start after the first run
    """

    method: str = DEFAULT_METHOD
    budget: int = 100
    starts: int | None = None
    seed: int = 0
    space: SearchSpace = field(default_factory=SearchSpace)
    sigma0: float = 0.3
    simplex_size: float = 0.25
    population_factor: int = 5
    x_tolerance: float = 1.0e-3
    f_tolerance: float = 1.0e-5
    max_restarts: int = 20

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"unknown optimisation method {self.method!r}; choose one of {', '.join(METHODS)}")
        if not isinstance(self.budget, int) or self.budget < 1:
            raise ValueError(f"the evaluation budget must be an integer >= 1, got {self.budget!r}")
        starts = DEFAULT_STARTS[self.method] if self.starts is None else self.starts
        if not isinstance(starts, int) or starts < 1:
            raise ValueError(f"the number of starts must be an integer >= 1, got {starts!r}")
        if self.space.dimension < 1:
            raise ValueError("the search space fixes every parameter: nothing to search")
        if self.method == "cma" and self.space.dimension < 2:
            raise ValueError("CMA-ES needs at least two free parameters; use nelder-mead or direct")
        if self.method == "direct" and starts != 1:
            raise ValueError("DIRECT-L is deterministic and ignores start points: use starts = 1")
        object.__setattr__(self, "starts", starts)
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"the seed must be a non-negative integer, got {self.seed!r}")
        for name in ("sigma0", "simplex_size", "x_tolerance", "f_tolerance"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"OptimiserSettings.{name} must be a finite positive number, got {value!r}")
        if not isinstance(self.population_factor, int) or self.population_factor < 2:
            raise ValueError("OptimiserSettings.population_factor must be an integer >= 2")
        if not isinstance(self.max_restarts, int) or self.max_restarts < 0:
            raise ValueError("OptimiserSettings.max_restarts must be a non-negative integer")

    def as_dict(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "budget": self.budget,
            "starts": self.starts,
            "seed": self.seed,
            "space": self.space.as_dict(),
            "sigma0": self.sigma0,
            "simplex_size": self.simplex_size,
            "population_factor": self.population_factor,
            "x_tolerance": self.x_tolerance,
            "f_tolerance": self.f_tolerance,
            "max_restarts": self.max_restarts,
        }

    @classmethod
    def from_dict(cls, mapping: dict[str, Any]) -> OptimiserSettings:
        values = dict(mapping)
        space = values.pop("space", None)
        if space is not None:
            values["space"] = SearchSpace.from_dict(space)
        return cls(**values)


@dataclass(frozen=True)
class StartTask:
    """One start: its index, its point in normalised coordinates and the seed of its own generator."""

    index: int
    unit_start: tuple[float, ...]
    seed: int


def draw_start_tasks(settings: OptimiserSettings) -> tuple[StartTask, ...]:
    """All start tasks, drawn up front from ``numpy.random.default_rng(settings.seed)``."""
    from scipy.stats import qmc

    generator = np.random.default_rng(settings.seed)
    count = int(settings.starts)  # type: ignore[arg-type]
    # A Sobol design keeps its balance only in powers of two: draw 2^m points and keep the first ones.
    exponent = max(0, math.ceil(math.log2(count)))
    design = qmc.Sobol(d=settings.space.dimension, scramble=True, rng=generator).random_base2(exponent)[:count]
    seeds = generator.integers(0, 2**62, size=count)
    return tuple(
        StartTask(index, tuple(float(value) for value in row), int(seed))
        for index, (row, seed) in enumerate(zip(design, seeds, strict=True))
    )


class _StartRun(ABC):
    """The ask/tell state machine of one start."""

    def __init__(self, task: StartTask, settings: OptimiserSettings):
        self.task = task
        self.settings = settings
        self.generator = np.random.default_rng(task.seed)
        self.stop_reason: str | None = None
        self.run_stop_reasons: list[str] = []

    @property
    def finished(self) -> bool:
        return self.stop_reason is not None

    @abstractmethod
    def ask(self) -> np.ndarray | None:
        """The next points (k x d, normalised) this start wants evaluated, or None when it has finished."""

    @abstractmethod
    def tell(self, values: np.ndarray) -> None:
        """The (finite) values of the points of the last ask, in order."""

    def close(self, reason: str) -> None:
        """Stop the start from outside (budget exhausted, search interrupted)."""
        if not self.finished:
            self.stop_reason = reason
            self.run_stop_reasons.append(reason)


class _CmaStart(_StartRun):
    """CMA-ES with IPOP restarts; sampling from the start's own generator (never NumPy's global state)."""

    def __init__(self, task: StartTask, settings: OptimiserSettings):
        super().__init__(task, settings)
        self.population = 4 + int(3 * math.log(settings.space.dimension))  # pycma's default
        self._pending: list[np.ndarray] = []
        self._begin(np.array(task.unit_start))

    def _standard_normal(self, *shape: int) -> np.ndarray:
        return self.generator.standard_normal(shape)

    def _begin(self, start: np.ndarray) -> None:
        import cma

        options = {
            "bounds": [0.0, 1.0],
            "popsize": self.population,
            "randn": self._standard_normal,
            "seed": math.nan,  # nan: pycma leaves NumPy's global generator alone
            "tolx": self.settings.x_tolerance,
            "tolfun": self.settings.f_tolerance,
            "verbose": -9,
            "verb_disp": 0,
            "verb_log": 0,
        }
        self.strategy = cma.CMAEvolutionStrategy(start.tolist(), self.settings.sigma0, options)

    def ask(self) -> np.ndarray | None:
        if self.finished:
            return None
        if self.strategy.stop():
            self.run_stop_reasons.append(STOP_TOLERANCE + ": " + ", ".join(sorted(self.strategy.stop())))
            if len(self.run_stop_reasons) > self.settings.max_restarts:
                self.stop_reason = STOP_TOLERANCE
                return None
            self.population *= 2
            self._begin(self.generator.random(self.settings.space.dimension))
        self._pending = self.strategy.ask()
        return np.array(self._pending, dtype=float)

    def tell(self, values: np.ndarray) -> None:
        self.strategy.tell(self._pending, [float(value) for value in values])


class _Stop(BaseException):
    """Raised inside an optimiser's thread to end it; BaseException so that no optimiser code swallows it."""


class _ThreadedStart(_StartRun):
    """Runs a function-calling optimiser in a thread; each of its (batched) calls becomes one ask."""

    def __init__(self, task: StartTask, settings: OptimiserSettings, target: Callable[..., str]):
        super().__init__(task, settings)
        self._requests: queue.Queue = queue.Queue()
        self._replies: queue.Queue = queue.Queue()
        self._thread = threading.Thread(
            target=self._main, args=(target,), daemon=True, name=f"efclab-tune-start-{task.index}"
        )
        self._thread.start()

    def _main(self, target: Callable[..., str]) -> None:
        try:
            reason = target(self, self._evaluate_batch)
        except _Stop:
            return
        except BaseException as error:  # a defect in the optimiser: handed to the driver, which re-raises it
            self._requests.put(("error", error))
            return
        self._requests.put(("done", reason))

    def _evaluate_batch(self, points: np.ndarray) -> np.ndarray:
        self._requests.put(("ask", np.asarray(points, dtype=float).reshape(-1, self.settings.space.dimension)))
        reply = self._replies.get()
        if reply is None:
            raise _Stop
        return reply

    def ask(self) -> np.ndarray | None:
        if self.finished:
            return None
        kind, payload = self._requests.get()
        if kind == "ask":
            return payload
        self._thread.join()
        if kind == "error":
            raise RuntimeError(f"optimiser start {self.task.index} failed: {payload!r}") from payload
        self.stop_reason = payload
        return None

    def tell(self, values: np.ndarray) -> None:
        self._replies.put(np.asarray(values, dtype=float))

    def close(self, reason: str) -> None:
        if self._thread.is_alive():
            self._replies.put(None)
            self._thread.join()
        super().close(reason)


def _nelder_mead_target(run: _ThreadedStart, evaluate_batch: Callable[[np.ndarray], np.ndarray]) -> str:
    from scipy.optimize import Bounds, minimize

    settings = run.settings
    dimension = settings.space.dimension
    start = np.array(run.task.unit_start)
    while True:
        simplex = [start.copy()]
        for axis in range(dimension):
            vertex = start.copy()
            # step inwards so that every vertex stays inside the cube
            inwards = 1.0 if start[axis] + settings.simplex_size <= 1.0 else -1.0
            vertex[axis] += inwards * settings.simplex_size
            simplex.append(vertex)
        result = minimize(
            lambda x: float(evaluate_batch(x[np.newaxis, :])[0]),
            start,
            method="Nelder-Mead",
            bounds=Bounds(np.zeros(dimension), np.ones(dimension)),
            options={
                "initial_simplex": np.array(simplex),
                "xatol": settings.x_tolerance,
                "fatol": settings.f_tolerance,
                "maxfev": 10**9,
                "maxiter": 10**9,
            },
        )
        run.run_stop_reasons.append(STOP_TOLERANCE if result.success else str(result.message))
        if len(run.run_stop_reasons) > settings.max_restarts:
            return STOP_TOLERANCE
        start = run.generator.random(dimension)


def _differential_evolution_target(run: _ThreadedStart, evaluate_batch: Callable[[np.ndarray], np.ndarray]) -> str:
    from scipy.optimize import differential_evolution

    settings = run.settings
    dimension = settings.space.dimension
    start = np.array(run.task.unit_start)

    def population_map(_function: Any, points: Any) -> list[float]:
        # DE hands its whole population to its "workers" map: one ask per generation.
        return [float(value) for value in evaluate_batch(np.array(list(points), dtype=float))]

    while True:
        result = differential_evolution(
            _never_called,
            bounds=[(0.0, 1.0)] * dimension,
            x0=start,
            popsize=settings.population_factor,
            rng=run.generator,
            updating="deferred",
            workers=population_map,
            polish=False,
            maxiter=10**6,
            tol=0.0,
            atol=settings.f_tolerance,
        )
        run.run_stop_reasons.append(STOP_TOLERANCE if result.success else str(result.message))
        if len(run.run_stop_reasons) > settings.max_restarts:
            return STOP_TOLERANCE
        start = run.generator.random(dimension)


def _never_called(_x: np.ndarray) -> float:  # pragma: no cover - DE's map is replaced by population_map
    raise RuntimeError("differential evolution evaluated its function outside the population map")


def _direct_target(run: _ThreadedStart, evaluate_batch: Callable[[np.ndarray], np.ndarray]) -> str:
    from scipy.optimize import Bounds, direct

    result = direct(
        lambda x: float(evaluate_batch(np.asarray(x)[np.newaxis, :])[0]),
        Bounds(np.zeros(run.settings.space.dimension), np.ones(run.settings.space.dimension)),
        # DIRECT allocates its work arrays by maxfun, and overshoots it a little: the driver cuts at the budget.
        maxfun=run.settings.budget,
        maxiter=10**4,
        locally_biased=True,
        len_tol=run.settings.x_tolerance,
    )
    run.run_stop_reasons.append(STOP_TOLERANCE + ": " + str(result.message))
    return STOP_TOLERANCE  # deterministic: a restart would repeat the same run


def _make_run(task: StartTask, settings: OptimiserSettings) -> _StartRun:
    if settings.method == "cma":
        return _CmaStart(task, settings)
    target = {
        "nelder-mead": _nelder_mead_target,
        "differential-evolution": _differential_evolution_target,
        "direct": _direct_target,
    }[settings.method]
    return _ThreadedStart(task, settings, target)


@dataclass(frozen=True)
class StartResult:
    """What one start did: where it began, its best point and value, how much it evaluated and why it stopped."""

    index: int
    start_point: ParameterPoint
    seed: int
    best_point: ParameterPoint | None
    best_indices: dict[str, float] | None
    evaluations: int
    stop_reason: str
    run_stop_reasons: tuple[str, ...]

    @property
    def best_value(self) -> float:
        return self.best_indices["L_tos"] if self.best_indices else math.inf

    def as_dict(self) -> dict[str, Any]:
        return {
            "index": self.index,
            "start_point": self.start_point.as_dict(),
            "seed": self.seed,
            "best": None if self.best_point is None else {**self.best_point.as_dict(), **(self.best_indices or {})},
            "evaluations": self.evaluations,
            "runs": len(self.run_stop_reasons),
            "stop_reason": self.stop_reason,
            "run_stop_reasons": list(self.run_stop_reasons),
        }

    @classmethod
    def from_dict(cls, mapping: dict[str, Any]) -> StartResult:
        best = mapping["best"]
        best_point = (
            None if best is None else ParameterPoint(**{name: best[name] for name in PARAMETER_NAMES if name in best})
        )
        best_indices = None if best is None else {name: best[name] for name in ("L_tos", "W_tos", "J_tos", "D_tos")}
        return cls(
            index=mapping["index"],
            start_point=ParameterPoint(**mapping["start_point"]),
            seed=mapping["seed"],
            best_point=best_point,
            best_indices=best_indices,
            evaluations=mapping["evaluations"],
            stop_reason=mapping["stop_reason"],
            run_stop_reasons=tuple(mapping["run_stop_reasons"]),
        )


@dataclass(frozen=True)
class TuningResult:
    """A finished search: settings, every start's result, the evaluation log and why it stopped.

    ``save`` writes a JSON summary and the log CSV beside it; ``load`` reads both back.
    """

    settings: OptimiserSettings
    objective: dict[str, Any]
    starts: tuple[StartResult, ...]
    log: EvaluationLog
    stop_reason: str
    wall_time_s: float
    recheck: dict[str, Any] | None = None

    @property
    def best_record(self) -> EvaluationRecord | None:
        return self.log.best()

    @property
    def best_point(self) -> ParameterPoint | None:
        record = self.best_record
        return None if record is None else record.point

    @property
    def evaluations(self) -> int:
        return len(self.log)

    def best_so_far(self) -> np.ndarray:
        return self.log.best_so_far()

    def best_summary(self) -> dict[str, Any] | None:
        """The best point and its indices: {"c_sky_Ns_per_m", "alpha", "beta", "L_tos", "W_tos", "J_tos", "D_tos"}."""
        record = self.best_record
        if record is None or record.result is None:
            return None
        return {**record.point.as_dict(), **record.result.indices.as_dict()}

    def on_bound(self) -> dict[str, str]:
        """{parameter: "lower" | "upper"} for each free parameter whose best value lies on a bound of the space.

        An optimum on a bound is an artefact of the box (or, for beta = 0, the pure isolation branch): widen the
        bound or read the result as "at least/at most".
        """
        point = self.best_point
        return {} if point is None else self.settings.space.on_bound(point)

    def summary(self) -> dict[str, Any]:
        """The JSON the ``tune`` verb prints: best, number of evaluations, per-start results, stop reason."""
        on_bound = self.on_bound()
        return {
            "best": self.best_summary(),
            "on_bound": sorted(on_bound),
            "on_bound_side": on_bound,
            "free_parameters": list(self.settings.space.free),
            "evaluations": self.evaluations,
            "failed_evaluations": len(self.log.failures()),
            "stop_reason": self.stop_reason,
            "method": self.settings.method,
            "seed": self.settings.seed,
            "starts": [start.as_dict() for start in self.starts],
            "recheck": self.recheck,
        }

    def save(self, json_path: str | os.PathLike[str], log_path: str | os.PathLike[str] | None = None) -> None:
        """Write the result JSON and the evaluation log CSV (default: ``<json stem>.evaluations.csv``)."""
        json_path = Path(json_path)
        log_path = Path(log_path) if log_path is not None else json_path.with_name(json_path.stem + ".evaluations.csv")
        self.log.write_csv(log_path)
        payload = {
            **self.summary(),
            "settings": self.settings.as_dict(),
            "objective": self.objective,
            "wall_time_s": self.wall_time_s,
            "best_so_far": [value if math.isfinite(value) else None for value in self.best_so_far().tolist()],
            "log_file": os.path.relpath(log_path, json_path.parent),
            "versions": package_versions(),
        }
        write_json_atomic(json_path, payload)

    @classmethod
    def load(cls, json_path: str | os.PathLike[str]) -> TuningResult:
        json_path = Path(json_path)
        payload = read_json_file(json_path, "tuning result")
        log = EvaluationLog.read_csv(json_path.parent / payload["log_file"])
        return cls(
            settings=OptimiserSettings.from_dict(payload["settings"]),
            objective=payload["objective"],
            starts=tuple(StartResult.from_dict(start) for start in payload["starts"]),
            log=log,
            stop_reason=payload["stop_reason"],
            wall_time_s=payload["wall_time_s"],
            recheck=payload.get("recheck"),
        )

    def same_outcome(self, other: TuningResult) -> bool:
        """Equal in everything but wall times."""
        return (
            self.settings == other.settings
            and self.starts == other.starts
            and self.stop_reason == other.stop_reason
            and self.log.same_outcome(other.log)
        )


def recheck_on_fresh_seeds(
    objective: Objective, result: TuningResult, seeds: list[int], executor: Executor | None = None
) -> TuningResult:
    """Re-evaluate each start's best point on the objective with other irregularity seeds.

    Common random numbers make the search's objective deterministic, but a point can be flattered by the one
    track realisation it was tuned on. This evaluates every start's best point on ``objective.with_seed(seed)``
    for each seed (outside the search's budget) and returns the result with ``recheck`` filled in: per start,
    L_tos on the search's seed and on each fresh seed, their mean, and which start is best on the fresh seeds.
    """
    from efclab.tune.objective import prepared

    executor = executor or SerialExecutor()
    with_seed = getattr(objective, "with_seed", None)
    if not callable(with_seed):
        raise ValueError("recheck_on_fresh_seeds needs an objective with with_seed(seed)")
    starts = [start for start in result.starts if start.best_point is not None]
    points = [start.best_point for start in starts]
    fresh: dict[int, list[float]] = {start.index: [] for start in starts}
    for seed in seeds:
        records = Evaluator(prepared(with_seed(seed), executor), executor).evaluate(points)  # type: ignore[arg-type]
        for start, record in zip(starts, records, strict=True):
            fresh[start.index].append(record.L_tos)
    entries = []
    for start in starts:
        values = fresh[start.index]
        entries.append(
            {
                "index": start.index,
                "point": start.best_point.as_dict(),  # type: ignore[union-attr]
                "L_tos_search": start.best_value,
                "L_tos_fresh": values,
                "L_tos_fresh_mean": float(np.mean(values)) if values else None,
            }
        )
    ranked = [entry for entry in entries if entry["L_tos_fresh_mean"] is not None]
    best_fresh = min(ranked, key=lambda entry: entry["L_tos_fresh_mean"])["index"] if ranked else None
    best_search = min(starts, key=lambda start: start.best_value).index if starts else None
    recheck = {
        "seeds": list(seeds),
        "starts": entries,
        "best_start_on_search_seed": best_search,
        "best_start_on_fresh_seeds": best_fresh,
    }
    if best_fresh != best_search:
        logger.warning("start %s is best on the search seed but start %s on fresh seeds", best_search, best_fresh)
    return dataclasses.replace(result, recheck=recheck)


def _method_values(records: list[EvaluationRecord], worst_finite: float | None) -> tuple[np.ndarray, float | None]:
    """Values told to a method: L_tos, with failures replaced by a finite penalty; and the updated worst value."""
    finite = [record.L_tos for record in records if math.isfinite(record.L_tos)]
    if finite:
        worst_finite = max(finite) if worst_finite is None else max(worst_finite, *finite)
    penalty = PENALTY_WITHOUT_FINITE if worst_finite is None else worst_finite + PENALTY_MARGIN
    values = np.array([record.L_tos if math.isfinite(record.L_tos) else penalty for record in records])
    return values, worst_finite


def optimise(
    objective: Objective,
    settings: OptimiserSettings | None = None,
    executor: Executor | None = None,
    progress: Callable[[int], None] | None = None,
) -> TuningResult:
    """Minimise ``objective`` by multi-start search within ``settings.budget`` evaluations.

    Parameters
    ----------
    objective : the objective (picklable if ``executor`` runs other processes)
    settings : method, budget, starts, seed, bounds (default: :class:`OptimiserSettings`)
    executor : where evaluations run (default: in this process)
    progress : called with the number of evaluations just finished

    Returns
    -------
    TuningResult with the log of every evaluation; its best point is the lowest L_tos evaluated.
    """
    settings = settings or OptimiserSettings()
    started = time.perf_counter()
    tasks = draw_start_tasks(settings)
    evaluator = Evaluator(objective, executor or SerialExecutor(), progress)
    runs: list[_StartRun] = []
    worst_finite: list[float | None] = [None] * len(tasks)
    remaining = settings.budget
    closing_reason = STOP_INTERRUPTED
    try:
        runs.extend(_make_run(task, settings) for task in tasks)
        while remaining > 0:
            requests = []
            for run in runs:
                units = run.ask()
                if units is not None:
                    requests.append((run, units))
            if not requests:
                break
            points: list[ParameterPoint] = []
            owners: list[int] = []
            granted = []
            for run, units in requests:
                take = max(0, min(len(units), remaining - len(points)))
                granted.append(take)
                points.extend(settings.space.from_unit(unit) for unit in units[:take])
                owners.extend([run.task.index] * take)
            records = evaluator.evaluate(points, owners)
            remaining -= len(records)
            position = 0
            for (run, units), take in zip(requests, granted, strict=True):
                own = records[position : position + take]
                position += take
                if take < len(units):
                    run.close(STOP_BUDGET)
                    continue
                values, worst_finite[run.task.index] = _method_values(own, worst_finite[run.task.index])
                run.tell(values)
        closing_reason = STOP_BUDGET
    finally:
        for run in runs:
            run.close(closing_reason)
    stop_reason = STOP_BUDGET if remaining <= 0 else STOP_CONVERGED
    log = evaluator.log
    start_results = []
    for task, run in zip(tasks, runs, strict=True):
        best = log.best(task.index)
        start_results.append(
            StartResult(
                index=task.index,
                start_point=settings.space.from_unit(np.array(task.unit_start)),
                seed=task.seed,
                best_point=None if best is None else best.point,
                best_indices=None if best is None or best.result is None else best.result.indices.as_dict(),
                evaluations=sum(1 for record in log if record.start == task.index),
                stop_reason=run.stop_reason or closing_reason,
                run_stop_reasons=tuple(run.run_stop_reasons),
            )
        )
    result = TuningResult(
        settings=settings,
        objective=objective.describe(),
        starts=tuple(start_results),
        log=log,
        stop_reason=stop_reason,
        wall_time_s=time.perf_counter() - started,
    )
    best = result.best_summary()
    logger.info("search stopped (%s) after %d evaluations; best %s", stop_reason, len(log), best)
    if result.on_bound():
        logger.warning("the best point lies on a bound of the search space: %s", result.on_bound())
    return result
