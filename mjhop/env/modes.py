"""The control modes of ``mjhop/Hopper-v0`` (``control=``): what an action is, where an env step
ends, and which speed the tracking reward compares with the target (see :mod:`mjhop.env`).

* :class:`TorqueMode` (``"residual"``, ``"torque"``): an env step ends on the grid k * dt; the
  action in Box(-1, 1)^3 times the torque scale is added to the paper's law (residual) or is
  the torque alone (torque, the law off). The speed is x_G's mean velocity over the trailing
  window of one nominal stride period (shorter after a reset), kept for N envs at once by
  :class:`SpeedWindows`.
* :class:`SpeedMode` (``"speed"``): an env step is one stride, to the next lift-off; the action
  is the stride's v_d and the speed is the stride's.

A mode holds no per-episode state: the env fleet (:mod:`mjhop.env.fleet`) keeps it, as arrays
over its envs.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces

from mjhop.env.config import NOMINAL_STRIDE_PERIOD, RESIDUAL_TORQUE_SCALE, EnvConfig
from mjhop.messages import plain
from mjhop.params import SUPPORTED_SPEEDS
from mjhop.sim import Simulator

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
    #: the (t, x_G) pairs of the speed window (:class:`SpeedWindows`)
    capacity: int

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
        #: the speed window's length in env steps, plus one (the (t, x_G) pairs it keeps)
        self.capacity = max(1, round(NOMINAL_STRIDE_PERIOD / self.dt)) + 1


class SpeedMode(Mode):
    """``"speed"``: an env step is one stride; the action is its v_d (m/s, or in units of
    :data:`SPEED_ACTION_BOUND` with ``normalize_action``).

    Parameters
    ----------
    cfg
        The configuration: its ``normalize_action``.
    """

    name, law, dt, to_liftoff = "speed", True, NOMINAL_STRIDE_PERIOD, True
    capacity = 1  # no speed window: the speed is the stride's
    max_events = math.inf  # a stride ends at a lift-off or after MAX_STRIDE_TIME

    def __init__(self, cfg: EnvConfig) -> None:
        self._normalize = cfg.normalize_action
        bound = 1.0 if cfg.normalize_action else SPEED_ACTION_BOUND
        self.action_space = spaces.Box(-bound, bound, shape=(1,), dtype=np.float32)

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


class SpeedWindows:
    """The trailing windows of (t, x_G) at the ends of the env steps of N envs (a ring each, of
    ``capacity`` pairs: the oldest drops out when a new one comes), and the speed over them.

    Parameters
    ----------
    n
        The number of envs.
    capacity
        The pairs a window keeps (:attr:`TorqueMode.capacity`).
    """

    def __init__(self, n: int, capacity: int) -> None:
        self.capacity = capacity
        self.t = np.zeros((n, capacity))
        self.x = np.zeros((n, capacity))
        self.count = np.zeros(n, dtype=np.int64)
        self.head = np.zeros(n, dtype=np.int64)

    def start(self, i: int, t: float, x_G: float) -> None:
        """Env i starts an episode at time t with the CoM at x_G: its window holds that pair.

        Parameters
        ----------
        i
            The env.
        t
            The simulation time (s).
        x_G
            The CoM's horizontal position (m).
        """
        self.t[i, 0], self.x[i, 0], self.count[i], self.head[i] = t, x_G, 1, 0

    def record(self, idx: np.ndarray, t: np.ndarray, x_G: np.ndarray) -> None:
        """The pairs at the ends of the env steps of the envs ``idx``.

        Parameters
        ----------
        idx
            The envs (int array).
        t
            Their simulation times (s).
        x_G
            Their CoM positions (m).
        """
        cap = self.capacity
        full = self.count[idx] == cap
        slot = np.where(full, self.head[idx], (self.head[idx] + self.count[idx]) % cap)
        self.t[idx, slot], self.x[idx, slot] = t, x_G
        self.head[idx] = np.where(full, (self.head[idx] + 1) % cap, self.head[idx])
        self.count[idx] = np.where(full, cap, self.count[idx] + 1)

    def speed(self, idx: np.ndarray) -> np.ndarray:
        """x_G's mean velocity over the windows of the envs ``idx``: (x_new - x_old) /
        (t_new - t_old), NaN where no time has passed since the reset.

        Parameters
        ----------
        idx
            The envs (int array).

        Returns
        -------
        numpy.ndarray
            The speeds (m/s).
        """
        old = self.head[idx]
        new = (old + self.count[idx] - 1) % self.capacity
        t_old, t_new = self.t[idx, old], self.t[idx, new]
        dx = self.x[idx, new] - self.x[idx, old]
        later = t_new > t_old
        return np.where(later, dx / np.where(later, t_new - t_old, 1.0), np.nan)

    def record_one(self, i: int, t: float, x_G: float) -> None:
        """:meth:`record` for env i alone (Python numbers: cheaper for one).

        Parameters
        ----------
        i
            The env.
        t
            Its simulation time (s).
        x_G
            Its CoM position (m).
        """
        cap, count, head = self.capacity, int(self.count[i]), int(self.head[i])
        if count == cap:
            self.t[i, head], self.x[i, head] = t, x_G
            self.head[i] = (head + 1) % cap
        else:
            slot = (head + count) % cap
            self.t[i, slot], self.x[i, slot] = t, x_G
            self.count[i] = count + 1

    def speed_one(self, i: int) -> float:
        """:meth:`speed` for env i alone.

        Parameters
        ----------
        i
            The env.

        Returns
        -------
        float
            The speed (m/s), NaN where no time has passed since the reset.
        """
        old = int(self.head[i])
        new = (old + int(self.count[i]) - 1) % self.capacity
        t_old, t_new = float(self.t[i, old]), float(self.t[i, new])
        x_old, x_new = float(self.x[i, old]), float(self.x[i, new])
        return (x_new - x_old) / (t_new - t_old) if t_new > t_old else math.nan

    def row(self, i: int) -> dict[str, Any]:
        """Env i's window, for a copy of the env.

        Parameters
        ----------
        i
            The env.

        Returns
        -------
        dict[str, Any]
            Its pairs, count and head.
        """
        return {
            "t": self.t[i].copy(),
            "x": self.x[i].copy(),
            "count": int(self.count[i]),
            "head": int(self.head[i]),
        }

    def load_row(self, i: int, row: dict[str, Any]) -> None:
        """Set env i's window from :meth:`row`.

        Parameters
        ----------
        i
            The env.
        row
            A window from :meth:`row`.
        """
        self.t[i], self.x[i] = row["t"], row["x"]
        self.count[i], self.head[i] = row["count"], row["head"]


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
