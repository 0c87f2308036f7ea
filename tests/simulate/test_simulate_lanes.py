"""Runs sharing the SIMD lanes (CompiledSimulator.simulate_lanes, run_evaluations, the objective's evaluate_many)
against the same runs one by one through the single compiled loop."""

from __future__ import annotations

import dataclasses
import shutil

import numpy as np
import pytest

from efclab.codegen.lanes import LANES
from efclab.errors import SimulationDivergedError
from efclab.parallel import SerialExecutor
from efclab.simulate import conditions, damper_choice, evaluation_settings, loop_cache
from efclab.simulate.full_vehicle_runs import evaluate_indices, evaluate_indices_many
from efclab.tune.evaluation import LANE_BATCH_POINTS, Evaluator, points_per_task
from efclab.tune.full_vehicle import full_vehicle_objective
from efclab.tune.space import ParameterPoint

needs_cxx = pytest.mark.skipif(shutil.which("g++") is None, reason="the lanes' loop needs g++")

EXPONENTIAL = dataclasses.replace(evaluation_settings.EvaluationSettings(), integrator="exponential")
C_SKY_NS_PER_M = (6.0e4, 8.0e4, 1.1e5, 1.4e5, 1.0e5)  # 5 runs: a group of 4 and a group of 1


@pytest.fixture(scope="module")
def efc_condition():
    damper = damper_choice.load_damper(None)
    compiled = loop_cache.compiled_condition("lm", 80.0, "efc", damper, EXPONENTIAL)
    track = conditions.condition_track_inputs(compiled.vehicle, 0, EXPONENTIAL).values[:2001]
    return compiled, track


@needs_cxx
def test_runs_in_lanes_are_the_single_runs(efc_condition):
    compiled, track = efc_condition
    assert compiled.loop.lane_stepper().compiled
    points = [{"c_sky_Ns_per_m": value} for value in C_SKY_NS_PER_M]
    lanes = compiled.simulator.simulate_lanes([track] * len(points), parameters=points, keep_states=True)
    for result, point in zip(lanes, points, strict=True):
        single = compiled.simulator.simulate(track, parameters=point)
        assert result.metadata["parameters"] == single.metadata["parameters"]
        for name in compiled.loop.output_names:
            peak = max(float(np.max(np.abs(single[name]))), 1e-300)
            assert np.max(np.abs(result[name] - single[name])) <= 1e-11 * peak, name
        assert np.allclose(result.states, single.states, rtol=1e-9, atol=1e-15)
        assert np.allclose(result.final_state, single.final_state, rtol=1e-9, atol=1e-15)
    assert lanes[-1].metadata["simulator"] == "compiled"  # alone in its group: the single loop
    assert lanes[0].metadata["simulator"] == "compiled-lanes"


@needs_cxx
@pytest.mark.parametrize("keep_states", [False, True])
def test_runs_in_lanes_carry_their_state_from_chunk_to_chunk(efc_condition, keep_states):
    compiled, track = efc_condition
    loop = compiled.loop
    chunked = type(loop)(
        loop.vehicle, loop.dampers, loop.strategies, loop.sensing, dataclasses.replace(loop.settings, chunk_steps=700)
    )
    simulator = type(compiled.simulator)(chunked)
    points = [{"c_sky_Ns_per_m": value} for value in C_SKY_NS_PER_M[:3]]
    lanes = simulator.simulate_lanes([track] * 3, parameters=points, keep_states=keep_states)
    for result, point in zip(lanes, points, strict=True):
        single = compiled.simulator.simulate(track, parameters=point)  # one chunk
        assert result.states.shape[0] == (single.states.shape[0] if keep_states else 0)
        assert np.allclose(result.final_state, single.final_state, rtol=1e-9, atol=1e-15)
        name = "damper_2_force_N"
        assert np.max(np.abs(result[name] - single[name])) <= 1e-11 * np.max(np.abs(single[name]))


@needs_cxx
def test_a_run_beyond_the_state_limit_is_reported_and_the_others_finish(efc_condition):
    compiled, track = efc_condition
    loop = compiled.loop
    reference = compiled.simulator.simulate(track)
    peak = float(np.max(np.abs(reference.states[:, : 2 * loop.vehicle.size])))
    # 10 x the track's motion crosses the limit; chunks of 150 steps: the lanes stop in a later call than the first
    strict = dataclasses.replace(loop.settings, state_limit=3.0 * peak, chunk_steps=150)
    tight = type(loop)(loop.vehicle, loop.dampers, loop.strategies, loop.sensing, strict)
    simulator = type(compiled.simulator)(tight)
    larger = 10.0 * track
    outcomes = simulator.simulate_lanes([track, larger, track], parameters=[None, None, {"c_sky_Ns_per_m": 9e4}])
    assert isinstance(outcomes[1], SimulationDivergedError)
    with pytest.raises(SimulationDivergedError) as raised:
        simulator.simulate(larger)
    assert outcomes[1].time_s == raised.value.time_s > 0.15
    assert not isinstance(outcomes[0], Exception) and not isinstance(outcomes[2], Exception)
    scale = float(np.max(np.abs(reference["damper_1_force_N"])))
    assert np.max(np.abs(outcomes[0]["damper_1_force_N"] - reference["damper_1_force_N"])) <= 1e-11 * scale


@needs_cxx
def test_the_indices_of_runs_in_lanes_are_those_of_single_runs():
    settings = dataclasses.replace(EXPONENTIAL, duration_s=5.0, lead_in_s=2.0)
    parameter_sets = [{"c_sky": value, "alpha": 0.2, "beta": 20.0} for value in C_SKY_NS_PER_M[:3]]
    many = evaluate_indices_many("worn", 100.0, "efc", parameter_sets, seed=4, settings=settings)
    for indices, parameters in zip(many, parameter_sets, strict=True):
        single = evaluate_indices("worn", 100.0, "efc", parameters, seed=4, settings=settings)
        assert indices.parameters == single.parameters
        for name in ("sperling", "jerk_rms_m_per_s3", "deflection_rms_mm", "track_shift_force_max_kN"):
            assert indices.index(name) == pytest.approx(single.index(name), rel=1e-10), name


@needs_cxx
def test_the_tuner_evaluates_a_large_batch_in_tasks_of_lanes_with_the_single_points_values():
    short = dataclasses.replace(EXPONENTIAL, lead_in_s=2.0)
    objective = full_vehicle_objective(
        profiles=("lm",), speeds_km_per_h=(80.0,), duration_s=5.0, seed=1, settings=short
    )
    objective = objective.prepare(SerialExecutor())
    assert points_per_task(objective, LANE_BATCH_POINTS - 1) == 1  # a small batch: one point a task (workers)
    assert points_per_task(objective, LANE_BATCH_POINTS) == LANES
    values = np.linspace(4.0e4, 1.6e5, LANE_BATCH_POINTS + 1)  # 4 tasks of 4 and one of 1
    points = [ParameterPoint(float(value), 0.2, 20.0) for value in values]
    records = Evaluator(objective, SerialExecutor()).evaluate(points)
    assert [record.point for record in records] == points
    for record, point in list(zip(records, points, strict=True))[::4]:
        assert record.ok
        assert record.L_tos == pytest.approx(objective(point).L_tos, rel=1e-10)
    assert records[-1].L_tos == objective(points[-1]).L_tos  # alone in its task: the single loop, bit for bit


@needs_cxx
@pytest.mark.parametrize("strategy", evaluation_settings.STRATEGY_ORDER)
def test_every_strategy_compiles_in_lanes_and_gives_its_single_runs_on_different_tracks(strategy):
    """The rewrites cover every construct of the seven laws' steps (a law they missed would fall back to one by
    one silently: ``compiled`` says it did not); each lane has its own track here, not a shared one."""
    damper = damper_choice.load_damper(None)
    compiled = loop_cache.compiled_condition("worn", 100.0, strategy, damper, EXPONENTIAL)
    track = conditions.condition_track_inputs(compiled.vehicle, 1, EXPONENTIAL).values[:1001]
    assert compiled.loop.lane_stepper().compiled
    scales = (1.0, 1.5, 0.5)
    lanes = compiled.simulator.simulate_lanes([scale * track for scale in scales])
    for result, scale in zip(lanes, scales, strict=True):
        single = compiled.simulator.simulate(scale * track)
        for name in compiled.loop.output_names:
            peak = max(float(np.max(np.abs(single[name]))), 1e-300)
            assert np.max(np.abs(result[name] - single[name])) <= 1e-11 * peak, name
