"""Gymnasium environment ``mjhop/Hopper-v0``: the paper's hopper with its speed target exposed.

The environment wraps :class:`mjhop.sim.Simulator` (same MJCF, controller, event location and
fall detection) and follows Gymnasium's ``Hopper-v5`` in naming and behaviour where it can.
``gymnasium.make("mjhop:mjhop/Hopper-v0", control="residual", target_speed=0.5)``.

Control modes (``control=``)
----------------------------
* ``"residual"`` (default): the action adds torques to the paper's controller, eqs. (11)-(17),
  with the speed loop (18)-(22) tracking the episode's target. A zero action is the paper's gait.
* ``"torque"``: the paper's torque law is off; the action is the three joint torques alone.
  (Phases and K_v are still tracked by the simulator and observed.)
* ``"speed"``: stride level. One env step is one stride, lift-off to lift-off; the action is the
  v_d the speed loop (18)-(22) tracks during that stride.

In the torque modes one env step lasts ``control_dt`` (default 0.01 s = 100 MuJoCo steps of
1e-4 s; a multiple of the model's time step). Env steps end on the fixed grid ``k * control_dt``
after the reset; an event-located step can make one env step up to one MuJoCo step shorter or
longer. ``dt`` is ``control_dt`` in the torque modes and ``NOMINAL_STRIDE_PERIOD`` (0.27 s; the
gait's period is 0.26-0.28 s over the supported speeds) in ``"speed"`` mode;
``metadata["render_fps"] = 1 / dt``.

Action space
------------
Torque modes: ``Box(-1, 1, (3,), float32)``; action ``a`` gives the torques
``tau = a * torque_scale`` (N m) on (th12, th23, th_r), i.e. (M_B, M_C, M_D) of Fig. 1. An
action outside the box raises ``ValueError`` (nothing is clipped; wrap the env in
``gymnasium.wrappers.ClipAction`` if your agent needs that). Default ``torque_scale``:

=========  ================  ======================================================
mode       torque_scale N m  why
=========  ================  ======================================================
torque     (500, 500, 400)   the motors' torque limits (the MJCF's ``ctrlrange``)
residual   (40, 40, 25)      about 10 % of them: corrections around the paper's law
=========  ================  ======================================================

In torque mode a ``torque_scale`` above the limits is refused (the box would be clipped); in
residual mode the law plus the residual saturates at the limits, as a motor does.

``"speed"`` mode: ``Box(-0.65, 0.65, (1,), float32)`` in m/s, the supported range
``mjhop.params.SUPPORTED_SPEEDS``: the v_d of the next stride (``info["v_d"]``). A plain float
is accepted too.

Observation space
-----------------
``Box(float64)`` of 14 numbers (15 with ``exclude_current_positions_from_observation=False``,
which prepends x_A); bounds are finite (``healthy_state_range`` for the state entries):

===  ==========  ====================================================  =====
idx  name        meaning                                               unit
===  ==========  ====================================================  =====
0    z_A         tiptoe height                                         m
1    th1         foot angle from the horizontal                        rad
2    th12        ankle angle (relative)                                rad
3    th23        knee angle (relative)                                 rad
4    th_r        reaction-wheel angle (relative to the thigh)          rad
5    xdot_A      tiptoe horizontal velocity                            m/s
6    zdot_A      tiptoe vertical velocity                              m/s
7-10 th*dot      angular velocities of th1, th12, th23, th_r           rad/s
11   phase       0 flight, 1 stance (the simulator's located phase)    -
12   K_v         the speed loop's gain (eq. 14), updated at lift-off   m
13   v_target    the episode's target speed                            m/s
===  ==========  ====================================================  =====

Reward
------
``reward = reward_survive + reward_speed + reward_ctrl`` (each term is in ``info``):

* ``reward_survive = healthy_reward`` (default 1) on every step that does not terminate, in
  every mode (so that ending an episode early never pays).
* ``reward_speed = -speed_cost_weight * (v - v_target)^2`` (default weight 10): in the torque
  modes ``v`` is the CoM's mean horizontal velocity over the env step, (x_G(t1) - x_G(t0)) /
  (t1 - t0); in ``"speed"`` mode it is the stride speed (x_G difference over the period, the
  speed loop's own measure, eq. 18).
* ``reward_ctrl = -ctrl_cost_weight * |a|^2`` (default 1e-3, the normalised action) in the torque
  modes; 0 in ``"speed"`` mode.

Episode end
-----------
``terminated=True`` on a fall (the simulator's criteria, :data:`mjhop.sim.FALL_KINDS`: the
ankle, knee or hip below the ground, the hip below 0.4 m, a joint faster than 100 rad/s, or
three strides in a row shorter than 0.05 s; the detail starts with the kind), on a simulator
failure (MuJoCo instability, non-finite state: a bug, never seen in the robustness runs of the
README), when an observed state entry leaves ``healthy_state_range`` (default (-1e3, 1e3); x_A
is exempt), and in ``"speed"`` mode when no lift-off comes within 5 s. ``info["termination"]``
is then one of ``"fall"``, ``"simulation_error"``, ``"state_out_of_range"``, ``"no_liftoff"``
and ``info["termination_detail"]`` the message. After a simulator failure the observation (and
``info``'s x_G, xdot_G, time) is the one from before the failing step, since MuJoCo may have reset
its data or the state is not finite; an out-of-range observation is clipped into the box.
Truncation comes from the ``TimeLimit`` of the registration (1000 env steps by default).

Reset
-----
The target is ``target_speed`` (a float, or a ``(low, high)`` range sampled uniformly at every
reset; default the whole supported range), or ``options["target_speed"]`` for one episode. The
start state is the lift-off state of the periodic gait at the target, linearly interpolated in
v_d from ``orbits_file`` (default ``assets/orbits.json``, written by ``mjhop-analyse orbits``;
targets beyond the grid take the nearest end) when that file exists and matches the MJCF and
the gains (P_sigma excepted: the orbit does not depend on it); otherwise the standing drop of
:func:`mjhop.params.standing_drop`. ``info["reset_from"]`` says which. Reset noise
``U(-s, s)``, ``s = reset_noise_scale``, is added to th1, th12, th23, th_r and all six
velocities; for z_A and zdot_A its absolute value (the tiptoe never starts in or into the
floor). x_A is then set so that x_G = 0.

The file is read with :mod:`mjhop.gait` (``{"mjcf_sha256": ..., "gains": {...}, "orbits":
[{"v_d": ..., "period": ..., "x_hat": [13 numbers]}, ...]}``); a mismatch warns once, at
construction.

Info
----
Every step: ``x_G``, ``xdot_G`` (CoM, m and m/s), ``phase``, ``time`` (s), ``target_speed``,
``v_d`` (what the speed loop tracked), ``x_velocity`` (the ``v`` of ``reward_speed``),
``n_strides`` and the reward terms; ``stride`` (a dict of :class:`mjhop.sim.StrideRecord`:
speed, period, sigma, K_v, apexes, ...) at a step in which a stride completed (the last one if
several); ``termination`` and ``termination_detail`` at a terminal step.

Rendering
---------
``render_mode`` ``"rgb_array"`` ((height, width, 3) uint8), ``"depth_array"`` ((height, width)
float32, metres) or ``"human"`` (MuJoCo's passive viewer, paced to real time; it needs a display,
and on Linux construction fails with a clear error without one).
:meth:`HopperEnv.render_segmentation` gives (height, width, 2) int32 (object id, object type)
with -1 for the background. Off-screen rendering uses :class:`mujoco.Renderer`, created on the
first render; headless machines need ``MUJOCO_GL=egl`` (or ``osmesa``) set before ``mujoco`` is
imported. ``camera``: ``None`` (default) is a camera tracking the hopper's CoM from the side; a
name or id selects an MJCF camera (-1: MuJoCo's free camera).
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any, Literal, SupportsFloat

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import logger, spaces, utils

from mjhop.gait import ORBITS_JSON, GaitTable, mjcf_sha256
from mjhop.params import (
    MODEL_XML,
    N_Q,
    SUPPORTED_SPEEDS,
    Gains,
    com_offset_x,
    load_gains,
    standing_drop,
)
from mjhop.quantities import ROOT_BODY
from mjhop.sim import MAX_STRIDE_TIME, Event, SimulationError, Simulator

ControlMode = Literal["residual", "torque", "speed"]
CONTROL_MODES: tuple[str, ...] = ("residual", "torque", "speed")
RENDER_MODES: list[str] = ["human", "rgb_array", "depth_array"]

#: Default time per env step in the torque modes (s): 100 MuJoCo steps at dt = 1e-4.
DEFAULT_CONTROL_DT = 0.01
#: Time per env step assumed in "speed" mode (s); the gait's period is 0.26-0.28 s.
NOMINAL_STRIDE_PERIOD = 0.27
#: Torque per unit action (N m) on (th12, th23, th_r) in "residual" mode; in "torque" mode the
#: default is the motors' torque limits (the MJCF's ``ctrlrange``), so the box maps onto them.
RESIDUAL_TORQUE_SCALE = (40.0, 40.0, 25.0)
#: Half-width (m/s) of the symmetric "speed"-mode action box.
SPEED_ACTION_BOUND = max(abs(SUPPORTED_SPEEDS[0]), abs(SUPPORTED_SPEEDS[1]))
#: Observation bound for x_A (m), which is exempt from the healthy state range.
X_A_BOUND = 1e6
DEFAULT_CAMERA_CONFIG: dict[str, float] = {
    "trackbodyid": ROOT_BODY,
    "distance": 3.0,
    "azimuth": 90.0,
    "elevation": -5.0,
}
DEFAULT_SIZE = 480


def load_gait_table(path: str | Path, mjcf: str | Path, gains: Gains) -> GaitTable | None:
    """The gait table of ``path`` (:mod:`mjhop.gait`) if it fits the MJCF (SHA-256 of its bytes)
    and the gains; else ``None``, with a warning saying why. P_sigma is exempt: on the orbit
    sigma = 0, so the orbit, K_v included, does not depend on it."""
    path = Path(path)
    try:
        table = GaitTable.from_json(json.loads(path.read_text()))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        warnings.warn(
            f"ignoring {path} ({type(exc).__name__}: {exc}); resets use the standing drop",
            stacklevel=3,
        )
        return None
    why = table.mismatch(gains, mjcf_sha256(mjcf))
    if why is not None:
        warnings.warn(f"ignoring {path}: {why}; resets use the standing drop", stacklevel=3)
        return None
    return table


def _speed_range(target: float | Sequence[float], what: str) -> tuple[float, float]:
    """(low, high) of a target speed or range, checked against SUPPORTED_SPEEDS."""
    lo_ok, hi_ok = SUPPORTED_SPEEDS
    if isinstance(target, (int, float, np.floating, np.integer)):
        low = high = float(target)
    else:
        try:
            low, high = (float(x) for x in target)
        except (TypeError, ValueError):
            raise ValueError(
                f"{what}={target!r} must be a speed in m/s or a (low, high) range"
            ) from None
    if not (math.isfinite(low) and math.isfinite(high)) or low > high:
        raise ValueError(f"{what}={target!r} must be finite with low <= high")
    if low < lo_ok or high > hi_ok:
        raise ValueError(
            f"{what}={target!r} m/s is outside the supported speed range "
            f"[{lo_ok}, {hi_ok}] m/s (mjhop.params.SUPPORTED_SPEEDS)"
        )
    return low, high


class HopperEnv(gym.Env[np.ndarray, np.ndarray], utils.EzPickle):
    """The hopper of the paper as a Gymnasium environment; see the module docstring for the
    observation layout, the action scaling, the reward terms and the episode end."""

    metadata: dict[str, Any] = {"render_modes": RENDER_MODES, "render_fps": 100.0}
    action_space: spaces.Box
    observation_space: spaces.Box

    def __init__(
        self,
        target_speed: float | tuple[float, float] = SUPPORTED_SPEEDS,
        control: ControlMode = "residual",
        control_dt: float = DEFAULT_CONTROL_DT,
        xml_file: str | Path | None = None,
        reset_noise_scale: float = 5e-3,
        render_mode: str | None = None,
        width: int = DEFAULT_SIZE,
        height: int = DEFAULT_SIZE,
        camera: str | int | None = None,
        gains: Gains | Mapping[str, float] | str | Path | None = None,
        torque_scale: float | Sequence[float] | None = None,
        healthy_reward: float = 1.0,
        speed_cost_weight: float = 10.0,
        ctrl_cost_weight: float = 1e-3,
        healthy_state_range: tuple[float, float] = (-1e3, 1e3),
        exclude_current_positions_from_observation: bool = True,
        orbits_file: str | Path | None = ORBITS_JSON,
    ) -> None:
        utils.EzPickle.__init__(
            self,
            target_speed=target_speed,
            control=control,
            control_dt=control_dt,
            xml_file=xml_file,
            reset_noise_scale=reset_noise_scale,
            render_mode=render_mode,
            width=width,
            height=height,
            camera=camera,
            gains=gains,
            torque_scale=torque_scale,
            healthy_reward=healthy_reward,
            speed_cost_weight=speed_cost_weight,
            ctrl_cost_weight=ctrl_cost_weight,
            healthy_state_range=healthy_state_range,
            exclude_current_positions_from_observation=exclude_current_positions_from_observation,
            orbits_file=orbits_file,
        )
        if control not in CONTROL_MODES:
            raise ValueError(f"control={control!r}: choose one of {', '.join(CONTROL_MODES)}")
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode={render_mode!r}: choose None or one of {RENDER_MODES}")
        self.control: str = control
        self._target_range = _speed_range(target_speed, "target_speed")
        for name, value in (
            ("reset_noise_scale", reset_noise_scale),
            ("healthy_reward", healthy_reward),
            ("speed_cost_weight", speed_cost_weight),
            ("ctrl_cost_weight", ctrl_cost_weight),
        ):
            if not math.isfinite(value) or (name != "healthy_reward" and value < 0):
                raise ValueError(f"{name}={value!r} must be a finite, non-negative number")
        if isinstance(gains, (str, Path)):
            gains = load_gains(gains)
        elif isinstance(gains, Mapping):
            gains = Gains().with_(**gains)
        self.gains: Gains = gains if gains is not None else Gains()
        self.xml_file = Path(xml_file) if xml_file is not None else MODEL_XML

        self.sim = Simulator(self.gains, self._target_range[0], xml_path=self.xml_file)
        self.sim.law_enabled = control != "torque"
        sim_dt = self.sim.dt

        self._n_sub = 0
        if control == "speed":
            self.dt = NOMINAL_STRIDE_PERIOD
        else:
            n_sub = round(control_dt / sim_dt) if math.isfinite(control_dt) else 0
            if n_sub < 1 or abs(n_sub * sim_dt - control_dt) > 1e-9 * max(control_dt, 1.0):
                raise ValueError(
                    f"control_dt={control_dt!r} s must be a positive multiple of the model's "
                    f"time step {sim_dt} s"
                )
            self._n_sub = n_sub
            self.dt = n_sub * sim_dt
        self.metadata = {"render_modes": list(RENDER_MODES), "render_fps": 1.0 / self.dt}

        if control == "speed":
            self._scale = np.zeros(3)
            self.action_space = spaces.Box(
                -SPEED_ACTION_BOUND, SPEED_ACTION_BOUND, shape=(1,), dtype=np.float32
            )
        else:
            limits = self.sim.torque_limits
            if torque_scale is not None:
                scale: Any = torque_scale
            else:
                scale = RESIDUAL_TORQUE_SCALE if control == "residual" else limits
            self._scale = np.broadcast_to(np.asarray(scale, dtype=float), (3,)).copy()
            if not (np.all(np.isfinite(self._scale)) and np.all(self._scale > 0)):
                raise ValueError(f"torque_scale={torque_scale!r} must be positive and finite")
            if control == "torque" and np.any(self._scale > np.asarray(limits)):
                raise ValueError(
                    f"torque_scale={torque_scale!r} exceeds the motors' torque limits "
                    f"{limits} N m (the MJCF's ctrlrange): the action box would be clipped"
                )
            self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)

        lo, hi = (float(x) for x in healthy_state_range)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"healthy_state_range={healthy_state_range!r}: need finite low < high")
        self._exclude_x = bool(exclude_current_positions_from_observation)
        n_state = 2 * N_Q - int(self._exclude_x)
        low = np.concatenate([np.full(n_state, lo), [0.0, lo, SUPPORTED_SPEEDS[0]]])
        high = np.concatenate([np.full(n_state, hi), [1.0, hi, SUPPORTED_SPEEDS[1]]])
        if not self._exclude_x:
            low[0], high[0] = -X_A_BOUND, X_A_BOUND
        self.observation_space = spaces.Box(low, high, dtype=np.float64)
        self.observation_structure = {
            "skipped_qpos": int(self._exclude_x),
            "qpos": N_Q - int(self._exclude_x),
            "qvel": N_Q,
            "phase": 1,
            "K_v": 1,
            "target_speed": 1,
        }
        self._obs_low, self._obs_high = low, high

        self._reset_noise_scale = float(reset_noise_scale)
        self._healthy_reward = float(healthy_reward)
        self._speed_cost_weight = float(speed_cost_weight)
        self._ctrl_cost_weight = float(ctrl_cost_weight)
        self.gait: GaitTable | None = None
        if orbits_file is not None and Path(orbits_file).is_file():
            self.gait = load_gait_table(orbits_file, self.xml_file, self.gains)

        if (
            render_mode == "human"
            and sys.platform.startswith("linux")
            and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
        ):
            # MuJoCo's viewer would end the process ("could not initialize GLFW")
            raise RuntimeError(
                "render_mode='human' needs a display (DISPLAY or WAYLAND_DISPLAY is not set); "
                "use 'rgb_array' on a headless machine"
            )
        self.render_mode = render_mode
        self.width, self.height = int(width), int(height)
        if self.width < 1 or self.height < 1:
            raise ValueError(f"width={width!r}, height={height!r} must be positive")
        self._camera: int | mujoco.MjvCamera = self._make_camera(camera)
        self._renderer: mujoco.Renderer | None = None
        self._viewer: Any = None
        self._last_frame_wall = 0.0

        self.target_speed = self._target_range[0]
        self._k = 0
        self._obs = np.zeros(self.observation_space.shape)
        self._i_phase = n_state
        self._healthy = (lo, hi)
        self._i_z = 0 if self._exclude_x else 1
        self._law_enabled = control != "torque"
        self._scale_tuple = (float(self._scale[0]), float(self._scale[1]), float(self._scale[2]))
        self._scratch = mujoco.MjData(self.sim.model)
        self._x_G = self._xdot_G = 0.0
        self._done: dict[str, str] | None = None

    # ------------------------------------------------------------------ reset
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode near the gait for the target (see the module docstring)."""
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - {"target_speed"})
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; known: ['target_speed']")
        if "target_speed" in options:
            low, high = _speed_range(options["target_speed"], "options['target_speed']")
        else:
            low, high = self._target_range
        target = low if low == high else float(self.np_random.uniform(low, high))
        if self.gait is not None:
            lo, hi = float(self.gait.v_d[0]), float(self.gait.v_d[-1])
            x_hat, source = self.gait.state(min(max(target, lo), hi)), "gait"
        else:
            x_hat, source = standing_drop(self.sim.params), "standing_drop"
        s = self._reset_noise_scale
        noise = self.np_random.uniform(-s, s, size=2 * N_Q)
        noise[0] = 0.0
        noise[[1, N_Q + 1]] = np.abs(noise[[1, N_Q + 1]])
        x_hat = x_hat.copy()
        x_hat[: 2 * N_Q] += noise
        x_hat[0] = -com_offset_x(self.sim.params, x_hat[:N_Q])

        self.target_speed = target
        sim = self.sim
        sim.extra_torque = (0.0, 0.0, 0.0)
        sim.reset(x_hat)
        sim.v_d = target
        self._k = 0
        self._done = None
        self._obs = self._observe()[0]
        self._x_G, self._xdot_G = self._com()
        info = {
            "x_G": self._x_G,
            "xdot_G": self._xdot_G,
            "phase": int(sim.ev.phase),
            "time": sim.time,
            "target_speed": target,
            "v_d": target,
            "n_strides": 0,
            "reset_from": source,
        }
        if self.render_mode == "human":
            self.render()
        return self._obs.copy(), info

    # ------------------------------------------------------------------ step
    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Advance one env step (``control_dt``, or one stride in ``"speed"`` mode)."""
        a = self._check_action(action)
        if self._done is not None:
            logger.warn(
                "step() called after the episode terminated "
                f"({self._done['termination']}); call reset() first"
            )
            obs = self._obs.copy()
            return obs, 0.0, True, False, {"target_speed": self.target_speed, **self._done}

        sim = self.sim
        t0, x_G0 = float(sim.data.time), self._x_G
        n0 = sim.run_state.n_strides
        if self.control == "speed":
            v_d = a[0]
            sim.v_d = v_d
            ctrl_cost = 0.0
            done = self._run(self._to_liftoff)
        else:
            v_d = self.target_speed
            a0, a1, a2 = a
            s0, s1, s2 = self._scale_tuple
            sim.extra_torque = (a0 * s0, a1 * s1, a2 * s2)
            ctrl_cost = self._ctrl_cost_weight * (a0 * a0 + a1 * a1 + a2 * a2)
            self._k += 1
            done = self._run(self._to_time)
        stride = sim.last_stride if sim.run_state.n_strides > n0 else None

        if done is None or done["termination"] != "simulation_error":
            (obs, in_box), t1 = self._observe(), float(sim.data.time)
            x_G, xdot_G = self._com()
            if done is None:
                done = self._check_state(obs, in_box, x_G + xdot_G)
        if done is not None and done["termination"] == "simulation_error":
            # MuJoCo may have reset its data, or the state is not finite: keep the last state
            obs, t1 = self._obs.copy(), t0
        else:
            self._x_G, self._xdot_G = x_G, xdot_G
        if done is not None:
            obs = np.clip(obs, self._obs_low, self._obs_high)

        if self.control == "speed":
            v = stride.speed if stride is not None else math.nan
        else:
            v = (self._x_G - x_G0) / (t1 - t0) if t1 > t0 else math.nan
        reward_speed = -self._speed_cost_weight * (v - self.target_speed) ** 2
        if not math.isfinite(reward_speed):
            reward_speed, v = 0.0, 0.0
        reward_survive = self._healthy_reward if done is None else 0.0
        reward = reward_survive + reward_speed - ctrl_cost

        info: dict[str, Any] = {
            "x_G": self._x_G,
            "xdot_G": self._xdot_G,
            "phase": int(obs[self._i_phase]),
            "time": t1,
            "target_speed": self.target_speed,
            "v_d": v_d,
            "x_velocity": v,
            "n_strides": sim.run_state.n_strides,
            "reward_survive": reward_survive,
            "reward_speed": reward_speed,
            "reward_ctrl": -ctrl_cost,
        }
        if stride is not None:
            info["stride"] = asdict(stride)
        if done is not None:
            info.update(done)
            self._done = dict(done)
        self._obs = obs
        if self.render_mode == "human":
            self.render()
        return obs.copy(), reward, done is not None, False, info

    def _check_state(self, obs: np.ndarray, in_box: bool, x: float) -> dict[str, str] | None:
        """Termination info if the new state is non-finite or outside the healthy range
        (``in_box``: from :meth:`_observe`; ``x``: the sum of x_G and xdot_G, a finiteness
        probe)."""
        if in_box and math.isfinite(x):
            return None
        if not (np.all(np.isfinite(obs)) and math.isfinite(x)):
            return {"termination": "simulation_error", "termination_detail": "non-finite state"}
        outside = (obs < self._obs_low) | (obs > self._obs_high)
        if outside.any():
            bad = np.flatnonzero(outside)
            return {
                "termination": "state_out_of_range",
                "termination_detail": f"observation entries {bad.tolist()} = "
                f"{obs[bad].tolist()} outside the observation box",
            }
        return None

    def _check_action(self, action: Any) -> list[float]:
        """The action as floats; ValueError naming a wrong shape or a NaN/inf entry."""
        shape = self.action_space.shape
        if type(action) is np.ndarray and action.shape == shape and action.dtype.kind in "fiub":
            a: list[float] = action.tolist()
        else:
            try:
                arr = np.asarray(action, dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(f"action {action!r} is not an array of numbers") from None
            if self.control == "speed" and arr.shape == ():
                arr = arr.reshape(1)
            if arr.shape != shape:
                raise ValueError(
                    f"action has shape {arr.shape}, expected {shape} ({self.control} mode)"
                )
            a = arr.tolist()
        if not all(map(math.isfinite, a)):
            raise ValueError(f"action {a} has non-finite entries (NaN or inf)")
        low, high = self.action_space.low, self.action_space.high
        if any(x < lo or x > hi for x, lo, hi in zip(a, low, high)):
            raise ValueError(
                f"action {a} is outside the action space [{low.tolist()}, {high.tolist()}] "
                f"({self.control} mode); it is not clipped"
            )
        return [float(x) for x in a]

    def _run(self, advance: Callable[[], str | None]) -> dict[str, str] | None:
        """Run ``advance`` (which returns a termination code or None); termination info.

        A :class:`SimulationError` is a simulator failure. So is any other exception raised
        while MuJoCo has flagged an instability (a warning is set or the state is not finite):
        the report of the failure must not escape ``step``.
        """
        try:
            code = advance()
        except SimulationError as exc:
            return {"termination": "simulation_error", "termination_detail": str(exc)}
        except Exception as exc:
            d = self.sim.data
            unstable = any(w.number > 0 for w in d.warning) or not (
                np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))
            )
            if not unstable:
                raise
            return {
                "termination": "simulation_error",
                "termination_detail": f"MuJoCo instability ({type(exc).__name__}: {exc})",
            }
        if code is None:
            return None
        if code == "fall":
            fall = self.sim.fall
            detail = f"{fall.kind}: {fall.reason} at t={fall.time:.4f} s" if fall else "fall"
            return {"termination": "fall", "termination_detail": detail}
        if code == "no_liftoff":
            detail = f"no lift-off within {MAX_STRIDE_TIME} s"
        else:
            detail = "no progress: too many events in one env step"
        return {"termination": code, "termination_detail": detail}

    def _to_time(self) -> str | None:
        """Step the simulator to the end of env step k (the grid k * dt)."""
        sim = self.sim
        t_stop = self._k * self.dt - 0.5 * sim.dt
        for _ in range(4 * self._n_sub + 100):
            event = sim.advance(t_stop)
            if event is None:
                return None
            if event is Event.FALL:
                return "fall"
        return "simulation_error"

    def _to_liftoff(self) -> str | None:
        """Step the simulator to the next lift-off ("speed" mode)."""
        sim = self.sim
        t_limit = sim.time + MAX_STRIDE_TIME
        while True:
            event = sim.advance(t_limit)
            if event is Event.LIFTOFF:
                return None
            if event is Event.FALL:
                return "fall"
            if event is None:
                return "no_liftoff"

    def _observe(self) -> tuple[np.ndarray, bool]:
        """The observation, and whether it is finite and inside the box (checked on Python
        floats: cheaper than numpy reductions on 14 numbers)."""
        d, ev = self.sim.data, self.sim.ev
        q: list[float] = d.qpos.tolist()
        state = q[1:] if self._exclude_x else q
        state += d.qvel.tolist()
        K_v = float(ev.K_v)
        lo, hi = self._healthy
        checked = state if self._exclude_x else state[1:]
        total = sum(checked) + K_v  # NaN or inf if any entry is
        ok = total - total == 0.0 and lo <= min(checked) and max(checked) <= hi and lo <= K_v <= hi
        if not self._exclude_x:
            ok = ok and -X_A_BOUND <= q[0] <= X_A_BOUND
        state += (float(ev.phase), K_v, self.target_speed)
        return np.array(state), ok

    def _com(self) -> tuple[float, float]:
        """x_G, xdot_G at the current (qpos, qvel). The simulator's own kinematics are one step
        stale after a step; recomputing them in place would change the solver's warm start, so
        a scratch MjData is used."""
        m, d, s = self.sim.model, self.sim.data, self._scratch
        np.copyto(s.qpos, d.qpos)
        np.copyto(s.qvel, d.qvel)
        mujoco.mj_kinematics(m, s)
        mujoco.mj_comPos(m, s)
        mujoco.mj_comVel(m, s)
        mujoco.mj_subtreeVel(m, s)
        return float(s.subtree_com[ROOT_BODY, 0]), float(s.subtree_linvel[ROOT_BODY, 0])

    # ------------------------------------------------------------------ rendering
    def _make_camera(self, camera: str | int | None) -> int | mujoco.MjvCamera:
        m = self.sim.model
        if camera is None:
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            cam.trackbodyid = int(DEFAULT_CAMERA_CONFIG["trackbodyid"])
            cam.distance = DEFAULT_CAMERA_CONFIG["distance"]
            cam.azimuth = DEFAULT_CAMERA_CONFIG["azimuth"]
            cam.elevation = DEFAULT_CAMERA_CONFIG["elevation"]
            return cam
        names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(m.ncam)]
        if isinstance(camera, str):
            cid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, camera)
            if cid < 0:
                raise ValueError(f"camera={camera!r} is not in the MJCF; cameras: {names}")
            return int(cid)
        if not -1 <= int(camera) < m.ncam:
            raise ValueError(f"camera={camera!r}: ids run from -1 (free) to {m.ncam - 1}")
        return int(camera)

    def _offscreen(self) -> mujoco.Renderer:
        if self._renderer is None:
            vis = self.sim.model.vis.global_
            vis.offwidth = max(vis.offwidth, self.width)
            vis.offheight = max(vis.offheight, self.height)
            try:
                self._renderer = mujoco.Renderer(self.sim.model, self.height, self.width)
            except Exception as exc:  # GL context creation failures vary by backend
                raise RuntimeError(
                    f"could not create an off-screen renderer ({exc}); on a headless machine "
                    "set MUJOCO_GL=egl (or osmesa) before importing mujoco"
                ) from exc
        self._renderer.update_scene(self.sim.data, camera=self._camera)
        return self._renderer

    def render(self) -> np.ndarray | None:
        """A frame in ``render_mode`` (see the module docstring); ``None`` in ``"human"``."""
        if self.render_mode is None:
            logger.warn("render() called without a render_mode; pass render_mode= to make()")
            return None
        if self.render_mode == "human":
            self._render_human()
            return None
        r = self._offscreen()
        if self.render_mode == "depth_array":
            r.enable_depth_rendering()
        else:
            r.disable_depth_rendering()
            r.disable_segmentation_rendering()
        frame: np.ndarray = r.render()
        return frame

    def render_segmentation(self) -> np.ndarray:
        """(height, width, 2) int32: per pixel the object id and type (mjtObj), -1 if none."""
        r = self._offscreen()
        r.enable_segmentation_rendering()
        frame: np.ndarray = r.render()
        r.disable_segmentation_rendering()
        return frame

    def _render_human(self) -> None:
        if self._viewer is None:
            import mujoco.viewer

            self._viewer = mujoco.viewer.launch_passive(self.sim.model, self.sim.data)
        self._viewer.sync()
        wait = self.dt - (time.perf_counter() - self._last_frame_wall)
        if wait > 0:
            time.sleep(wait)
        self._last_frame_wall = time.perf_counter()

    def close(self) -> None:
        """Release the renderer and the viewer; safe to call twice."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
