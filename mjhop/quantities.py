"""The physical quantities the controller needs, read from MuJoCo's ``(model, data)``.

x_G and xdot_G: horizontal position and velocity of the overall centre of mass G (eqs. 13, 18).
Pi_A: angular momentum about the tiptoe A with absolute velocities (eq. 14),
``Pi_A = [L_G + (r_G - r_A) x M v_G]_y``. E: total mechanical energy (eqs. 15-16): kinetic,
gravitational (zero at the ground level of A) and the two spring potentials.

All are valid after ``mj_step1`` (or ``mj_forward``); :func:`com_motion` calls
``mj_subtreeVel`` itself, since MuJoCo fills the subtree velocities only on demand.
"""

from __future__ import annotations

from typing import NamedTuple

import mujoco

#: Body id of the foot, the root of the chain: its subtree is the whole hopper.
ROOT_BODY = 1


class ComMotion(NamedTuple):
    """CoM position and velocity (m, m/s) and Pi_A (kg m^2/s).

    Parameters
    ----------
    x_G
        Horizontal position of the centre of mass G (m).
    z_G
        Vertical position of G (m).
    xdot_G
        Horizontal velocity of G (m/s).
    zdot_G
        Vertical velocity of G (m/s).
    Pi_A
        Angular momentum about the tiptoe A (kg m^2/s), eq. 14.
    """

    x_G: float
    z_G: float
    xdot_G: float
    zdot_G: float
    Pi_A: float


def com_motion(model: mujoco.MjModel, data: mujoco.MjData) -> ComMotion:
    """x_G, z_G, their rates and Pi_A at the current state (calls ``mj_subtreeVel``).

    Parameters
    ----------
    model
        The hopper's MuJoCo model.
    data
        Its data, after ``mj_step1`` or ``mj_forward``.

    Returns
    -------
    ComMotion
        CoM position and velocity (m, m/s) and Pi_A (kg m^2/s).
    """
    mujoco.mj_subtreeVel(model, data)
    M = model.body_subtreemass[ROOT_BODY]
    x_G, _, z_G = data.subtree_com[ROOT_BODY]
    xdot_G, _, zdot_G = data.subtree_linvel[ROOT_BODY]
    L_Gy = data.subtree_angmom[ROOT_BODY, 1]
    return ComMotion(
        float(x_G),
        float(z_G),
        float(xdot_G),
        float(zdot_G),
        float(Pi_A_from(L_Gy, x_G - data.qpos[0], z_G - data.qpos[1], M * xdot_G, M * zdot_G)),
    )


def Pi_A_from(L_Gy: float, dx: float, dz: float, p_x: float, p_z: float) -> float:
    """y-component of L_G + r x p, with r = r_G - r_A = (dx, dz) and p = M v_G (eq. 14).

    Parameters
    ----------
    L_Gy
        y-component of the angular momentum about G (kg m^2/s).
    dx
        x_G - x_A (m).
    dz
        z_G - z_A (m).
    p_x
        Horizontal linear momentum M xdot_G (kg m/s).
    p_z
        Vertical linear momentum M zdot_G (kg m/s).

    Returns
    -------
    float
        Pi_A (kg m^2/s).
    """
    return L_Gy + dz * p_x - dx * p_z


def energy(data: mujoco.MjData) -> float:
    """Total mechanical energy E (J): MuJoCo's potential (gravity + springs) plus kinetic.

    Parameters
    ----------
    data
        The hopper's MuJoCo data, with ``energy`` computed (valid after ``mj_step1``).

    Returns
    -------
    float
        E (J).
    """
    return float(data.energy[0] + data.energy[1])
