"""Full-vehicle experiments: the speed-varying closed loop, the variable delay line, the speed ramp (Fig. 12), the
delay study (Fig. 13) and the files ``efclab compare`` writes for the report."""

import dataclasses
import math

import numpy as np
import pytest

from efclab.errors import InputError
from efclab.models.damper.ideal_damper import IdealDamper
from efclab.models.track import ConstantSpeed, FadedIrregularity, HeldRamp, track_input_series
from efclab.models.vehicle.full_vehicle import build_full_vehicle
from efclab.simulate import (
    compare,
    conditions,
    evaluation_settings,
    full_vehicle_runs,
    loop_cache,
    ramp_and_delay,
    speed_varying,
)

DAMPER = IdealDamper.from_file()  # the linear-model checks need the ideal damper
SETTINGS = evaluation_settings.EvaluationSettings()
SPEED = 80.0 / 3.6


def _relative_difference(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(b)), 1e-300))


def _regular_run(settings, irregularity, duration_s, strategy="efc"):
    compiled = loop_cache.compiled_condition("lm", 80.0, strategy, DAMPER, settings)
    time = np.arange(round(duration_s / 1e-3) + 1) * 1e-3
    vehicle = compiled.vehicle
    track = track_input_series(
        vehicle.track_input_names, conditions.wheelset_distances_m(vehicle), irregularity, ConstantSpeed(SPEED), time
    )
    return compiled.simulator.simulate(track.values)


def test_speed_varying_loop_with_delay_line_equals_the_constant_speed_loop():
    """The creep damping moved into speed-carrying elements, at constant speed, and the variable delay line at tap
    0 give the constant-speed closed loop; at taps 3 and 5 (the line's end) they give the sensing chain's own 3 and
    5 ms delays (EFC, whose
    desired force the damper realises from the delayed deflection rate as well). Run in 1 s pieces."""
    irregularity = FadedIrregularity(conditions.random_track(SETTINGS.track_settings, 6, 100.0), 0.0, SPEED * 0.5)
    entry = speed_varying.speed_varying_loop("lm", "efc", DAMPER, SETTINGS, 80.0, maximum_delay_steps=5)
    profile = HeldRamp(SPEED, SPEED, 1.0, 1.0)
    names = (evaluation_settings.FRONT_FLOOR_ACCELERATION, "damper_1_force_N", "damper_2_force_N")
    delays = ((0, SETTINGS), (3, evaluation_settings.EvaluationSettings(delay_s=0.003)))
    for delay_steps, settings in (*delays, (5, evaluation_settings.EvaluationSettings(delay_s=0.005))):
        piecewise = speed_varying.simulate_speed_profile(
            entry, irregularity, profile, 3.0, names, SETTINGS, piece_s=1.0, delay_steps=delay_steps
        )
        plain = _regular_run(settings, irregularity, 3.0)
        for name in names:
            assert _relative_difference(piecewise[name], plain[name]) < 1e-10, (delay_steps, name)
    with pytest.raises(InputError):
        speed_varying.simulate_speed_profile(entry, irregularity, profile, 1.0, names, SETTINGS, delay_steps=6)


def test_held_ramp_distance_is_the_integral_of_its_speed():
    profile = HeldRamp(10.0, 30.0, 5.0, 20.0)
    time = np.linspace(0.0, 40.0, 400001)
    speed = profile.speed_m_per_s(time)
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(time))])
    np.testing.assert_allclose(profile.distance_m(time), integral, rtol=0, atol=1e-6)
    assert profile.speed_m_per_s(np.array([4.0, 15.0, 30.0])) == pytest.approx([10.0, 20.0, 30.0])


DELAY_STUDY = ramp_and_delay.DelayStudySettings(
    profile="lm", delays_ms=(0.0, 5.0), speed_ranges_km_per_h=((80.0, 80.0),), sweep_s=2.0, hold_s=1.0, fade_in_s=0.5
)


@pytest.fixture(scope="module")
def delay_frame():
    return ramp_and_delay.delay_study(["efc"], DELAY_STUDY, DAMPER, SETTINGS, seed=0)


def test_delay_study_zero_delay_equals_the_plain_evaluation(delay_frame):
    """A 'sweep' from 80 to 80 km/h: the study's RMS acceleration at 0 and 5 ms equals that of the plain
    constant-speed closed loop without and with the sensing chain's 5 ms delay, on the same sinusoid."""
    irregularity = ramp_and_delay.sinusoid_track(10.0, 0.004, SPEED * DELAY_STUDY.fade_in_s)
    duration = DELAY_STUDY.hold_s + DELAY_STUDY.sweep_s
    assert list(delay_frame.columns) == ["strategy", "speed_range_km_per_h", "delay_ms", "acceleration_rms_m_per_s2"]
    for delay_ms, settings in ((0.0, SETTINGS), (5.0, evaluation_settings.EvaluationSettings(delay_s=0.005))):
        result = _regular_run(settings, irregularity, duration)
        sweep = result.time_s >= DELAY_STUDY.hold_s - 1e-9
        expected = math.sqrt(np.mean(result[evaluation_settings.FRONT_FLOOR_ACCELERATION][sweep] ** 2))
        value = float(delay_frame.loc[delay_frame["delay_ms"] == delay_ms, "acceleration_rms_m_per_s2"].iloc[0])
        assert value == pytest.approx(expected, rel=1e-10)
    values = delay_frame["acceleration_rms_m_per_s2"].to_numpy()
    assert abs(values[1] / values[0] - 1.0) > 1e-4  # the delay changes the response


RAMP = ramp_and_delay.SpeedRampSettings(
    profile="lm",
    start_speed_km_per_h=60.0,
    end_speed_km_per_h=80.0,
    paper_ramp_s=80.0,  # 20 s from 60 to 80 km/h
    hold_s=6.0,
    window_s=2.0,
    step_s=2.0,
    fade_in_s=2.0,
)


@pytest.fixture(scope="module")
def ramp_frame():
    return ramp_and_delay.speed_ramp(["soft"], RAMP, DAMPER, SETTINGS, seed=0)


def test_speed_ramp_follows_the_quasi_steady_response(ramp_frame):
    """Soft on a slow ramp (60 -> 80 km/h over 20 s, 10 m sinusoid, 1.7-2.2 Hz): each window's RMS front-floor
    acceleration and yaw envelope are those of the steady response at the window's speed (linear model with the
    Maxwell damper at that speed's creep damping), within the error of a slowly changing frequency."""
    assert set(ramp_frame.columns) >= {
        "strategy",
        "speed_km_per_h",
        "acceleration_rms_m_per_s2",
        "yaw_envelope_rad_per_s2",
        "roll_envelope_rad_per_s2",
    }
    speeds = ramp_frame["speed_km_per_h"].to_numpy()
    assert np.all(np.diff(speeds) > 0) and 60.0 < speeds[0] < speeds[-1] < 80.0
    spring = DAMPER.series_stiffness_N_per_m
    for _, row in ramp_frame.iloc[1::3].iterrows():
        speed = row["speed_km_per_h"] / 3.6
        vehicle = build_full_vehicle(profile="lm", speed_m_per_s=speed)
        frequency = speed / RAMP.wavelength_m
        omega = 2 * np.pi * frequency
        impedance = 1j * omega * 45e3 * spring / (spring + 1j * omega * 45e3)
        rows = vehicle.damper_deflection
        dynamic = vehicle.stiffness - omega**2 * vehicle.mass + 1j * omega * vehicle.damping + impedance * rows.T @ rows
        receptance = np.linalg.solve(dynamic, vehicle.track_stiffness + 1j * omega * vehicle.track_damping)
        kinds = np.array([name.startswith("cross_level") for name in vehicle.track_input_names])
        inputs = np.where(kinds, 0.0, RAMP.amplitude_m) * np.exp(-1j * omega * np.asarray(vehicle.track_input_delays_s))
        floor = omega**2 * abs(vehicle.outputs["front_floor_lateral_m"].ravel() @ receptance @ inputs)
        yaw = omega**2 * abs(receptance[vehicle.coordinate("carbody_yaw_rad")] @ inputs)
        assert row["acceleration_rms_m_per_s2"] == pytest.approx(floor / math.sqrt(2), rel=0.03)
        assert row["yaw_envelope_rad_per_s2"] == pytest.approx(yaw, rel=0.03)


@pytest.mark.slow
def test_documented_findings_of_the_index_table():
    """docs/evaluation.md's robust findings on the default (MR) damper, on seed 0 of the full table, in every
    condition: EFC has the lowest jerk of the paper's strategies (soft included) and a better Sperling index than
    soft; ADD or SH-ADD has the best Sperling index; hard or SH the lowest deflection; hard is worse than soft in
    Sperling (the locked MR damper)."""
    table = full_vehicle_runs.evaluate_conditions(seed=0)
    paper = ("soft", "hard", "sh", "add", "shadd", "efc")
    for profile, speed in evaluation_settings.PAPER_CONDITIONS:
        rows = {name: table.find(profile, speed, name) for name in evaluation_settings.STRATEGY_ORDER}
        jerk = {name: row.jerk_rms_m_per_s3 for name, row in rows.items()}
        deflection = {name: row.deflection_rms_mm for name, row in rows.items()}
        sperling = {name: row.sperling for name, row in rows.items()}
        assert min(paper, key=jerk.get) == "efc"
        assert sperling["efc"] < sperling["soft"] < sperling["hard"]
        assert min(sperling, key=sperling.get) in ("shadd", "add")
        assert min(deflection, key=deflection.get) in ("hard", "sh")


def test_compare_files_are_what_the_report_reads(tmp_path, ramp_frame, delay_frame):
    """The compare/*.csv files load with the report's own reader (the contract of its docstring), PNGs beside."""
    from efclab.reports.sections.compare import load_compare

    settings = compare.CompareSettings(
        conditions=(("lm", 80.0),),
        strategies=("soft", "efc"),
        seed=0,
        evaluation=evaluation_settings.EvaluationSettings(duration_s=5.0, lead_in_s=5.0),
        signals=compare.SignalSettings(),
        ramp=None,
        delay=None,
    )
    result = compare.run_compare(settings, DAMPER)
    result = compare.CompareResult(
        result.table, result.moving_sperling, result.spectra, result.time_histories, ramp_frame, delay_frame
    )
    written = compare.write_compare(result, tmp_path / "compare")
    assert {path.name for path in written} >= {"indices.csv", "delay.csv", "speed_ramp.csv", "indices.png"}
    data = load_compare(tmp_path)
    indices = data.content["indices"]
    assert list(indices["strategy"]) == ["soft", "efc"]
    efc = result.table.find("lm", 80.0, "efc")
    assert float(indices["sperling"].iloc[1]) == pytest.approx(efc.sperling, rel=1e-9)
    moving = data.content["moving_sperling"]
    assert moving["time_s"].max() <= 5.0 - 2.0 + 1e-9  # 4 s windows centred inside the 5 s record
    assert data.content["spectra"]["frequency_Hz"].max() <= 10.0
    assert data.content["speed_ramp"] is not None and data.content["delay"] is not None


def test_seed_table_means_and_rankings_count_each_run(tmp_path):
    """indices_mean.csv and rankings.csv from a hand-made seed table: means, sample standard deviations and the
    change of the means against soft as in Tables 2-4; per run (seed x condition) one winner per criterion, PDD
    left out of the paper's criteria."""
    import pandas

    rows = []
    values = {  # (seed, strategy) -> sperling, jerk, deflection, force
        (0, "soft"): (2.0, 3.0, 4.0, 10.0),
        (0, "sh"): (1.8, 5.0, 2.0, 11.0),
        (0, "pdd"): (1.7, 2.0, 6.0, 12.0),
        (0, "efc"): (1.9, 4.0, 5.0, 9.0),
        (1, "soft"): (2.2, 3.2, 4.2, 10.5),
        (1, "sh"): (2.3, 5.1, 2.1, 11.5),
        (1, "pdd"): (2.4, 2.2, 6.2, 12.5),
        (1, "efc"): (2.1, 4.2, 5.2, 9.5),
    }
    for (seed, strategy), (sperling, jerk, deflection, force) in values.items():
        rows.append(
            {
                "seed": seed,
                "profile": "lm",
                "speed_km_per_h": 80.0,
                "strategy": strategy,
                "sperling": sperling,
                "jerk_rms_m_per_s3": jerk,
                "deflection_rms_mm": deflection,
                "track_shift_force_max_kN": force,
            }
        )
    frame = pandas.DataFrame(rows)
    means = compare.seed_means(frame).set_index("strategy")
    assert means.loc["soft", "sperling"] == pytest.approx(2.1)
    assert means.loc["efc", "sperling"] == pytest.approx(2.0)
    assert means.loc["efc", "sperling_std"] == pytest.approx(math.sqrt(0.02))
    assert means.loc["efc", "sperling_change_percent"] == pytest.approx(100 * 0.1 / 2.1)
    assert means.loc["soft", "deflection_rms_mm_change_percent"] == pytest.approx(0.0)
    assert int(means.loc["efc", "seeds"]) == 2
    rankings = compare.seed_rankings(frame)

    def count(criterion, strategy):
        selected = rankings[(rankings["criterion"] == criterion) & (rankings["strategy"] == strategy)]
        return int(selected["runs"].sum())

    assert count("lowest sperling", "pdd") == 1 and count("lowest sperling", "efc") == 1
    assert count("lowest sperling, paper's strategies", "sh") == 1
    assert count("lowest sperling, paper's strategies", "efc") == 1
    assert count("lowest jerk_rms_m_per_s3", "pdd") == 2
    assert count("lowest jerk_rms_m_per_s3, paper's semi-active", "efc") == 2
    assert count("highest deflection_rms_mm, paper's strategies", "efc") == 2
    assert set(rankings["of_runs"]) == {2}
    result = compare.CompareResult(full_vehicle_runs.IndexTable(()), None, None, None, None, None, seed_table=frame)
    written = compare.write_compare(result, tmp_path, figures=False)
    assert {path.name for path in written} == {
        "indices.csv",
        "indices_by_seed.csv",
        "indices_mean.csv",
        "rankings.csv",
        "paired_differences.csv",
        "condition_rankings.csv",
    }


def test_the_seed_table_on_a_pool_is_the_serial_table_row_for_row():
    """Rows computed in worker processes come back in the serial order, with the same numbers (a tuned
    controller's rows included)."""
    from efclab.parallel import open_executor
    from efclab.simulate.tuned_controllers import TunedController

    settings = dataclasses.replace(SETTINGS, duration_s=5.0, lead_in_s=0.5, fade_in_s=0.5)
    damper = DAMPER
    conditions = (("worn", 100.0),)
    efc = (("c_sky_Ns_per_m", 8.0e4), ("fractional_order", 0.2), ("beta_s_per_m", 300.0))
    controller = TunedController("tuned", (*efc, ("isolation_stiffness_N_per_m", 3.8e5)))
    arguments = (conditions, ("soft", "sh"), (0, 3), damper, settings)
    serial = compare.seed_table(*arguments, controllers=(controller,))
    with open_executor(2) as executor:
        pooled = compare.seed_table(*arguments, controllers=(controller,), executor=executor)
    assert len(serial) == 2 * 3
    assert list(serial["strategy"]) == list(pooled["strategy"])
    assert serial.equals(pooled)


def test_the_seed_table_takes_the_rows_it_is_given_and_runs_the_others():
    """compare hands the seed table its own table's rows on its seed: they are the seed's rows (same runs), not
    run again; a given seed of the wrong length is refused."""
    settings = dataclasses.replace(SETTINGS, duration_s=5.0, lead_in_s=0.5, fade_in_s=0.5)
    arguments = ((("lm", 80.0),), ("soft", "hard"), (0, 2), DAMPER, settings)
    computed = compare.seed_table(*arguments)
    rows = [compare.run_evaluation("lm", 80.0, name, None, 0, DAMPER, settings).indices for name in ("soft", "hard")]
    assert compare.seed_table(*arguments, known={0: rows}).equals(computed)
    marked = [dataclasses.replace(row, sperling=-1.0) for row in rows]  # recognisable: no run gives it
    frame = compare.seed_table(*arguments, known={0: marked})
    assert list(frame["sperling"][frame["seed"] == 0]) == [-1.0, -1.0]
    assert (
        frame[frame["seed"] == 2].reset_index(drop=True).equals(computed[computed["seed"] == 2].reset_index(drop=True))
    )
    with pytest.raises(ValueError, match="known rows"):
        compare.seed_table(*arguments, known={0: rows[:1]})


def test_runs_on_one_speed_profile_share_its_track_inputs_read_only():
    """The delay study's runs and strategies ride one sinusoid at one speed profile: its inputs are made once per
    process, equal to a fresh synthesis, and cannot be changed by a run."""
    vehicle = conditions.condition_vehicle("lm", 80.0)
    names = tuple(vehicle.track_input_names)
    distances = tuple(float(d) for d in conditions.wheelset_distances_m(vehicle))
    profile = HeldRamp(SPEED, SPEED + 2.0, 1.0, 2.0)
    track = ramp_and_delay.sinusoid_track(10.0, 0.004, SPEED * 0.5)
    shared = speed_varying._shared_track(names, distances, track, profile, 3000, 1e-3)
    assert speed_varying._shared_track(names, distances, track, profile, 3000, 1e-3) is shared
    fresh = track_input_series(names, distances, track, profile, np.arange(3001) * 1e-3)
    np.testing.assert_array_equal(shared.values, fresh.values)
    np.testing.assert_array_equal(shared.rates, fresh.rates)
    with pytest.raises(ValueError):
        shared.values[0, 0] = 1.0
