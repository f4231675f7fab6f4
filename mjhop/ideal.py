"""The ideal (rigid, inelastic, no-slip) contact inside MuJoCo: impact map and pinned twin.

:func:`impact_velocity` is the F2G jump (5)-(6), qdot+ = (I - P_c) qdot-, with
P_c = H^-1 G^T (G H^-1 G^T)^-1 G built from MuJoCo's own mass matrix H and the x and z rows G
of the tiptoe Jacobian (the constraint (10); its y row is zero and would make G H^-1 G^T
singular). :func:`pinned_model` is the fixed-base twin of the hopper: the same MJCF with the
tiptoe slides removed, i.e. the stance phase (3) with the tiptoe pinned exactly, and
:func:`pin_reaction` its reaction lambda = (lambda_x, lambda_z) of eq. (7);
:func:`contact_free_model` is the flight twin (the tiptoe contact removed) and
:func:`tiptoe_friction` the friction coefficient that bounds |lambda_x| / lambda_z.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from mjhop.params import ModelError, load_spec

#: The tiptoe's contact pair in the MJCF (its sliding friction bounds the rigid stance).
TIPTOE_PAIR = "tiptoe_floor"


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


def impact_impulse(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """The impulse Lambda = -(G H^-1 G^T)^-1 G qdot- of the impact (5)-(6) on the tiptoe
    (N s; qdot+ = qdot- + H^-1 G^T Lambda), at the current state after ``mj_forward``.

    Parameters
    ----------
    model
        The hopper's MuJoCo model.
    data
        Its data at the impact (``qvel`` is qdot-), after ``mj_forward``.

    Returns
    -------
    numpy.ndarray
        (Lambda_x, Lambda_z), shape (2,).
    """
    H, G = mass_matrix(model, data), tiptoe_jacobian(model, data)
    return -np.linalg.solve(G @ np.linalg.solve(H, G.T), G @ data.qvel)


def pin_reaction(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[float, float]:
    """(lambda_x, lambda_z): the force of the pin on the tiptoe in the pinned twin (eq. 7),
    from the interaction force of the foot with the world.

    Parameters
    ----------
    model
        The pinned twin (:func:`pinned_model`).
    data
        Its data after ``mj_forward`` at the state and controls of interest
        (``mj_rnePostConstraint`` is called here).

    Returns
    -------
    tuple[float, float]
        lambda_x and lambda_z (N); the stance holds while lambda_z > 0.
    """
    mujoco.mj_rnePostConstraint(model, data)
    return float(data.cfrc_int[1, 3]), float(data.cfrc_int[1, 5])


def tiptoe_friction(model: mujoco.MjModel) -> float:
    """The sliding friction coefficient mu of the tiptoe's contact pair: a rigid stance
    holds without slip while |lambda_x| <= mu lambda_z.

    Parameters
    ----------
    model
        The hopper's model with its contact pair (not the contact-free twin).

    Returns
    -------
    float
        mu, the pair's first friction coefficient.

    Raises
    ------
    mjhop.params.ModelError
        If the model has no pair named :data:`TIPTOE_PAIR`.
    """
    pair = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_PAIR, TIPTOE_PAIR)
    if pair < 0:
        raise ModelError(f"the model has no contact pair {TIPTOE_PAIR!r} (see hopper.xml)")
    return float(model.pair_friction[pair, 0])


def contact_free_model(xml_path: str | Path | None = None) -> mujoco.MjModel:
    """The full hopper without its tiptoe contact: the flight vector field f_F (eq. 3).

    Parameters
    ----------
    xml_path
        The MJCF (None: the package's hopper.xml).

    Returns
    -------
    mujoco.MjModel
        The compiled model with every contact pair deleted.

    Raises
    ------
    mjhop.params.ModelError
        If the MJCF cannot be read or fails :func:`mjhop.params.load_model`'s checks.
    """
    spec = load_spec(xml_path)
    for pair in list(spec.pairs):
        spec.delete(pair)
    return spec.compile()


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
