"""The environment class :class:`HopperEnv` (see :mod:`mjhop.env` for its documentation)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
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
from mjhop.env.fleet import EnvFleet
from mjhop.env.modes import SPEED_ACTION_BOUND, make_mode
from mjhop.env.observation import Observer
from mjhop.env.rendering import View, display_available
from mjhop.env.rewards import RewardWeights
from mjhop.env.tasks import TASK_TYPES
from mjhop.env.termination import Termination
from mjhop.gait import ORBITS_JSON, GaitTable, load_gait
from mjhop.kinematics import Kinematics
from mjhop.params import N_Q, Gains, com_offset_x, standing_drop
from mjhop.sim import Simulator
from mjhop.sim.rigid import RigidSimulator

__all__ = ["SPEED_ACTION_BOUND", "HopperEnv"]

#: The env's own attributes that change as it runs, besides its fleet row (the rest is rebuilt
#: from the arguments).
_LIVE = ("task", "_np_random", "_np_random_seed")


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
    observation_extras
        Optional observation entries appended after v_target: any of ``"xdot_G"``,
        ``"stride_speed"``, ``"time_since_liftoff"`` (:mod:`mjhop.env.observation`); none by
        default.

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
        observation_extras: Sequence[str] = (),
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
            cfg.exclude_current_positions_from_observation,
            cfg.scale_observation,
            cfg.observation_extras,
        )
        self.observation_space = self.observer.space
        self.observation_structure = self.observer.structure
        self.obs_scale = self.observer.scale
        self.gait: GaitTable | None = None
        if cfg.orbits_file is not None and cfg.orbits_file.is_file():
            self.gait = load_gait(self.gains, self.xml_file, cfg.orbits_file, warn=True)
        self._set_rendering()
        self._scratch = Kinematics(self.sim.model)
        #: the fleet that steps this env (its own fleet of one, or a vector env's) and its slot
        self._fleet: EnvFleet | None = None
        self._slot = 0
        EnvFleet([self])
        self.target_speed = cfg.target_speed[0]

    # ------------------------------------------------------------------ state in the fleet
    def _fleet_of(self) -> EnvFleet:
        assert self._fleet is not None, "an env is bound to a fleet at construction"
        return self._fleet

    @property
    def target_speed(self) -> float:
        """The current target speed (m/s)."""
        return float(self._fleet_of().target[self._slot])

    @target_speed.setter
    def target_speed(self, v: float) -> None:
        self._fleet_of().target[self._slot] = v

    @property
    def _obs(self) -> np.ndarray:
        """The last raw observation (a copy)."""
        return self._fleet_of().obs[self._slot].copy()

    @_obs.setter
    def _obs(self, obs: np.ndarray) -> None:
        self._fleet_of().obs[self._slot] = obs

    @property
    def _done(self) -> Termination | None:
        """The termination of the episode, or None while it runs."""
        return self._fleet_of().done[self._slot]

    @_done.setter
    def _done(self, done: Termination | None) -> None:
        self._fleet_of().done[self._slot] = done

    def fleet_row(self) -> dict[str, Any]:
        """This env's per-episode state kept in its fleet (for a copy, or a move to another
        fleet).

        Returns
        -------
        dict[str, Any]
            The target, the last observation, x_G and xdot_G, the env-step count and the
            speed window, the termination.
        """
        f, i = self._fleet_of(), self._slot
        return {
            "target": float(f.target[i]),
            "obs": f.obs[i].copy(),
            "x_G": float(f.x_G[i]),
            "xdot_G": float(f.xdot_G[i]),
            "t0": float(f.t0[i]),
            "k": int(f.k[i]),
            "window": f.windows.row(i),
            "done": f.done[i],
            "stride_speed": float(f.stride_speed[i]),
        }

    def load_fleet_row(self, row: dict[str, Any]) -> None:
        """Take the per-episode state of :meth:`fleet_row` into this env's fleet slot (and
        mirror the simulator's and the task's state there).

        Parameters
        ----------
        row
            From :meth:`fleet_row`.
        """
        f, i = self._fleet_of(), self._slot
        f.target[i], f.obs[i] = row["target"], row["obs"]
        f.x_G[i], f.xdot_G[i] = row["x_G"], row["xdot_G"]
        f.t0[i], f.k[i], f.done[i] = row["t0"], row["k"], row["done"]
        f.windows.load_row(i, row["window"])
        f.stride_speed[i] = row["stride_speed"]
        f.sync(i)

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
            "fleet_row": self.fleet_row(),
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
        utils.EzPickle.__setstate__(self, state)  # builds a new env and takes its attributes
        self._fleet_of().members[self._slot] = self  # its fleet steps this env, not the new one
        if live is None:
            return
        self.__dict__.update(live["env"])
        sim = self.sim
        sim.extra_torque = live["extra_torque"]
        sim.ground_height = live["ground_height"]  # moves the floor: before MuJoCo's forward
        sim.restore(live["snapshot"])
        sim.landing.last_stride = live["last_stride"]
        self.load_fleet_row(live["fleet_row"])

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
        fleet, i = self._fleet_of(), self._slot
        fleet.done[i] = None
        x_G, xdot_G = self._com()
        fleet.x_G[i], fleet.xdot_G[i], fleet.k[i] = x_G, xdot_G, 0
        fleet.windows.start(i, sim.time, x_G)
        fleet.stride_speed[i] = target  # before the first stride: the start's gait's speed
        since = sim.time - sim.run_state.t_prev_liftoff
        extras = self.observer.select(xdot_G, target, since)
        fleet.obs[i] = self.observer.observe(sim, target, extras)[0]
        fleet.sync(i)
        info = {
            "x_G": x_G,
            "xdot_G": xdot_G,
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
        obs, reward, terminated, info = self._fleet_of().step_one(self._slot, a)
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, False, info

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
