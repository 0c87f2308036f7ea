"""The seven suspension states as the user sees them, one home for every table, PDF page and PNG.

Order: the paper's table order (soft, hard, SH, ADD, PDD, SH-ADD, EFC); labels: the paper's; colours: the
colour-blind-safe Okabe-Ito set, EFC the strongest with a thicker line, the passive settings dashed.
"""

from __future__ import annotations

from typing import Any

from efclab.control.strategies import STRATEGY_NAMES

STRATEGY_ORDER: tuple[str, ...] = STRATEGY_NAMES
# The strategies the paper tested (it has no PDD) and its semi-active ones (the jerk comparison of its section 6).
PAPER_STRATEGIES = ("soft", "hard", "sh", "add", "shadd", "efc")
PAPER_SEMI_ACTIVE = ("sh", "add", "shadd", "efc")
STRATEGY_LABELS = {
    "soft": "Soft",
    "hard": "Hard",
    "sh": "SH",
    "add": "ADD",
    "pdd": "PDD",
    "shadd": "SH-ADD",
    "efc": "EFC",
}
STRATEGY_COLOURS = {
    "soft": "#999999",
    "hard": "#000000",
    "sh": "#0072B2",
    "add": "#E69F00",
    "pdd": "#CC79A7",
    "shadd": "#009E73",
    "efc": "#D55E00",
}
# Further (e.g. tuned EFC) columns: a fixed colour per name, so a name looks the same on every page.
_FALLBACK_COLOURS = ("#56B4E9", "#F0E442", "#7F3C8D", "#11A579", "#3969AC")


def strategy_label(name: str) -> str:
    """The paper's label of a strategy (a tuned EFC column efc:<label> is "EFC <label>"; another name is its own)."""
    if name.startswith("efc:"):
        return "EFC " + name[len("efc:") :]
    return STRATEGY_LABELS.get(name, name)


# A tuned EFC column (efc:<label>): Tol's wine, far from SH's blue and EFC's vermillion.
TUNED_EFC_COLOUR = "#882255"


def strategy_colour(name: str) -> str:
    if name in STRATEGY_COLOURS:
        return STRATEGY_COLOURS[name]
    if name == "efc:tuned":
        return TUNED_EFC_COLOUR
    return _FALLBACK_COLOURS[sum(map(ord, name)) % len(_FALLBACK_COLOURS)]


def strategy_line_style(name: str) -> dict[str, Any]:
    """Keyword arguments for ``Axes.plot`` that draw one strategy the same way on every page and picture."""
    return {
        "color": strategy_colour(name),
        "label": strategy_label(name),
        "linewidth": 2.4 if name == "efc" else 1.5,
        "linestyle": "--" if name in ("soft", "hard") else "-",
        "zorder": 3 if name == "efc" else 2,
    }


def sort_strategies(names) -> list[str]:
    """Strategies in the paper's order; unknown names after them, alphabetically."""
    names = list(dict.fromkeys(names))
    known = [name for name in STRATEGY_ORDER if name in names]
    return known + sorted(name for name in names if name not in STRATEGY_ORDER)
