"""The rig run's report page: latency histogram, deadline misses over time, indices against the offline run."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np


def write_rig_page(report: dict[str, Any], path: str | os.PathLike[str]) -> Path:
    """Draw the page of a rig report (:func:`efclab.rig.plant.run_rig`) into ``path`` (PNG or PDF), atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from efclab.fileio import atomic_path

    path = Path(path)
    figure, (latency, misses, indices) = plt.subplots(1, 3, figsize=(15, 4.2))
    histogram = report["latency_histogram_ms"]
    if histogram["counts"]:
        edges = np.asarray(histogram["edges_ms"])
        latency.bar(edges, histogram["counts"], width=np.diff(np.append(edges, edges[-1] + 0.01)), align="edge")
        latency.set_yscale("log")
    summary = report["latency"]
    latency.set_title(
        f"round trip: p50 {summary['p50_ms']:.3f}, p99 {summary['p99_ms']:.3f}, max {summary['max_ms']:.2f} ms"
    )
    latency.set_xlabel("round-trip latency / ms (last bin: >= 2 ms)")
    latency.set_ylabel("replies")
    dt = report["control_step_s"]
    steps = report["counters"]["steps"]
    missed = np.asarray(report["deadline_miss_steps"], dtype=float)
    bins = np.arange(0.0, steps * dt + 1.0, 1.0)
    counts, _ = np.histogram(missed * dt, bins=bins)
    misses.step(bins[:-1], counts, where="post")
    misses.set_title(f"deadline misses ({report['mode']}): {report['counters']['deadline_misses']} of {steps}")
    misses.set_xlabel("simulated time / s")
    misses.set_ylabel("misses per second of simulated time")
    names = list(report["indices"])
    positions = np.arange(len(names))
    indices.bar(positions - 0.2, [report["indices"][name] for name in names], 0.4, label="rig")
    if "offline_indices" in report:
        indices.bar(positions + 0.2, [report["offline_indices"][name] for name in names], 0.4, label="offline")
    indices.set_xticks(positions, ["Sperling\n/ 1", "jerk RMS\n/ m/s^3", "deflection RMS\n/ mm", "max ΣY\n/ kN"])
    indices.set_title(f"indices: {report['strategy']}, {report['profile']} {report['speed_km_per_h']:g} km/h")
    indices.legend()
    figure.tight_layout()
    with atomic_path(path) as staged:
        figure.savefig(staged, format=path.suffix.lstrip(".") or "png", dpi=110)
    plt.close(figure)
    return path
