"""CLI verbs of the models subpackage: ``efclab modes`` (modal analysis of the full-vehicle lateral model)."""

from __future__ import annotations

import argparse
import json
import math
import sys

from efclab.errors import check_range

# The linear critical-speed search ends at 400 km/h. Damping beyond 100 times the hard MR setting (about 1e5 N*s/m)
# makes the secondary suspension rigid: the eigenproblem loses the modes the labels need.
MAXIMUM_SPEED_KM_PER_H = 400.0
# The creep damping 2 f22 / v overflows as v -> 0 (a standing vehicle has no creep forces to speak of).
MINIMUM_SPEED_KM_PER_H = 1.0
MAXIMUM_DAMPING_NS_PER_M = 1.0e7


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "modes",
        help="eigenfrequencies, damping ratios and labels of the full-vehicle lateral model",
        description="Modal analysis of the full-vehicle lateral model with a linear secondary damper (soft setting).",
    )
    parser.add_argument("--profile", default="lm", help="wheel profile: lm (new LM, conicity 0.1) or worn (0.39)")
    parser.add_argument("--speed", type=float, default=80.0, metavar="KMH", help="running speed, km/h (default 80)")
    parser.add_argument(
        "--damping",
        type=float,
        default=None,
        metavar="NS_PER_M",
        help="linear damping of each controllable damper, N*s/m per bogie (default: the soft setting; 0: none)",
    )
    parser.add_argument("--parameters", default=None, metavar="TOML", help="vehicle parameter file (default: shipped)")
    parser.add_argument("--critical-speed", action="store_true", help="also compute the linear critical speed")
    parser.add_argument("--json", action="store_true", help='print JSON {"modes": [...]} instead of a table')
    parser.set_defaults(handler=run_modes)


def run_modes(arguments: argparse.Namespace) -> int:
    from efclab.models.vehicle.full_vehicle import build_full_vehicle, default_parameters, read_full_vehicle_parameters
    from efclab.models.vehicle.modal import critical_speed_m_per_s, vehicle_modes

    check_range(arguments.speed, "--speed", MINIMUM_SPEED_KM_PER_H, MAXIMUM_SPEED_KM_PER_H, "km/h")
    if arguments.damping is not None:
        check_range(arguments.damping, "--damping", 0.0, MAXIMUM_DAMPING_NS_PER_M, "N*s/m")
    parameters = read_full_vehicle_parameters(arguments.parameters) if arguments.parameters else default_parameters()
    vehicle = build_full_vehicle(parameters, arguments.profile, arguments.speed / 3.6)
    damping = (
        arguments.damping
        if arguments.damping is not None
        else parameters.controlled_damper.soft_equivalent_damping_Ns_per_m
    )
    modes = vehicle_modes(vehicle, damping)
    payload: dict[str, object] = {
        "profile": arguments.profile,
        "speed_km_per_h": arguments.speed,
        "secondary_damping_Ns_per_m": damping,
        "modes": [mode.as_dict() for mode in modes],
    }
    if arguments.critical_speed:
        critical = critical_speed_m_per_s(arguments.profile, parameters, damping)
        payload["critical_speed_km_per_h"] = critical * 3.6 if math.isfinite(critical) else None
    if arguments.json:
        json.dump(payload, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    print(
        f"full-vehicle lateral model, profile {arguments.profile}, {arguments.speed:g} km/h, "
        f"secondary damping {damping:g} N*s/m per bogie"
    )
    print(f"{'label':28s} {'frequency_Hz':>12s} {'damping_ratio':>13s} {'damped_Hz':>10s}")
    overdamped = 0
    for mode in modes:
        if not mode.oscillatory:
            overdamped += 1
            continue
        print(f"{mode.label:28s} {mode.frequency_Hz:12.3f} {mode.damping_ratio:13.3f} {mode.damped_frequency_Hz:10.3f}")
    print(f"({overdamped} real eigenvalues not listed; --json lists every mode)")
    unstable = [mode.label for mode in modes if mode.damping_ratio < 0]
    if unstable:
        print(f"unstable: {', '.join(sorted(set(unstable)))} (negative damping ratio)")
    if arguments.critical_speed:
        critical = payload["critical_speed_km_per_h"]
        print("critical speed: " + (f"{critical:.1f} km/h" if critical is not None else "above 400 km/h"))
    return 0
