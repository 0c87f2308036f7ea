"""The ``ride`` verb: the Sperling index, overall and per segment, of a measured acceleration record."""

from __future__ import annotations

import argparse

# Units check of `ride`: a carbody's RMS acceleration stays well under 1 m/s^2 in service (the paper's runs:
# 0.1-0.3 m/s^2; a Sperling index of 4.5, "dangerous", is about 1.6 m/s^2 RMS at 1 Hz). 5 m/s^2 RMS, half a g
# sustained, is beyond any carbody; a record in mm/s^2 is a thousand times its value in m/s^2.
MAXIMUM_CARBODY_RMS_M_PER_S2 = 5.0


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "ride",
        help="Sperling index (GB/T 5599-2019, frequency domain) of a measured acceleration CSV",
        description=(
            "Sperling index, overall and per segment, of an acceleration record: a CSV with a time_s column (s) "
            "and accelerations in m/s^2."
        ),
    )
    parser.add_argument("csv", metavar="ACCEL.csv", help="CSV file with time_s and acceleration columns (m/s^2)")
    parser.add_argument("--column", help="acceleration column (needed when the file has more than one)")
    parser.add_argument("--direction", choices=("lateral", "vertical"), default="lateral", help="weighting")
    parser.add_argument(
        "--segment", type=float, default=5.0, metavar="SECONDS", help="segment length in s (default 5, GB/T 5599-2019)"
    )
    parser.add_argument("--window", choices=("rect", "hann"), default="rect", help="FFT window (default rect)")
    parser.add_argument(
        "--combine",
        choices=("mean", "energy", "max"),
        default="mean",
        help="how segments make the overall value (default mean of the segment indices)",
    )
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.set_defaults(handler=run_ride)


def ride_payload(result, record) -> dict:
    """The JSON form of a Sperling result of a record."""
    settings = result.settings
    return {
        "sperling": result.sperling,
        "segments": [float(value) for value in result.segment_sperling],
        "segment_start_s": [float(value) for value in result.segment_start_s + record.time_s[0]],
        "direction": settings.direction,
        "segment_s": result.segment_duration_s,
        "window": settings.window,
        "combine": settings.combine,
        "sample_rate_Hz": result.sample_rate_Hz,
        "column": record.column,
        "file": str(record.path),
        "unused_samples": result.unused_samples,
    }


def format_table(result, record) -> str:
    """A short human-readable table of the per-segment and overall index."""
    settings = result.settings
    lines = [
        f"{record.path}: {settings.direction} Sperling index (GB/T 5599-2019, frequency domain)",
        f"column {record.column}, {result.sample_rate_Hz:.6g} Hz, segments of {result.segment_duration_s:g} s, "
        f"{settings.window} window",
        "",
        f"{'segment':>7}  {'start_s':>9}  {'end_s':>9}  {'sperling':>8}",
    ]
    for number, (start, value) in enumerate(zip(result.segment_start_s, result.segment_sperling, strict=True), 1):
        start_s = start + record.time_s[0]
        lines.append(f"{number:>7}  {start_s:>9.2f}  {start_s + result.segment_duration_s:>9.2f}  {value:>8.3f}")
    lines.append("")
    lines.append(f"overall ({settings.combine} of {result.segment_sperling.size} segments): {result.sperling:.3f}")
    if result.unused_samples:
        lines.append(f"({result.unused_samples} trailing samples shorter than a segment not evaluated)")
    return "\n".join(lines)


def run_ride(arguments: argparse.Namespace) -> int:
    import numpy as np

    from efclab.errors import InputError
    from efclab.fileio import json_text
    from efclab.metrics.record import read_acceleration_csv
    from efclab.metrics.sperling import SperlingSettings, sperling_index

    settings = SperlingSettings(
        direction=arguments.direction, segment_s=arguments.segment, window=arguments.window, combine=arguments.combine
    )
    record = read_acceleration_csv(arguments.csv, arguments.column)
    rms = float(np.sqrt(np.mean(np.square(record.acceleration_m_per_s2 - np.mean(record.acceleration_m_per_s2)))))
    if rms > MAXIMUM_CARBODY_RMS_M_PER_S2:
        raise InputError(
            f"{record.path}: column '{record.column}': RMS acceleration {rms:.4g} m/s^2 is implausible for a carbody "
            f"(at most {MAXIMUM_CARBODY_RMS_M_PER_S2:g} m/s^2; mm/s^2 or cm/s^2 in an m/s^2 column?)"
        )
    try:
        result = sperling_index(record.acceleration_m_per_s2, record.sample_rate_Hz, settings)
    except InputError as error:
        raise InputError(f"{record.path}: column '{record.column}': {error}") from None
    if arguments.json:
        print(json_text(ride_payload(result, record)))
    else:
        print(format_table(result, record))
    return 0
