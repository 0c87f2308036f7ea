"""One tuning, as ``efclab tune`` and the run pipeline both do it: search, re-check the winner, save, export.

The search (:func:`efclab.tune.optimise.optimise`) runs on the given executor; the winner is re-checked on fresh
irregularity seeds where asked (common random numbers during the search, docs/tune.md); the result is saved as
``tune.json`` and ``evaluations.csv`` beside the controller config, which is written last.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from pathlib import Path
from typing import Any

from efclab.errors import EfclabError
from efclab.tune.optimise import OptimiserSettings, TuningResult, optimise, recheck_on_fresh_seeds

RESULT_FILE = "tune.json"
LOG_FILE = "evaluations.csv"


def tune_and_save(
    objective: Any,
    settings: OptimiserSettings,
    executor: Executor,
    config_path: str | Path,
    progress: Callable[[int], None] | None = None,
    recheck_seeds: Sequence[int] = (),
    damper_file: str | Path | None = None,
) -> TuningResult:
    """Tune, save ``tune.json`` and ``evaluations.csv`` beside ``config_path``, then write the config there.

    Parameters
    ----------
    objective : a prepared objective (:func:`efclab.tune.objective.prepared`)
    settings : method, budget, starts, seed and search space
    executor : where the evaluations run
    config_path : the controller config to write (``.toml``)
    progress : called with the number of evaluations just finished
    recheck_seeds : fresh irregularity seeds the winner is re-checked on (none: no re-check)
    damper_file : the damper the objective simulates, recorded in the config's provenance

    Raises
    ------
    EfclabError : every evaluation failed (the log is saved first, so the failures can be read)
    """
    from efclab.export.config import write_controller_config

    config_path = Path(config_path)
    result = optimise(objective, settings, executor, progress)
    if recheck_seeds and result.best_point is not None and hasattr(objective, "with_seed"):
        result = recheck_on_fresh_seeds(objective, result, list(recheck_seeds), executor)
    result.save(config_path.parent / RESULT_FILE, config_path.parent / LOG_FILE)
    if result.best_point is None:
        raise EfclabError(
            f"every one of the {result.evaluations} evaluations failed; see {config_path.parent / LOG_FILE}"
        )
    write_controller_config(config_path, result=result, objective=objective, damper_file=damper_file)
    return result
