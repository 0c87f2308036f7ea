"""``identify``: from rig CSVs to the damper JSON file (hysteresis fit, lag fit, inverse table, figures, manifest).

The damper file (format ``efclab-mr-damper`` version 1, read by
:func:`efclab.models.damper.mr_damper.load_damper_file`)::

    format, format_version
    model        hysteresis law (paper form, units in the keys), lag G(s), force_scale, command, inverse_table
    parameters   name -> {value, unit, standard_error, standard_error_autocorrelation_corrected, note}
    model_selection  the chosen hysteresis model and why (the cross-validation table with --model auto)
    hysteresis_fit   settings, per-test fit % and RMSE (used in the fit or not), every start, correlations
    lag_fit      candidates (first, second, paper order) with fit %, chosen order and why, t90
    validation   the whole model (lag included) on every test, as ``efclab validate`` prints it
    physics      energy per cycle at each current, loop orientation, equivalent damping, stiffness
    manifest     command, settings, seed, versions, input-file hashes (no clock time: same inputs, same bytes)

Wall times are reported (:attr:`IdentificationResult.seconds`), never written into the file.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from efclab.errors import InputError
from efclab.fileio import data_directory, manifest, write_json_atomic
from efclab.identify.inverse import build_inverse_table
from efclab.identify.lag_fit import LagFitResult, LagFitSettings, fit_lag
from efclab.identify.measurements import DamperTest, read_test_csv
from efclab.identify.multistart import HysteresisFitResult, fit_hysteresis
from efclab.identify.parameterisation import HysteresisFitSettings, model_settings
from efclab.identify.scoring import TestFit, first_scored_sample, model_measurement, score_model
from efclab.identify.selection import select_model, selection_given
from efclab.identify.synthetic_tests import PAPER_LAG
from efclab.models.damper.mr_damper import (
    DAMPER_FILE_FORMAT,
    DAMPER_FILE_VERSION,
    MRDamperModel,
    energy_per_cycle_J,
    equivalent_damping_Ns_per_m,
)

LOGGER = logging.getLogger(__name__)

SINE_FOLDER = "mr-damper-sine"
STEP_FOLDER = "mr-damper-step"
# The shipped data: every sine series (10 mm 1 Hz and 5 mm 3 Hz) fitted; cross-validation holds each out in turn.
SHIPPED_SINE_PATTERN = "*mm*Hz*.csv"
# The model ``identify`` fits when none is named: the choice of ``--model auto`` on the shipped data
# (docs/identify.md, the cross-validation table; data/damper/mr_damper.json records it).
DEFAULT_MODEL = "eq34"
PHYSICS_CURRENTS_A = (0.0, 0.25, 0.3, 0.5, 0.7, 0.75, 1.0)


@dataclass(frozen=True)
class IdentificationSettings:
    """Everything ``identify`` does, in one place.

    Attributes
    ----------
    model : a member of the model family (``MODEL_FAMILY``) or "auto" (chosen by cross-validation)
    hysteresis : settings of the joint Bouc–Wen fit (its model fields are set from ``model``)
    lag : settings of the lag fit
    force_scale : equivalent force-scaling factor lab -> vehicle (paper: 5)
    seed : seed of the generator that draws every start
    physics_amplitude_m, physics_frequency_Hz : the sine on which energy per cycle and equivalent damping are
        reported (the fitted tests' 10 mm, 1 Hz)
    """

    model: str = DEFAULT_MODEL
    hysteresis: HysteresisFitSettings = field(default_factory=HysteresisFitSettings)
    lag: LagFitSettings = field(default_factory=LagFitSettings)
    force_scale: float = 5.0
    seed: int = 2025
    physics_amplitude_m: float = 0.01
    physics_frequency_Hz: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.force_scale) and self.force_scale > 0):
            raise ValueError("IdentificationSettings.force_scale must be a finite positive number")
        if not (self.physics_amplitude_m > 0 and self.physics_frequency_Hz > 0):
            raise ValueError("IdentificationSettings: physics amplitude and frequency must be positive")
        if self.model != "auto":
            model_settings(self.model)  # raises ValueError for an unknown name

    def to_json(self) -> dict[str, Any]:
        return {
            "model": self.model,
            "hysteresis": self.hysteresis.to_json(),
            "lag": self.lag.to_json(),
            "force_scale": self.force_scale,
            "seed": self.seed,
            "physics_amplitude_m": self.physics_amplitude_m,
            "physics_frequency_Hz": self.physics_frequency_Hz,
        }


def shipped_tests() -> tuple[list[Path], list[Path], list[Path]]:
    """(sine tests to fit, sine tests to validate on, step tests) of the shipped data: every sine series is
    fitted (none held out: the cross-validation table holds out each series in turn)."""
    folder = data_directory()
    fit = sorted((folder / SINE_FOLDER).glob(SHIPPED_SINE_PATTERN))
    steps = sorted((folder / STEP_FOLDER).glob("*.csv"))
    if not fit:
        raise InputError(f"{folder / SINE_FOLDER}: no shipped sine tests found")
    return fit, [], steps


@dataclass(frozen=True)
class IdentificationResult:
    """The identified damper and every figure behind it."""

    model: MRDamperModel
    hysteresis: HysteresisFitResult | RecordedHysteresis
    lag: LagFitResult | None
    validation: tuple[TestFit, ...]
    physics: dict[str, Any]
    settings: IdentificationSettings
    fit_tests: tuple[DamperTest, ...]
    validation_tests: tuple[DamperTest, ...]
    step_tests: tuple[DamperTest, ...]
    input_files: tuple[str, ...]
    command: str = "efclab identify"
    selection: dict[str, Any] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)  # wall time per stage, s (reported, not saved)

    def damper_document(self) -> dict[str, Any]:
        parameters = {
            entry["name"]: {key: value for key, value in entry.items() if key != "name"}
            for entry in self.hysteresis.physical_parameters
        }
        lag_json: dict[str, Any]
        if self.lag is None:
            lag_json = {"fitted": False, "note": "no step tests: the paper's G(s) (Eq. 35) is used as is"}
        else:
            lag_json = {"fitted": True, **self.lag.to_json()}
        return {
            "format": DAMPER_FILE_FORMAT,
            "format_version": DAMPER_FILE_VERSION,
            "description": "MR damper identified by efclab identify: modified Bouc-Wen (Eq. 34) + lag G(s) (Eq. 35)",
            "model": self.model.to_json(),
            "parameters": parameters,
            "model_selection": self.selection,
            "hysteresis_fit": _with_data_relative_files(self.hysteresis.to_json(), "tests"),
            "lag_fit": lag_json,
            "validation": [_with_data_relative_files(figure.to_json()) for figure in self.validation],
            "physics": self.physics,
            "manifest": self._manifest(),
        }

    def _manifest(self) -> dict[str, Any]:
        """The run's manifest; shipped inputs are named relative to the data folder ("data/...")."""
        record = manifest(self.command, self.settings.to_json(), list(self.input_files), self.settings.seed)
        # the clock time and the argv (with its output path) would make two identical runs differ
        record.pop("created_utc", None)
        record.pop("argv", None)
        for entry in record["inputs"]:
            entry["file"] = data_relative(entry["file"])
        return record

    def write(self, path: str | os.PathLike[str]) -> Path:
        """Write the damper file atomically."""
        write_json_atomic(path, self.damper_document())
        return Path(path)

    def write_report_files(self, folder: str | os.PathLike[str]) -> list[Path]:
        """The report's identify/ files (:mod:`efclab.identify.results`) for ``folder``, the identify/ folder."""
        from efclab.identify.results import save_identification_results

        fitted = [t.name for t in self.fit_tests]
        return save_identification_results(Path(folder).parent, self.model, self._all_tests(), fitted)

    def _all_tests(self) -> list[DamperTest]:
        return [*self.fit_tests, *self.validation_tests, *self.step_tests]


def data_relative(path: str | os.PathLike[str]) -> str:
    """A shipped file as "data/<path in the data folder>" (the same on every machine); any other path as given."""
    resolved = Path(path).resolve()
    shipped = data_directory().resolve()
    return "data/" + resolved.relative_to(shipped).as_posix() if resolved.is_relative_to(shipped) else str(path)


def _with_data_relative_files(record: dict[str, Any], key: str | None = None) -> dict[str, Any]:
    """The record with its "file" (or the "file" of each entry under ``key``) made data-relative."""
    if key is not None:
        return {**record, key: [_with_data_relative_files(entry) for entry in record[key]]}
    return {**record, "file": data_relative(record["file"])} if record.get("file") else record


def physics_checks(model: MRDamperModel, tests: Sequence[DamperTest], settings: IdentificationSettings) -> dict:
    """Energy per cycle (positive, rising with current), loop orientation, equivalent damping, stiffness."""
    lab = model.at_lab_scale()
    amplitude, frequency = settings.physics_amplitude_m, settings.physics_frequency_Hz
    energies = [energy_per_cycle_J(lab, current, amplitude, frequency) for current in PHYSICS_CURRENTS_A]
    damping = {
        f"{current:g}": equivalent_damping_Ns_per_m(model, current, amplitude, frequency)
        for current in PHYSICS_CURRENTS_A
    }
    orientation = []
    for test in tests:
        if not test.constant_current:
            continue
        prepared, predicted = model_measurement(model, test)
        scored = slice(prepared.first_scored, None)
        measured_work = float(np.trapezoid(test.force_N[scored], test.displacement_m[scored]))
        model_work = float(np.trapezoid(predicted[scored], test.displacement_m[scored]))
        orientation.append(
            {
                "test": test.name,
                "measured_work_J": measured_work,
                "model_work_J": model_work,
                "same_orientation": bool(np.sign(measured_work) == np.sign(model_work)),
            }
        )
    return {
        "sine": {"amplitude_m": amplitude, "frequency_Hz": frequency},
        "currents_A": list(PHYSICS_CURRENTS_A),
        "energy_per_cycle_lab_J": energies,
        "energy_positive": bool(all(e > 0 for e in energies)),
        "energy_rising_with_current": bool(all(b > a for a, b in zip(energies, energies[1:], strict=False))),
        "equivalent_damping_vehicle_Ns_per_m": damping,
        "equivalent_damping_note": "energy per cycle / (pi omega X^2) on this sine, x force_scale",
        "loop_orientation": orientation,
        "fastest_rate_per_s": model.fastest_rate_per_s,
        "rk4_step_limit_s": 2.785 / model.fastest_rate_per_s,
        "stiffness_note": (
            "largest |eigenvalue| of the damper state Jacobian on a 0.3 m/s sine at 0 and 1 A (and the lag's 1/T_p); "
            "explicit RK4 is stable for |lambda| h < 2.785"
        ),
    }


def identify_damper(
    sine_files: Sequence[str | os.PathLike[str]] = (),
    step_files: Sequence[str | os.PathLike[str]] = (),
    validation_files: Sequence[str | os.PathLike[str]] = (),
    settings: IdentificationSettings | None = None,
    command: str = "efclab identify",
    workers: int = 1,
    hysteresis_from: str | os.PathLike[str] | None = None,
) -> IdentificationResult:
    """Identify the damper from sine tests (fitted), step tests (lag) and held-out tests (validation).

    With no files at all, the shipped data is used: every sine series fitted, the synthetic step tests for the
    lag. Every file is read and validated before any fitting starts. With ``settings.model == "auto"`` the model
    is first chosen by leave-one-series-out cross-validation over the fitted series
    (:mod:`efclab.identify.selection`). ``workers`` processes run the starts and the cross-validation's fits
    (:func:`efclab.parallel.open_executor`; the result does not depend on it). ``hysteresis_from``: take the
    hysteresis (law, fit record and model choice) from an earlier damper file made on the same sine tests (their
    sha256 checked) and fit only the lag -- what the same fit would give again, without its cost.
    """
    from efclab.parallel import open_executor

    settings = settings or IdentificationSettings()
    if not sine_files and not step_files and not validation_files:
        fit_paths, validation_paths, step_paths = shipped_tests()
    else:
        fit_paths, validation_paths, step_paths = list(sine_files), list(validation_files), list(step_files)
    if not fit_paths:
        raise InputError("identify: no sine tests to fit (give SWEEP.csv files)")
    fit_tests = [read_test_csv(path) for path in fit_paths]
    validation_tests = [read_test_csv(path) for path in validation_paths]
    step_tests = [read_test_csv(path) for path in step_paths]
    for test in [*fit_tests, *validation_tests]:
        if not test.constant_current:
            raise InputError(f"{test.source}: current_A changes: give current-step tests with --step")
    for test in step_tests:
        if test.constant_current:
            raise InputError(f"{test.source}: current_A is constant: a step test needs a current step")
    for test in [*fit_tests, *validation_tests, *step_tests]:
        prepare_check(test, settings.hysteresis.warm_up_s)
    seconds: dict[str, float] = {}
    began = time.perf_counter()
    with contextlib.ExitStack() as stack:
        executor = stack.enter_context(open_executor(workers)) if workers > 1 else None
        if hysteresis_from is not None:
            hysteresis, selection = recorded_hysteresis(str(hysteresis_from), [str(p) for p in fit_paths])
            model_name = selection["chosen"]
        elif settings.model == "auto":
            LOGGER.info("cross-validating the model family on %d tests", len(fit_tests))
            chosen = select_model(fit_tests, settings.hysteresis, settings.seed, executor=executor)
            selection = chosen.to_json()
            model_name = chosen.chosen
            seconds["cross_validation"] = chosen.seconds
        else:
            model_name = settings.model
            selection = selection_given(model_name)
        if hysteresis_from is None:
            hysteresis_settings = model_settings(model_name, settings.hysteresis)
            rng = np.random.default_rng(settings.seed)
            LOGGER.info("hysteresis fit (%s) on %d tests", model_name, len(fit_tests))
            began_fit = time.perf_counter()
            hysteresis = fit_hysteresis(fit_tests, hysteresis_settings, rng, validation_tests, executor=executor)
            seconds["hysteresis_fit"] = time.perf_counter() - began_fit
        began_lag = time.perf_counter()
        lag_result = None
        lag = PAPER_LAG
        if step_tests:
            LOGGER.info("lag fit on %d step tests", len(step_tests))
            # its own stream of the seed: the lag's starts do not depend on how the hysteresis was obtained
            lag_result = fit_lag(hysteresis.law, step_tests, settings.lag, np.random.default_rng([settings.seed, 1]))
            lag = lag_result.lag
        seconds["lag_fit"] = time.perf_counter() - began_lag
        began_rest = time.perf_counter()
        model = MRDamperModel(law=hysteresis.law, lag=lag, force_scale=settings.force_scale)
        # the inverse table and the physics checks are independent simulations: on the pool beside the scoring
        if executor is not None:
            table_future = executor.submit(build_inverse_table, model)
            physics_future = executor.submit(physics_checks, model, [*fit_tests, *validation_tests], settings)
        used = {id(t) for t in fit_tests}
        warm = settings.hysteresis.warm_up_s
        validation = []
        for test in [*fit_tests, *validation_tests, *step_tests]:
            validation.append(score_model(model, test, id(test) in used, warm if test.constant_current else None))
        if executor is not None:
            table, physics = table_future.result(), physics_future.result()
        else:
            table, physics = (
                build_inverse_table(model),
                physics_checks(model, [*fit_tests, *validation_tests], settings),
            )
        model = dataclasses.replace(model, inverse_table=table)
        seconds["inverse_validation_physics"] = time.perf_counter() - began_rest
    seconds["total"] = time.perf_counter() - began
    return IdentificationResult(
        model=model,
        hysteresis=hysteresis,
        lag=lag_result,
        validation=tuple(validation),
        physics=physics,
        settings=settings,
        fit_tests=tuple(fit_tests),
        validation_tests=tuple(validation_tests),
        step_tests=tuple(step_tests),
        input_files=tuple(
            str(p)
            for p in [*fit_paths, *validation_paths, *step_paths, *([hysteresis_from] if hysteresis_from else [])]
        ),
        command=command,
        selection=selection,
        seconds=seconds,
    )


@dataclass(frozen=True)
class RecordedHysteresis:
    """The hysteresis fit of an earlier damper file, as the damper document needs it (law, parameters, record)."""

    law: Any
    physical_parameters: tuple[dict[str, Any], ...]
    record: dict[str, Any]

    def to_json(self) -> dict[str, Any]:
        return self.record


def recorded_hysteresis(path: str, sine_files: Sequence[str]) -> tuple[RecordedHysteresis, dict[str, Any]]:
    """(hysteresis, model selection) of a damper file made on the same sine tests (``--hysteresis-from``).

    Raises
    ------
    InputError : not a damper file, or its sine tests differ (by sha256) from ``sine_files``
    """
    from efclab.fileio import read_json_file, sha256_of_file
    from efclab.models.damper.mr_damper import model_from_json

    document = read_json_file(path, "damper file")
    law = model_from_json(document, path).law
    record, selection = document.get("hysteresis_fit"), document.get("model_selection")
    if not isinstance(record, dict) or not isinstance(selection, dict) or "chosen" not in selection:
        raise InputError(f"{path}: lacks 'hysteresis_fit' or 'model_selection' (not written by this efclab identify)")
    recorded = {e.get("sha256") for e in (document.get("manifest") or {}).get("inputs", []) if isinstance(e, dict)}
    for file in sine_files:
        if sha256_of_file(Path(file)) not in recorded:
            raise InputError(f"{path}: its hysteresis was not fitted on {file} (sha256 differs or absent)")
    parameters = tuple({"name": name, **entry} for name, entry in (document.get("parameters") or {}).items())
    return RecordedHysteresis(law, parameters, record), {**selection, "hysteresis_from": Path(path).name}


def prepare_check(test: DamperTest, warm_up_s: float | None) -> None:
    """Refuse, before any fitting, a test shorter than its warm-up plus 20 samples (InputError, one line)."""
    first_scored_sample(test, warm_up_s if test.constant_current else None)
