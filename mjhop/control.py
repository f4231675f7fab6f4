"""The paper's controller: stance/flight torques (11)-(17) and the speed loop (18)-(22).

The torque laws are pure functions of the phase and a few scalars, written with nothing but
arithmetic and a sign of a real part, so that they evaluate on complex numbers: the reference
model differentiates them exactly by complex step. Both models (MuJoCo and the reference ODE)
call these same functions.

The controller's discrete state, the phase and K_v, changes only at events (touchdown F2G,
lift-off G2F), which the simulator locates. :class:`ControlCallback` adapts the law to MuJoCo's
global control callback for users who call ``mj_step`` themselves; it reads the phase and K_v
but never changes them, because MuJoCo invokes the callback from ``mj_forward`` too.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from enum import IntEnum
from typing import Any, TypeVar

import mujoco

from mjhop.params import Gains
from mjhop.quantities import com_motion, energy

S = TypeVar("S", float, complex)


class Phase(IntEnum):
    """The smooth phase the hybrid system is in (Sec. 2.2)."""

    FLIGHT = 0
    STANCE = 1


def _sgn(x: S) -> float:
    """sgn of the real part: piecewise constant, so its complex-step derivative is 0."""
    r = x.real
    return 1.0 if r > 0 else (-1.0 if r < 0 else 0.0)


def x_Delta(g: Gains, Pi_A: S, K_v: S) -> S:
    """Nominal tiptoe offset x_Delta = P_Pi Pi_A - K_v (eq. 14).

    Parameters
    ----------
    g
        Controller gains (uses ``P_Pi``).
    Pi_A
        Angular momentum about the tiptoe A (kg m^2/s).
    K_v
        Speed-loop offset (m).

    Returns
    -------
    S
        x_Delta (m), real or complex as the arguments.
    """
    return g.P_Pi * Pi_A - K_v


def flight_torques(
    g: Gains,
    th12dot: S,
    th23dot: S,
    x_A: S,
    xdot_A: S,
    x_G: S,
    xdot_G: S,
    Pi_A: S,
    K_v: S,
) -> tuple[S, S, S]:
    """(M_B, M_C, M_D) in flight, eqs. (11)-(13): joint dampers and the tiptoe placement PD.

    Parameters
    ----------
    g
        Controller gains (uses ``D_B``, ``D_C``, ``P``, ``D``, ``P_Pi``).
    th12dot
        Ankle angle rate (rad/s).
    th23dot
        Knee angle rate (rad/s).
    x_A
        Horizontal position of the tiptoe A (m).
    xdot_A
        Horizontal velocity of the tiptoe A (m/s).
    x_G
        Horizontal position of the centre of mass G (m).
    xdot_G
        Horizontal velocity of the centre of mass G (m/s).
    Pi_A
        Angular momentum about the tiptoe A (kg m^2/s).
    K_v
        Speed-loop offset (m).

    Returns
    -------
    tuple[S, S, S]
        The torques (M_B, M_C, M_D) at the ankle, knee and hip (N m).
    """
    M_B = -g.D_B * th12dot
    M_C = -g.D_C * th23dot
    M_D = g.P * (x_A - (x_G + x_Delta(g, Pi_A, K_v))) + g.D * (xdot_A - xdot_G)
    return M_B, M_C, M_D


def stance_torques(g: Gains, th12: S, th23: S, th_r: S, th_rdot: S, E: S) -> tuple[S, S, S]:
    """(M_B, M_C, M_D) in stance, eqs. (15)-(17): energy regulation and the wheel spring-damper.

    The paper prints sgn(-th23) for the knee (16). In this project's angle convention (every
    angle counter-clockwise positive, th12 < 0 and th23 > 0 in the working posture) that reading
    drives the knee against the ankle and pumps no energy into the model; the reading used here,
    M_C = P_E (E - E0) sgn(th23), drives both joints towards extension when E < E0.

    Parameters
    ----------
    g
        Controller gains (uses ``P_E``, ``E0``, ``P_r``, ``D_r``).
    th12
        Ankle angle (rad).
    th23
        Knee angle (rad).
    th_r
        Reaction-wheel angle (rad).
    th_rdot
        Reaction-wheel angle rate (rad/s).
    E
        Total mechanical energy (J).

    Returns
    -------
    tuple[S, S, S]
        The torques (M_B, M_C, M_D) at the ankle, knee and hip (N m).
    """
    e = g.P_E * (E - g.E0)
    M_B = e * _sgn(th12)
    M_C = e * _sgn(th23)
    M_D = -g.P_r * th_r - g.D_r * th_rdot
    return M_B, M_C, M_D


def sigma(x_G: S, x_G_prev: S, T: S, v_d: float) -> S:
    """Speed-loop output sigma = x_G(t+T) - x_G(t) - T v_d (eq. 18), evaluated at lift-off.

    Parameters
    ----------
    x_G
        Horizontal CoM position at this lift-off, x_G(t+T) (m).
    x_G_prev
        Horizontal CoM position at the previous lift-off, x_G(t) (m).
    T
        Time between the two lift-offs (s).
    v_d
        Target speed (m/s).

    Returns
    -------
    S
        sigma (m).
    """
    return x_G - x_G_prev - T * v_d


def K_v_update(K_v: S, sigma_: S, P_sigma: float) -> S:
    """The lift-off jump of K_v, g_G2F^{K_v} = K_v - P_sigma sigma (eq. 22).

    Parameters
    ----------
    K_v
        Speed-loop offset before the jump (m).
    sigma_
        Speed-loop output sigma at this lift-off (m), see :func:`sigma`.
    P_sigma
        Speed-loop gain (dimensionless).

    Returns
    -------
    S
        K_v after the jump (m).
    """
    return K_v - P_sigma * sigma_


def mujoco_torques(
    model: mujoco.MjModel, data: mujoco.MjData, g: Gains, phase: Phase, K_v: float
) -> tuple[float, float, float]:
    """The torques of ``phase`` at MuJoCo's current state (valid after ``mj_step1``).

    Parameters
    ----------
    model
        The hopper's MuJoCo model.
    data
        Its data, at the state to evaluate.
    g
        Controller gains.
    phase
        Which law applies: stance (eqs. 15-17) or flight (eqs. 11-13).
    K_v
        Speed-loop offset (m), used in flight only.

    Returns
    -------
    tuple[float, float, float]
        The torques (M_B, M_C, M_D) at the ankle, knee and hip (N m).
    """
    qpos, qvel = data.qpos, data.qvel
    if phase is Phase.STANCE:
        return stance_torques(g, qpos[3], qpos[4], qpos[5], qvel[5], energy(data))
    cm = com_motion(model, data)
    return flight_torques(g, qvel[3], qvel[4], qpos[0], qvel[0], cm.x_G, cm.xdot_G, cm.Pi_A, K_v)


class ControlCallback:
    """The control law as MuJoCo's control callback: ``callback(model, data)`` sets ``data.ctrl``.

    ``phase`` and ``K_v`` are read, never written, by the call: whoever locates the events
    (F2G, G2F) sets them between steps. Use :meth:`installed` to make it MuJoCo's global
    callback for a block, with the previous callback restored afterwards.

    Parameters
    ----------
    gains
        Controller gains.
    phase
        The initial phase.
    K_v
        The initial speed-loop offset (m).
    """

    def __init__(self, gains: Gains, phase: Phase = Phase.FLIGHT, K_v: float = 0.0) -> None:
        self.gains = gains
        self.phase = phase
        self.K_v = K_v

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        data.ctrl[:] = mujoco_torques(model, data, self.gains, self.phase, self.K_v)

    @contextlib.contextmanager
    def installed(self) -> Iterator[ControlCallback]:
        """Install as ``mujoco.set_mjcb_control`` for the block; restore the previous one.

        Yields
        ------
        ControlCallback
            This callback, installed.
        """
        previous: Callable[[Any, Any], None] | None = mujoco.get_mjcb_control()
        mujoco.set_mjcb_control(self)
        try:
            yield self
        finally:
            mujoco.set_mjcb_control(previous)
