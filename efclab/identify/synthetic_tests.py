"""Synthetic rig tests simulated from a known damper: the shipped current-step tests and truth-recovery data.

No public current-step data exists for the shipped damper, so the step tests in ``data/mr-damper-step/`` are
generated here: the hysteresis identified from the shipped sine tests, the paper's lag G(s) (Eq. 35), the rig
moving the piston at a constant 0.1 m/s while the commanded current steps 0 -> 1 A (step-up) or 1 -> 0 A
(step-down), sampled at 2 kHz, with measurement noise. Every file says ``# synthetic: true`` and the true
values are written beside the data (``truth.json``). Regenerate with::

    python -m efclab.identify.synthetic_tests --damper HYSTERESIS.json --out data/mr-damper-step --seed 2025

where HYSTERESIS.json is a damper file whose hysteresis law is taken as the truth (the lag is the paper's).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from efclab.fileio import write_json_atomic, write_text_atomic
from efclab.identify.measurements import DamperTest, write_test_csv
from efclab.models.damper.mr_damper import CurrentLag, CurrentLaw, MRDamperModel, simulate_force

# Paper Eq. 35 (DESIGN.md): T_p1, T_p2, T_p3, T_z, tau in s.
PAPER_LAG = CurrentLag(
    pole_time_constants_s=(0.003433745, 0.0097444, 0.0097903), zero_time_constant_s=0.0079687, delay_s=0.002
)


@dataclass(frozen=True)
class StepTestDesign:
    """The simulated current-step test.

    Attributes
    ----------
    speed_m_per_s : constant piston speed during the step, m/s
    sample_rate_Hz : sampling rate, Hz
    duration_s : test length, s
    ramp_s : the speed rises from 0 with a raised cosine over this time, s
    step_time_s : when the commanded current steps, s
    start_displacement_m : piston position at t = 0, m
    force_noise_N : standard deviation of white load-cell noise, N
    displacement_noise_m : standard deviation of white displacement-sensor noise, m
    velocity_noise_m_per_s : standard deviation of white noise on the (rig-filtered) velocity, m/s
    """

    speed_m_per_s: float = 0.1
    sample_rate_Hz: float = 2000.0
    duration_s: float = 0.25
    ramp_s: float = 0.02
    step_time_s: float = 0.08
    start_displacement_m: float = -0.0125
    force_noise_N: float = 5.0
    displacement_noise_m: float = 2.0e-6
    velocity_noise_m_per_s: float = 5.0e-4

    def __post_init__(self) -> None:
        for name in ("speed_m_per_s", "sample_rate_Hz", "duration_s", "ramp_s", "step_time_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"StepTestDesign.{name} must be positive")
        if not self.ramp_s < self.step_time_s < self.duration_s:
            raise ValueError("StepTestDesign: need ramp_s < step_time_s < duration_s")
        for name in ("force_noise_N", "displacement_noise_m", "velocity_noise_m_per_s"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"StepTestDesign.{name} must be >= 0")

    def motion(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(time, displacement, velocity): a raised-cosine start then constant speed."""
        time_s = np.arange(int(round(self.duration_s * self.sample_rate_Hz)) + 1) / self.sample_rate_Hz
        ramp = np.clip(time_s / self.ramp_s, 0.0, 1.0)
        velocity = self.speed_m_per_s * 0.5 * (1.0 - np.cos(math.pi * ramp))
        # exact integral of the raised cosine, then of the constant part
        inside = self.speed_m_per_s * 0.5 * (time_s - self.ramp_s / math.pi * np.sin(math.pi * ramp))
        after = self.speed_m_per_s * (0.5 * self.ramp_s + (time_s - self.ramp_s))
        displacement = self.start_displacement_m + np.where(time_s <= self.ramp_s, inside, after)
        return time_s, displacement, velocity


def lab_model(law: CurrentLaw, lag: CurrentLag) -> MRDamperModel:
    """The lab damper (force_scale 1) of a law and a lag, for simulating rig tests."""
    return MRDamperModel(law=law, lag=lag, force_scale=1.0)


def simulate_test(
    model: MRDamperModel,
    name: str,
    time_s: np.ndarray,
    displacement_m: np.ndarray,
    velocity_m_per_s: np.ndarray,
    current_A: np.ndarray,
    rng: np.random.Generator,
    force_noise_N: float,
    displacement_noise_m: float = 0.0,
    velocity_noise_m_per_s: float = 0.0,
    substeps: int = 8,
    metadata: dict[str, str] | None = None,
) -> tuple[DamperTest, np.ndarray]:
    """Simulate a rig test on the true motion and add white noise; returns (test, noise-free force)."""
    force, _ = simulate_force(model, time_s, displacement_m, velocity_m_per_s, current_A, substeps=substeps)
    test = DamperTest(
        name=name,
        time_s=np.asarray(time_s, dtype=float),
        displacement_m=displacement_m + rng.normal(0.0, displacement_noise_m, np.size(time_s)),
        velocity_m_per_s=velocity_m_per_s + rng.normal(0.0, velocity_noise_m_per_s, np.size(time_s)),
        force_N=force + rng.normal(0.0, force_noise_N, np.size(time_s)),
        current_A=np.asarray(current_A, dtype=float),
        metadata={"synthetic": "true", **(metadata or {})},
    )
    return test, force


def step_tests(
    law: CurrentLaw, lag: CurrentLag, design: StepTestDesign, rng: np.random.Generator
) -> list[tuple[DamperTest, np.ndarray]]:
    """The step-up (0 -> 1 A) and step-down (1 -> 0 A) tests of ``design``: (test, noise-free force) each."""
    model = lab_model(law, lag)
    time_s, displacement, velocity = design.motion()
    results = []
    for name, before, after in (("step_up_0A_to_1A", 0.0, 1.0), ("step_down_1A_to_0A", 1.0, 0.0)):
        command = np.where(time_s < design.step_time_s - 1e-12, before, after)
        metadata = {
            "generator": "efclab.identify.synthetic_tests (see SOURCE.md beside this file)",
            "truth": "truth.json",
            "step_time_s": f"{design.step_time_s:g}",
            "speed_m_per_s": f"{design.speed_m_per_s:g}",
        }
        results.append(
            simulate_test(
                model,
                name,
                time_s,
                displacement,
                velocity,
                command,
                rng,
                design.force_noise_N,
                design.displacement_noise_m,
                design.velocity_noise_m_per_s,
                metadata=metadata,
            )
        )
    return results


def sine_tests(
    law: CurrentLaw,
    amplitude_m: float,
    frequency_Hz: float,
    currents_A: Sequence[float],
    cycles: float,
    sample_rate_Hz: float,
    noise_fraction: float,
    rng: np.random.Generator,
) -> list[tuple[DamperTest, np.ndarray]]:
    """Constant-current sine tests with white force noise of ``noise_fraction`` x the force's RMS."""
    model = lab_model(law, PAPER_LAG)
    time_s = np.arange(int(round(cycles * sample_rate_Hz / frequency_Hz)) + 1) / sample_rate_Hz
    omega = 2.0 * math.pi * frequency_Hz
    displacement = amplitude_m * np.sin(omega * time_s)
    velocity = amplitude_m * omega * np.cos(omega * time_s)
    results = []
    for current in currents_A:
        command = np.full(time_s.size, float(current))
        clean, _ = simulate_force(model, time_s, displacement, velocity, command, substeps=8)
        noise = noise_fraction * float(np.sqrt(np.mean(clean**2)))
        name = f"{amplitude_m * 1e3:g}mm{frequency_Hz:g}Hz{current:g}A".replace(".", "x")
        test, force = simulate_test(model, name, time_s, displacement, velocity, command, rng, noise)
        results.append((test, force))
    return results


def truth_document(law: CurrentLaw, lag: CurrentLag, design: StepTestDesign, seed: int, law_source: str) -> dict:
    model = lab_model(law, lag)
    return {
        "synthetic": True,
        "description": "true values of the simulated current-step tests beside this file",
        "seed": seed,
        "hysteresis_law_from": law_source,
        "model": model.to_json(),
        "lag_t90_s": lag.time_to_fraction_s(0.9),
        "design": dataclasses.asdict(design),
    }


SOURCE_TEXT = """# Synthetic MR damper current-step tests (simulated, not measured)

No public current-step data exists for the damper of data/mr-damper-sine/, so these two tests are
**synthetic**: simulated by `efclab.identify.synthetic_tests` (the generator is in the repository) from

- the modified Bouc–Wen hysteresis identified from the shipped sine tests (law in `truth.json`);
- the paper's current-to-force lag G(s), Eq. 35: T_p1 = 0.003433745 s, T_p2 = 0.0097444 s,
  T_p3 = 0.0097903 s, T_z = 0.0079687 s, tau = 0.002 s;
- the rig moving the piston at a constant 0.1 m/s (raised-cosine start over 20 ms) while the commanded current
  steps 0 -> 1 A (`step_up_0A_to_1A.csv`) or 1 -> 0 A (`step_down_1A_to_0A.csv`) at t = 0.08 s;
- 2 kHz sampling, white noise: force 5 N, displacement 2 um, velocity 0.5 mm/s (standard deviations).

Every file carries `# synthetic: true`. `truth.json` holds the true model, the lag's time to 90 % and the
design; the seed is {seed}. Regenerate:

    python -m efclab.identify.synthetic_tests --damper HYSTERESIS.json --out data/mr-damper-step --seed {seed}

Licence: derived from the MIT-licensed measurements of data/mr-damper-sine/ (LICENSE beside this file).
"""


def write_step_data(
    folder: str | os.PathLike[str],
    law: CurrentLaw,
    seed: int,
    law_source: str,
    lag: CurrentLag = PAPER_LAG,
    design: StepTestDesign | None = None,
    licence_from: str | os.PathLike[str] | None = None,
) -> list[Path]:
    """Write the step tests, ``truth.json`` and ``SOURCE.md`` (and a copy of the licence) into ``folder``."""
    design = design or StepTestDesign()
    folder = Path(folder)
    rng = np.random.default_rng(seed)
    written = []
    for test, _ in step_tests(law, lag, design, rng):
        written.append(write_test_csv(test, folder / f"{test.name}.csv"))
    write_json_atomic(folder / "truth.json", truth_document(law, lag, design, seed, law_source))
    write_text_atomic(folder / "SOURCE.md", SOURCE_TEXT.format(seed=seed))
    if licence_from is not None:
        write_text_atomic(folder / "LICENSE", Path(licence_from).read_text(encoding="utf-8"))
    return written


def main(argv: list[str] | None = None) -> int:
    from efclab.errors import InputError
    from efclab.models.damper.mr_damper import load_damper_file

    parser = argparse.ArgumentParser(
        prog="python -m efclab.identify.synthetic_tests", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--damper", required=True, help="damper JSON whose hysteresis law is the truth")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--seed", type=int, default=2025)
    parser.add_argument("--licence", default=None, help="licence file to copy beside the data")
    arguments = parser.parse_args(argv)
    try:
        law = load_damper_file(arguments.damper).law
        paths = write_step_data(
            arguments.out, law, arguments.seed, Path(arguments.damper).name, licence_from=arguments.licence
        )
    except InputError as error:
        print(f"synthetic: error: {error}", file=sys.stderr)
        return 2
    for path in paths:
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
