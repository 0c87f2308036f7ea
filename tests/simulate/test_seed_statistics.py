"""Paired t-intervals of the seed table: they cover the true difference at their level, ignore the track scatter
shared by all strategies (common random numbers), and rank only what the seeds can tell apart."""

import numpy as np
import pandas
import pytest
from scipy import stats

from efclab.simulate.seed_statistics import condition_rankings, paired_differences, ranking_groups

CONDITION = ("worn", 80.0)


def _seed_table(generator, seeds, true_means, track_scatter=0.3, noise=0.02):
    """A seed table of one condition: per seed a shared track effect plus each strategy's own noise."""
    rows = []
    for seed in range(seeds):
        track = track_scatter * generator.standard_normal()
        for strategy, mean in true_means.items():
            value = mean + track + noise * generator.standard_normal()
            rows.append(
                {
                    "seed": seed,
                    "profile": CONDITION[0],
                    "speed_km_per_h": CONDITION[1],
                    "strategy": strategy,
                    "sperling": value,
                    "jerk_rms_m_per_s3": value,
                    "deflection_rms_mm": value,
                    "track_shift_force_max_kN": value,
                }
            )
    return pandas.DataFrame(rows)


def test_the_interval_is_scipys_paired_t_interval():
    generator = np.random.default_rng(1)
    frame = _seed_table(generator, 8, {"soft": 2.4, "efc": 2.2})
    row = paired_differences(frame).query("strategy == 'efc' and index == 'sperling'").iloc[0]
    table = frame.pivot(index="seed", columns="strategy", values="sperling")
    reference = stats.ttest_rel(table["efc"], table["soft"])
    interval = reference.confidence_interval(confidence_level=0.95)
    assert row["difference_mean"] == pytest.approx((table["efc"] - table["soft"]).mean(), rel=1e-12)
    assert row["difference_low"] == pytest.approx(interval.low, rel=1e-9)
    assert row["difference_high"] == pytest.approx(interval.high, rel=1e-9)
    assert row["p_value"] == pytest.approx(reference.pvalue, rel=1e-6)
    assert row["seeds"] == 8 and row["significant"]


def test_intervals_cover_the_true_difference_at_their_level():
    generator = np.random.default_rng(7)
    replicates = 200
    frames = []
    for replicate in range(replicates):  # each replicate its own "condition" (speed), evaluated in one call
        frame = _seed_table(generator, 6, {"soft": 2.4, "efc": 2.3})
        frames.append(frame.assign(speed_km_per_h=float(replicate + 1)))
    rows = paired_differences(pandas.concat(frames, ignore_index=True)).query("index == 'sperling'")
    assert len(rows) == replicates
    covered = ((rows["difference_low"] <= -0.1) & (-0.1 <= rows["difference_high"])).mean()
    # 95 % nominal; the binomial 99.9 % band for 200 trials is about 0.90-1.00
    assert 0.90 <= covered <= 0.995


def test_the_shared_track_scatter_does_not_widen_the_paired_interval():
    generator = np.random.default_rng(3)
    frame = _seed_table(generator, 8, {"soft": 2.4, "efc": 2.35}, track_scatter=0.5, noise=0.01)
    row = paired_differences(frame).iloc[0]
    table = frame.pivot(index="seed", columns="strategy", values="sperling")
    unpaired = stats.ttest_ind(table["efc"], table["soft"]).confidence_interval(0.95)
    assert row["difference_high"] - row["difference_low"] < 0.1 * (unpaired.high - unpaired.low)
    assert row["significant"]  # a 2 % difference under a 20 % track scatter is resolved by pairing


def test_rankings_are_resolved_only_where_the_intervals_do_not_overlap():
    generator = np.random.default_rng(5)
    means = {"soft": 2.4, "sh": 2.1, "add": 2.1 + 1e-4, "efc": 1.9}
    frame = _seed_table(generator, 8, means, noise=0.03)
    ranking = condition_rankings(frame).query("index == 'sperling' and group == 'all'").set_index("strategy")
    assert ranking.loc["efc", "rank"] == 1 and ranking.loc["soft", "rank"] == 4
    assert ranking.loc["efc", "resolved_against_next"]  # 0.2 ahead of the next with noise 0.03
    tied = ranking.loc[["sh", "add"]].sort_values("rank")
    assert not tied.iloc[0]["resolved_against_next"] and not tied.iloc[0]["lead_resolved"]
    assert pandas.isna(ranking.loc["soft", "resolved_against_next"])  # last place: nothing to be ahead of


def test_groups_of_the_paper_carry_the_tuned_columns():
    groups = ranking_groups(["soft", "sh", "efc", "efc:tuned", "pdd"])
    assert groups["all"] is None
    assert "efc:tuned" in groups["paper's semi-active"] and "pdd" not in groups["paper's strategies"]
    assert "soft" not in groups["paper's semi-active"]
