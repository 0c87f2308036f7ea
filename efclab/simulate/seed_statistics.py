"""Which differences of the seed table are real: paired differences against soft with t-intervals, and rankings.

The seed table (``indices_by_seed.csv``) runs every strategy of a seed and condition on the same track (common
random numbers), so the difference between a strategy and soft **on the same seed** is free of the track's scatter
between seeds; over n seeds its mean has a Student-t interval (paired t, n - 1 degrees of freedom, as
``scipy.stats.ttest_rel``; the seeds are independent track realisations). Two summaries:

- :func:`paired_differences` (``paired_differences.csv``): per condition, strategy and index, the mean of the
  strategy's value minus soft's with its interval, and the same for the per-seed change against soft in %
  (100 (soft - x)/soft, positive: better, as Tables 2-4), with the paired t-test's p-value;
- :func:`condition_rankings` (``condition_rankings.csv``): per condition, index and group of strategies, the
  strategies ordered by their mean (lowest first), and whether each place is **resolved**: its interval of the
  difference against soft does not overlap the next strategy's (the rule of the issue; soft's own interval is
  the point 0). A lowest value whose interval overlaps the runner-up's is "unresolved": the seeds cannot tell
  them apart at that confidence. The direct paired interval of (runner-up - winner) is given as well; it is
  narrower than the overlap test (common random numbers) and decides more often.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence

import numpy as np

INDEX_COLUMNS = ("sperling", "jerk_rms_m_per_s3", "deflection_rms_mm", "track_shift_force_max_kN")
CONDITION_KEYS = ["profile", "speed_km_per_h"]
CONFIDENCE = 0.95


def _paired_interval(values: np.ndarray, reference: np.ndarray, confidence: float) -> tuple[float, float, float]:
    """(low, high, p-value) of the mean of values - reference: the paired t-interval (NaN with fewer than 2 pairs).

    The textbook formula with scipy.stats' t quantile (the same numbers as ``scipy.stats.ttest_rel``, tested, at a
    small fraction of its cost: the seed tables have thousands of pairs of columns).
    """
    from scipy import stats

    difference = np.asarray(values, dtype=float) - np.asarray(reference, dtype=float)
    count = difference.size
    if count < 2:
        return math.nan, math.nan, math.nan
    mean = float(difference.mean())
    error = float(difference.std(ddof=1)) / math.sqrt(count)
    if error == 0.0:
        return mean, mean, 0.0 if mean != 0 else 1.0  # no scatter: the interval is the point
    half = _t_quantile(confidence, count - 1) * error
    p_value = float(2.0 * stats.t.sf(abs(mean) / error, count - 1))
    return mean - half, mean + half, p_value


@functools.lru_cache(maxsize=64)
def _t_quantile(confidence: float, degrees_of_freedom: int) -> float:
    """Two-sided Student-t quantile (one scipy call per sample size, not per pair of columns)."""
    from scipy import stats

    return float(stats.t.ppf(0.5 + 0.5 * confidence, degrees_of_freedom))


def _one_sample_interval(values: np.ndarray, confidence: float) -> tuple[float, float]:
    return _paired_interval(values, np.zeros_like(values), confidence)[:2]


def _pivot(frame, index: str) -> dict[tuple[str, float], dict[str, np.ndarray]]:
    """{(profile, speed): {strategy: values by seed (NaN where absent)}} of one index (one unstack for the table)."""
    wide = frame.set_index([*CONDITION_KEYS, "seed", "strategy"])[index].unstack("strategy")
    strategies = [str(name) for name in wide.columns]
    values = wide.to_numpy(dtype=float)
    profiles = wide.index.get_level_values(0).to_numpy()
    speeds = wide.index.get_level_values(1).to_numpy(dtype=float)
    tables: dict[tuple[str, float], dict[str, np.ndarray]] = {}
    for condition in dict.fromkeys(zip(profiles, speeds, strict=True)):
        rows = (profiles == condition[0]) & (speeds == condition[1])
        block = values[rows]
        tables[(str(condition[0]), float(condition[1]))] = {
            name: block[:, column] for column, name in enumerate(strategies) if np.isfinite(block[:, column]).any()
        }
    return tables


def _pairs(table: dict[str, np.ndarray], first: str, second: str) -> tuple[np.ndarray, np.ndarray]:
    """The seeds on which both strategies ran: (first's values, second's values)."""
    both = np.isfinite(table[first]) & np.isfinite(table[second])
    return table[first][both], table[second][both]


def paired_differences(frame, reference: str = "soft", confidence: float = CONFIDENCE):
    """Mean paired difference against ``reference`` with its t-interval, per condition, strategy and index.

    Parameters
    ----------
    frame : the seed table (columns seed, profile, speed_km_per_h, strategy and the indices)
    reference : the strategy every other is paired with (the paper's: soft)
    confidence : confidence level of the intervals

    Returns
    -------
    DataFrame with profile, speed_km_per_h, strategy, index, seeds, reference_mean, mean, difference_mean,
    difference_low, difference_high (strategy - reference, in the index's unit), change_percent_mean,
    change_percent_low, change_percent_high (per-seed 100 (reference - x)/reference), p_value and significant
    (the difference interval excludes 0).
    """
    import pandas

    rows = []
    for index in INDEX_COLUMNS:
        for (profile, speed), table in _pivot(frame, index).items():
            if reference not in table:
                continue
            for strategy in table:
                if strategy == reference:
                    continue
                values, base = _pairs(table, strategy, reference)
                low, high, p_value = _paired_interval(values, base, confidence)
                change = 100.0 * (base - values) / base
                change_low, change_high = _one_sample_interval(change, confidence)
                rows.append(
                    {
                        "profile": profile,
                        "speed_km_per_h": speed,
                        "strategy": strategy,
                        "index": index,
                        "seeds": int(values.size),
                        "reference_mean": float(np.nanmean(table[reference])),
                        "mean": float(values.mean()),
                        "difference_mean": float((values - base).mean()),
                        "difference_low": low,
                        "difference_high": high,
                        "change_percent_mean": float(change.mean()),
                        "change_percent_low": change_low,
                        "change_percent_high": change_high,
                        "p_value": p_value,
                        "significant": bool(np.isfinite(low) and (low > 0 or high < 0)),
                    }
                )
    return pandas.DataFrame(rows)


def condition_rankings(
    frame,
    groups: Mapping[str, Sequence[str] | None] | None = None,
    reference: str = "soft",
    confidence: float = CONFIDENCE,
):
    """Per condition, index and group: the strategies by mean (lowest first) and whether each place is resolved.

    Parameters
    ----------
    frame : the seed table
    groups : {group name: strategies, or None for all of the table}; strategies absent from the table are skipped
        (default: {"all": None})
    reference : the strategy of the paired differences whose intervals are compared (soft)
    confidence : confidence level

    Returns
    -------
    DataFrame with group, profile, speed_km_per_h, index, rank (1 = lowest mean), strategy, mean,
    difference_low, difference_high (against ``reference``), resolved_against_next (its interval lies wholly
    below the next strategy's; the last place: empty), lead_low, lead_high (paired interval of next - this) and
    lead_resolved (that interval excludes 0).
    """
    import pandas

    groups = dict(groups) if groups is not None else {"all": None}
    rows = []
    for index in INDEX_COLUMNS:
        for (profile, speed), table in _pivot(frame, index).items():
            intervals = {}
            for strategy in table:
                if strategy == reference:
                    intervals[strategy] = (0.0, 0.0)
                elif reference in table:
                    intervals[strategy] = _paired_interval(*_pairs(table, strategy, reference), confidence)[:2]
                else:
                    intervals[strategy] = (math.nan, math.nan)
            means = {strategy: float(np.nanmean(values)) for strategy, values in table.items()}
            for group, members in groups.items():
                names = [name for name in table if members is None or name in members]
                ordered = sorted(names, key=lambda name: (means[name], name))
                for rank, strategy in enumerate(ordered, start=1):
                    row = {
                        "group": group,
                        "profile": profile,
                        "speed_km_per_h": speed,
                        "index": index,
                        "rank": rank,
                        "strategy": strategy,
                        "mean": means[strategy],
                        "difference_low": intervals[strategy][0],
                        "difference_high": intervals[strategy][1],
                        "resolved_against_next": None,
                        "lead_low": math.nan,
                        "lead_high": math.nan,
                        "lead_resolved": None,
                    }
                    if rank < len(ordered):
                        following = ordered[rank]
                        row["resolved_against_next"] = bool(intervals[strategy][1] < intervals[following][0])
                        lead = _paired_interval(*_pairs(table, following, strategy), confidence)
                        row["lead_low"], row["lead_high"] = lead[0], lead[1]
                        row["lead_resolved"] = bool(np.isfinite(lead[0]) and lead[0] > 0)
                    rows.append(row)
    return pandas.DataFrame(rows)


def ranking_groups(strategies: Sequence[str]) -> dict[str, tuple[str, ...] | None]:
    """The groups of the paper's claims for the strategies of a table: all; the paper's strategies (no PDD); the
    paper's semi-active ones (SH, ADD, SH-ADD, EFC); each with the tuned EFC columns (``efc:<label>``) added."""
    from efclab.control.catalogue import PAPER_SEMI_ACTIVE, PAPER_STRATEGIES
    from efclab.simulate.tuned_controllers import is_tuned

    tuned = tuple(name for name in strategies if is_tuned(name))
    return {
        "all": None,
        "paper's strategies": (*PAPER_STRATEGIES, *tuned),
        "paper's semi-active": (*PAPER_SEMI_ACTIVE, *tuned),
    }
