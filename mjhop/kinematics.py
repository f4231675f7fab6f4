"""Kinematics at a given state, on a scratch ``MjData`` of its own.

The simulator's own derived fields are one step stale after ``mj_step2``, and recomputing them
in place would change the solver's warm start; so whatever needs positions or the centre of
mass at a state (the figures, ``mjhop plot``, the run log's frames, the renderer, the
environment's x_G) computes them here, and the simulator's data are never touched.
"""

from __future__ import annotations

import mujoco
import numpy as np

from mjhop.params import BODIES, SITES
from mjhop.quantities import ComMotion, com_motion


class Kinematics:
    """A scratch ``MjData`` for ``model``; the numpy views of q and qdot are made once (each
    attribute access of ``MjData`` builds a new one).

    Parameters
    ----------
    model
        The hopper's MuJoCo model.
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, BODIES[0])
        self.sites = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, s) for s in SITES]
        self._qpos, self._qvel = self.data.qpos, self.data.qvel

    def pose(self, qpos: np.ndarray | list[float]) -> mujoco.MjData:
        """Set q and compute the body and site poses and the centre of mass (``mj_kinematics``,
        ``mj_comPos``).

        Parameters
        ----------
        qpos
            The configuration q, shape (6,).

        Returns
        -------
        mujoco.MjData
            The scratch data (reused by the next call).
        """
        self._qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        return self.data

    def motion(self, qpos: np.ndarray, qvel: np.ndarray) -> ComMotion:
        """x_G, z_G, their rates and Pi_A at (q, qdot) (:func:`mjhop.quantities.com_motion`).

        Parameters
        ----------
        qpos
            The configuration q, shape (6,).
        qvel
            The velocity qdot, shape (6,).

        Returns
        -------
        ComMotion
            CoM position and velocity (m, m/s) and Pi_A (kg m^2/s).
        """
        np.copyto(self._qvel, qvel)
        self.pose(qpos)
        mujoco.mj_comVel(self.model, self.data)
        return com_motion(self.model, self.data)

    def at_rest(self, qpos: np.ndarray) -> mujoco.MjData:
        """Set q, qdot = 0 and run ``mj_forward`` (everything a renderer reads).

        Parameters
        ----------
        qpos
            The configuration q, shape (6,).

        Returns
        -------
        mujoco.MjData
            The scratch data (reused by the next call).
        """
        self._qpos[:] = qpos
        self._qvel[:] = 0.0
        mujoco.mj_forward(self.model, self.data)
        return self.data

    def paths(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(x_G, z_G) (N, 2) and the sites A-D, x and z (N, 4, 2), for each row of qpos (N, 6).

        Parameters
        ----------
        qpos
            The configurations, shape (N, 6), or one, shape (6,) (then N = 1).

        Returns
        -------
        com : numpy.ndarray
            (x_G, z_G) of each row, shape (N, 2) (m).
        points : numpy.ndarray
            x and z of the sites A, B, C, D of each row, shape (N, 4, 2) (m).
        """
        qpos = np.atleast_2d(qpos)
        com = np.empty((len(qpos), 2))
        points = np.empty((len(qpos), len(self.sites), 2))
        for i, q in enumerate(qpos):
            d = self.pose(q)
            com[i] = d.subtree_com[self.root, [0, 2]]
            points[i] = d.site_xpos[self.sites][:, [0, 2]]
        return com, points
