"""The rigid stance of a simulator (:mod:`mjhop.sim.rigid`): one interface (:class:`RigidCore`),
two backends. :class:`CRigid` calls the compiled ``mjhop/sim/backends/_rigid.c``;
:class:`~mjhop.sim.backends.pyrigid.PyRigid` is the same in Python, with the same operations,
so both give bit-identical trajectories. The method names are the C functions' without their
``hop_rigid_`` prefix; the state both step on is a :class:`~mjhop.sim.backends.layout.HopRigid`.
"""

from __future__ import annotations

import ctypes
from typing import Protocol

from mjhop.sim.backends.core import Workspace
from mjhop.sim.backends.layout import Code, HopRigid


class RigidCore(Protocol):
    """The rigid stance of one simulator (``_rigid.c``'s exported functions)."""

    def impact(self) -> Code:
        """F2G: the impact map (5)-(6) at the landed touchdown, into the pinned twin.

        Returns
        -------
        Code
            ``Code.TOUCHDOWN``, or ``Code.SLIP`` if the impulse leaves the friction cone.
        """
        ...

    def stance(self, t_stop: float, max_steps: int) -> Code:
        """Pinned stance steps until ``t_stop``, ``max_steps`` or a stop.

        Parameters
        ----------
        t_stop
            The time to stop at (s).
        max_steps
            The most steps to take.

        Returns
        -------
        Code
            ``Code.RUNNING``, ``Code.STRIDE`` (the lift-off landed), ``Code.SLIP``,
            ``Code.UNSTABLE`` or ``Code.HEALTH``.
        """
        ...

    def sync(self) -> None:
        """The full model's data at the pinned state."""
        ...


class CRigid:
    """The compiled rigid stance on a workspace and a rigid state.

    Parameters
    ----------
    lib
        The compiled core, from :func:`mjhop.sim.backends.build.load`.
    ws
        The simulator's workspace (kept alive).
    state
        The rigid state (its twin's model, data and start buffer kept alive by the caller).
    """

    def __init__(self, lib: ctypes.CDLL, ws: Workspace, state: HopRigid) -> None:
        self._lib = lib
        p = ctypes.c_void_p
        self._args = (
            p(ws.model._address),
            p(ws.data._address),
            ctypes.byref(ws.const),
            ctypes.byref(ws.ev),
            ctypes.byref(state),
        )
        self._keep = (ws, state)

    def impact(self) -> Code:
        """``hop_rigid_impact``: see :meth:`RigidCore.impact`.

        Returns
        -------
        Code
            ``Code.TOUCHDOWN`` or ``Code.SLIP``.
        """
        return Code(self._lib.hop_rigid_impact(*self._args))

    def stance(self, t_stop: float, max_steps: int) -> Code:
        """``hop_rigid_stance``: see :meth:`RigidCore.stance`.

        Parameters
        ----------
        t_stop
            The time to stop at (s).
        max_steps
            The most steps to take.

        Returns
        -------
        Code
            What the stance stopped at.
        """
        return Code(self._lib.hop_rigid_stance(*self._args, t_stop, max_steps))

    def sync(self) -> None:
        """``hop_rigid_sync``: see :meth:`RigidCore.sync`."""
        self._lib.hop_rigid_sync(*self._args)
