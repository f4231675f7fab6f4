"""MuJoCo's warnings, kept inside mjhop.

MuJoCo reports an instability (``mjWARN_BADQACC`` and the like) by printing to stdout and
appending to ``MUJOCO_LOG.TXT`` in the working directory, unless a user warning handler is set.
:func:`captured` sets one for a block, which collects the text instead, and restores the
previous handler afterwards. The simulator steps inside it and turns what MuJoCo flagged into a
:class:`mjhop.sim.SimulationError` that carries the text. The handler is process-wide, like
every MuJoCo callback: two threads stepping at once may see each other's messages.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import mujoco


@contextlib.contextmanager
def captured(sink: list[str]) -> Iterator[list[str]]:
    """MuJoCo's warning messages go to ``sink`` for the block.

    Parameters
    ----------
    sink
        The list each warning message is appended to.

    Yields
    ------
    list[str]
        ``sink`` itself.
    """
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(sink.append)
    try:
        yield sink
    finally:
        mujoco.set_mju_user_warning(previous)
