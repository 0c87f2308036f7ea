"""The evaluations' choice of RK4 substeps for the MR damper and the check of each run against its peak."""

import dataclasses

import numpy as np
import pytest

from efclab.models.damper.mr_damper import DESIGN_VELOCITY_M_PER_S, largest_rate_on_sine, load_damper_file
from efclab.simulate import conditions, damper_choice, evaluation_settings, full_vehicle_runs, loop_cache


def _damper():
    from efclab.models.damper.mr_damper import default_damper_file

    return load_damper_file(default_damper_file())


def test_damper_rate_scales_with_the_deflection_rate_as_its_jacobian_does():
    """The scaled rate is never below the rate of the damper's Jacobian on a sine of that velocity amplitude (the
    scaling is conservative) and within 25 % of it."""
    damper = _damper()
    for velocity in (0.1, 0.2):
        scaled = damper_choice.damper_rate_per_s(damper, velocity)
        measured = max(largest_rate_on_sine(damper, current, velocity) for current in (0.0, 1.0))
        assert measured <= scaled * 1.002 and scaled <= 1.25 * measured, velocity
    assert damper_choice.damper_rate_per_s(damper, DESIGN_VELOCITY_M_PER_S) == pytest.approx(damper.fastest_rate_per_s)


def test_the_fastest_rate_of_a_damper_is_computed_once_per_process_even_for_copies(monkeypatch):
    """Every task sent to a worker carries a fresh (unpickled) copy of the damper, whose cached rate is lost: the
    rate is kept per process by the damper's value, so a copy costs no new Jacobian sweep (and gets the same rate)."""
    import pickle

    from efclab.models.damper import mr_damper

    calls = []
    sweep = mr_damper.largest_rate_on_sine
    monkeypatch.setattr(mr_damper, "largest_rate_on_sine", lambda *a: calls.append(a) or sweep(*a))
    mr_damper._fastest_rate.cache_clear()
    damper = _damper()
    copy = pickle.loads(pickle.dumps(damper))  # as a task sends it: its rate not computed yet
    first = damper_choice.damper_rate_per_s(damper)
    swept = len(calls)
    assert swept == 2  # at 0 and 1 A
    assert copy == damper and "fastest_rate_per_s" not in vars(copy)
    assert damper_choice.damper_rate_per_s(copy) == first == damper.fastest_rate_per_s and len(calls) == swept
    other = dataclasses.replace(damper, force_scale=2.0 * damper.force_scale)
    damper_choice.damper_rate_per_s(other)
    assert len(calls) == 2 * swept  # another damper: its own sweep


def test_a_run_faster_than_its_substeps_allow_is_rerun_with_more(monkeypatch):
    """Substeps chosen for a 0.01 m/s deflection rate cannot serve a run that peaks near 0.1 m/s: the run is
    repeated with the substeps of its peak, and that result is the one a run with those substeps gives."""
    damper = _damper()
    settings = dataclasses.replace(
        evaluation_settings.EvaluationSettings(), duration_s=5.0, lead_in_s=1.0, fade_in_s=0.5
    )
    monkeypatch.setattr(loop_cache, "SUBSTEP_DEFLECTION_RATE_M_PER_S", 0.01)
    monkeypatch.setattr(loop_cache, "MINIMUM_SUBSTEPS", 1)
    # A tighter stability product than RK4's, so that the rule's choice depends on the deflection rate whatever the
    # identified damper's stiffness (the mechanism is tested, not one damper file's numbers).
    monkeypatch.setattr(conditions, "STABLE_RATE_STEP_PRODUCT", 0.5)
    run = full_vehicle_runs.run_evaluation("lm", 100.0, "pdd", seed=1, damper=damper, settings=settings)
    peak = conditions.peak_deflection_rate_m_per_s(run.result)
    first = conditions.stable_substeps("lm", 100.0, damper, 1e-3, 0.01)
    needed = conditions.stable_substeps("lm", 100.0, damper, 1e-3, 1.25 * peak)
    assert needed > first
    assert run.result.metadata["substeps"] == needed
    fixed = full_vehicle_runs.run_evaluation(
        "lm", 100.0, "pdd", seed=1, damper=damper, settings=dataclasses.replace(settings, substeps=needed)
    )
    np.testing.assert_array_equal(run.result.states, fixed.result.states)


def test_default_substeps_serve_the_paper_conditions_without_rerun():
    """At LM 100 km/h (the liveliest LM condition) the default choice holds: 2 substeps (at least
    MINIMUM_SUBSTEPS), peak below 0.2 m/s."""
    damper = _damper()
    settings = dataclasses.replace(evaluation_settings.EvaluationSettings(), duration_s=6.0, lead_in_s=2.0)
    run = full_vehicle_runs.run_evaluation("lm", 100.0, "pdd", seed=0, damper=damper, settings=settings)
    assert run.result.metadata["substeps"] == 2
    assert conditions.peak_deflection_rate_m_per_s(run.result) < conditions.SUBSTEP_DEFLECTION_RATE_M_PER_S
