"""Evaluating an objective in deterministic batches on an executor, and the log of every evaluation.

A batch is submitted whole; its results are read back in submission order, so the log (and everything decided
from it) is the same whatever the executor and its number of workers. A failed evaluation
(:class:`~efclab.tune.objective.EvaluationFailedError` or :class:`~efclab.errors.SimulationDivergedError`
raised by the objective, or a non-finite L_tos) is recorded with L_tos = +inf, its message and a log line; it
never stops the search. Any other exception is a defect and propagates.

Log CSV columns (one row per evaluation, in evaluation order; indices are dimensionless ratios to soft)::

    evaluation, batch, start, c_sky_Ns_per_m, alpha, beta, k_sc_N_per_m, status, L_tos, W_tos, J_tos, D_tos,
    L_tos_<profile>, W_tos_<profile>, J_tos_<profile>, D_tos_<profile> (for each profile), wall_time_s, message
"""

from __future__ import annotations

import csv
import logging
import math
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from efclab.errors import InputError, SimulationDivergedError
from efclab.fileio import atomic_path
from efclab.tune.objective import (
    INDEX_NAMES,
    EvaluationFailedError,
    Objective,
    ObjectiveResult,
    ProfileResult,
    TosIndices,
)
from efclab.tune.space import PARAMETER_NAMES, ParameterPoint

logger = logging.getLogger(__name__)

STATUS_OK = "ok"
STATUS_FAILED = "failed"
STATUS_NON_FINITE = "non-finite"


@dataclass(frozen=True)
class EvaluationRecord:
    """One evaluation: where, by which start, with what result.

    Attributes
    ----------
    evaluation : index in the log, from 0, in submission order
    batch : index of the batch it was submitted in
    start : index of the optimiser start that asked for it (-1 for studies without starts)
    point : the parameter point
    status : "ok", "failed" or "non-finite"
    result : the objective's result (None when failed)
    wall_time_s : wall time of the evaluation in its worker, s
    message : the failure's message ("" when ok)
    """

    evaluation: int
    batch: int
    start: int
    point: ParameterPoint
    status: str
    result: ObjectiveResult | None
    wall_time_s: float
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.status == STATUS_OK

    @property
    def L_tos(self) -> float:
        """The objective value; +inf for a failed evaluation."""
        return self.result.L_tos if self.ok and self.result is not None else math.inf

    def same_outcome(self, other: EvaluationRecord) -> bool:
        """Equal in everything but the wall time (which no two runs share)."""
        return (
            self.evaluation == other.evaluation
            and self.batch == other.batch
            and self.start == other.start
            and self.point == other.point
            and self.status == other.status
            and _indices_row(self.result) == _indices_row(other.result)
        )


def _indices_row(result: ObjectiveResult | None) -> tuple[float, ...]:
    if result is None:
        return ()
    values = [result.L_tos, result.W_tos, result.J_tos, result.D_tos]
    for profile in result.profiles:
        values.extend(profile.indices.as_dict()[name] for name in INDEX_NAMES)
    return tuple(values)


def evaluate_point(objective: Objective, point: ParameterPoint) -> tuple[str, ObjectiveResult | None, float, str]:
    """Evaluate one point in a worker: (status, result or None, wall time s, message). Module-level: picklable."""
    started = time.perf_counter()
    try:
        result = objective(point)
    except (EvaluationFailedError, SimulationDivergedError) as error:
        return STATUS_FAILED, None, time.perf_counter() - started, str(error)
    elapsed = time.perf_counter() - started
    if not result.is_finite():
        return STATUS_NON_FINITE, None, elapsed, f"non-finite indices {result.indices.as_dict()}"
    return STATUS_OK, result, elapsed, ""


def evaluate_points(
    objective: Objective, points: Sequence[ParameterPoint]
) -> list[tuple[str, ObjectiveResult | None, float, str]]:
    """Evaluate several points in one worker task, as :func:`evaluate_point` does one: through the objective's
    ``evaluate_many`` (its runs share the compiled loop's SIMD lanes); the wall time of each is the task's share.
    Module-level: picklable."""
    started = time.perf_counter()
    outcomes = objective.evaluate_many(points)  # type: ignore[attr-defined]
    share = (time.perf_counter() - started) / max(len(points), 1)
    records = []
    for outcome in outcomes:
        if isinstance(outcome, EvaluationFailedError | SimulationDivergedError):
            records.append((STATUS_FAILED, None, share, str(outcome)))
        elif not outcome.is_finite():
            records.append((STATUS_NON_FINITE, None, share, f"non-finite indices {outcome.indices.as_dict()}"))
        else:
            records.append((STATUS_OK, outcome, share, ""))
    return records


# Batches of fewer points go one point per task: a task of 4 points in the SIMD lanes costs 2.7 single runs on one
# worker (benchmarks/bench_full_vehicle.py), so with 2 workers the Nelder-Mead rounds of 2-4 points were slower in
# lanes; from 16 points on, the lanes' tasks are at least 4 and keep 4 workers busy.
LANE_BATCH_POINTS = 16


def points_per_task(objective: Objective, batch_points: int) -> int:
    """How many points of a batch of ``batch_points`` one worker task evaluates: the objective's
    ``points_per_task`` when it has ``evaluate_many`` and the batch has at least :data:`LANE_BATCH_POINTS`, else 1.
    It depends on the objective and the batch only, never on the executor: the tasks, and so every number, are the
    same whatever the executor and its workers."""
    if batch_points < LANE_BATCH_POINTS or not callable(getattr(objective, "evaluate_many", None)):
        return 1
    return max(1, int(getattr(objective, "points_per_task", 1)))


class EvaluationLog:
    """Every evaluation of a search or study, in order; saves itself to CSV and loads back."""

    def __init__(self, profiles: Sequence[str], records: Sequence[EvaluationRecord] = ()):
        self.profiles = tuple(profiles)
        self.records: list[EvaluationRecord] = list(records)

    def __len__(self) -> int:
        return len(self.records)

    def __iter__(self):
        return iter(self.records)

    def append(self, record: EvaluationRecord) -> None:
        if record.evaluation != len(self.records):
            raise ValueError(f"evaluation {record.evaluation} appended at position {len(self.records)}")
        self.records.append(record)

    def values(self) -> np.ndarray:
        """L_tos of every evaluation (+inf where failed)."""
        return np.array([record.L_tos for record in self.records], dtype=float)

    def best_so_far(self) -> np.ndarray:
        """Running minimum of L_tos over the evaluations (+inf until the first success)."""
        values = self.values()
        return np.minimum.accumulate(values) if len(values) else values

    def best(self, start: int | None = None) -> EvaluationRecord | None:
        """The record with the lowest L_tos (earliest on ties), of one start or of all; None if none succeeded."""
        candidates = [r for r in self.records if r.ok and (start is None or r.start == start)]
        if not candidates:
            return None
        return min(candidates, key=lambda record: (record.L_tos, record.evaluation))

    def failures(self) -> list[EvaluationRecord]:
        return [record for record in self.records if not record.ok]

    def same_outcome(self, other: EvaluationLog) -> bool:
        return len(self) == len(other) and all(a.same_outcome(b) for a, b in zip(self, other, strict=True))

    def columns(self) -> list[str]:
        columns = ["evaluation", "batch", "start", *PARAMETER_NAMES, "status", *INDEX_NAMES]
        for profile in self.profiles:
            columns.extend(f"{name}_{profile}" for name in INDEX_NAMES)
        return [*columns, "wall_time_s", "message"]

    def write_csv(self, path: str | os.PathLike[str]) -> None:
        """Write the log atomically; floats are written with repr(), so they read back bit for bit."""
        columns = self.columns()
        with atomic_path(path) as temporary:
            with open(temporary, "w", newline="", encoding="utf-8") as stream:
                writer = csv.writer(stream)
                writer.writerow(columns)
                for record in self.records:
                    writer.writerow(self._row(record))

    def _row(self, record: EvaluationRecord) -> list[str]:
        row = [str(record.evaluation), str(record.batch), str(record.start)]
        row.extend(repr(value) for value in record.point.as_tuple())
        row.append(record.status)
        nan = repr(math.nan)
        if record.result is None:
            row.extend([repr(math.inf), nan, nan, nan])
            row.extend([nan] * (len(INDEX_NAMES) * len(self.profiles)))
        else:
            row.extend(repr(value) for value in record.result.indices.as_dict().values())
            for profile in self.profiles:
                row.extend(repr(value) for value in record.result.profile(profile).indices.as_dict().values())
        row.extend([repr(record.wall_time_s), record.message])
        return row

    @classmethod
    def read_csv(cls, path: str | os.PathLike[str]) -> EvaluationLog:
        """Load a log written by :meth:`write_csv` (per-condition details are not in the CSV)."""
        path = Path(path)
        try:
            with open(path, newline="", encoding="utf-8") as stream:
                rows = list(csv.reader(stream))
        except FileNotFoundError:
            raise InputError(f"{path}: evaluation log not found") from None
        if not rows:
            raise InputError(f"{path}: empty evaluation log")
        header = rows[0]
        fixed = ["evaluation", "batch", "start", *PARAMETER_NAMES, "status", *INDEX_NAMES]
        # Logs written before k_sc was a parameter lack its column: the point then has the paper's k_sc = k_s.
        earlier = [name for name in fixed if name != "k_sc_N_per_m"]
        if header[: len(earlier)] == earlier:
            fixed = earlier
        if header[: len(fixed)] != fixed or header[-2:] != ["wall_time_s", "message"]:
            raise InputError(f"{path}: row 1: not an efclab evaluation log header")
        profile_columns = header[len(fixed) : -2]
        profiles = list(dict.fromkeys(column.split("_", 2)[2] for column in profile_columns))
        log = cls(profiles)
        for row_number, row in enumerate(rows[1:], start=2):
            if len(row) != len(header):
                raise InputError(f"{path}: row {row_number}: expected {len(header)} columns, found {len(row)}")
            try:
                log.append(cls._record_from_row(dict(zip(header, row, strict=True)), profiles))
            except (ValueError, KeyError) as error:
                raise InputError(f"{path}: row {row_number}: {error}") from None
        return log

    @staticmethod
    def _record_from_row(row: dict[str, str], profiles: Sequence[str]) -> EvaluationRecord:
        point = ParameterPoint(**{name: float(row[name]) for name in PARAMETER_NAMES if name in row})
        result = None
        if row["status"] == STATUS_OK:
            profile_results = tuple(
                ProfileResult(
                    profile,
                    TosIndices(
                        *(float(row[f"{name}_{profile}"]) for name in INDEX_NAMES[1:]), float(row[f"L_tos_{profile}"])
                    ),
                )
                for profile in profiles
            )
            result = ObjectiveResult(
                float(row["L_tos"]), float(row["W_tos"]), float(row["J_tos"]), float(row["D_tos"]), profile_results
            )
        return EvaluationRecord(
            evaluation=int(row["evaluation"]),
            batch=int(row["batch"]),
            start=int(row["start"]),
            point=point,
            status=row["status"],
            result=result,
            wall_time_s=float(row["wall_time_s"]),
            message=row["message"],
        )


class Evaluator:
    """Submits batches of points to an executor and logs each evaluation in submission order.

    Parameters
    ----------
    objective : the objective (picklable when the executor is a process pool or a cluster)
    executor : where evaluations run
    progress : called with the number of evaluations just finished (for a progress bar)
    """

    def __init__(
        self,
        objective: Objective,
        executor: Executor,
        progress: Callable[[int], None] | None = None,
    ):
        self.objective = objective
        self.executor = executor
        self.progress = progress
        self.log = EvaluationLog(objective.profiles)
        self._batches = 0

    def evaluate(self, points: Sequence[ParameterPoint], starts: Sequence[int] | None = None) -> list[EvaluationRecord]:
        """Evaluate ``points`` as one batch; return their records in the order of ``points``."""
        if starts is None:
            starts = [-1] * len(points)
        if len(starts) != len(points):
            raise ValueError("Evaluator.evaluate needs one start index per point")
        if not points:
            return []
        size = points_per_task(self.objective, len(points))
        futures = {}
        for first in range(0, len(points), size):
            group = list(points[first : first + size])
            if size == 1:
                futures[self.executor.submit(evaluate_point, self.objective, group[0])] = first
            else:
                futures[self.executor.submit(evaluate_points, self.objective, group)] = first
        outcomes: list[tuple[str, ObjectiveResult | None, float, str] | None] = [None] * len(points)
        for future in as_completed(futures):
            first = futures[future]
            done = [future.result()] if size == 1 else future.result()
            outcomes[first : first + len(done)] = done
            if self.progress is not None:
                self.progress(len(done))
        batch = self._batches
        self._batches += 1
        records = []
        for point, start, outcome in zip(points, starts, outcomes, strict=True):
            assert outcome is not None  # every future completed above
            status, result, wall_time_s, message = outcome
            record = EvaluationRecord(len(self.log), batch, start, point, status, result, wall_time_s, message)
            if not record.ok:
                logger.warning(
                    "evaluation %d at c_sky = %.6g N*s/m, alpha = %.4g, beta = %.4g s/m, k_sc = %.4g N/m %s "
                    "(counted as L_tos = +inf): %s",
                    record.evaluation,
                    point.c_sky_Ns_per_m,
                    point.alpha,
                    point.beta,
                    point.k_sc_N_per_m,
                    status,
                    message,
                )
            self.log.append(record)
            records.append(record)
        return records
