"""The multi-index track calibration recovers a known amplitude and shape, within its budget, from a stand-in
for the simulations whose indices depend on the track in a known way (the real runs are minutes each)."""

import math

import numpy as np
import pytest

from efclab.errors import InputError
from efclab.models.damper.ideal_damper import IdealDamper
from efclab.simulate import track_calibration
from efclab.simulate.evaluation_settings import EvaluationSettings

DAMPER = IdealDamper(20e6, 25 * math.pi, 1e3, 1e5)  # any DamperModel: the stand-in ignores it
TRUTH = {"amplitude": 2.6, "cutoff": 0.45, "roll_off": 0.05}


def _stand_in(profile, speed_km_per_h, seed, damper, settings):
    """Soft's indices as smooth power laws of the track's amplitude a and shape (Omega_c, Omega_r), per condition."""
    track = settings.track_settings
    a, cutoff, roll_off = track.amplitude_factor, track.cutoff_wavenumber_rad_per_m, track.roll_off_wavenumber_rad_per_m
    scale = (1.0 if profile == "lm" else 1.1) * (speed_km_per_h / 80.0)
    noise = 1.0 + 0.002 * math.sin(seed + 1.0)  # seeds scatter a little; the same seeds for every point
    sperling = 1.2 * scale * a**0.3 * cutoff**0.08 * noise
    deflection = 2.0 * scale * a * roll_off**-0.25 * cutoff**-0.1 * noise
    jerk = 3.0 * scale * a * cutoff**0.6 * noise
    return (sperling, deflection, jerk)


def _targets():
    """The 'paper' values: the stand-in at the true track, seed-averaged over seeds 0-3."""
    settings = EvaluationSettings(
        track=track_calibration.TrackSettings(
            amplitude_factor=TRUTH["amplitude"],
            cutoff_wavenumber_rad_per_m=TRUTH["cutoff"],
            roll_off_wavenumber_rad_per_m=TRUTH["roll_off"],
        )
    )
    return {
        condition: tuple(np.mean([_stand_in(*condition, seed, None, settings) for seed in range(4)], axis=0))
        for condition in track_calibration.PAPER_SOFT_INDICES
    }


def test_known_amplitude_and_shape_are_recovered_within_the_budget(monkeypatch):
    monkeypatch.setattr(track_calibration, "_soft_condition", _stand_in)
    monkeypatch.setattr(track_calibration, "PAPER_SOFT_INDICES", _targets())
    result = track_calibration.calibrate_soft_indices(seeds=range(4), damper=DAMPER, budget=60)
    assert result.evaluations <= 60
    assert result.after.amplitude_factor == pytest.approx(TRUTH["amplitude"], rel=0.02)
    assert result.after.cutoff_wavenumber_rad_per_m == pytest.approx(TRUTH["cutoff"], rel=0.02)
    assert result.after.roll_off_wavenumber_rad_per_m == pytest.approx(TRUTH["roll_off"], rel=0.05)
    assert result.cost_after < 1e-5 < result.cost_before
    rows = result.rows()
    assert len(rows) == 12 and all(abs(row["error_after_percent"]) < 0.5 for row in rows)


def test_the_budget_is_hard_and_the_best_point_seen_is_returned(monkeypatch):
    monkeypatch.setattr(track_calibration, "_soft_condition", _stand_in)
    monkeypatch.setattr(track_calibration, "PAPER_SOFT_INDICES", _targets())
    result = track_calibration.calibrate_soft_indices(seeds=range(2), damper=DAMPER, budget=5)
    assert result.evaluations <= 5 and result.stop_reason == "budget"
    assert result.cost_after <= result.cost_before


def test_bad_requests_are_input_errors():
    with pytest.raises(InputError, match="budget"):
        track_calibration.calibrate_soft_indices(seeds=range(2), damper=DAMPER, budget=1)
    with pytest.raises(InputError, match="no paper soft values"):
        track_calibration.calibrate_soft_indices(damper=DAMPER, conditions=(("lm", 60.0),))
