"""The ideal (rigid, inelastic, no-slip) contact inside MuJoCo: impact map and pinned twin.

:func:`impact_velocity` is the F2G jump (5)-(6), qdot+ = (I - P_c) qdot-, with
P_c = H^-1 G^T (G H^-1 G^T)^-1 G built from MuJoCo's own mass matrix H and the x and z rows G
of the tiptoe Jacobian (the constraint (10); its y row is zero and would make G H^-1 G^T
singular). :func:`pinned_model` is the fixed-base twin of the hopper: the same MJCF with the
tiptoe slides removed, i.e. the stance phase (3) with the tiptoe pinned exactly.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from mjhop.params import load_spec


def tiptoe_jacobian(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """G = d(x_A, z_A)/dq, the 2 x nv Jacobian of the constraint (10).

    Parameters
    ----------
    model
        The hopper's MuJoCo model.
    data
        Its data, with the kinematics computed at the configuration of interest.

    Returns
    -------
    numpy.ndarray
        G, shape (2, nv): the x and z rows of the tiptoe site's Jacobian.
    """
    jacp = np.zeros((3, model.nv))
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "A")
    mujoco.mj_jacSite(model, data, jacp, None, site)
    return jacp[[0, 2]]


def mass_matrix(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """H(q) of eq. (1), dense (needs ``mj_forward`` or ``mj_step1`` first).

    Parameters
    ----------
    model
        The hopper's MuJoCo model.
    data
        Its data, after ``mj_forward`` or ``mj_step1``.

    Returns
    -------
    numpy.ndarray
        H, shape (nv, nv).
    """
    H = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, H)
    return H


def constraint_projector(H: np.ndarray, G: np.ndarray) -> np.ndarray:
    """P_c = H^-1 G^T (G H^-1 G^T)^-1 G, eq. (6).

    Parameters
    ----------
    H
        The mass matrix, shape (nv, nv) (:func:`mass_matrix`).
    G
        The constraint Jacobian, shape (2, nv) (:func:`tiptoe_jacobian`).

    Returns
    -------
    numpy.ndarray
        P_c, shape (nv, nv).
    """
    HinvGt = np.linalg.solve(H, G.T)
    return HinvGt @ np.linalg.solve(G @ HinvGt, G)


def impact_velocity(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """qdot+ = (I - P_c) qdot- at the current configuration, eq. (5).

    Parameters
    ----------
    model
        The hopper's MuJoCo model.
    data
        Its data, at the impact: ``qpos`` the configuration, ``qvel`` the velocity qdot- before
        it (``mj_forward`` is called here).

    Returns
    -------
    numpy.ndarray
        qdot+, shape (nv,): the velocity after the impact.
    """
    mujoco.mj_forward(model, data)
    P_c = constraint_projector(mass_matrix(model, data), tiptoe_jacobian(model, data))
    return (np.eye(model.nv) - P_c) @ data.qvel


def pinned_model(xml_path: str | Path | None = None) -> mujoco.MjModel:
    """The hopper with the tiptoe pinned at the origin: qpos = [th1, th12, th23, th_r] (the
    keyframes, of the full q, are dropped).

    Parameters
    ----------
    xml_path
        The hopper MJCF file (None: the package's ``assets/hopper.xml``).

    Returns
    -------
    mujoco.MjModel
        The compiled fixed-base model (nq = nv = 4).

    Raises
    ------
    mjhop.params.ModelError
        The MJCF cannot be read or fails the checks of :func:`mjhop.params.load_model`.
    """
    spec = load_spec(xml_path)
    for name in ("x_A", "z_A"):
        spec.delete(spec.joint(name))
    for element in [*spec.pairs, *spec.keys]:
        spec.delete(element)
    return spec.compile()
