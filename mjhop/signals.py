"""SIGTERM handled as SIGINT: both end a command the same way.

:func:`terminate_as_interrupt` makes SIGTERM raise :class:`Terminated`, a ``KeyboardInterrupt``,
for a block: every clean-up written for Ctrl-C (worker pools shut down, temporary files removed,
nothing renamed to a final name) runs for SIGTERM too. The command lines then print one line and
exit with :func:`exit_status`: 130 for SIGINT, 143 for SIGTERM (128 + the signal number).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Python runs the signal handler (the main thread)."""


def _raise_terminated(signum: int, frame: FrameType | None) -> None:
    raise Terminated()


@contextlib.contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """For the block, SIGTERM raises :class:`Terminated` (in the main thread; elsewhere this
    does nothing).

    Yields
    ------
    None
        While the SIGTERM handler is installed; the previous handler is restored afterwards.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def exit_status(exc: KeyboardInterrupt) -> int:
    """130 for Ctrl-C, 143 for SIGTERM.

    Parameters
    ----------
    exc
        The interrupt: a :class:`Terminated` for SIGTERM, else Ctrl-C.

    Returns
    -------
    int
        The exit status, 128 + the signal number.
    """
    return 128 + (signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT)


def signal_name(exc: KeyboardInterrupt) -> str:
    """What ended a command, in one word, for its last line.

    Parameters
    ----------
    exc
        The interrupt: a :class:`Terminated` for SIGTERM, else Ctrl-C.

    Returns
    -------
    str
        ``"terminated"`` for SIGTERM, else ``"interrupted"``.
    """
    return "terminated" if isinstance(exc, Terminated) else "interrupted"
