"""The speed-grid grammar of ``--speeds`` (``mjhop batch``, ``mjhop-analyse sweep``).

``LOW:HIGH:N`` is N evenly spaced speeds v_d from LOW to HIGH (m/s), LOW <= HIGH, N >= 1
(N = 1 needs LOW = HIGH), each rounded to 12 decimals so that a grid point is the decimal
number it stands for (``-0.8:0.8:17`` holds -0.7, not -0.7000000000000001); ``V1,V2,...``
lists the speeds themselves. Every speed must be finite. A value starting with ``-`` needs the
``=`` form on a command line: ``--speeds=-0.8:0.8:17``.
"""

from __future__ import annotations

import math

#: The grammar, as an error message states it.
GRAMMAR = "LOW:HIGH:N (LOW <= HIGH, N >= 1; N = 1 needs LOW = HIGH) or a comma list V1,V2,..."
#: The most speeds a grid may hold (a batch run or a sweep point each takes seconds).
MAX_SPEEDS = 10_000
#: Decimals a grid point is rounded to.
GRID_DECIMALS = 12


def parse_speeds(text: str) -> list[float]:
    """The speeds of ``text`` (see the module docstring).

    Parameters
    ----------
    text
        ``LOW:HIGH:N`` or ``V1,V2,...`` (m/s).

    Returns
    -------
    list[float]
        The speeds v_d (m/s), in order.

    Raises
    ------
    ValueError
        One line naming the text and the grammar, if it is malformed, holds a non-finite speed
        or more than :data:`MAX_SPEEDS` speeds.
    """
    count = (
        int(text.split(":")[2])
        if text.count(":") == 2 and _is_int(text.split(":")[2])
        else text.count(",") + 1
    )
    if count > MAX_SPEEDS:
        raise ValueError(f"--speeds {text!r} holds {count} speeds; at most {MAX_SPEEDS}")
    try:
        speeds = _grid(text) if ":" in text else [float(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"malformed --speeds {text!r}: use {GRAMMAR}") from None
    if not all(math.isfinite(v) for v in speeds):
        raise ValueError(f"malformed --speeds {text!r}: speeds must be finite")
    return speeds


def _is_int(text: str) -> bool:
    return text.strip().lstrip("+-").isdigit() and len(text) < 100


def _grid(text: str) -> list[float]:
    low_s, high_s, n_s = text.split(":")
    low, high, n = float(low_s), float(high_s), int(n_s)
    if n < 1 or low > high or (n == 1 and low != high):
        raise ValueError
    values = [low] if n == 1 else [low + (high - low) * i / (n - 1) for i in range(n)]
    return [round(v, GRID_DECIMALS) + 0.0 for v in values]
