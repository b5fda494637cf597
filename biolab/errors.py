"""The one exception type users see.

Everything a user can get wrong (a parameter out of range, an unknown plugin name, a missing
scene file, an old LLVM) raises :class:`BiolabError` with a single line that names what is wrong
and how to fix it. The command line prints that line and exits with status 2; library code
never lets a traceback from deep inside Dr.Jit, Mitsuba or MuJoCo reach the user for bad input.
"""

from __future__ import annotations

import math


class BiolabError(ValueError):
    """A user-facing error whose message is one self-contained line."""

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).split()))


def check_range(owner: str, name: str, value, lo, hi, *, integer: bool = False):
    """Validate a numeric parameter and return it converted to int or float.

    Parameters
    ----------
    owner:
        What the parameter belongs to, e.g. ``"layout 'log_polar'"``.
    name, value:
        The parameter's name and the value given.
    lo, hi:
        Inclusive bounds; ``None`` leaves a side open.
    integer:
        Require an integral value.

    Raises
    ------
    BiolabError
        If the value is not a number, not integral when required, or out of range.
    """
    kind = "an integer" if integer else "a number"
    bounds = f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
    try:
        num = float(value)
    except (TypeError, ValueError):
        raise BiolabError(f"{owner}: {name}={value!r} is not {kind}; allowed: {kind} in {bounds}") from None
    # int() of inf or nan raises, so non-finite values are refused before it is called.
    if integer and (isinstance(value, bool) or not math.isfinite(num) or num != int(num)):
        raise BiolabError(f"{owner}: {name}={value!r} is not {kind}; allowed: {kind} in {bounds}")
    if num != num or (lo is not None and num < lo) or (hi is not None and num > hi):
        raise BiolabError(f"{owner}: {name}={value!r} is out of range; allowed: {kind} in {bounds}")
    return int(num) if integer else num
