"""Tuned EFC columns: read from a controller config, labelled, and run in the same loop as the paper's EFC."""

import dataclasses

import pytest

from efclab.errors import InputError
from efclab.export.config import controller_config_for
from efclab.simulate.evaluation_settings import EvaluationSettings
from efclab.simulate.full_vehicle_runs import run_evaluation
from efclab.simulate.tuned_controllers import TunedController, read_tuned_controllers, run_tuned


def _config(tmp_path, name="efc.toml", **changes):
    values = {"c_sky_Ns_per_m": 7.5e4, "alpha": 0.25, "beta_s_per_m": 900.0}
    values.update(changes)
    path = tmp_path / name
    controller_config_for(values["c_sky_Ns_per_m"], values["alpha"], values["beta_s_per_m"]).write(path)
    return path


def test_configs_are_read_with_labels_and_defaults(tmp_path):
    first, second = _config(tmp_path, "a.toml"), _config(tmp_path, "b.toml", beta_s_per_m=20.0)
    controllers = read_tuned_controllers([str(first), f"paper20={second}", str(second)])
    assert [c.strategy for c in controllers] == ["efc:tuned", "efc:paper20", "efc:tuned2"]
    parameters = controllers[0].parameter_dict()
    assert parameters == pytest.approx(
        {
            "c_sky_Ns_per_m": 7.5e4,
            "fractional_order": 0.25,
            "beta_s_per_m": 900.0,
            "isolation_stiffness_N_per_m": 3.8e5,
        }
    )
    assert controllers[1].source == str(second)


def test_bad_configs_and_labels_are_one_line_errors(tmp_path):
    path = _config(tmp_path)
    with pytest.raises(InputError, match="given twice"):
        read_tuned_controllers([f"x={path}", f"x={path}"])
    with pytest.raises(InputError, match="label"):
        read_tuned_controllers([f"bad label={path}"])
    text = path.read_text().replace('name = "efc"', 'name = "sh"', 1)
    (tmp_path / "sh.toml").write_text(text)
    with pytest.raises(InputError, match="EFC configs"):
        read_tuned_controllers([str(tmp_path / "sh.toml")])
    missing = "\n".join(line for line in path.read_text().splitlines() if not line.startswith("beta_s_per_m"))
    (tmp_path / "missing.toml").write_text(missing)
    with pytest.raises(InputError, match="beta_s_per_m"):
        read_tuned_controllers([str(tmp_path / "missing.toml")])


def test_a_tuned_column_with_the_papers_parameters_is_the_papers_efc():
    settings = dataclasses.replace(EvaluationSettings(), duration_s=5.0, lead_in_s=5.0, fade_in_s=2.0)
    paper = TunedController.of("paper", 1.1e5, 0.2, 20.0)
    tuned = run_tuned(paper, "lm", 80.0, 3, None, settings).indices
    reference = run_evaluation("lm", 80.0, "efc", None, 3, None, settings).indices
    assert tuned.strategy == "efc:paper" and reference.strategy == "efc"
    for name in ("sperling", "jerk_rms_m_per_s3", "deflection_rms_mm", "track_shift_force_max_kN"):
        assert getattr(tuned, name) == pytest.approx(getattr(reference, name), rel=1e-12)
