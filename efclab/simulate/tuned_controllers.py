"""Tuned EFC settings as extra columns of the comparison (``efclab compare --controller [LABEL=]efc.toml``).

A tuned controller is EFC with other parameters (c_sky, alpha, beta, k_sc): it runs in the same compiled closed
loop as the paper's EFC (the parameters are inputs of the compiled step), on the same tracks (common random
numbers), and appears in every table, bar chart, spectrum and moving-Sperling curve under the strategy name
``efc:<label>`` (e.g. ``efc:tuned``), beside the paper's EFC (``efc``, beta = 20).

The controller config (``efclab tune --out efc.toml``, :mod:`efclab.export.config`) is read here only for its
``[strategy]`` table (``name = "efc"``, ``c_sky_Ns_per_m``, ``alpha``, ``beta_s_per_m``,
``isolation_stiffness_N_per_m``): the simulation models its own sensing chain and damper, so the comparison
is the parameters' and not the export's (``efclab evaluate --controller`` runs an exported artefact itself).
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from efclab.errors import InputError

TUNED_PREFIX = "efc:"
DEFAULT_LABEL = "tuned"
_LABEL_PATTERN = re.compile(r"^[A-Za-z0-9_.-]{1,32}$")
# [strategy] keys of a controller config and the EFC setting each gives.
_CONFIG_KEYS = {
    "c_sky_Ns_per_m": "c_sky_Ns_per_m",
    "alpha": "fractional_order",
    "beta_s_per_m": "beta_s_per_m",
    "isolation_stiffness_N_per_m": "isolation_stiffness_N_per_m",
}


def is_tuned(strategy: str) -> bool:
    """Whether a strategy name of a table is a tuned EFC column (``efc:<label>``)."""
    return strategy.startswith(TUNED_PREFIX)


@dataclass(frozen=True)
class TunedController:
    """EFC with tuned parameters, shown as the column ``efc:<label>``.

    Attributes
    ----------
    label : short name, letters, digits, ``_ . -`` (up to 32)
    parameters : EFC settings as (name, value) pairs: c_sky_Ns_per_m (N*s/m), fractional_order, beta_s_per_m
        (s/m), isolation_stiffness_N_per_m (N/m)
    source : the config file it was read from, if any
    """

    label: str
    parameters: tuple[tuple[str, float], ...]
    source: str | None = None

    def __post_init__(self) -> None:
        if not _LABEL_PATTERN.match(self.label):
            raise InputError(f"controller label {self.label!r}: use 1-32 letters, digits, '_', '.' or '-'")
        values = dict(self.parameters)
        missing = sorted(set(_CONFIG_KEYS.values()) - set(values))
        if missing:
            raise InputError(f"controller {self.label}: missing parameter(s) {', '.join(missing)}")
        for name, value in values.items():
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise InputError(f"controller {self.label}: {name} must be a finite number, got {value!r}")
        object.__setattr__(self, "parameters", tuple(sorted((name, float(value)) for name, value in values.items())))

    @property
    def strategy(self) -> str:
        """Its name in the tables: ``efc:<label>``."""
        return TUNED_PREFIX + self.label

    def parameter_dict(self) -> dict[str, float]:
        return dict(self.parameters)

    @classmethod
    def of(
        cls,
        label: str,
        c_sky_Ns_per_m: float,
        alpha: float,
        beta_s_per_m: float,
        isolation_stiffness_N_per_m: float = 3.8e5,
        source: str | None = None,
    ) -> TunedController:
        """From the four numbers (e.g. a tuning result's best point; the pipeline's own tuned EFC)."""
        return cls(
            label,
            (
                ("c_sky_Ns_per_m", c_sky_Ns_per_m),
                ("fractional_order", alpha),
                ("beta_s_per_m", beta_s_per_m),
                ("isolation_stiffness_N_per_m", isolation_stiffness_N_per_m),
            ),
            source,
        )

    def as_dict(self) -> dict[str, Any]:
        return {
            "strategy": self.strategy,
            "label": self.label,
            "parameters": self.parameter_dict(),
            "source": self.source,
        }


def read_tuned_controller(specification: str, default_label: str = DEFAULT_LABEL) -> TunedController:
    """``[LABEL=]path/efc.toml`` -> the tuned controller of that config's ``[strategy]`` table.

    Raises
    ------
    InputError : unreadable file, not an EFC config, a missing or non-numeric parameter, a bad label
    """
    from efclab.fileio import read_toml_file

    label, separator, path_text = specification.partition("=")
    if not separator:
        label, path_text = default_label, specification
    path = Path(path_text)
    document = read_toml_file(path, "controller config")
    strategy = document.get("strategy")
    if not isinstance(strategy, dict):
        raise InputError(f"{path}: no [strategy] table (not an efclab controller config)")
    if strategy.get("name") != "efc":
        raise InputError(f"{path}: [strategy] name is {strategy.get('name')!r}; --controller takes EFC configs")
    values = {}
    for key, setting in _CONFIG_KEYS.items():
        value = strategy.get(key)
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise InputError(f"{path}: [strategy] {key} must be a finite number, got {value!r}")
        values[setting] = float(value)
    return TunedController(label, tuple(values.items()), str(path))


def read_tuned_controllers(specifications: list[str]) -> tuple[TunedController, ...]:
    """Several ``--controller`` options; unlabelled ones are ``tuned``, ``tuned2``, ...; labels must differ."""
    controllers = []
    unlabelled = 0
    for specification in specifications:
        default = DEFAULT_LABEL
        if "=" not in specification:
            unlabelled += 1
            default = DEFAULT_LABEL if unlabelled == 1 else f"{DEFAULT_LABEL}{unlabelled}"
        controllers.append(read_tuned_controller(specification, default))
    labels = [controller.label for controller in controllers]
    repeated = sorted({label for label in labels if labels.count(label) > 1})
    if repeated:
        raise InputError(f"--controller: label(s) {', '.join(repeated)} given twice")
    return tuple(controllers)


def run_tuned(
    controller: TunedController, profile: str, speed_km_per_h: float, seed: int, damper: Any, settings: Any
) -> Any:
    """One condition of a tuned controller: the EFC run with its parameters, labelled ``efc:<label>``."""
    from efclab.simulate.full_vehicle_runs import run_evaluation

    run = run_evaluation(profile, speed_km_per_h, "efc", controller.parameter_dict(), seed, damper, settings)
    return dataclasses.replace(run, indices=dataclasses.replace(run.indices, strategy=controller.strategy))
