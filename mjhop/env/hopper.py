"""The environment class :class:`HopperEnv` (see :mod:`mjhop.env` for its documentation)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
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
    RENDER_MODES,
    ControlMode,
    EnvConfig,
    speed_range,
)
from mjhop.env.modes import SPEED_ACTION_BOUND, make_mode
from mjhop.env.observation import Observer
from mjhop.env.rendering import View, display_available
from mjhop.env.rewards import RewardWeights
from mjhop.env.tasks import TASK_TYPES
from mjhop.env.termination import Posture, Termination, unhealthy
from mjhop.gait import ORBITS_JSON, GaitTable, load_gait
from mjhop.kinematics import Kinematics
from mjhop.params import N_Q, Gains, com_offset_x, standing_drop
from mjhop.quantities import ROOT_BODY
from mjhop.sim import Event, SimulationError, Simulator, stepping
from mjhop.sim.rigid import RigidSimulator

__all__ = ["SPEED_ACTION_BOUND", "HopperEnv"]

#: The env's own attributes that change as it runs (the rest is rebuilt from the arguments).
_LIVE = (
    "target_speed",
    "_obs",
    "_x_G",
    "_xdot_G",
    "_done",
    "_t0",
    "task",
    "mode",
    "_np_random",
    "_np_random_seed",
)


class HopperEnv(gym.Env[np.ndarray, np.ndarray], utils.EzPickle):
    """The hopper of the paper as a Gymnasium environment; see :mod:`mjhop.env` for the
    observation layout, the action scaling, the tasks, the reward terms and the episode end.

    Parameters
    ----------
    target_speed
        The target speed (m/s), or a ``(low, high)`` range sampled uniformly at every reset;
        ``None``: the whole supported range (``schedule``:
        :data:`mjhop.env.tasks.SCHEDULE_RANGE`).
    control
        The control mode: ``"residual"``, ``"torque"`` or ``"speed"``.
    task
        The task: ``"track"``, ``"schedule"``, ``"push"`` or ``"terrain"``.
    control_dt
        Time per env step in the torque modes (s), a multiple of the model's time step.
    xml_file
        The MJCF model; ``None``: the package's model.
    reset_noise_scale
        ``s`` of the reset noise ``U(-s, s)`` on the angles and velocities.
    render_mode
        ``None``, ``"human"``, ``"rgb_array"`` or ``"depth_array"``.
    width
        Frame width (pixels).
    height
        Frame height (pixels).
    camera
        ``None``: track the CoM from the side; a name or id: an MJCF camera (-1: free).
    gains
        The controller's gains: a :class:`mjhop.params.Gains`, a mapping of overrides of the
        default gains, a gains file, or ``None`` (the defaults).
    torque_scale
        Torque per unit action (N m) on (th12, th23, th_r), one number or three; ``None``: the
        mode's default (residual: :data:`RESIDUAL_TORQUE_SCALE`, torque: the motors' limits).
    normalize_action
        ``"speed"`` mode only: the action box is ``Box(-1, 1)``, mapped onto the supported
        speeds.
    scale_observation
        Whether every observation entry is scaled (:mod:`mjhop.env.observation`).
    healthy_reward
        ``reward_survive`` of a step that does not terminate.
    track_weight
        Weight of the tracking term ``reward_track``.
    ctrl_cost_weight
        Weight of the control cost ``reward_ctrl``.
    exclude_current_positions_from_observation
        Whether the observation leaves out x_A.
    orbits_file
        The periodic orbits the reset starts from (JSON); ``None`` or a missing file: the
        standing drop.
    feedback
        A stride feedback file (:mod:`mjhop.feedback`) applied under the paper's law at every
        lift-off; ``None``: the paper's controller.
    contact
        ``"soft"``: MuJoCo's soft contact at the MJCF's time step; ``"ideal"``: the paper's rigid
        contact (:class:`mjhop.sim.rigid.RigidSimulator` at :data:`mjhop.sim.rigid.RIGID_DT`;
        a stance outside the friction cone ends the episode as the fall ``"slip"``).

    Raises
    ------
    ValueError
        If an argument is not allowed (:meth:`EnvConfig.from_kwargs`, with the message naming
        the value and what is allowed).
    RuntimeError
        If ``render_mode="human"`` and no display is available.
    """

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
        feedback: str | Path | None = None,
        contact: str = "soft",
    ) -> None:
        kwargs = {k: v for k, v in locals().items() if k != "self"}
        utils.EzPickle.__init__(self, **kwargs)
        cfg = self.config = EnvConfig.from_kwargs(**kwargs)
        self.control: str = cfg.control
        self.gains: Gains = cfg.gains
        self.xml_file = cfg.xml_file
        self.sim = _simulator(cfg)
        self.sim.feedback = cfg.feedback
        self.mode = make_mode(cfg, self.sim)
        self.sim.law_enabled = self.mode.law
        self.dt = self.mode.dt
        self.action_space = self.mode.action_space
        modes = [m for m in RENDER_MODES if m != "human" or display_available()]
        self.metadata = {"render_modes": modes, "render_fps": 1.0 / self.dt}
        self.task = TASK_TYPES[cfg.task](cfg.target_speed)
        self.weights = RewardWeights(cfg.track_weight, cfg.healthy_reward, cfg.ctrl_cost_weight)
        self.observer = Observer(
            cfg.exclude_current_positions_from_observation, cfg.scale_observation
        )
        self.observation_space = self.observer.space
        self.observation_structure = self.observer.structure
        self.obs_scale = self.observer.scale
        self.gait: GaitTable | None = None
        if cfg.orbits_file is not None and cfg.orbits_file.is_file():
            self.gait = load_gait(self.gains, self.xml_file, cfg.orbits_file, warn=True)
        self._set_rendering()
        self.target_speed = cfg.target_speed[0]
        self._obs = np.zeros(self.observation_space.shape)
        self._scratch = Kinematics(self.sim.model)
        self._site_D = mujoco.mj_name2id(self.sim.model, mujoco.mjtObj.mjOBJ_SITE, "D")
        self._x_G = self._xdot_G = 0.0
        self._done: Termination | None = None

    # ------------------------------------------------------------------ copies
    def __getstate__(self) -> dict[str, Any]:
        """The constructor's arguments and the running state, for pickle and ``copy.deepcopy``.

        The running state: the simulator's :class:`~mjhop.sim.Snapshot` (MuJoCo's state with
        its warm start, the events, the stride counters) with the settings a snapshot leaves
        out (``extra_torque``, ``ground_height``) and the last stride, the RNG, the task, the
        mode's speed window and step counter, the last observation and the episode's end. A
        renderer or viewer is not part of it (a copy makes its own when it renders).

        Returns
        -------
        dict[str, Any]
            The picklable state :meth:`__setstate__` takes.
        """
        state = dict(utils.EzPickle.__getstate__(self))
        sim = self.sim
        state["_live"] = {
            "env": {k: self.__dict__[k] for k in _LIVE if k in self.__dict__},
            "snapshot": sim.save(),
            "extra_torque": sim.extra_torque,
            "ground_height": sim.ground_height,
            "last_stride": sim.last_stride,
        }
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Rebuild the env from its arguments and put it in the state of :meth:`__getstate__`:
        the copy's next step equals the original's, bit for bit.

        Parameters
        ----------
        state
            From :meth:`__getstate__` (or, without the running state, from EzPickle: a new
            env, not reset).
        """
        state = dict(state)
        live = state.pop("_live", None)
        utils.EzPickle.__setstate__(self, state)
        if live is None:
            return
        self.__dict__.update(live["env"])
        sim = self.sim
        sim.extra_torque = live["extra_torque"]
        sim.ground_height = live["ground_height"]  # moves the floor: before MuJoCo's forward
        sim.restore(live["snapshot"])
        sim.landing.last_stride = live["last_stride"]

    # ------------------------------------------------------------------ construction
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
        """Start an episode near the gait for the target (see :mod:`mjhop.env`).

        Parameters
        ----------
        seed
            Seed of the env's ``np_random`` (Gymnasium's convention).
        options
            ``{"target_speed": v}`` sets the target (a speed or a ``(low, high)`` range, m/s)
            for this episode.

        Returns
        -------
        tuple[numpy.ndarray, dict[str, Any]]
            The first observation and the ``info`` (with ``reset_from``: ``"gait"`` or
            ``"standing_drop"``).

        Raises
        ------
        ValueError
            If ``options`` has a key other than ``target_speed``, or the target speed is
            outside the supported range.
        """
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
        self._done = None
        self._x_G, self._xdot_G = self._com()
        self.mode.reset(sim.time, self._x_G)
        self._obs = self.observer.observe(sim, target)[0]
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
        """Advance one env step (``control_dt``, or one stride in ``"speed"`` mode).

        Parameters
        ----------
        action
            The action, in the action space (see :mod:`mjhop.env`).

        Returns
        -------
        tuple[numpy.ndarray, SupportsFloat, bool, bool, dict[str, Any]]
            Gymnasium's ``(observation, reward, terminated, truncated, info)``; ``truncated``
            is always False (the ``TimeLimit`` wrapper truncates). After termination, without
            a reset: the last observation, reward 0 and ``terminated`` True, with a warning.

        Raises
        ------
        ValueError
            If the action has the wrong shape, a non-finite entry or an entry outside the
            action space (nothing is clipped).
        """
        a = self.mode.check(action)
        if self._done is not None:
            logger.warn(
                "step() called after the episode terminated "
                f"({self._done.kind}); call reset() first"
            )
            obs = self.obs_scale.apply(self._obs)
            return obs, 0.0, True, False, {"target_speed": self.target_speed, **self._done.info()}
        sim = self.sim
        n0 = sim.run_state.n_strides
        self._t0 = sim.time
        v_d, mean_sq = self.mode.apply(sim, a, self.target_speed)
        done = self._run()
        stride = sim.last_stride if sim.run_state.n_strides > n0 else None
        obs, done = self._outcome(done)
        v = self.mode.speed(stride)
        terms = self.weights.terms(v, self.target_speed, mean_sq, done is not None)
        info: dict[str, Any] = {
            "x_G": self._x_G,
            "xdot_G": self._xdot_G,
            "phase": int(obs[self.observer.i_phase]),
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

    def _outcome(self, done: Termination | None) -> tuple[np.ndarray, Termination | None]:
        """The new raw observation and the termination after a step. After a simulator failure
        the observation (and x_G, xdot_G) stay those before the step: MuJoCo may have reset its
        data or the state is not finite. A terminal observation outside the box is clipped."""
        if done is not None and done.kind == "simulation_error":
            return self._obs.copy(), done
        obs, in_box = self.observer.observe(self.sim, self.target_speed)
        x_G, xdot_G = self._com()
        if done is None:
            done = self._check_state(obs, in_box, x_G + xdot_G)
        if done is not None and done.kind == "simulation_error":
            return self._obs.copy(), done
        self._x_G, self._xdot_G = x_G, xdot_G
        self.mode.record(self.sim.time, x_G)
        if done is not None:
            obs = self.observer.clip(obs)
        return obs, done

    def _check_state(self, obs: np.ndarray, in_box: bool, x: float) -> Termination | None:
        """The termination of a new state: non-finite, outside the observation box, or outside
        the healthy ranges (``in_box``: from :meth:`Observer.observe`; ``x``: x_G + xdot_G, a
        finiteness probe)."""
        if not (in_box and math.isfinite(x)):
            return self.observer.fault(obs, x)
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

    # ------------------------------------------------------------------ stepping
    def _run(self) -> Termination | None:
        """Run :meth:`_simulate`; its termination, or a simulator failure's.

        A :class:`SimulationError` is a simulator failure. So is any other exception raised
        while MuJoCo has flagged an instability (a warning is set or the state is not finite):
        the report of the failure must not escape ``step``.
        """
        try:
            return self._simulate()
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

    def _simulate(self) -> Termination | None:
        """Step the simulator through one env step (:func:`stepping`) with the task's hooks:
        its timed disturbances fire on time, and it sees every lift-off (a new target, a
        ground step). The step ends at the mode's ``t_stop``, or at the first lift-off in
        ``"speed"`` mode (none by ``t_stop``: :meth:`Termination.no_liftoff`)."""
        sim, task, mode = self.sim, self.task, self.mode
        t_stop = mode.t_stop(sim)
        events = 0
        for stop in stepping(sim, t_stop, pause_at=lambda: task.next_time):
            if stop.event is None:  # a disturbance's pause, or t_stop
                if task.next_time >= t_stop:
                    break
                task.fire(self.np_random, sim)
                continue
            if stop.event is Event.FALL:
                return self._fall()
            if stop.event is Event.LIFTOFF:
                self.target_speed = task.on_liftoff(self.np_random, sim, self.target_speed)
                if mode.to_liftoff:
                    return None
                sim.v_d = self.target_speed
            events += 1
            if events >= mode.max_events:
                return Termination(
                    "simulation_error", "no progress: too many events in one env step"
                )
        return Termination.no_liftoff() if mode.to_liftoff else None

    def _fall(self) -> Termination:
        fall = self.sim.fall
        assert fall is not None, "Event.FALL without a recorded fall"
        return Termination.fall(fall)

    # ------------------------------------------------------------------ observation
    def _com(self) -> tuple[float, float]:
        """x_G, xdot_G at the current (qpos, qvel), from scratch kinematics (the simulator's own
        are one step stale after a step; recomputing them in place would change the solver's
        warm start)."""
        motion = self._scratch.motion(self.sim.data.qpos, self.sim.data.qvel)
        return motion.x_G, motion.xdot_G

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        """A frame in ``render_mode`` (see :mod:`mjhop.env`); ``None`` in ``"human"``.

        Returns
        -------
        numpy.ndarray | None
            (height, width, 3) uint8 for ``"rgb_array"``, (height, width) float32 (m) for
            ``"depth_array"``; ``None`` for ``"human"`` or without a ``render_mode`` (with a
            warning).
        """
        if self.render_mode is None:
            logger.warn("render() called without a render_mode; pass render_mode= to make()")
            return None
        return self._view.render(self.render_mode)

    def render_segmentation(self) -> np.ndarray:
        """(height, width, 2) int32: per pixel the object id and type (mjtObj), -1 if none.

        Returns
        -------
        numpy.ndarray
            The segmentation frame of the current state.
        """
        return self._view.segmentation()

    def close(self) -> None:
        """Release the renderer and the viewer; safe to call twice."""
        self._view.close()


def _simulator(cfg: EnvConfig) -> Simulator:
    """The simulator of the configuration's contact model, at the first target speed."""
    if cfg.contact == "ideal":
        return RigidSimulator(cfg.gains, cfg.target_speed[0], xml_path=cfg.xml_file)
    return Simulator(cfg.gains, cfg.target_speed[0], xml_path=cfg.xml_file)
