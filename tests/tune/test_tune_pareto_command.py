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


def test_tune_free_k_sc_searches_four_parameters_and_exports_k_sc(tmp_path, capsys):
    import tomllib

    out = tmp_path / "efc.toml"
    arguments = ["tune", "--objective", "synthetic", "--profile", "lm", "--budget", "30", "--free", "k_sc"]
    assert main([*arguments, "--workers", "1", "--recheck-seeds", "0", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["free_parameters"] == ["c_sky_Ns_per_m", "alpha", "beta", "k_sc_N_per_m"]
    log = (tmp_path / "evaluations.csv").read_text().splitlines()
    column = log[0].split(",").index("k_sc_N_per_m")
    values = {float(line.split(",")[column]) for line in log[1:]}
    assert len(values) > 1 and all(3.8e4 <= value <= 3.8e6 for value in values)  # 0.1-10 k_s, searched
    with open(out, "rb") as stream:
        exported = tomllib.load(stream)["strategy"]["isolation_stiffness_N_per_m"]
    assert exported == summary["best"]["k_sc_N_per_m"]
