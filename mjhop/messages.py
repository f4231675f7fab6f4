"""How a user-facing message shows what it names: an exception in one line, a value as the user
wrote it (``-9647.18``, not ``np.float64(-9647.18)``)."""

from __future__ import annotations

from typing import Any

import numpy as np


def first_line(exc: BaseException, typed: bool = False) -> str:
    """The first line of ``exc``'s message, or the type's name if the message is empty.

    Parameters
    ----------
    exc
        The exception.
    typed
        Put the type's name before the line (``TypeName: line``).

    Returns
    -------
    str
        One line.
    """
    lines = str(exc).strip().splitlines()
    if not lines:
        return type(exc).__name__
    return f"{type(exc).__name__}: {lines[0]}" if typed else lines[0]


def plain(value: Any) -> str:
    """``repr`` of ``value`` with numpy scalars and arrays (also inside tuples and lists) as the
    Python numbers and lists they hold.

    Parameters
    ----------
    value
        Any value.

    Returns
    -------
    str
        Its ``repr``, as the user would write it (``-9647.18``, not ``np.float64(-9647.18)``).
    """
    return repr(_python(value))


def _python(value: Any) -> Any:
    if isinstance(value, (np.generic, np.ndarray)):
        return value.tolist()
    if isinstance(value, (tuple, list)):
        return type(value)(_python(v) for v in value)
    return value
