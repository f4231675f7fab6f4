"""N simulators advanced together (:class:`SimFleet`): one call into the C core
(``mjhop/sim/backends/_fleet.c``) runs every member to its pause time on a pool of threads,
with the GIL released, and hands a member back only at what Python does (see :meth:`run`).

A member is advanced as :meth:`Simulator.advance <mjhop.sim.Simulator.advance>` advances it,
operation for operation (the same core functions, the touchdown and split-stance events landed
in C as :meth:`Simulator.finish <mjhop.sim.Simulator.finish>` lands them), so a member's
trajectory does not depend on the fleet's size, its threads, or its neighbours. A member's
contact model is its simulator's: MuJoCo's soft contact, or the rigid one of
:class:`~mjhop.sim.rigid.RigidSimulator` (the flight on the core, the impact and the pinned
stance of ``_rigid.c``, as its ``advance`` runs them). Without the C core the same loops run
in Python (:meth:`SimFleet._run_python`, bit-identical, one thread).
"""

from __future__ import annotations

import ctypes
import os
from collections.abc import Sequence

import mujoco
import numpy as np

from mjhop.messages import plain
from mjhop.sim.backends import build as _core
from mjhop.sim.backends.layout import CONTACT_MODES, IO, Code, HopMember
from mjhop.sim.backends.pycore import flagged
from mjhop.sim.rigid import RigidSimulator
from mjhop.sim.simulator import Simulator

#: ``max_events`` standing for "no budget" (an int64 no event count reaches).
NO_BUDGET = 1 << 62


def contact_of(sim: Simulator) -> str:
    """The contact model a simulator steps with (a key of :data:`CONTACT_MODES`).

    Parameters
    ----------
    sim
        The simulator.

    Returns
    -------
    str
        ``"ideal"`` for a :class:`~mjhop.sim.rigid.RigidSimulator`, else ``"soft"``.
    """
    return "ideal" if isinstance(sim, RigidSimulator) else "soft"


def default_threads(n: int) -> int:
    """The threads a fleet of ``n`` members uses by default: the cores this process may run
    on, at most ``n``.

    Parameters
    ----------
    n
        The number of members.

    Returns
    -------
    int
        ``min(n, usable cores)``, at least 1.
    """
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    return max(1, min(n, cores))


class SimFleet:
    """N simulators advanced together.

    Parameters
    ----------
    sims
        The members (each with its own model and data; a model is never shared).
    threads
        Threads per call (the calling one included); ``None``: :func:`default_threads`.

    Raises
    ------
    ValueError
        If ``sims`` is empty, a model is shared or is not the hopper's (6 coordinates), or
        ``threads`` is not a positive integer.
    """

    def __init__(self, sims: Sequence[Simulator], threads: int | None = None) -> None:
        if not sims:
            raise ValueError("a fleet needs at least one simulator")
        if len({id(s.model) for s in sims}) != len(sims):
            raise ValueError("the fleet's simulators share a model: each needs its own")
        if any(s.model.nq != 6 or s.model.nv != 6 for s in sims):
            raise ValueError("a fleet steps the hopper's model (6 coordinates)")
        n = len(sims)
        self.threads = default_threads(n) if threads is None else threads
        if not isinstance(self.threads, int) or isinstance(self.threads, bool):
            raise ValueError(f"threads={plain(threads)} must be a positive integer")
        if self.threads < 1:
            raise ValueError(f"threads={threads} must be a positive integer")
        self.sims = list(sims)
        self._lib = _core.load() if all(s.backend == "c" for s in sims) else None
        self._scratch = [mujoco.MjData(s.model) for s in sims]
        self._members = (HopMember * n)()
        #: the members' inputs and outputs, one row each, columns :class:`IO` (the C core
        #: reads and writes them in place)
        self.io = np.zeros((n, IO.SIZE))
        self.io[:, IO.MAX_EVENTS] = NO_BUDGET
        row = self.io.strides[0]
        for i, (e, sim, p) in enumerate(zip(self._members, self.sims, self._scratch)):
            ws = sim.workspace
            e.m, e.d, e.scratch = sim.model._address, sim.data._address, p._address
            e.c, e.s = ctypes.addressof(ws.const), ctypes.addressof(ws.ev)
            e.bufs = ws.bufs.ctypes.data
            e.ring_t, e.ring_s = ws.ring[0].ctypes.data, ws.ring[1].ctypes.data
            e.contact = CONTACT_MODES[contact_of(sim)]
            if isinstance(sim, RigidSimulator):
                e.rigid = ctypes.addressof(sim.rigid_state)
            e.io = self.io.ctypes.data + i * row
        self._all = np.arange(n, dtype=np.intc)
        self.observe(self._all)

    def __len__(self) -> int:
        return len(self.sims)

    def run(self, idx: np.ndarray) -> np.ndarray:
        """Advance the members ``idx`` each to its pause time (``io`` column ``T_PAUSE``; from
        one call, on the fleet's threads), applying the action times its scale as the extra
        torques first where ``SET_ACTION`` is set. A member stops early with a code for
        Python: ``STRIDE`` (a lift-off landed: close the stride with
        :meth:`Simulator.finish <mjhop.sim.Simulator.finish>`), ``HEALTH`` (a fall or an
        instability, the same), ``NO_PROGRESS`` (``N_EVENTS`` reached ``MAX_EVENTS``; the
        touchdowns and split stances are counted there). Every member run is observed at its
        stop (the columns ``QPOS`` ... ``HIP_Z``).

        Parameters
        ----------
        idx
            The members to run (int array).

        Returns
        -------
        numpy.ndarray
            The code each member stopped with (``Code.RUNNING``: at its pause time).
        """
        idx = np.ascontiguousarray(idx, dtype=np.intc)
        if self._lib is None:
            for i in idx.tolist():
                self._run_python(int(i))
        elif len(idx):
            self._lib.hop_fleet_step(
                self._members, idx.ctypes.data_as(ctypes.POINTER(ctypes.c_int)), len(idx),
                self.threads,
            )  # fmt: skip
        return self.io[idx, IO.CODE].astype(np.int64)

    def observe(self, idx: np.ndarray) -> None:
        """Observe the members ``idx`` at their current state (after Python stepped them).

        Parameters
        ----------
        idx
            The members to observe (int array).
        """
        idx = np.ascontiguousarray(idx, dtype=np.intc)
        if self._lib is None:
            for i in idx.tolist():
                self._observe_python(int(i))
        elif len(idx):
            ptr = idx.ctypes.data_as(ctypes.POINTER(ctypes.c_int))
            self._lib.hop_fleet_observe(self._members, ptr, len(idx))

    def take_warning(self, i: int) -> None:
        """Move member i's last MuJoCo warning (if its last run had one) to its simulator's
        :attr:`~mjhop.sim.Simulator.mujoco_warnings`.

        Parameters
        ----------
        i
            The member.
        """
        e = self._members[i]
        if e.warned:
            self.sims[i].mujoco_warnings.append(e.warning.decode(errors="replace"))
            e.warned = 0

    def apply_action(self, i: int) -> None:
        """Member i's action times its scale as its extra torques, if ``SET_ACTION`` is set
        (``apply_action`` of ``_fleet.c`` in Python, the Python fallback's).

        Parameters
        ----------
        i
            The member.
        """
        io, ev = self.io[i], self.sims[i].ev
        if io[IO.SET_ACTION]:
            x = [float(io[IO.ACTION + j]) * float(io[IO.SCALE + j]) for j in range(3)]
            if x != list(ev.extra):
                ev.extra[:] = x
                ev.controls_changed = 1
            io[IO.SET_ACTION] = 0

    # ------------------------------------------------------------------ the Python backend
    def _run_python(self, i: int) -> None:
        """``run_member`` of ``_fleet.c`` in Python (the simulator's Python core)."""
        io, sim = self.io[i], self.sims[i]
        self.apply_action(i)
        run = self._rigid_python if isinstance(sim, RigidSimulator) else self._soft_python
        io[IO.CODE] = int(run(io, sim))
        io[IO.THREAD] = 0
        self._observe_python(i)

    @staticmethod
    def _soft_python(io: np.ndarray, sim: Simulator) -> Code:
        """``run_soft`` of ``_fleet.c`` in Python."""
        core, d = sim.core, sim.data
        t_pause = float(io[IO.T_PAUSE])
        while d.time < t_pause:
            code = core.advance(t_pause, NO_BUDGET, None)
            if code == Code.RUNNING:
                continue
            if code == Code.TOUCHDOWN:
                core.land_touchdown()
            elif code == Code.LIFTOFF:
                core.land_liftoff()
                return Code.STRIDE
            elif code == Code.LIFTOFF_HERE:
                core.land_here()
                return Code.STRIDE
            elif code == Code.AIRBORNE:
                return Code.STRIDE
            elif code != Code.SPLIT:
                return code
            if flagged(d):
                return Code.HEALTH
            sim.ev.t_step = d.time
            io[IO.N_EVENTS] += 1.0
            if io[IO.N_EVENTS] >= io[IO.MAX_EVENTS]:
                return Code.NO_PROGRESS
        return Code.RUNNING

    @staticmethod
    def _rigid_python(io: np.ndarray, sim: Simulator) -> Code:
        """``run_rigid`` of ``_fleet.c`` in Python."""
        assert isinstance(sim, RigidSimulator)
        core, rigid, d, ev = sim.core, sim.rigid, sim.data, sim.ev
        t_pause = float(io[IO.T_PAUSE])
        while d.time < t_pause:
            if ev.phase == 1:
                code = rigid.stance(t_pause, NO_BUDGET)
                if code == Code.RUNNING:
                    continue
                return code
            code = core.advance(t_pause, NO_BUDGET, None)
            if code == Code.RUNNING:
                continue
            if code != Code.TOUCHDOWN:
                return code
            core.land_touchdown()
            if flagged(d):
                return Code.HEALTH
            ev.t_step = d.time
            if rigid.impact() == Code.SLIP:
                return Code.SLIP
            io[IO.N_EVENTS] += 1.0
            if io[IO.N_EVENTS] >= io[IO.MAX_EVENTS]:
                return Code.NO_PROGRESS
        return Code.RUNNING

    def _observe_python(self, i: int) -> None:
        """``observe`` of ``_fleet.c`` in Python."""
        io, sim, p = self.io[i], self.sims[i], self._scratch[i]
        m, d, c = sim.model, sim.data, sim.workspace.const
        io[IO.QPOS : IO.QPOS + 6] = d.qpos
        io[IO.QVEL : IO.QVEL + 6] = d.qvel
        io[IO.PHASE], io[IO.K_V], io[IO.TIME] = sim.ev.phase, sim.ev.K_v, d.time
        p.qvel[:] = d.qvel
        p.qpos[:] = d.qpos
        for stage in (mujoco.mj_kinematics, mujoco.mj_comPos, mujoco.mj_comVel):
            stage(m, p)
        mujoco.mj_subtreeVel(m, p)
        r = c.root
        io[IO.X_G], io[IO.Z_G] = p.subtree_com[r, 0], p.subtree_com[r, 2]
        io[IO.XDOT_G], io[IO.HIP_Z] = p.subtree_linvel[r, 0], p.site_xpos[c.site_D, 2]
