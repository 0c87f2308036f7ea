"""Identification of the MR damper from rig measurements (paper §5.1–§5.2, Eqs. 34–38).

Pipeline: :mod:`~efclab.identify.measurements` (CSV schema and validation) and
:mod:`~efclab.identify.convert` (the source's text format) → the hysteresis fit (modified Bouc–Wen, joint
output-error fit with IPOPT): :mod:`~efclab.identify.parameterisation` (settings, model family, the law in
normalised coordinates), :mod:`~efclab.identify.problem` (the multiple-shooting NLP),
:mod:`~efclab.identify.multistart` (the starts on any executor), :mod:`~efclab.identify.uncertainty` (standard
errors), :mod:`~efclab.identify.selection` (the model chosen by cross-validation) →
:mod:`~efclab.identify.lag_fit` (current-to-force lag G(s)) → :mod:`~efclab.identify.inverse` (force–velocity–
current table) → :mod:`~efclab.identify.pipeline` (the JSON damper file the simulators read through
:func:`efclab.models.damper.mr_damper.load_damper_file`). :mod:`~efclab.identify.scoring` is the one fit
definition (fit %, RMSE, velocity bands, warm-up) that ``validate``, the damper file and
:mod:`~efclab.identify.results` (the report's files) share; :mod:`~efclab.identify.synthetic_tests` simulates
rig tests from a known damper.
"""

# The entry points, imported on first use so that ``efclab --help`` stays fast (PEP 562).
_LAZY = {
    "identify_damper": "efclab.identify.pipeline",
    "IdentificationResult": "efclab.identify.pipeline",
    "IdentificationSettings": "efclab.identify.pipeline",
    "validate_damper": "efclab.identify.scoring",
    "read_test_csv": "efclab.identify.measurements",
}
__all__ = sorted(_LAZY)


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'efclab.identify' has no attribute {name!r}")
