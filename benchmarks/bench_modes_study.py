"""The kinematic-mode study (docs/full_vehicle.md): which defensible primary and contact values move the bogie
kinematic mode and the front-floor spectrum peak toward the paper's 1 Hz (new LM) / 2 Hz (worn LM), with the
three carbody modes within 10 % of 0.50 / 0.85 / 1.42 Hz.

Varied (the paper gives none of them): the primary longitudinal half-spacing d (shipped inboard 0.65 m; outboard
axleboxes of metro bogies sit near +-1.0 m), which sets the primary yaw stiffness 2 k_x d^2 per wheelset with
Table 1's k_x; a creep reduction factor kappa on Kalker's f11 and f22 (0.5-1 is usual for real, contaminated or
worn surfaces); and, outside the defensible range for comparison, k_x itself. For each set: the bogie kinematic
mode (frequency, damping ratio), the three carbody modes, the front-floor lateral acceleration PSD peak on the
German low spectrum with the soft equivalent damping (linear model, efclab.models.vehicle.modal), at 80 and
100 km/h, and the worn wheel's linear critical speed.

    python benchmarks/bench_modes_study.py [--smallest]

Prints a Markdown table; the shape, not the amplitude, of the spectrum matters here, so the calibration factor
of the track is left out. Measures nothing about time; prints the CPU time it took with the load.
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import time

import numpy as np

from efclab.models.track import spectrum
from efclab.models.vehicle.full_vehicle import build_full_vehicle, default_parameters
from efclab.models.vehicle.modal import (
    bogie_kinematic_mode,
    carbody_modes,
    critical_speed_m_per_s,
    track_acceleration_psd,
    vehicle_modes,
)

CARBODY_TARGETS_HZ = {"carbody_lower_sway": 0.50, "carbody_yaw": 0.85, "carbody_upper_sway": 1.42}
PAPER_PEAK_HZ = {"lm": 1.0, "worn": 2.0}
FREQUENCIES_HZ = np.linspace(0.3, 8.0, 1541)  # 5 mHz steps


def parameters_for(half_spacing_m: float, creep_factor: float, longitudinal_factor: float = 1.0):
    base = default_parameters()
    contact = base.contact
    parameters = base.replace(
        "primary",
        lateral_half_spacing_m=half_spacing_m,
        longitudinal_stiffness_N_per_m=base.primary.longitudinal_stiffness_N_per_m * longitudinal_factor,
    )
    return parameters.replace(
        "contact",
        longitudinal_creep_coefficient_N=contact.longitudinal_creep_coefficient_N * creep_factor,
        lateral_creep_coefficient_N=contact.lateral_creep_coefficient_N * creep_factor,
    )


def study_row(half_spacing_m: float, creep_factor: float, longitudinal_factor: float, speeds_km_per_h, critical):
    parameters = parameters_for(half_spacing_m, creep_factor, longitudinal_factor)
    track = spectrum("german_low")
    row = {
        "d_m": half_spacing_m,
        "kappa": creep_factor,
        "k_x_factor": longitudinal_factor,
        "yaw_stiffness_MNm_per_rad": 2 * parameters.primary.longitudinal_stiffness_N_per_m * half_spacing_m**2 / 1e6,
    }
    worst_carbody = 0.0
    for profile in ("lm", "worn"):
        for speed in speeds_km_per_h:
            vehicle = build_full_vehicle(parameters, profile, speed / 3.6)
            modes = vehicle_modes(vehicle)
            kinematic = bogie_kinematic_mode(modes)
            carbody = carbody_modes(modes)
            for label, target in CARBODY_TARGETS_HZ.items():
                if label in carbody:
                    worst_carbody = max(worst_carbody, abs(carbody[label].frequency_Hz / target - 1.0))
                else:
                    worst_carbody = math.inf
            psd = track_acceleration_psd(vehicle, vehicle.outputs["front_floor_lateral_m"], track, FREQUENCIES_HZ)
            key = f"{profile}_{speed:g}"
            row[f"kinematic_{key}"] = (kinematic.frequency_Hz, kinematic.damping_ratio) if kinematic else None
            row[f"peak_{key}"] = float(FREQUENCIES_HZ[int(np.argmax(psd))])
    row["carbody_worst_percent"] = 100.0 * worst_carbody
    if critical:
        row["worn_critical_km_per_h"] = 3.6 * critical_speed_m_per_s("worn", parameters)
    return row


def _cell(value) -> str:
    if value is None:
        return "–"
    if isinstance(value, tuple):
        return f"{value[0]:.2f} ({value[1]:.2f})"
    return f"{value:.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smallest", action="store_true", help="one set, one speed (for the test run)")
    arguments = parser.parse_args()
    started_cpu, started_wall = time.process_time(), time.perf_counter()
    if arguments.smallest:
        sets, speeds, critical = [(1.0, 0.75, 1.0)], (80.0,), False
    else:
        defensible = list(itertools.product((0.65, 0.8, 1.0), (1.0, 0.75, 0.6, 0.5), (1.0,)))
        outside = [(0.65, 1.0, 5.0), (1.0, 0.5, 5.0), (0.65, 0.3, 1.0), (1.0, 0.3, 1.0)]
        sets, speeds, critical = defensible + outside, (80.0, 100.0), True
    rows = [study_row(*values, speeds, critical) for values in sets]
    keys = [f"{profile}_{speed:g}" for profile in ("lm", "worn") for speed in speeds]
    header = ["d / m", "κ", "k_x ×", "2k_x d² / MN m rad⁻¹"]
    header += [f"kinematic {key} / Hz (ζ)" for key in keys] + [f"floor peak {key} / Hz" for key in keys]
    header += ["carbody modes, worst / %"] + (["worn critical / km/h"] if critical else [])
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for row in rows:
        cells = [f"{row['d_m']:.2f}", f"{row['kappa']:.2f}", f"{row['k_x_factor']:g}"]
        cells.append(f"{row['yaw_stiffness_MNm_per_rad']:.1f}")
        cells += [_cell(row[f"kinematic_{key}"]) for key in keys] + [_cell(row[f"peak_{key}"]) for key in keys]
        cells.append(f"{row['carbody_worst_percent']:.1f}")
        if critical:
            cells.append(f"{row['worn_critical_km_per_h']:.0f}")
        print("| " + " | ".join(cells) + " |")
    load = os.getloadavg()[0]
    print(
        f"\n{len(rows)} sets; CPU {time.process_time() - started_cpu:.1f} s, wall "
        f"{time.perf_counter() - started_wall:.1f} s, load average {load:.1f}"
    )


if __name__ == "__main__":
    main()
