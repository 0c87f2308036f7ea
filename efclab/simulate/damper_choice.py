"""Which damper a full-vehicle evaluation uses: the shipped identified MR damper by default, or a user's file (.json MR
damper, .toml ideal damper), and its stiffness for the substep rule.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from efclab.errors import InputError
from efclab.models.damper.base import DamperModel

# The damper of the evaluations when none is given: "mr", the shipped identified MR damper
# (data/damper/mr_damper.json, docs/identify.md). "ideal" (data/damper/ideal_damper.toml) stays available as a file
# (`--damper data/damper/ideal_damper.toml`). The track is calibrated with the default damper: when the default or
# its file changes, rerun the refresh of docs/evaluation.md (`efclab calibrate-track` first).
DEFAULT_DAMPER = "mr"


IDEAL_DAMPER_FILE = ("damper", "ideal_damper.toml")


def default_damper_file() -> Path:
    """The file of the default damper (:data:`DEFAULT_DAMPER`): the shipped MR damper JSON or the ideal damper TOML."""
    from efclab.fileio import data_file

    if DEFAULT_DAMPER == "mr":
        module = _mr_damper_module()
        if module is None:
            raise InputError("the default damper is the MR damper, but efclab.models.damper.mr_damper is missing")
        return Path(module.default_damper_file())
    return data_file(*IDEAL_DAMPER_FILE)


def default_damper() -> DamperModel:
    """The damper of the evaluations when none is given (:data:`DEFAULT_DAMPER`).

    "mr": the shipped identified MR damper (Bouc-Wen with the current law, current lag, x5 force scale, inverse
    table; docs/identify.md). "ideal": the ideal variable damper of ``data/damper/ideal_damper.toml`` (Maxwell
    element with 20 MN/m series stiffness, 25*pi rad/s command lag, 15-115 kN*s/m; soft 0.3 -> 45 kN*s/m, hard
    0.7 -> 85 kN*s/m), the default before the MR damper was identified.
    """
    return load_damper(default_damper_file())


def _mr_damper_module():
    import importlib

    try:
        return importlib.import_module("efclab.models.damper.mr_damper")
    except ModuleNotFoundError as error:
        if error.name != "efclab.models.damper.mr_damper":
            raise
        return None


def load_damper(path: str | Path | None) -> DamperModel:
    """A damper from a file: ``.toml`` -> ideal variable damper, ``.json`` -> identified MR damper; None: default.

    Raises
    ------
    InputError : missing file, unknown type, or a file that fails its schema (one line naming the file)
    """
    if path is None:
        return default_damper()
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: damper file not found")
    if path.suffix == ".toml":
        from efclab.models.damper.ideal_damper import IdealDamper

        return IdealDamper.from_file(path)
    if path.suffix == ".json":
        module = _mr_damper_module()
        if module is None:
            raise InputError(f"{path}: an MR damper file, but the MR damper model is not available in this version")
        try:
            return module.load_damper_file(path)
        except InputError:
            raise
        except (KeyError, TypeError, ValueError) as error:
            raise InputError(f"{path}: not a valid damper file ({error})") from None
    raise InputError(f"{path}: unknown damper file type '{path.suffix}' (.toml: ideal damper, .json: MR damper)")


def damper_rate_per_s(damper: DamperModel, deflection_rate_m_per_s: float | None = None) -> float:
    """The fastest rate of a damper's own dynamics, 1/s (0 if it does not say).

    The ideal damper's Maxwell element relaxes at k_m/c, fastest at c_min, whatever the motion. The MR damper
    offers ``fastest_rate_per_s``, taken at its design velocity (0.3 m/s): its Bouc-Wen z relaxes at about
    2|v|/z_y, in proportion to the deflection rate v, so at another ``deflection_rate_m_per_s`` the rate is
    scaled in proportion (measured: 2256, 4520, 6783 1/s at 0.1, 0.2, 0.3 m/s, 1 A — proportional within 0.2 %;
    at 0 A the rate grows a little faster than v, so the scaling from 0.3 m/s overestimates), never below the
    current lag's 1/T_p.
    """
    from efclab.models.damper.ideal_damper import IdealDamper

    if isinstance(damper, IdealDamper):
        return damper.series_stiffness_N_per_m / damper.minimum_damping_Ns_per_m
    fastest = float(getattr(damper, "fastest_rate_per_s", 0.0) or 0.0)
    if deflection_rate_m_per_s is None or not hasattr(damper, "lag"):
        return fastest
    from efclab.models.damper.mr_damper import DESIGN_VELOCITY_M_PER_S

    lag_rates = [1.0 / value for value in damper.lag.pole_time_constants_s]
    return max([fastest * abs(deflection_rate_m_per_s) / DESIGN_VELOCITY_M_PER_S, *lag_rates])


def describe_damper(damper: DamperModel) -> str:
    """One line naming the damper model and its parameters."""
    if dataclasses.is_dataclass(damper):
        values = ", ".join(f"{item.name}={getattr(damper, item.name)!r}" for item in dataclasses.fields(damper))
        return f"{type(damper).__name__}({values})"
    return f"{type(damper).__name__} ({damper.command_name})"


def damper_key(damper: DamperModel) -> Any:
    """A cache key for a damper model: the model itself if hashable, else its identity."""
    try:
        hash(damper)
    except TypeError:
        return ("id", id(damper))
    return damper
