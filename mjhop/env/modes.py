"""The control modes of ``mjhop/Hopper-v0`` (``control=``): what an action is, where an env step
ends, and which speed the tracking reward compares with the target (see :mod:`mjhop.env`).

* :class:`TorqueMode` (``"residual"``, ``"torque"``): an env step ends on the grid k * dt; the
  action in Box(-1, 1)^3 times the torque scale is added to the paper's law (residual) or is
  the torque alone (torque, the law off). The speed is x_G's mean velocity over the trailing
  window of one nominal stride period (shorter after a reset).
* :class:`SpeedMode` (``"speed"``): an env step is one stride, to the next lift-off; the action
  is the stride's v_d and the speed is the stride's.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np
from gymnasium import spaces

from mjhop.env.config import NOMINAL_STRIDE_PERIOD, RESIDUAL_TORQUE_SCALE, EnvConfig
from mjhop.messages import plain
from mjhop.params import SUPPORTED_SPEEDS
from mjhop.sim import MAX_STRIDE_TIME, Simulator, StrideRecord

#: Half-width (m/s) of the symmetric "speed"-mode action box (in m/s, without normalize_action).
SPEED_ACTION_BOUND = max(abs(SUPPORTED_SPEEDS[0]), abs(SUPPORTED_SPEEDS[1]))


class Mode:
    """What the modes share: the action box and the check of an action against it."""

    name: str
    #: whether the paper's torque law (eqs. 11-17) runs
    law: bool
    #: the env step (s)
    dt: float
    action_space: spaces.Box
    #: the events one env step may see before it is a simulator failure (no progress)
    max_events: float
    #: whether an env step ends at the first lift-off
    to_liftoff: bool

    def check(self, action: Any) -> list[float]:
        """The action as floats; ValueError naming a wrong shape, a NaN/inf entry or an entry
        outside the box (nothing is clipped).

        Parameters
        ----------
        action
            The agent's action: an array-like of the box's shape (in ``"speed"`` mode a plain
            number too).

        Returns
        -------
        list[float]
            The action's entries.

        Raises
        ------
        ValueError
            If the action is not numeric, has the wrong shape, has a NaN or inf entry, or has
            an entry outside the action box.
        """
        shape = self.action_space.shape
        if type(action) is np.ndarray and action.shape == shape and action.dtype.kind in "fiub":
            a: list[float] = action.tolist()
        else:
            if np.iscomplexobj(action):
                raise ValueError(f"action {action!r} is complex; it must be real numbers")
            try:
                arr = np.asarray(action, dtype=np.float64)
            except (TypeError, ValueError, OverflowError):
                raise ValueError(f"action {action!r} is not an array of numbers") from None
            if self.to_liftoff and arr.shape == ():
                arr = arr.reshape(1)
            if arr.shape != shape:
                raise ValueError(
                    f"action has shape {arr.shape}, expected {shape} ({self.name} mode)"
                )
            a = arr.tolist()
        if not all(map(math.isfinite, a)):
            raise ValueError(f"action {a} has non-finite entries (NaN or inf)")
        low, high = self.action_space.low, self.action_space.high
        # as Python floats: 1e308 against a float32 bound is no overflow warning
        if any(x < lo or x > hi for x, lo, hi in zip(a, low.tolist(), high.tolist())):
            raise ValueError(
                f"action {a} is outside the action space [{low.tolist()}, {high.tolist()}] "
                f"({self.name} mode); it is not clipped"
            )
        return [float(x) for x in a]


class TorqueMode(Mode):
    """``"residual"`` and ``"torque"``: env step k ends at k * dt (``control_dt``, a multiple
    of the model's time step).

    Parameters
    ----------
    cfg
        The configuration: its ``control``, ``control_dt`` and ``torque_scale``.
    sim
        The simulator: its time step and its motors' torque limits.

    Raises
    ------
    ValueError
        If ``control_dt`` is not a positive multiple of the model's time step, or, in
        ``"torque"`` mode, ``torque_scale`` exceeds the motors' torque limits.
    """

    to_liftoff = False

    def __init__(self, cfg: EnvConfig, sim: Simulator) -> None:
        self.name, self.law = cfg.control, cfg.control == "residual"
        self.n_sub = _steps_per_env_step(cfg.control_dt, sim.dt)
        self.dt = self.n_sub * sim.dt
        self.max_events = 4 * self.n_sub + 100
        limits = sim.torque_limits
        default = RESIDUAL_TORQUE_SCALE if self.law else limits
        scale = cfg.torque_scale if cfg.torque_scale is not None else default
        if not self.law and any(s > lim for s, lim in zip(scale, limits)):
            raise ValueError(
                f"torque_scale={cfg.torque_scale!r} exceeds the motors' torque limits "
                f"{limits} N m (the MJCF's ctrlrange): the action box would be clipped"
            )
        self.scale = (float(scale[0]), float(scale[1]), float(scale[2]))
        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        window = max(1, round(NOMINAL_STRIDE_PERIOD / self.dt))
        self._window: deque[tuple[float, float]] = deque(maxlen=window + 1)
        self._k = 0

    def reset(self, t: float, x_G: float) -> None:
        """Start an episode at time ``t`` with the CoM at ``x_G``.

        Parameters
        ----------
        t
            The simulation time at the reset (s).
        x_G
            The CoM's horizontal position (m).
        """
        self._k = 0
        self._window.clear()
        self._window.append((t, x_G))

    def apply(self, sim: Simulator, a: list[float], target: float) -> tuple[float, float]:
        """Set the extra torque; the step's v_d (the target) and the mean squared action.

        Parameters
        ----------
        sim
            The simulator; its ``extra_torque`` is set to the action times the torque scale
            (N m).
        a
            The checked action: three entries in [-1, 1] for (th12, th23, th_r).
        target
            The current target speed (m/s).

        Returns
        -------
        tuple[float, float]
            The step's v_d (``target``, m/s) and the mean of the squared action entries.
        """
        a0, a1, a2 = a
        s0, s1, s2 = self.scale
        sim.extra_torque = (a0 * s0, a1 * s1, a2 * s2)
        self._k += 1
        return target, (a0 * a0 + a1 * a1 + a2 * a2) / 3.0

    def t_stop(self, sim: Simulator) -> float:
        """Where the current env step ends: the grid time k * dt, to the nearest MuJoCo step.

        Parameters
        ----------
        sim
            The simulator (its time step).

        Returns
        -------
        float
            The stop time (s): k * dt less half a MuJoCo step.
        """
        return self._k * self.dt - 0.5 * sim.dt

    def record(self, t: float, x_G: float) -> None:
        """The CoM position at the end of an env step.

        Parameters
        ----------
        t
            The simulation time at the end of the env step (s).
        x_G
            The CoM's horizontal position (m).
        """
        self._window.append((t, x_G))

    def speed(self, stride: StrideRecord | None) -> float:
        """The speed measure of the tracking reward: x_G's mean velocity over the trailing
        window.

        Parameters
        ----------
        stride
            The stride completed in the env step, if any (not used in this mode).

        Returns
        -------
        float
            The mean velocity (m/s); NaN if no time has passed since the reset.
        """
        (t_old, x_old), (t_new, x_new) = self._window[0], self._window[-1]
        return (x_new - x_old) / (t_new - t_old) if t_new > t_old else math.nan


class SpeedMode(Mode):
    """``"speed"``: an env step is one stride; the action is its v_d (m/s, or in units of
    :data:`SPEED_ACTION_BOUND` with ``normalize_action``).

    Parameters
    ----------
    cfg
        The configuration: its ``normalize_action``.
    """

    name, law, dt, to_liftoff = "speed", True, NOMINAL_STRIDE_PERIOD, True
    max_events = math.inf  # a stride ends at a lift-off or after MAX_STRIDE_TIME

    def __init__(self, cfg: EnvConfig) -> None:
        self._normalize = cfg.normalize_action
        bound = 1.0 if cfg.normalize_action else SPEED_ACTION_BOUND
        self.action_space = spaces.Box(-bound, bound, shape=(1,), dtype=np.float32)

    def reset(self, t: float, x_G: float) -> None:
        """Start an episode (nothing to remember).

        Parameters
        ----------
        t
            The simulation time at the reset (s); not used.
        x_G
            The CoM's horizontal position (m); not used.
        """

    def apply(self, sim: Simulator, a: list[float], target: float) -> tuple[float, float]:
        """Set v_d; the step's v_d and the mean squared action (no control cost: 0).

        Parameters
        ----------
        sim
            The simulator; its ``v_d`` is set.
        a
            The checked action: one entry, v_d in m/s (with ``normalize_action``, in units of
            :data:`SPEED_ACTION_BOUND`).
        target
            The current target speed (m/s); not used (the action is the v_d).

        Returns
        -------
        tuple[float, float]
            The stride's v_d (m/s) and 0.0.
        """
        v_d = a[0] * SPEED_ACTION_BOUND if self._normalize else a[0]
        sim.v_d = v_d
        return v_d, 0.0

    def t_stop(self, sim: Simulator) -> float:
        """The latest end of the stride: :data:`MAX_STRIDE_TIME` from now.

        Parameters
        ----------
        sim
            The simulator (its current time).

        Returns
        -------
        float
            The stop time (s).
        """
        return sim.time + MAX_STRIDE_TIME

    def record(self, t: float, x_G: float) -> None:
        """Nothing: the speed is the stride's.

        Parameters
        ----------
        t
            The simulation time at the end of the env step (s); not used.
        x_G
            The CoM's horizontal position (m); not used.
        """

    def speed(self, stride: StrideRecord | None) -> float:
        """The speed measure of the tracking reward: the stride's speed (eq. 18).

        Parameters
        ----------
        stride
            The stride completed in the env step, if any.

        Returns
        -------
        float
            The stride's speed (m/s); NaN without a stride.
        """
        return float(stride.speed) if stride is not None else math.nan


def make_mode(cfg: EnvConfig, sim: Simulator) -> TorqueMode | SpeedMode:
    """The mode ``cfg.control`` names.

    Parameters
    ----------
    cfg
        The configuration.
    sim
        The simulator (used by the torque modes).

    Returns
    -------
    TorqueMode | SpeedMode
        A :class:`SpeedMode` for ``"speed"``, a :class:`TorqueMode` otherwise.
    """
    return SpeedMode(cfg) if cfg.control == "speed" else TorqueMode(cfg, sim)


def _steps_per_env_step(control_dt: float, sim_dt: float) -> int:
    """MuJoCo steps per env step; ValueError if ``control_dt`` is not a multiple of dt."""
    n_sub = round(control_dt / sim_dt) if math.isfinite(control_dt) else 0
    if n_sub < 1 or abs(n_sub * sim_dt - control_dt) > 1e-9 * max(control_dt, 1.0):
        raise ValueError(
            f"control_dt={plain(control_dt)} s must be a positive multiple of the model's "
            f"time step {sim_dt} s"
        )
    return n_sub
