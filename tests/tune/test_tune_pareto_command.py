"""`efclab tune --pareto` end to end on the synthetic objective."""

import json

from efclab.cli import main


def test_tune_pareto_prints_the_front_and_writes_its_files(tmp_path, capsys):
    out = tmp_path / "efc.toml"
    arguments = ["tune", "--pareto", "--objective", "synthetic", "--profile", "lm", "--budget", "40"]
    status = main([*arguments, "--population", "10", "--workers", "1", "--out", str(out), "--json"])
    assert status == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["evaluations"] == 40
    assert summary["front"] and all(
        {"c_sky_Ns_per_m", "alpha", "beta", "W_tos", "J_tos", "D_tos", "L_tos"} <= set(row) for row in summary["front"]
    )
    for name in ("efc.toml", "pareto.json", "pareto_front.csv", "pareto_evaluations.csv"):
        assert (tmp_path / name).is_file()
