"""The report pages of issue 14 read what the verbs wrote: the paired-difference pages and the Pareto front page."""

import numpy as np
import pandas
import pytest

from efclab.errors import InputError
from efclab.reports.pages import PageCollector
from efclab.reports.sections.compare_statistics import load_statistics, render_statistics
from efclab.reports.sections.tune_pareto import load_pareto, render_pareto
from efclab.simulate.seed_statistics import condition_rankings, paired_differences, ranking_groups
from efclab.tune.pareto import ParetoSettings, pareto_front
from efclab.tune.synthetic import SyntheticObjective


def _seed_table():
    generator = np.random.default_rng(2)
    rows = []
    for seed in range(4):
        for profile, speed in (("worn", 80.0), ("lm", 100.0)):
            track = 0.2 * generator.standard_normal()
            for strategy, mean in {"soft": 2.4, "add": 2.1, "efc": 2.2, "efc:tuned": 2.15}.items():
                value = mean + track + 0.01 * generator.standard_normal()
                rows.append(
                    {
                        "seed": seed,
                        "profile": profile,
                        "speed_km_per_h": speed,
                        "strategy": strategy,
                        "sperling": value,
                        "jerk_rms_m_per_s3": 2 * value,
                        "deflection_rms_mm": 3 * value,
                        "track_shift_force_max_kN": 10 * value,
                    }
                )
    return pandas.DataFrame(rows)


def test_the_statistics_pages_draw_from_the_written_files(tmp_path):
    frame = _seed_table()
    (tmp_path / "compare").mkdir()
    paired_differences(frame).to_csv(tmp_path / "compare" / "paired_differences.csv", index=False)
    rankings = condition_rankings(frame, ranking_groups(list(frame["strategy"].unique())))
    rankings.to_csv(tmp_path / "compare" / "condition_rankings.csv", index=False)
    statistics = load_statistics(tmp_path)
    pages = PageCollector("compare")
    render_statistics(statistics, pages)
    assert len(pages.pages) == 4  # one per index
    assert load_statistics(tmp_path / "elsewhere") is None


def test_an_unknown_strategy_in_the_statistics_is_named(tmp_path):
    frame = paired_differences(_seed_table())
    frame.loc[3, "strategy"] = "bogus"
    (tmp_path / "compare").mkdir()
    frame.to_csv(tmp_path / "compare" / "paired_differences.csv", index=False)
    with pytest.raises(InputError, match="row 5, column 'strategy': unknown strategy 'bogus'"):
        load_statistics(tmp_path)


def test_the_pareto_page_draws_the_saved_front(tmp_path):
    objective = SyntheticObjective()
    result = pareto_front(objective, ParetoSettings(budget=40, population=10, seed=1, space=objective.space))
    (tmp_path / "tune").mkdir()
    result.save(tmp_path / "tune" / "pareto.json")
    pareto = load_pareto(tmp_path)
    assert len(pareto["front"]) == len(result.front())
    pages = PageCollector("tune")
    render_pareto(pareto, pages)
    assert len(pages.pages) == 1
