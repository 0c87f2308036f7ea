"""The Pareto front of (W_tos, J_tos, D_tos): the trade-off that the weighted sum L_tos (Eq. 39) hides.

L_tos = W_tos + 0.1*J_tos + 0.1*D_tos picks one point of a trade-off between ride comfort (Sperling), jerk and
secondary deflection; an engineer choosing a setting wants the whole front. :func:`pareto_front` searches it with
pymoo's NSGA-II (a maintained multi-objective optimiser) over the same search space, on the same executors and
with the same evaluation log as the single-objective search:

- deterministic for a seed: the initial population is a scrambled Sobol design drawn from
  ``numpy.random.default_rng(seed)``, NSGA-II's own operators draw from its generator seeded by the same seed
  (pymoo >= 0.6.2 keeps a ``numpy.random.Generator``; NumPy's global state is untouched), and every generation is
  one batch whose results are read in submission order;
- a hard budget: a generation that asks for more points than are left is cut, and the search stops;
- a failed evaluation is logged (L_tos = +inf) and given to NSGA-II as an infeasible point (constraint
  violation 1, objectives of the worst finite point + 1), so it never enters the front and never stops the search.

The front is the non-dominated set of **every** successful evaluation (not only the last population), so no
evaluation of the budget is wasted. The point minimising L_tos over the log is always on it (a positively weighted
sum is minimised by a non-dominated point), and :attr:`ParetoResult.L_tos_optimum` marks it.

Files (``ParetoResult.save``): ``pareto.json`` (``{"front": [...], "evaluations": N, ...}``), the front as CSV
(``c_sky_Ns_per_m, alpha, beta, k_sc_N_per_m, W_tos, J_tos, D_tos, L_tos``, sorted by W_tos) and the evaluation log.
"""

from __future__ import annotations

import csv
import math
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from efclab.fileio import atomic_path, package_versions, read_json_file, write_json_atomic
from efclab.parallel import SerialExecutor
from efclab.tune.evaluation import EvaluationLog, EvaluationRecord, Evaluator
from efclab.tune.objective import Objective
from efclab.tune.optimise import PENALTY_MARGIN, PENALTY_WITHOUT_FINITE
from efclab.tune.space import PARAMETER_NAMES, SearchSpace

OBJECTIVE_NAMES = ("W_tos", "J_tos", "D_tos")
FRONT_COLUMNS = (*PARAMETER_NAMES, *OBJECTIVE_NAMES, "L_tos")
STOP_BUDGET = "budget"


@dataclass(frozen=True)
class ParetoSettings:
    """Settings of an NSGA-II search of the (W_tos, J_tos, D_tos) front.

    Attributes
    ----------
    budget : hard limit on objective evaluations (>= population)
    population : NSGA-II population size (and offspring per generation; 300 / 20 = 15 generations)
    seed : seed of the initial design and of NSGA-II's operators
    space : bounds of the search (the tuner's default space)
    """

    budget: int = 300
    population: int = 20
    seed: int = 0
    space: SearchSpace = field(default_factory=SearchSpace)

    def __post_init__(self) -> None:
        if not isinstance(self.population, int) or self.population < 4:
            raise ValueError(f"the NSGA-II population must be an integer >= 4, got {self.population!r}")
        if not isinstance(self.budget, int) or self.budget < self.population:
            raise ValueError(f"the evaluation budget must be an integer >= the population, got {self.budget!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"the seed must be a non-negative integer, got {self.seed!r}")
        if self.space.dimension < 1:
            raise ValueError("the search space fixes every parameter: nothing to search")

    def as_dict(self) -> dict[str, Any]:
        return {
            "method": "nsga2",
            "budget": self.budget,
            "population": self.population,
            "seed": self.seed,
            "space": self.space.as_dict(),
        }

    @classmethod
    def from_dict(cls, mapping: dict[str, Any]) -> ParetoSettings:
        return cls(
            budget=int(mapping["budget"]),
            population=int(mapping["population"]),
            seed=int(mapping["seed"]),
            space=SearchSpace.from_dict(mapping["space"]),
        )


def non_dominated(values: np.ndarray) -> np.ndarray:
    """Indices of the rows of ``values`` (n x m, minimised) that no other row dominates (duplicates: the first)."""
    from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

    values = np.asarray(values, dtype=float)
    if len(values) == 0:
        return np.zeros(0, dtype=int)
    _, first = np.unique(values, axis=0, return_index=True)
    first = np.sort(first)
    front = NonDominatedSorting().do(values[first], only_non_dominated_front=True)
    return np.sort(first[front])


def hypervolume(values: np.ndarray, reference: Sequence[float]) -> float:
    """Hypervolume dominated by the rows of ``values`` (minimised) up to ``reference`` (pymoo's exact HV)."""
    from pymoo.indicators.hv import HV

    values = np.asarray(values, dtype=float)
    inside = values[np.all(values < np.asarray(reference, dtype=float), axis=1)]
    if len(inside) == 0:
        return 0.0
    return float(HV(ref_point=np.asarray(reference, dtype=float))(inside))


@dataclass(frozen=True)
class ParetoResult:
    """A finished front search: settings, the evaluation log, and the non-dominated set of its evaluations."""

    settings: ParetoSettings
    objective: dict[str, Any]
    log: EvaluationLog
    stop_reason: str
    wall_time_s: float

    @property
    def evaluations(self) -> int:
        return len(self.log)

    def _successful(self) -> list[EvaluationRecord]:
        return [record for record in self.log if record.ok and record.result is not None]

    def front_records(self) -> list[EvaluationRecord]:
        """The non-dominated successful evaluations, sorted by W_tos (then J_tos)."""
        records = self._successful()
        if not records:
            return []
        values = np.array([[getattr(record.result, name) for name in OBJECTIVE_NAMES] for record in records])
        members = [records[index] for index in non_dominated(values)]
        return sorted(members, key=lambda record: (record.result.W_tos, record.result.J_tos))  # type: ignore[union-attr]

    def front_values(self) -> np.ndarray:
        """(W_tos, J_tos, D_tos) of the front, one row per member."""
        return np.array(
            [[getattr(record.result, name) for name in OBJECTIVE_NAMES] for record in self.front_records()]
        ).reshape(-1, len(OBJECTIVE_NAMES))

    @staticmethod
    def _row(record: EvaluationRecord) -> dict[str, float]:
        assert record.result is not None  # only successful records reach here
        indices = {name: getattr(record.result, name) for name in (*OBJECTIVE_NAMES, "L_tos")}
        return {**record.point.as_dict(), **indices}

    def front(self) -> list[dict[str, float]]:
        """The front: [{"c_sky_Ns_per_m", "alpha", "beta", "k_sc_N_per_m", "W_tos", "J_tos", "D_tos", "L_tos"}]."""
        return [self._row(record) for record in self.front_records()]

    @property
    def best_record(self) -> EvaluationRecord | None:
        """The evaluation with the lowest L_tos (on the front, see the module notes)."""
        return self.log.best()

    @property
    def best_point(self):
        record = self.best_record
        return None if record is None else record.point

    def best_summary(self) -> dict[str, Any] | None:
        """The L_tos optimum of the log, in the shape of :meth:`TuningResult.best_summary` (for the export)."""
        record = self.best_record
        if record is None or record.result is None:
            return None
        return {**record.point.as_dict(), **record.result.indices.as_dict()}

    def on_bound(self) -> dict[str, str]:
        point = self.best_point
        return {} if point is None else self.settings.space.on_bound(point)

    def summary(self) -> dict[str, Any]:
        """The JSON ``efclab tune --pareto`` prints: ``{"front": [...], "evaluations": N, ...}``."""
        on_bound = self.on_bound()
        return {
            "front": self.front(),
            "evaluations": self.evaluations,
            "failed_evaluations": len(self.log.failures()),
            "L_tos_optimum": self.best_summary(),
            "on_bound": sorted(on_bound),
            "on_bound_side": on_bound,
            "free_parameters": list(self.settings.space.free),
            "stop_reason": self.stop_reason,
            "method": "nsga2",
            "seed": self.settings.seed,
        }

    def write_front_csv(self, path: str | os.PathLike[str]) -> None:
        """The front as CSV (floats with repr, so they read back bit for bit)."""
        with atomic_path(path) as temporary:
            with open(temporary, "w", newline="", encoding="utf-8") as stream:
                writer = csv.writer(stream)
                writer.writerow(FRONT_COLUMNS)
                for row in self.front():
                    writer.writerow([repr(row[name]) for name in FRONT_COLUMNS])

    def save(
        self,
        json_path: str | os.PathLike[str],
        front_path: str | os.PathLike[str] | None = None,
        log_path: str | os.PathLike[str] | None = None,
    ) -> None:
        """Write the JSON, the front CSV (default ``<stem>_front.csv``) and the log (``<stem>_evaluations.csv``)."""
        json_path = Path(json_path)
        front_path = Path(front_path) if front_path is not None else json_path.with_name(json_path.stem + "_front.csv")
        log_path = Path(log_path) if log_path is not None else json_path.with_name(json_path.stem + "_evaluations.csv")
        self.log.write_csv(log_path)
        self.write_front_csv(front_path)
        payload = {
            **self.summary(),
            "settings": self.settings.as_dict(),
            "objective": self.objective,
            "wall_time_s": self.wall_time_s,
            "front_file": os.path.relpath(front_path, json_path.parent),
            "log_file": os.path.relpath(log_path, json_path.parent),
            "versions": package_versions(),
        }
        write_json_atomic(json_path, payload)

    @classmethod
    def load(cls, json_path: str | os.PathLike[str]) -> ParetoResult:
        json_path = Path(json_path)
        payload = read_json_file(json_path, "Pareto result")
        return cls(
            settings=ParetoSettings.from_dict(payload["settings"]),
            objective=payload["objective"],
            log=EvaluationLog.read_csv(json_path.parent / payload["log_file"]),
            stop_reason=payload["stop_reason"],
            wall_time_s=payload["wall_time_s"],
        )

    def same_outcome(self, other: ParetoResult) -> bool:
        """Equal in everything but wall times."""
        return (
            self.settings == other.settings
            and self.stop_reason == other.stop_reason
            and self.log.same_outcome(other.log)
        )


def _objective_values(
    records: Sequence[EvaluationRecord], worst: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(F, G, worst): objectives (failures at the worst finite values + 1), constraint (1 = failed), worst so far."""
    finite = [[getattr(r.result, name) for name in OBJECTIVE_NAMES] for r in records if r.ok and r.result is not None]
    if finite:
        batch_worst = np.max(np.array(finite), axis=0)
        worst = batch_worst if worst is None else np.maximum(worst, batch_worst)
    # the tuner's rule for failures (efclab.tune.optimise), per objective
    penalty = np.full(len(OBJECTIVE_NAMES), PENALTY_WITHOUT_FINITE) if worst is None else worst + PENALTY_MARGIN
    values = np.array(
        [
            [getattr(r.result, name) for name in OBJECTIVE_NAMES] if r.ok and r.result is not None else penalty
            for r in records
        ],
        dtype=float,
    ).reshape(-1, len(OBJECTIVE_NAMES))
    violation = np.array([[0.0 if r.ok else 1.0] for r in records]).reshape(-1, 1)
    return values, violation, worst


def pareto_front(
    objective: Objective,
    settings: ParetoSettings | None = None,
    executor: Executor | None = None,
    progress: Callable[[int], None] | None = None,
) -> ParetoResult:
    """Search the (W_tos, J_tos, D_tos) Pareto front of ``objective`` with NSGA-II within ``settings.budget``.

    Parameters
    ----------
    objective : the objective (picklable if ``executor`` runs other processes)
    settings : budget, population, seed, bounds (default: :class:`ParetoSettings`)
    executor : where evaluations run (default: in this process)
    progress : called with the number of evaluations just finished

    Returns
    -------
    ParetoResult with the log of every evaluation and the non-dominated set of them.
    """
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.evaluator import Evaluator as PymooEvaluator
    from pymoo.core.problem import Problem
    from pymoo.core.termination import NoTermination
    from pymoo.problems.static import StaticProblem
    from scipy.stats import qmc

    settings = settings or ParetoSettings()
    started = time.perf_counter()
    space = settings.space
    dimension = space.dimension
    generator = np.random.default_rng(settings.seed)
    exponent = math.ceil(math.log2(settings.population))
    initial = qmc.Sobol(d=dimension, scramble=True, rng=generator).random_base2(exponent)[: settings.population]
    problem = Problem(n_var=dimension, n_obj=len(OBJECTIVE_NAMES), n_ieq_constr=1, xl=0.0, xu=1.0)
    algorithm = NSGA2(pop_size=settings.population, sampling=initial, eliminate_duplicates=True)
    # NSGA-II's own generator, seeded from the same seed (a separate stream from the initial design's).
    algorithm.setup(problem, termination=NoTermination(), seed=int(generator.integers(0, 2**31 - 1)), verbose=False)
    evaluator = Evaluator(objective, executor or SerialExecutor(), progress)
    remaining = settings.budget
    worst: np.ndarray | None = None
    while remaining > 0:
        offspring = algorithm.ask()
        if offspring is None or len(offspring) == 0:
            break
        offspring = offspring[: min(len(offspring), remaining)]
        units = np.clip(offspring.get("X"), 0.0, 1.0)
        records = evaluator.evaluate([space.from_unit(unit) for unit in units])
        remaining -= len(records)
        values, violation, worst = _objective_values(records, worst)
        PymooEvaluator().eval(StaticProblem(problem, F=values, G=violation), offspring)
        algorithm.tell(infills=offspring)
    return ParetoResult(
        settings=settings,
        objective=objective.describe(),
        log=evaluator.log,
        stop_reason=STOP_BUDGET,
        wall_time_s=time.perf_counter() - started,
    )
