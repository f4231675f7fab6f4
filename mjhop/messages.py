"""How a user-facing message shows what it names: an exception in one line."""

from __future__ import annotations


def first_line(exc: BaseException, typed: bool = False) -> str:
    """The first line of ``exc``'s message (``typed``: after its type's name), or the type's
    name if the message is empty."""
    lines = str(exc).strip().splitlines()
    if not lines:
        return type(exc).__name__
    return f"{type(exc).__name__}: {lines[0]}" if typed else lines[0]
