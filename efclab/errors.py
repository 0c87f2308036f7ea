"""The project's exception types. The CLI turns each into a one-line message and an exit status."""


class EfclabError(Exception):
    """Base class of every error efclab raises on purpose."""


class InputError(EfclabError):
    """Bad user input: a file, a column, a value or an option. The CLI exits with status 2.

    The message is one line and names the file, row and column where they are known.
    """


class SimulationDivergedError(EfclabError):
    """A simulation left its physically plausible range; carries the simulated time at which it did."""

    def __init__(self, message: str, time_s: float):
        super().__init__(f"{message} (diverged at t = {time_s:.3f} s)")
        self.time_s = time_s


def check_range(value: float, option: str, low: float, high: float, unit: str = "", low_open: bool = False) -> float:
    """``value`` if it is a finite number in [low, high] (``low_open``: (low, high]), else an InputError
    naming the option and the valid range. The upper bounds of size-like options are what can finish
    (memory and time), stated where the option is checked."""
    import math

    def text(number: float) -> str:  # integers in full (a seed's bound), other numbers short
        return str(number) if isinstance(number, int) else f"{number:g}"

    unit_text = f" {unit}" if unit else ""
    valid = f"valid {'(' if low_open else '['}{text(low)}, {text(high)}]{unit_text}"
    if not (isinstance(value, int | float) and math.isfinite(value)):
        raise InputError(f"{option} must be a finite number, got {value} ({valid})")
    if low_open and value <= low:
        raise InputError(f"{option} must be greater than {text(low)}{unit_text}, got {text(value)} ({valid})")
    if value < low:
        raise InputError(f"{option} must be at least {text(low)}{unit_text}, got {text(value)} ({valid})")
    if value > high:
        raise InputError(f"{option} must be at most {text(high)}{unit_text}, got {text(value)} ({valid})")
    return value


SEED_MAX = 2**32 - 1


def check_seed(value: int, option: str = "--seed") -> int:
    """A seed of numpy's generators as the CLI accepts it: an integer in [0, 2**32 - 1]."""
    return int(check_range(value, option, 0, SEED_MAX))
