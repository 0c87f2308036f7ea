"""Controllers: strategies (passive, SH, ADD, PDD, SH-ADD, EFC), fractional operator, sensing chain.

The dampers' inverses (a demand to a command) live with the dampers in :mod:`efclab.models.damper`.

Every law is written once against :class:`efclab.backend.Operations`, so the same code runs on NumPy
floats (the plain reference simulator) and on CasADi symbols (the compiled simulator).
"""

from efclab.control.fractional import FractionalOperator, oustaloup
from efclab.control.sensing import SensingChain, SensingSettings
from efclab.control.strategies import STRATEGY_NAMES, make_strategy

__all__ = [
    "STRATEGY_NAMES",
    "FractionalOperator",
    "SensingChain",
    "SensingSettings",
    "make_strategy",
    "oustaloup",
]
