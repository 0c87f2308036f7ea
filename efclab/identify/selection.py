"""Choosing the hysteresis model by cross-validation (``efclab identify --model auto``).

Leave-one-series-out over the sine series (tests of one amplitude and frequency, e.g. "10 mm 1 Hz"): each
candidate of :data:`~efclab.identify.parameterisation.MODEL_FAMILY` is fitted on all series but one and predicts
the series left out (with the shipped data: fit 10 mm 1 Hz, predict 5 mm 3 Hz, and the reverse). Every fit
starts from the same seed, so the table does not depend on the order the tasks run in.

Criterion (stated in the damper file): a held-out test's figure is the smaller of its fit % and its
low-velocity (|v| < 0.02 m/s) band's fit % — the low band is where a vehicle's damper spends most of its time;
a candidate's score is the worst such figure over every held-out test of every fold; the highest score wins,
and among candidates within :data:`TIE_POINTS` of it the one with the fewest parameters.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Any

import numpy as np

from efclab.errors import InputError
from efclab.identify.measurements import DamperTest
from efclab.identify.multistart import fit_hysteresis
from efclab.identify.parameterisation import MODEL_DESCRIPTIONS, MODEL_FAMILY, HysteresisFitSettings, model_settings
from efclab.identify.scoring import TestFit, series_of

LOGGER = logging.getLogger(__name__)

TIE_POINTS = 0.2
# Each cross-validation fit runs from the data-based start only (the final fit takes HysteresisFitSettings.starts).
CROSS_VALIDATION_STARTS = 1
LOW_BAND_LOWER_M_PER_S = 0.0
CRITERION = (
    "leave-one-series-out over the sine series; a held-out test's figure is min(fit %, fit % of its |v| < 0.02 m/s "
    f"band); a candidate's score is the worst figure over all held-out tests; highest score wins, ties within "
    f"{TIE_POINTS:g} points go to the fewer parameters; each fit from the data-based start"
)


def held_out_figure(figure: TestFit) -> float:
    """min(fit %, low-band fit %) of a held-out test (the low band's figure when it has one)."""
    low = figure.band(LOW_BAND_LOWER_M_PER_S).fit_percent
    return figure.fit_percent if low is None else min(figure.fit_percent, low)


@dataclass(frozen=True)
class FoldResult:
    """One candidate fitted on some series and scored on the one left out."""

    model: str
    trained_on: tuple[str, ...]
    held_out: str
    parameters: int
    objective: float
    held_out_figures: tuple[TestFit, ...]
    seconds: float

    @property
    def worst_fit_percent(self) -> float:
        return min(f.fit_percent for f in self.held_out_figures)

    @property
    def worst_low_band_fit_percent(self) -> float | None:
        values = [f.band(LOW_BAND_LOWER_M_PER_S).fit_percent for f in self.held_out_figures]
        values = [v for v in values if v is not None]
        return min(values) if values else None

    @property
    def score(self) -> float:
        return min(held_out_figure(f) for f in self.held_out_figures)

    def to_json(self) -> dict[str, Any]:
        return {
            "trained_on": list(self.trained_on),
            "held_out": self.held_out,
            "objective": self.objective,
            "worst_fit_percent": self.worst_fit_percent,
            "worst_low_band_fit_percent": self.worst_low_band_fit_percent,
            "tests": [
                {
                    "test": f.name,
                    "current_A": f.current_A,
                    "fit_percent": f.fit_percent,
                    "rmse_N": f.rmse_N,
                    "bands": [band.to_json() for band in f.bands],
                }
                for f in self.held_out_figures
            ],
        }


@dataclass(frozen=True)
class ModelSelection:
    """The cross-validation table and the choice."""

    chosen: str
    folds: tuple[FoldResult, ...]
    seconds: float

    def candidates(self) -> list[str]:
        return list(dict.fromkeys(f.model for f in self.folds))

    def score(self, model: str) -> float:
        return min(f.score for f in self.folds if f.model == model)

    def to_json(self) -> dict[str, Any]:
        table = []
        for model in self.candidates():
            folds = [f for f in self.folds if f.model == model]
            lows = [f.worst_low_band_fit_percent for f in folds if f.worst_low_band_fit_percent is not None]
            table.append(
                {
                    "model": model,
                    "description": MODEL_DESCRIPTIONS[model],
                    "parameters": folds[0].parameters,
                    "score": self.score(model),
                    "worst_fit_percent": min(f.worst_fit_percent for f in folds),
                    "worst_low_band_fit_percent": min(lows) if lows else None,
                    "folds": [f.to_json() for f in folds],
                }
            )
        return {"chosen": self.chosen, "by": "cross-validation", "criterion": CRITERION, "table": table}


def _fold_task(
    model: str,
    base: HysteresisFitSettings,
    training: Sequence[DamperTest],
    held_out: Sequence[DamperTest],
    seed: int,
) -> FoldResult:
    """Fit one candidate on the training series and score it on the held-out one (a task for any executor)."""
    began = time.perf_counter()
    settings = dataclasses.replace(model_settings(model, base), starts=CROSS_VALIDATION_STARTS)
    result = fit_hysteresis(training, settings, np.random.default_rng(seed), held_out, uncertainty=False)
    return FoldResult(
        model=model,
        trained_on=tuple(sorted({series_of(t) for t in training})),
        held_out=series_of(held_out[0]),
        parameters=len(result.parameter_names),
        objective=result.best_start.objective,
        held_out_figures=tuple(f for f in result.tests if not f.used_in_fit),
        seconds=time.perf_counter() - began,
    )


def choose(folds: Sequence[FoldResult]) -> str:
    """The candidate of the criterion (module docstring)."""
    models = list(dict.fromkeys(f.model for f in folds))
    scores = {m: min(f.score for f in folds if f.model == m) for m in models}
    best = max(scores.values())
    tied = [m for m in models if scores[m] >= best - TIE_POINTS]
    sizes = {m: next(f.parameters for f in folds if f.model == m) for m in tied}
    return min(tied, key=lambda m: (sizes[m], -scores[m], models.index(m)))


def select_model(
    tests: Sequence[DamperTest],
    base: HysteresisFitSettings,
    seed: int,
    candidates: Sequence[str] = tuple(MODEL_FAMILY),
    executor: Executor | None = None,
) -> ModelSelection:
    """Cross-validate every candidate over the series of ``tests`` and choose one.

    Raises
    ------
    InputError : fewer than two series (nothing to hold out)
    """
    began = time.perf_counter()
    series: dict[str, list[DamperTest]] = {}
    for test in tests:
        series.setdefault(series_of(test), []).append(test)
    if len(series) < 2:
        raise InputError(
            "identify --model auto: cross-validation needs sine tests of at least two series (amplitude and "
            f"frequency), found {', '.join(series) or 'none'}; give --model NAME"
        )
    tasks = []
    for model in candidates:
        for name in sorted(series):
            training = [t for s, group in sorted(series.items()) if s != name for t in group]
            tasks.append((model, base, training, series[name], seed))
    if executor is None:
        folds = [_fold_task(*task) for task in tasks]
    else:
        futures = [executor.submit(_fold_task, *task) for task in tasks]
        folds = [future.result() for future in futures]
    for fold in folds:
        LOGGER.info(
            "%s trained on %s -> %s: worst %.2f %%, score %.2f",
            fold.model,
            fold.trained_on,
            fold.held_out,
            fold.worst_fit_percent,
            fold.score,
        )
    return ModelSelection(chosen=choose(folds), folds=tuple(folds), seconds=time.perf_counter() - began)


def selection_given(model: str) -> dict[str, Any]:
    """The damper file's record when the model was given, not cross-validated."""
    if model not in MODEL_FAMILY:
        raise InputError(f"--model {model}: unknown (expected auto or one of {', '.join(MODEL_FAMILY)})")
    return {"chosen": model, "by": "given (--model)", "description": MODEL_DESCRIPTIONS[model]}
