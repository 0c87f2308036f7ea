"""Parameter files: TOML tables whose entries carry a value and where it comes from.

Format (units in the key names, SI)::

    [carbody]
    mass_kg = { value = 20.0e3, source = "paper §2.2" }

``source`` says whether a value is from a paper table, a calibration or an assumption. Plain numbers are
accepted too (source unknown). Settings dataclasses are built from a table with :func:`build_settings`, which
rejects unknown and missing keys.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from efclab.errors import InputError
from efclab.fileio import read_toml_file

SettingsType = TypeVar("SettingsType")


@dataclass(frozen=True)
class ParameterFile:
    """Values and provenance read from one parameter file, keyed by ``section.name``."""

    path: Path
    values: dict[str, dict[str, Any]]
    sources: dict[str, dict[str, str]]
    metadata: dict[str, Any]

    def section(self, name: str) -> dict[str, Any]:
        if name not in self.values:
            raise InputError(f"{self.path}: section [{name}] missing")
        return dict(self.values[name])

    def number(self, section: str, key: str) -> float:
        """The value of ``[section] key`` as a float; a string, boolean or table there is an InputError."""
        value = self.section(section).get(key)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise InputError(f"{self.path}: [{section}] {key} = {value!r} is not a number")
        return float(value)


def read_parameter_file(path: str | Path) -> ParameterFile:
    """Read a parameter TOML file; tables named ``meta`` hold free-form metadata."""
    path = Path(path)
    document = read_toml_file(path, "parameter file")
    values: dict[str, dict[str, Any]] = {}
    sources: dict[str, dict[str, str]] = {}
    metadata = document.pop("meta", {})
    for section_name, section in document.items():
        if not isinstance(section, dict):
            raise InputError(f"{path}: top-level key '{section_name}' must be a [section]")
        values[section_name] = {}
        sources[section_name] = {}
        for key, entry in section.items():
            if isinstance(entry, dict):
                if "value" not in entry:
                    raise InputError(f"{path}: [{section_name}] {key} has no 'value'")
                value, source = entry["value"], str(entry.get("source", "unknown"))
            else:
                value, source = entry, "unknown"
            if isinstance(value, float) and not math.isfinite(value):
                raise InputError(f"{path}: [{section_name}] {key} is not finite")
            values[section_name][key] = value
            sources[section_name][key] = source
    return ParameterFile(path=path, values=values, sources=sources, metadata=metadata)


def build_settings(
    settings_class: type[SettingsType], mapping: dict[str, Any], where: str, every_key: bool = False
) -> SettingsType:
    """Build a frozen settings dataclass from a mapping, rejecting unknown and missing keys.

    ``every_key``: also the keys whose field has a default must be in the file (a file that states its values,
    e.g. a calibrated track: a missing amplitude factor must not silently become the default 1.0).
    """
    names = {field.name for field in dataclasses.fields(settings_class)}  # type: ignore[arg-type]
    unknown = sorted(set(mapping) - names)
    if unknown:
        raise InputError(f"{where}: unknown key(s) {', '.join(unknown)} for {settings_class.__name__}")
    missing = sorted(names - set(mapping)) if every_key else []
    if missing:
        raise InputError(f"{where}: missing key(s) {', '.join(missing)} for {settings_class.__name__}")
    try:
        return settings_class(**mapping)
    except TypeError as error:
        raise InputError(f"{where}: {error}") from None
    except ValueError as error:
        raise InputError(f"{where}: {error}") from None


def require_positive(owner: object, *names: str) -> None:
    """Validation helper for ``__post_init__``: each named field must be a finite number > 0."""
    for name in names:
        value = getattr(owner, name)
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ValueError(f"{type(owner).__name__}.{name} must be a finite positive number, got {value!r}")
