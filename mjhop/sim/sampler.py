"""Sampling a simulator's state on a time grid from inside its stepping loop (:class:`Sampler`),
and the one stepping-and-sampling loop (:func:`stepping`) that runs, renders, figures, logs and
the environment's steps are made of."""

from __future__ import annotations

import bisect
import ctypes
import math
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, NamedTuple

import mujoco
import numpy as np

from mjhop.messages import plain
from mjhop.sim.backends.layout import HopSampler
from mjhop.sim.records import Event

if TYPE_CHECKING:
    from mjhop.sim.simulator import Simulator


class Sampler:
    """Samples a simulator's state on the time grid t0 + k / rate (k = 0, 1, ...) from inside its
    stepping loop: set ``sim.sampler`` to it (or step with :func:`stepping`). The grid time t_k
    is taken at the end of the first step that ends at or after t_k - ``lead`` (default dt/2:
    the step nearest to t_k; after an event step, at the state it was landed on). A row is
    [time, qpos, qvel, applied torques (:meth:`Simulator.applied_torques`), K_v, phase, x_G,
    xdot_G, Pi_A, E], the derived quantities as :mod:`mjhop.quantities` gives them after
    ``mj_forward`` (computed on a separate ``MjData``). No row lies past a lift-off: one taken
    at the state where the next step sees a lift-off (seen one step late, and landed in the
    step before) is taken back, and the last row before a return is tested at once. Up to
    ``cap`` rows are kept; ``advance`` returns early (None) when it is full, and :meth:`take`
    empties it, so the caller's loop must take the rows (:func:`stepping` does).

    Parameters
    ----------
    sim
        The simulator sampled.
    rate
        The grid's rate (Hz).
    cap
        The most rows kept between two :meth:`take` calls.
    t0
        The grid's first time (s).
    lead
        How long before a grid time it is due (s), from 0 to half a step; ``None``: dt/2.

    Raises
    ------
    ValueError
        If ``rate`` is not positive and finite, ``cap < 1``, ``t0`` is not finite, or
        ``lead`` is outside [0, dt/2].
    """

    #: the stages of ``mj_forward`` that the derived quantities need (hop_sample_due)
    STAGES = (
        mujoco.mj_kinematics,
        mujoco.mj_comPos,
        mujoco.mj_energyPos,
        mujoco.mj_crb,
        mujoco.mj_comVel,
        mujoco.mj_energyVel,
        mujoco.mj_subtreeVel,
    )

    def __init__(
        self,
        sim: Simulator,
        rate: float,
        cap: int = 256,
        t0: float = 0.0,
        lead: float | None = None,
    ) -> None:
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"rate={plain(rate)} must be a positive rate in Hz")
        if cap < 1:
            raise ValueError(f"cap={cap} must be a positive number of rows")
        if not math.isfinite(t0):
            raise ValueError(f"t0={plain(t0)} must be a finite time in s")
        half = 0.5 * sim.dt if lead is None else float(lead)
        if not 0.0 <= half <= 0.5 * sim.dt:
            raise ValueError(f"lead={plain(lead)} must be a time in s from 0 to half a step")
        ws, m = sim.workspace, sim.model
        self.row_len = 1 + m.nq + m.nv + m.nu + 6
        self.rows = np.zeros((cap, self.row_len))
        #: scratch data: each use sets the state it reads (a run log's frames are computed on
        #: it between stepping calls)
        self.probe = mujoco.MjData(m)
        self.grid = HopSampler(
            m=m._address,
            d=ws.data._address,
            c=ctypes.addressof(ws.const),
            s=ctypes.addressof(ws.ev),
            bufs=ws.bufs.ctypes.data,
            ring_t=ws.ring[0].ctypes.data,
            ring_s=ws.ring[1].ctypes.data,
            rows=self.rows.ctypes.data,
            probe=self.probe._address,
            rate=float(rate),
            half=half,
            t0=float(t0),
            due=t0 - half,
            due_prev=t0 - half,
            k=0,
            k_prev=0,
            row_len=self.row_len,
            cap=cap,
            n_rows=0,
        )
        self.address = ctypes.addressof(self.grid)
        self._ws = ws  # keeps the arrays the pointers point into alive

    @property
    def due(self) -> float:
        """The time from which the next grid time is due."""
        return float(self.grid.due)

    @property
    def full(self) -> bool:
        """Whether ``cap`` rows are waiting to be taken."""
        return self.grid.n_rows >= self.grid.cap

    def take(self) -> np.ndarray:
        """The rows taken since the last call (a copy, one row per sample), oldest first.

        Returns
        -------
        numpy.ndarray
            Shape (n, row length), the rows as described in the class docstring.
        """
        n = self.grid.n_rows
        self.grid.n_rows = 0
        return self.rows[:n].copy()


class Stop(NamedTuple):
    """Where :func:`stepping` handed over: the sampler's rows since the last stop (none without
    a sampler) and the event the simulator stopped at (None: a pause, the rows full, or the
    end)."""

    rows: np.ndarray
    event: Event | None


def stepping(
    sim: Simulator,
    t_stop: float,
    sampler: Sampler | None = None,
    every: float = math.inf,
    pause_at: Callable[[], float] | None = None,
) -> Iterator[Stop]:
    """Step ``sim`` until ``t_stop`` and hand over at every event, whenever the sampler is full,
    at every multiple of ``every``, at the time ``pause_at()`` returns and at t_stop. It ends
    after a fall (the last stop carries Event.FALL) or at t_stop; a caller that has what it
    wants stops iterating (the sampler is then detached).

    Parameters
    ----------
    sim
        The simulator to step.
    t_stop
        The time to stop at (s).
    sampler
        The sampler attached while stepping (its first row is the start state, if due), or
        ``None``.
    every
        Hand over at every multiple of this time (s); default: never.
    pause_at
        Returns a time (s) to hand over at; asked anew before each stretch of stepping (the
        caller may move it at a stop).

    Yields
    ------
    Stop
        The rows since the last stop and the event stopped at.
    """
    empty = np.empty((0, sampler.row_len if sampler else 0))
    sim.sampler = sampler
    try:
        sim.sample_due()
        while True:
            pause = min(t_stop, (math.floor(sim.time / every) + 1) * every)
            if pause_at is not None:
                pause = min(pause, pause_at())
            event = sim.advance(pause)
            yield Stop(sampler.take() if sampler else empty, event)
            if event is Event.FALL or (event is None and sim.time >= t_stop):
                return
    finally:
        sim.sampler = None


class GridFirsts:
    """Picks, from increasing sample times handed over in order, those that are the first at or
    after a time of the grid t0 + k / rate (k = 0, 1, ...), t_k being due from t_k - ``half`` on,
    with the comparisons of the sampler's grid step (``take_row`` in ``_core.c``): so a run log
    takes its frames at the state samples nearest to the frame times.

    Parameters
    ----------
    rate
        The grid's rate (Hz).
    half
        How long before a grid time it is due (s).
    t0
        The grid's first time (s).
    """

    def __init__(self, rate: float, half: float, t0: float = 0.0) -> None:
        self.rate, self.half, self.t0 = rate, half, t0
        self.k = 0  # the next grid time

    def firsts(self, times: list[float]) -> list[int]:
        """The indices of the times (after those of the earlier calls) that are the first at or
        after a grid time.

        Parameters
        ----------
        times
            Increasing sample times (s), continuing those of the earlier calls.

        Returns
        -------
        list[int]
            Indices into ``times``, increasing.
        """
        t0, rate, half = self.t0, self.rate, self.half
        out: list[int] = []
        i = bisect.bisect_left(times, t0 + self.k / rate - half)
        while i < len(times):
            out.append(i)
            k, t = self.k + 1, times[i]
            while t0 + k / rate - half <= t:
                k += 1
            self.k = k
            i = bisect.bisect_left(times, t0 + k / rate - half, i + 1)
        return out
