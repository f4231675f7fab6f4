"""Simulated time paced to the wall clock: a live run streamed to Foxglove and the viewer run
the hopper at real time, or slower (a slow-motion factor), instead of as fast as it computes."""

from __future__ import annotations

import math
import time
from collections.abc import Callable


class Pacer:
    """Keeps simulated time ``t`` at ``speed`` times the wall clock from :meth:`start` on:
    :meth:`wait` sleeps while the simulation is ahead. Behind, it does not sleep (and does not
    try to catch up later: :meth:`wait` rebases when more than ``max_lag`` s behind).

    Parameters
    ----------
    speed
        Simulated seconds per wall second (1: real time; 0.25: four times slower).
    clock, sleep
        The wall clock and the sleep function (stand-ins in tests).
    max_lag
        Wall seconds the simulation may fall behind before the pacing forgets the lost time.

    Raises
    ------
    ValueError
        ``speed`` is not a finite positive number.
    """

    def __init__(
        self,
        speed: float = 1.0,
        *,
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], None] = time.sleep,
        max_lag: float = 0.25,
    ) -> None:
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"speed {speed!r}: must be a positive number (1 = real time)")
        self.speed, self.clock, self.sleep, self.max_lag = speed, clock, sleep, max_lag
        self._t0: float | None = None
        self._wall0 = 0.0

    def start(self, t: float) -> None:
        """Pace from simulated time ``t`` on, starting now (also after a pause or a seek).

        Parameters
        ----------
        t
            The simulated time now (s).
        """
        self._t0, self._wall0 = t, self.clock()

    def wait(self, t: float) -> float:
        """Sleep until simulated time ``t`` is due; return the wall seconds slept.

        Parameters
        ----------
        t
            The simulated time reached, s.

        Returns
        -------
        float
            How long it slept (0 if the simulation is not ahead of the clock).
        """
        if self._t0 is None:
            self.start(t)
            return 0.0
        ahead = self._wall0 + (t - self._t0) / self.speed - self.clock()
        if ahead > 0:
            self.sleep(ahead)
            return ahead
        if -ahead > self.max_lag:
            self.start(t)
        return 0.0
