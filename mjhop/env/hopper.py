"""The environment class :class:`HopperEnv` (see :mod:`mjhop.env` for its documentation)."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import logger, spaces, utils

from mjhop.env.config import (
    DEFAULT_CONTROL_DT,
    DEFAULT_SIZE,
    NOMINAL_STRIDE_PERIOD,
    RENDER_MODES,
    RESIDUAL_TORQUE_SCALE,
    ControlMode,
    EnvConfig,
    speed_range,
)
from mjhop.env.observation import OBS_BOUND, X_A_BOUND, ObservationScale
from mjhop.env.rendering import View, display_available
from mjhop.env.rewards import RewardWeights
from mjhop.env.tasks import TASK_TYPES
from mjhop.env.termination import Posture, Termination, unhealthy
from mjhop.gait import ORBITS_JSON, GaitTable, load_gait
from mjhop.kinematics import Kinematics
from mjhop.params import N_Q, SUPPORTED_SPEEDS, Gains, com_offset_x, standing_drop
from mjhop.quantities import ROOT_BODY
from mjhop.sim import MAX_STRIDE_TIME, Event, SimulationError, Simulator

#: Half-width (m/s) of the symmetric "speed"-mode action box (in m/s, without normalize_action).
SPEED_ACTION_BOUND = max(abs(SUPPORTED_SPEEDS[0]), abs(SUPPORTED_SPEEDS[1]))


class HopperEnv(gym.Env[np.ndarray, np.ndarray], utils.EzPickle):
    """The hopper of the paper as a Gymnasium environment; see :mod:`mjhop.env` for the
    observation layout, the action scaling, the tasks, the reward terms and the episode end."""

    metadata: dict[str, Any] = {"render_modes": list(RENDER_MODES), "render_fps": 100.0}
    action_space: spaces.Box
    observation_space: spaces.Box

    def __init__(
        self,
        target_speed: float | tuple[float, float] | None = None,
        control: ControlMode = "residual",
        task: str = "track",
        control_dt: float = DEFAULT_CONTROL_DT,
        xml_file: str | Path | None = None,
        reset_noise_scale: float = 5e-3,
        render_mode: str | None = None,
        width: int = DEFAULT_SIZE,
        height: int = DEFAULT_SIZE,
        camera: str | int | None = None,
        gains: Gains | Mapping[str, float] | str | Path | None = None,
        torque_scale: float | Sequence[float] | None = None,
        normalize_action: bool = False,
        scale_observation: bool = False,
        healthy_reward: float = 0.1,
        track_weight: float = 1.0,
        ctrl_cost_weight: float = 0.05,
        exclude_current_positions_from_observation: bool = True,
        orbits_file: str | Path | None = ORBITS_JSON,
    ) -> None:
        kwargs = {k: v for k, v in locals().items() if k != "self"}
        utils.EzPickle.__init__(self, **kwargs)
        cfg = self.config = EnvConfig.from_kwargs(**kwargs)
        self.control: str = cfg.control
        self.gains: Gains = cfg.gains
        self.xml_file = cfg.xml_file
        self.sim = Simulator(self.gains, cfg.target_speed[0], xml_path=self.xml_file)
        self.sim.law_enabled = cfg.control != "torque"
        self.dt = self._env_dt(cfg.control_dt)
        modes = [m for m in RENDER_MODES if m != "human" or display_available()]
        self.metadata = {"render_modes": modes, "render_fps": 1.0 / self.dt}
        self.task = TASK_TYPES[cfg.task](cfg.target_speed)
        self.weights = RewardWeights(cfg.track_weight, cfg.healthy_reward, cfg.ctrl_cost_weight)
        self._set_action_space()
        self._set_observation_space()
        self.gait: GaitTable | None = None
        if cfg.orbits_file is not None and cfg.orbits_file.is_file():
            self.gait = load_gait(self.gains, self.xml_file, cfg.orbits_file, warn=True)
        self._set_rendering()
        self.target_speed = cfg.target_speed[0]
        self._k = 0
        self._obs = np.zeros(self.observation_space.shape)
        self._scratch = Kinematics(self.sim.model)
        self._site_D = mujoco.mj_name2id(self.sim.model, mujoco.mjtObj.mjOBJ_SITE, "D")
        self._x_G = self._xdot_G = 0.0
        self._window: deque[tuple[float, float]] = deque(maxlen=self._window_steps + 1)
        self._done: Termination | None = None

    # ------------------------------------------------------------------ construction
    def _env_dt(self, control_dt: float) -> float:
        """The env step (s); sets the number of MuJoCo steps per env step."""
        sim_dt = self.sim.dt
        self._n_sub = 0
        self._window_steps = 1
        if self.control == "speed":
            return NOMINAL_STRIDE_PERIOD
        n_sub = round(control_dt / sim_dt) if math.isfinite(control_dt) else 0
        if n_sub < 1 or abs(n_sub * sim_dt - control_dt) > 1e-9 * max(control_dt, 1.0):
            raise ValueError(
                f"control_dt={control_dt!r} s must be a positive multiple of the model's "
                f"time step {sim_dt} s"
            )
        self._n_sub = n_sub
        self._window_steps = max(1, round(NOMINAL_STRIDE_PERIOD / (n_sub * sim_dt)))
        return n_sub * sim_dt

    def _set_action_space(self) -> None:
        cfg = self.config
        if self.control == "speed":
            self._scale = (0.0, 0.0, 0.0)
            bound = 1.0 if cfg.normalize_action else SPEED_ACTION_BOUND
            self.action_space = spaces.Box(-bound, bound, shape=(1,), dtype=np.float32)
            return
        limits = self.sim.torque_limits
        default = RESIDUAL_TORQUE_SCALE if self.control == "residual" else limits
        scale = cfg.torque_scale if cfg.torque_scale is not None else default
        if self.control == "torque" and any(s > lim for s, lim in zip(scale, limits)):
            raise ValueError(
                f"torque_scale={cfg.torque_scale!r} exceeds the motors' torque limits "
                f"{limits} N m (the MJCF's ctrlrange): the action box would be clipped"
            )
        self._scale = (float(scale[0]), float(scale[1]), float(scale[2]))
        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)

    def _set_observation_space(self) -> None:
        cfg = self.config
        self._exclude_x = cfg.exclude_current_positions_from_observation
        n_state = 2 * N_Q - int(self._exclude_x)
        lo, hi = SUPPORTED_SPEEDS
        low = np.concatenate([np.full(n_state, -OBS_BOUND), [0.0, -OBS_BOUND, lo]])
        high = np.concatenate([np.full(n_state, OBS_BOUND), [1.0, OBS_BOUND, hi]])
        if not self._exclude_x:
            low[0], high[0] = -X_A_BOUND, X_A_BOUND
        self._obs_low, self._obs_high = low, high
        self._i_phase = n_state
        self.obs_scale = ObservationScale.for_layout(self._exclude_x, cfg.scale_observation)
        self.observation_space = spaces.Box(
            self.obs_scale.apply(low), self.obs_scale.apply(high), dtype=np.float64
        )
        self.observation_structure = {
            "skipped_qpos": int(self._exclude_x),
            "qpos": N_Q - int(self._exclude_x),
            "qvel": N_Q,
            "phase": 1,
            "K_v": 1,
            "target_speed": 1,
        }

    def _set_rendering(self) -> None:
        cfg = self.config
        if cfg.render_mode == "human" and not display_available():
            raise RuntimeError(
                "render_mode='human' needs a display (DISPLAY or WAYLAND_DISPLAY is not set); "
                "use 'rgb_array' on a headless machine"
            )
        self.render_mode = cfg.render_mode
        self.width, self.height = cfg.width, cfg.height
        self._view = View(self.sim, cfg.width, cfg.height, cfg.camera, self.dt)

    # ------------------------------------------------------------------ reset
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode near the gait for the target (see :mod:`mjhop.env`)."""
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - {"target_speed"})
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; known: ['target_speed']")
        if "target_speed" in options:
            low, high = speed_range(options["target_speed"], "options['target_speed']")
        else:
            low, high = self.config.target_speed
        target = low if low == high else float(self.np_random.uniform(low, high))
        x_hat, source = self._start_state(target)
        self.target_speed = target
        sim = self.sim
        sim.extra_torque = (0.0, 0.0, 0.0)
        self.task.reset(self.np_random, sim)
        sim.reset(x_hat)
        sim.v_d = target
        self._k = 0
        self._done = None
        self._x_G, self._xdot_G = self._com()
        self._window.clear()
        self._window.append((sim.time, self._x_G))
        self._obs = self._observe()[0]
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
        return self.obs_scale.apply(self._obs), info

    def _start_state(self, target: float) -> tuple[np.ndarray, str]:
        """The noisy start x_hat at the target, and where it came from."""
        if self.gait is not None:
            lo, hi = float(self.gait.v_d[0]), float(self.gait.v_d[-1])
            x_hat, source = self.gait.state(min(max(target, lo), hi)), "gait"
        else:
            x_hat, source = standing_drop(self.sim.params), "standing_drop"
        s = self.config.reset_noise_scale
        noise = self.np_random.uniform(-s, s, size=2 * N_Q)
        noise[0] = 0.0
        noise[[1, N_Q + 1]] = np.abs(noise[[1, N_Q + 1]])
        x_hat = x_hat.copy()
        x_hat[: 2 * N_Q] += noise
        x_hat[0] = -com_offset_x(self.sim.params, x_hat[:N_Q])
        return x_hat, source

    # ------------------------------------------------------------------ step
    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Advance one env step (``control_dt``, or one stride in ``"speed"`` mode)."""
        a = self._check_action(action)
        if self._done is not None:
            logger.warn(
                "step() called after the episode terminated "
                f"({self._done.kind}); call reset() first"
            )
            obs = self.obs_scale.apply(self._obs)
            return obs, 0.0, True, False, {"target_speed": self.target_speed, **self._done.info()}
        sim = self.sim
        n0 = sim.run_state.n_strides
        v_d, mean_sq = self._apply_action(a)
        done = self._run(self._to_liftoff if self.control == "speed" else self._to_time)
        stride = sim.last_stride if sim.run_state.n_strides > n0 else None
        obs, done = self._outcome(done)
        v = self._speed(stride)
        terms = self.weights.terms(v, self.target_speed, mean_sq, done is not None)
        info: dict[str, Any] = {
            "x_G": self._x_G,
            "xdot_G": self._xdot_G,
            "phase": int(obs[self._i_phase]),
            "time": sim.time if done is None or done.kind != "simulation_error" else self._t0,
            "target_speed": self.target_speed,
            "v_d": v_d,
            "x_velocity": v,
            "n_strides": sim.run_state.n_strides,
            **terms,
        }
        if stride is not None:
            info["stride"] = asdict(stride)
        if done is not None:
            info.update(done.info())
            self._done = done
        self._obs = obs
        if self.render_mode == "human":
            self.render()
        reward = terms["reward_track"] + terms["reward_survive"] + terms["reward_ctrl"]
        return self.obs_scale.apply(obs), reward, done is not None, False, info

    def _apply_action(self, a: list[float]) -> tuple[float, float]:
        """Hand the action to the simulator; the v_d of the step and the mean squared action
        (the control cost's argument)."""
        sim = self.sim
        self._t0 = sim.time
        if self.control == "speed":
            v_d = a[0] * SPEED_ACTION_BOUND if self.config.normalize_action else a[0]
            sim.v_d = v_d
            return v_d, 0.0
        a0, a1, a2 = a
        s0, s1, s2 = self._scale
        sim.extra_torque = (a0 * s0, a1 * s1, a2 * s2)
        self._k += 1
        return self.target_speed, (a0 * a0 + a1 * a1 + a2 * a2) / 3.0

    def _outcome(self, done: Termination | None) -> tuple[np.ndarray, Termination | None]:
        """The new raw observation and the termination after a step. After a simulator failure
        the observation (and x_G, xdot_G) stay those before the step: MuJoCo may have reset its
        data or the state is not finite. A terminal observation outside the box is clipped."""
        if done is not None and done.kind == "simulation_error":
            return self._obs.copy(), done
        obs, in_box = self._observe()
        x_G, xdot_G = self._com()
        if done is None:
            done = self._check_state(obs, in_box, x_G + xdot_G)
        if done is not None and done.kind == "simulation_error":
            return self._obs.copy(), done
        self._x_G, self._xdot_G = x_G, xdot_G
        self._window.append((self.sim.time, x_G))
        if done is not None:
            obs = np.clip(obs, self._obs_low, self._obs_high)
        return obs, done

    def _speed(self, stride: Any) -> float:
        """The speed the tracking reward compares with the target: the stride speed in
        ``"speed"`` mode (NaN without a stride); in the torque modes x_G's mean velocity over
        the trailing window of one nominal stride period (shorter after a reset)."""
        if self.control == "speed":
            return float(stride.speed) if stride is not None else math.nan
        (t_old, x_old), (t_new, x_new) = self._window[0], self._window[-1]
        return (x_new - x_old) / (t_new - t_old) if t_new > t_old else math.nan

    def _check_state(self, obs: np.ndarray, in_box: bool, x: float) -> Termination | None:
        """The termination of a new state: non-finite, outside the observation box, or outside
        the healthy ranges (``in_box``: from :meth:`_observe`; ``x``: x_G + xdot_G, a
        finiteness probe)."""
        if not (in_box and math.isfinite(x)):
            if not (np.all(np.isfinite(obs)) and math.isfinite(x)):
                return Termination("simulation_error", "non-finite state")
            bad = np.flatnonzero((obs < self._obs_low) | (obs > self._obs_high))
            return Termination(
                "unhealthy",
                f"observation entries {bad.tolist()} = {obs[bad].tolist()} outside the "
                "observation box",
            )
        return unhealthy(self._posture())

    def _posture(self) -> Posture:
        """The healthy-range quantities of the current state (:meth:`_com` has just run the
        scratch kinematics)."""
        q, qd, s = self.sim.data.qpos, self.sim.data.qvel, self._scratch.data
        ground = self.sim.ground_height if self.task.name == "terrain" else 0.0
        return Posture(
            joint_rates=(float(qd[2]), float(qd[3]), float(qd[4]), float(qd[5])),
            hip_height=float(s.site_xpos[self._site_D, 2]) - ground,
            com_height=float(s.subtree_com[ROOT_BODY, 2]) - ground,
            thigh_attitude=float(q[2] + q[3] + q[4]),
            stride_gap=self.sim.time - self.sim.run_state.t_prev_liftoff,
        )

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

    # ------------------------------------------------------------------ stepping
    def _run(self, advance: Callable[[], Termination | None]) -> Termination | None:
        """Run ``advance``; its termination, or a simulator failure's.

        A :class:`SimulationError` is a simulator failure. So is any other exception raised
        while MuJoCo has flagged an instability (a warning is set or the state is not finite):
        the report of the failure must not escape ``step``.
        """
        try:
            return advance()
        except SimulationError as exc:
            return Termination("simulation_error", str(exc))
        except Exception as exc:
            d = self.sim.data
            unstable = any(w.number > 0 for w in d.warning) or not (
                np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))
            )
            if not unstable:
                raise
            return Termination(
                "simulation_error", f"MuJoCo instability ({type(exc).__name__}: {exc})"
            )

    def _advance(self, t_stop: float) -> Event | None:
        """:meth:`Simulator.advance` to ``t_stop`` with the task's hooks: its timed
        disturbances fire on time, and it sees every lift-off (a new target, a ground step)."""
        sim, task = self.sim, self.task
        while True:
            t_fire = task.next_time
            event = sim.advance(min(t_stop, t_fire))
            if event is None and t_fire < t_stop:
                task.fire(self.np_random, sim)
                continue
            if event is Event.LIFTOFF:
                self.target_speed = task.on_liftoff(self.np_random, sim, self.target_speed)
                if self.control != "speed":
                    sim.v_d = self.target_speed
            return event

    def _to_time(self) -> Termination | None:
        """Step the simulator to the end of env step k (the grid k * dt)."""
        t_stop = self._k * self.dt - 0.5 * self.sim.dt
        for _ in range(4 * self._n_sub + 100):
            event = self._advance(t_stop)
            if event is None:
                return None
            if event is Event.FALL:
                return self._fall()
        return Termination("simulation_error", "no progress: too many events in one env step")

    def _to_liftoff(self) -> Termination | None:
        """Step the simulator to the next lift-off ("speed" mode)."""
        t_limit = self.sim.time + MAX_STRIDE_TIME
        while True:
            event = self._advance(t_limit)
            if event is Event.LIFTOFF:
                return None
            if event is Event.FALL:
                return self._fall()
            if event is None:
                return Termination.no_liftoff()

    def _fall(self) -> Termination:
        fall = self.sim.fall
        assert fall is not None, "Event.FALL without a recorded fall"
        return Termination.fall(fall)

    # ------------------------------------------------------------------ observation
    def _observe(self) -> tuple[np.ndarray, bool]:
        """The raw observation, and whether it is finite and inside the box (checked on Python
        floats: cheaper than numpy reductions on 14 numbers)."""
        d, ev = self.sim.data, self.sim.ev
        q: list[float] = d.qpos.tolist()
        state = q[1:] if self._exclude_x else q
        state += d.qvel.tolist()
        K_v = float(ev.K_v)
        checked = state if self._exclude_x else state[1:]
        total = sum(checked) + K_v  # NaN or inf if any entry is
        ok = (
            total - total == 0.0
            and -OBS_BOUND <= min(checked)
            and max(checked) <= OBS_BOUND
            and -OBS_BOUND <= K_v <= OBS_BOUND
        )
        if not self._exclude_x:
            ok = ok and -X_A_BOUND <= q[0] <= X_A_BOUND
        state += (float(ev.phase), K_v, self.target_speed)
        return np.array(state), ok

    def _com(self) -> tuple[float, float]:
        """x_G, xdot_G at the current (qpos, qvel), from scratch kinematics (the simulator's own
        are one step stale after a step; recomputing them in place would change the solver's
        warm start)."""
        motion = self._scratch.motion(self.sim.data.qpos, self.sim.data.qvel)
        return motion.x_G, motion.xdot_G

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        """A frame in ``render_mode`` (see :mod:`mjhop.env`); ``None`` in ``"human"``."""
        if self.render_mode is None:
            logger.warn("render() called without a render_mode; pass render_mode= to make()")
            return None
        return self._view.render(self.render_mode)

    def render_segmentation(self) -> np.ndarray:
        """(height, width, 2) int32: per pixel the object id and type (mjtObj), -1 if none."""
        return self._view.segmentation()

    def close(self) -> None:
        """Release the renderer and the viewer; safe to call twice."""
        self._view.close()
