"""The stepping core of a simulator: one interface (:class:`Core`), two backends.

A core runs the per-step loop (the flight and stance steps with the law between ``mj_step1``
and ``mj_step2``, the event tests, the stance trackers, the periodic health check, the
sampling) on a :class:`Workspace` that the simulator owns, and returns a
:class:`~mjhop.sim.backends.layout.Code` at every event for the simulator to locate. :class:`CCore`
calls
the compiled ``mjhop/sim/backends/_core.c``; :class:`~mjhop.sim.backends.pycore.PyCore` is the same
loop in Python,
with the same floating-point operations, so both give bit-identical trajectories. The method
names are the C functions' without their ``hop_`` prefix.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import mujoco
import numpy as np

from mjhop.params import Gains
from mjhop.sim.backends.layout import Code, HopConst, HopState

if TYPE_CHECKING:
    from mjhop.sim.sampler import Sampler


@dataclass
class Workspace:
    """What a core steps on: MuJoCo's model and data, the constants and the event state, the
    two saved pre-step states and the slip ring.

    Attributes
    ----------
    model
        The MuJoCo model.
    data
        The MuJoCo data.
    const
        The simulator's constants (gains, geometry, event thresholds, ids).
    ev
        The per-step event state.
    bufs
        The two saved pre-step states, shape (2, state size of ``STATE_SPEC``); ``ev.flip``
        picks the current one.
    ring
        The slip ring, shape (2, ``const.ring_cap``): times (s) and slips (m).
    gains
        The controller's gains (eqs. 11-22).
    """

    model: mujoco.MjModel
    data: mujoco.MjData
    const: HopConst
    ev: HopState
    bufs: np.ndarray
    ring: np.ndarray
    gains: Gains


class Core(Protocol):
    """The per-step loop of one simulator (``mjhop/sim/backends/_core.c``'s exported functions)."""

    def advance(self, t_stop: float, max_steps: int, sampler: Sampler | None) -> Code:
        """Step until ``time >= t_stop``, ``max_steps`` steps or an event (with a sampler:
        sampling on its grid, and stopping when it is full).

        Parameters
        ----------
        t_stop
            The time to stop at (s).
        max_steps
            The most MuJoCo steps to take.
        sampler : ~mjhop.sim.sampler.Sampler or None
            The state sampler, or ``None`` for no sampling.

        Returns
        -------
        Code
            The event stopped at, or ``Code.RUNNING`` (``Code.HEALTH`` for a look at a fall
            or an instability).
        """
        ...

    def sample_due(self, sampler: Sampler) -> None:
        """Let the sampler take the current state if it is due.

        Parameters
        ----------
        sampler : ~mjhop.sim.sampler.Sampler
            The state sampler.
        """
        ...

    def controlled_step(self) -> None:
        """mj_step1, the law of the current phase, mj_step2."""
        ...

    def torques(self) -> None:
        """Set the controls to the law of the current phase (after ``mj_step1``)."""
        ...

    def force_here(self) -> float:
        """The eq. (9) force at the current state with the stance torques there.

        Returns
        -------
        float
            The normal force (N).
        """
        ...

    def rigid_normal_force(self) -> float:
        """The eq. (9) force at the state of the last ``mj_fwdAcceleration``.

        Returns
        -------
        float
            The normal force (N).
        """
        ...

    def land_touchdown(self) -> None:
        """F2G (eq. 4): land the step that crossed the ground on z_A = h, start the stance."""
        ...

    def land_liftoff(self) -> None:
        """G2F (eq. 7): bisect the previous step onto the lift-off and land there."""
        ...

    def land_here(self) -> None:
        """A lift-off at the start of the step just taken: back to that start."""
        ...


class CCore:
    """The compiled core on a workspace.

    Parameters
    ----------
    lib
        The compiled core, from :func:`mjhop.sim.backends.build.load`.
    ws
        The workspace it steps on (kept alive by the core).
    """

    def __init__(self, lib: ctypes.CDLL, ws: Workspace) -> None:
        self._lib = lib
        p, dp = ctypes.c_void_p, ctypes.POINTER(ctypes.c_double)
        self._args = (
            p(ws.model._address),
            p(ws.data._address),
            ctypes.byref(ws.const),
            ctypes.byref(ws.ev),
        )
        self._landing_args = (*self._args, ws.bufs.ctypes.data_as(dp))
        self._arrays = (
            ws.bufs.ctypes.data_as(dp),
            ws.ring[0].ctypes.data_as(dp),
            ws.ring[1].ctypes.data_as(dp),
        )
        self._ws = ws  # keeps the arrays the pointers point into alive

    def advance(self, t_stop: float, max_steps: int, sampler: Sampler | None) -> Code:
        """``hop_advance``: see :meth:`Core.advance`.

        Parameters
        ----------
        t_stop
            The time to stop at (s).
        max_steps
            The most MuJoCo steps to take.
        sampler : ~mjhop.sim.sampler.Sampler or None
            The state sampler, or ``None`` for no sampling.

        Returns
        -------
        Code
            The event stopped at, or ``Code.RUNNING``.
        """
        g = None if sampler is None else sampler.address
        return Code(self._lib.hop_advance(*self._args, *self._arrays, t_stop, max_steps, g))

    def sample_due(self, sampler: Sampler) -> None:
        """``hop_sample_due``: see :meth:`Core.sample_due`.

        Parameters
        ----------
        sampler : ~mjhop.sim.sampler.Sampler
            The state sampler.
        """
        self._lib.hop_sample_due(sampler.address)

    def controlled_step(self) -> None:
        """``hop_controlled_step``: mj_step1, the law of the current phase, mj_step2."""
        self._lib.hop_controlled_step(*self._args)

    def torques(self) -> None:
        """``hop_torques``: set the controls to the law of the current phase."""
        self._lib.hop_torques(*self._args)

    def force_here(self) -> float:
        """``hop_force_here``: see :meth:`Core.force_here`.

        Returns
        -------
        float
            The normal force (N).
        """
        return float(self._lib.hop_force_here(*self._args))

    def rigid_normal_force(self) -> float:
        """``hop_rigid_normal_force``: see :meth:`Core.rigid_normal_force`.

        Returns
        -------
        float
            The normal force (N).
        """
        return float(self._lib.hop_rigid_normal_force(*self._args[:2]))

    def land_touchdown(self) -> None:
        """``hop_land_touchdown``: see :meth:`Core.land_touchdown`."""
        self._lib.hop_land_touchdown(*self._landing_args)

    def land_liftoff(self) -> None:
        """``hop_land_liftoff``: see :meth:`Core.land_liftoff`."""
        self._lib.hop_land_liftoff(*self._landing_args)

    def land_here(self) -> None:
        """``hop_land_here``: see :meth:`Core.land_here`."""
        self._lib.hop_land_here(*self._landing_args)
