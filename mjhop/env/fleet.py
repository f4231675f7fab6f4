"""The env step of N ``mjhop/Hopper-v0`` envs at once (:class:`EnvFleet`): the one step every
env runs, the single env as a fleet of one, the vector env (:mod:`mjhop.env.vector`) as a fleet
of N, so that N single envs and one vector env give the same numbers bit for bit (the same C
kernel steps both).

An env step is three parts:

1. the action, over all envs at once (the torque modes: the extra torques are set in C from
   the action and the torque scale; ``"speed"`` mode: v_d per env, once a stride);
2. the simulation: one call of :class:`~mjhop.sim.fleet.SimFleet` runs every env to the end of
   its step (or to its task's next disturbance) on a pool of threads, through touchdowns and
   split stances, and hands back the envs with something only Python does: a lift-off (the
   stride's close, eq. 22 and the stride feedback, then the task's hook: a new target, a ground
   step), a push, a fall or an instability. Those few envs go on from there in Python
   (:meth:`EnvFleet._rest`, the stepping loop of one env step, event for event) and are
   stepped on in further fleet calls, together;
3. the observation, the termination and the reward, in NumPy over all envs (:meth:`EnvFleet.step`,
   the vector env); only an env whose step terminates has its termination named in Python. For
   one env (:meth:`EnvFleet.step_one`, the single env) the same operations on Python numbers,
   which cost less than NumPy's calls on arrays of one; the vector env's test holds the two to
   the bit.
"""

from __future__ import annotations

import math
from collections.abc import Generator, Sequence
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from mjhop import mjwarn
from mjhop.env import termination as term
from mjhop.env.modes import SpeedMode, SpeedWindows
from mjhop.env.observation import OBS_BOUND, X_A_BOUND
from mjhop.env.rewards import TRACK_MARGIN
from mjhop.env.termination import Posture, Termination, unhealthy
from mjhop.params import N_Q
from mjhop.sim import MAX_STRIDE_TIME, Event, SimulationError
from mjhop.sim.backends.layout import IO, Code
from mjhop.sim.fleet import NO_BUDGET, SimFleet

if TYPE_CHECKING:
    from mjhop.env.hopper import HopperEnv

_RUNNING, _NO_PROGRESS = int(Code.RUNNING), int(Code.NO_PROGRESS)  # (an enum's lookup is slow)

#: What a member's rest of an env step yields (a pause time to be advanced to), is sent (the
#: fleet's code) and returns (its termination, or None).
_Rest = Generator[float, int, "Termination | None"]


@dataclass
class FleetStep:
    """What one env step of the envs ``idx`` gave.

    Attributes
    ----------
    obs
        The observations handed out (scaled if the envs scale them), shape (n, obs size).
    reward
        The rewards, shape (n,).
    terminated
        Whether each step terminated, shape (n,).
    done
        The terminations (None where the step did not terminate).
    info
        The ``info`` entries every step has, each an array of shape (n,).
    strides
        The stride completed in each step (``asdict`` of its record), or None.
    """

    obs: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    done: list[Termination | None]
    info: dict[str, np.ndarray]
    strides: list[dict[str, Any] | None]


class EnvFleet:
    """The per-episode state and the env step of N envs made with the same arguments.

    Each member env keeps its simulator, task, RNG and mode; the fleet keeps, as arrays over
    the members, what its step reads and writes (the target, the speed windows, the last
    observation, x_G and xdot_G) and mirrors what Python changes at events (the task's next
    disturbance, the stride count, the last lift-off, the ground, a recorded fall).

    Parameters
    ----------
    members
        The envs; each is bound to the fleet (its state moves into the fleet's arrays).
    threads
        Threads per fleet call (:class:`~mjhop.sim.fleet.SimFleet`); ``None``: the default.

    Raises
    ------
    ValueError
        If ``members`` is empty or the members' modes, observations or reward weights differ.
    """

    def __init__(self, members: Sequence[HopperEnv], threads: int | None = None) -> None:
        if not members:
            raise ValueError("a fleet needs at least one env")
        first = members[0]
        for env in members[1:]:
            if (env.config.control, env.observer.exclude_x, env.observer.extras, env.weights) != (
                first.config.control,
                first.observer.exclude_x,
                first.observer.extras,
                first.weights,
            ) or env.config.control_dt != first.config.control_dt:
                raise ValueError("the envs of a fleet must be made with the same arguments")
        n = len(members)
        self.members = list(members)
        self.mode, self.observer, self.weights = first.mode, first.observer, first.weights
        self.sims = SimFleet([env.sim for env in members], threads)
        self.sim_dt = first.sim.dt
        n_obs = first.observation_space.shape[0]
        self.target = np.zeros(n)
        self.obs = np.zeros((n, n_obs))
        self.x_G, self.xdot_G, self.t0 = np.zeros(n), np.zeros(n), np.zeros(n)
        #: the last stride's speed (the observation's ``stride_speed``)
        self.stride_speed = np.zeros(n)
        self.k = np.zeros(n, dtype=np.int64)
        self.windows = SpeedWindows(n, self.mode.capacity)
        self.done: list[Termination | None] = [None] * n
        # mirrors of what Python changes at events (sync)
        self.next_time, self.t_prev = np.zeros(n), np.zeros(n)
        self.ground = np.zeros(n)
        self.n_strides = np.zeros(n, dtype=np.int64)
        self.fall_pending = np.zeros(n, dtype=bool)
        self.scale = np.array(getattr(self.mode, "scale", (0.0, 0.0, 0.0)), dtype=float)
        self.max_events = NO_BUDGET if math.isinf(self.mode.max_events) else self.mode.max_events
        self.sims.io[:, IO.MAX_EVENTS] = self.max_events
        self._one = [np.array([i], dtype=np.intc) for i in range(n)]
        for i, env in enumerate(members):
            state = env.fleet_row() if getattr(env, "_fleet", None) is not None else None
            env._fleet, env._slot = self, i
            if state is not None:
                env.load_fleet_row(state)

    def __len__(self) -> int:
        return len(self.members)

    # ------------------------------------------------------------------ member state
    def sync(self, i: int) -> None:
        """Mirror what Python changed in member i (its task, stride count, last lift-off,
        ground, a recorded fall) and observe its simulator's state.

        Parameters
        ----------
        i
            The member.
        """
        env = self.members[i]
        sim = env.sim
        rs = sim.run_state
        self.next_time[i] = env.task.next_time
        self.t_prev[i] = rs.t_prev_liftoff
        self.n_strides[i] = rs.n_strides
        self.ground[i] = sim.ground_height if env.task.name == "terrain" else 0.0
        self.fall_pending[i] = rs.fall is not None
        self.sims.observe(np.array([i]))

    # ------------------------------------------------------------------ the step
    def step(self, actions: np.ndarray, idx: np.ndarray) -> FleetStep:
        """One env step of the members ``idx`` with checked actions.

        Parameters
        ----------
        actions
            The actions, float64, shape (len(idx), action size), inside the action box.
        idx
            The members to step (int array, increasing).

        Returns
        -------
        FleetStep
            The observations, rewards, terminations and infos.
        """
        io, mode = self.sims.io, self.mode
        n0 = self.n_strides[idx]
        t0 = io[idx, IO.TIME]
        self.t0[idx] = t0
        if mode.to_liftoff:
            v_d, mean_sq = self._apply_speeds(actions, idx)
            t_stop = t0 + MAX_STRIDE_TIME
        else:
            io[idx, IO.ACTION : IO.ACTION + 3] = actions
            io[idx, IO.SCALE : IO.SCALE + 3] = self.scale
            io[idx, IO.SET_ACTION] = 1.0
            self.k[idx] += 1
            v_d = self.target[idx]
            a0, a1, a2 = actions[:, 0], actions[:, 1], actions[:, 2]
            mean_sq = (a0 * a0 + a1 * a1 + a2 * a2) / 3.0
            t_stop = self.k[idx] * mode.dt - 0.5 * self.sim_dt
        ran_under = self.target[idx].copy()  # a lift-off hook may move the target
        done = self._simulate(idx, t_stop)
        return self._outcome(idx, done, n0, v_d, mean_sq, ran_under)

    def step_one(self, i: int, a: list[float]) -> tuple[np.ndarray, float, bool, dict[str, Any]]:
        """One env step of member i alone (the single env): :meth:`step` with the action, the
        outcome and the info in Python numbers, which for one env cost less than NumPy's
        calls (the same operations; ``tests/env/test_vector.py`` holds the two to the bit).

        Parameters
        ----------
        i
            The member.
        a
            Its checked action.

        Returns
        -------
        tuple[numpy.ndarray, float, bool, dict[str, Any]]
            The observation handed out, the reward, whether the step terminated, the info.
        """
        io, mode = self.sims.io[i], self.mode
        n0 = int(self.n_strides[i])
        t0 = float(io[IO.TIME])
        self.t0[i] = t0
        target = float(self.target[i])
        if mode.to_liftoff:
            env = self.members[i]
            assert isinstance(env.mode, SpeedMode)
            v_d, mean_sq = env.mode.apply(env.sim, a, target)
            t_stop = t0 + MAX_STRIDE_TIME
        else:
            a0, a1, a2 = a
            io[IO.ACTION : IO.ACTION + 3] = a
            io[IO.SCALE : IO.SCALE + 3] = self.scale
            io[IO.SET_ACTION] = 1.0
            k = int(self.k[i]) + 1
            self.k[i] = k
            v_d, mean_sq = target, (a0 * a0 + a1 * a1 + a2 * a2) / 3.0
            t_stop = k * mode.dt - 0.5 * self.sim_dt
        next_time = float(self.next_time[i])
        pause = next_time if next_time < t_stop else t_stop
        io[IO.T_PAUSE], io[IO.N_EVENTS] = pause, 0.0
        code = -1 if self.fall_pending[i] else int(self.sims.run(self._one[i])[0])
        done: list[Termination | None] = [Termination.no_liftoff() if mode.to_liftoff else None]
        if not (code == _RUNNING and pause == t_stop):
            ks, arr = np.zeros(1, dtype=np.int64), np.array
            self._run_slow(self._one[i], ks, arr([t_stop]), arr([pause]), arr([code]), done)
        return self._outcome_one(i, done[0], n0, v_d, mean_sq, t0, target)

    def _outcome_one(
        self, i: int, done: Termination | None, n0: int, v_d: float, mean_sq: float, t0: float,
        ran_under: float,
    ) -> tuple[np.ndarray, float, bool, dict[str, Any]]:  # fmt: skip
        """:meth:`_outcome` for member i alone, in Python numbers."""
        obs_, io = self.observer, self.sims.io[i]
        target = float(self.target[i])
        sim = self.members[i].sim
        stride = sim.last_stride if int(self.n_strides[i]) > n0 else None
        if stride is not None:
            self.stride_speed[i] = stride.speed
        failed = done is not None and done.kind == "simulation_error"
        if not failed:
            r = io.tolist()
            q, qd = r[IO.QPOS : IO.QPOS + 6], r[IO.QVEL : IO.QVEL + 6]
            x_G, xdot_G = r[IO.X_G], r[IO.XDOT_G]
            extras: list[float] = []
            if obs_.extras:
                since = r[IO.TIME] - float(self.t_prev[i])
                extras = obs_.select(xdot_G, float(self.stride_speed[i]), since)
            obs, ok = obs_.observe_values(q, qd, r[IO.PHASE], r[IO.K_V], target, extras)
            if done is None:
                probe = x_G + xdot_G
                if not (ok and math.isfinite(probe)):
                    done = obs_.fault(obs, probe)
                else:
                    done = unhealthy(self._posture(i, r))
            failed = done is not None and done.kind == "simulation_error"
        if failed:
            obs = self.obs[i].copy()
        else:
            self.x_G[i], self.xdot_G[i] = x_G, xdot_G
            if not self.mode.to_liftoff:
                self.windows.record_one(i, r[IO.TIME], x_G)
            if done is not None:
                obs = obs_.clip(obs)
        self.obs[i], self.done[i] = obs, done
        if self.mode.to_liftoff:
            v = float(stride.speed) if stride is not None else math.nan
        else:
            v = self.windows.speed_one(i)
        track = ran_under if self.mode.to_liftoff else target
        terms = self.weights.terms(v, track, mean_sq, done is not None)
        info: dict[str, Any] = {
            "x_G": float(self.x_G[i]),
            "xdot_G": float(self.xdot_G[i]),
            "phase": int(obs[obs_.i_phase]),
            "time": t0 if failed else float(io[IO.TIME]),
            "target_speed": target,
            "v_d": v_d,
            "x_velocity": v,
            "n_strides": int(self.n_strides[i]),
            **terms,
        }
        if stride is not None:
            info["stride"] = asdict(stride)
        if done is not None:
            info.update(done.info())
        reward = terms["reward_track"] + terms["reward_survive"] + terms["reward_ctrl"]
        return obs_.scale.apply(obs), reward, done is not None, info

    def _posture(self, i: int, r: list[float]) -> Posture:
        """The healthy-range quantities of member i from its ``io`` row ``r``."""
        ground = float(self.ground[i])
        q, qd = r[IO.QPOS : IO.QPOS + 6], r[IO.QVEL : IO.QVEL + 6]
        return Posture(
            joint_rates=(qd[2], qd[3], qd[4], qd[5]),
            hip_height=r[IO.HIP_Z] - ground,
            com_height=r[IO.Z_G] - ground,
            thigh_attitude=q[2] + q[3] + q[4],
            stride_gap=r[IO.TIME] - float(self.t_prev[i]),
        )

    def _apply_speeds(self, actions: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``"speed"`` mode: each member's v_d (a Python setting, once a stride)."""
        v_d = np.empty(len(idx))
        for k, i in enumerate(idx.tolist()):
            env = self.members[i]
            v_d[k] = env.mode.apply(env.sim, [float(actions[k, 0])], float(self.target[i]))[0]
        return v_d, np.zeros(len(idx))

    def _simulate(self, idx: np.ndarray, t_stop: np.ndarray) -> list[Termination | None]:
        """Run the members ``idx`` through their env step; their terminations."""
        io = self.sims.io
        next_time = self.next_time[idx]
        pause = np.where(next_time < t_stop, next_time, t_stop)
        io[idx, IO.T_PAUSE] = pause
        io[idx, IO.N_EVENTS] = 0.0
        # a fall recorded at the last step's lift-off is reported first
        python = self.fall_pending[idx]
        if python.any():
            codes = np.full(len(idx), -1)
            codes[~python] = self.sims.run(idx[~python])
        else:
            codes = self.sims.run(idx)
        end = Termination.no_liftoff() if self.mode.to_liftoff else None
        done: list[Termination | None] = [end] * len(idx)
        fast = (codes == _RUNNING) & (pause == t_stop)
        if not fast.all():
            self._run_slow(idx, np.flatnonzero(~fast), t_stop, pause, codes, done)
        return done

    def _run_slow(
        self,
        idx: np.ndarray,
        slow: np.ndarray,
        t_stop: np.ndarray,
        pause: np.ndarray,
        codes: np.ndarray,
        done: list[Termination | None],
    ) -> None:
        """Step the members that came back with an event on in Python (:meth:`_rest`), the
        ones waiting for the core together in further fleet calls."""
        rests: dict[int, tuple[int, _Rest]] = {}
        waiting: list[int] = []
        for k in slow.tolist():
            i = int(idx[k])
            code = None if codes[k] < 0 else int(codes[k])
            rest = self._rest(i, float(t_stop[k]), float(pause[k]), code)
            rests[i] = (k, rest)
            if self._drive(i, k, rest, None, done):
                waiting.append(i)
        while waiting:
            back = self.sims.run(np.array(waiting)).tolist()
            waiting = [i for i, c in zip(waiting, back) if self._drive(i, *rests[i], c, done)]
        for i in rests:
            self.sync(i)

    def _drive(
        self, i: int, k: int, rest: _Rest, code: int | None, done: list[Termination | None]
    ) -> bool:
        """Start member i's rest (``code`` None) or send it the code of its last run; True if
        it waits for the core again (its pause time set), else its termination is in
        ``done[k]``."""
        sim = self.members[i].sim
        try:
            pause = next(rest) if code is None else rest.send(code)
        except StopIteration as stop:
            done[k] = stop.value
            return False
        except SimulationError as exc:
            done[k] = Termination("simulation_error", str(exc))
            return False
        except Exception as exc:
            d = sim.data
            unstable = any(w.number > 0 for w in d.warning) or not (
                np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))
            )
            if not unstable:
                raise
            detail = f"MuJoCo instability ({type(exc).__name__}: {exc})"
            done[k] = Termination("simulation_error", detail)
            return False
        self.sims.io[i, IO.T_PAUSE] = pause
        return True

    def _advance(self, i: int, pause: float, code: int | None) -> Generator[float, int, Any]:
        """Member i's ``Simulator.advance(pause)``, the core's runs yielded to the fleet
        (``code``: the result of a run already made); the event, None or ``Code.NO_PROGRESS``."""
        sim = self.members[i].sim
        while True:
            if code is None:
                if not sim.time < pause:
                    return None
                fall = sim.pending_fall()
                if fall is not None:
                    return fall
                code = yield pause
            if code == Code.NO_PROGRESS:
                return Code.NO_PROGRESS
            if code != Code.RUNNING:
                self.sims.take_warning(i)
                with mjwarn.captured(sim.mujoco_warnings):
                    event = sim.finish(Code(code))
                if event is not None:
                    return event
            code = None

    def _rest(self, i: int, t_stop: float, pause: float, code: int | None) -> _Rest:
        """The rest of member i's env step from a fleet run's code (None: from its start),
        event for event as the stepping loop of one env step: a task's disturbance fires on
        time, a lift-off gets the task's hook (and ends a ``"speed"``-mode step), every event
        counts towards the step's budget."""
        env = self.members[i]
        sim, task, mode = env.sim, env.task, self.mode
        io = self.sims.io[i]
        event = yield from self._advance(i, pause, code)
        while True:
            if event is Code.NO_PROGRESS:
                return _no_progress()
            if event is None:
                if task.next_time >= t_stop:
                    break
                task.fire(env.np_random, sim)
                if sim.time >= t_stop:
                    break
            elif event is Event.FALL:
                fall = sim.fall
                assert fall is not None, "Event.FALL without a recorded fall"
                return Termination.fall(fall)
            else:
                if event is Event.LIFTOFF:
                    self.target[i] = task.on_liftoff(env.np_random, sim, float(self.target[i]))
                    if mode.to_liftoff:
                        return None
                    sim.v_d = float(self.target[i])
                io[IO.N_EVENTS] += 1.0
                if io[IO.N_EVENTS] >= io[IO.MAX_EVENTS]:
                    return _no_progress()
            pause = min(t_stop, task.next_time)
            event = yield from self._advance(i, pause, None)
        return Termination.no_liftoff() if mode.to_liftoff else None

    # ------------------------------------------------------------------ the outcome
    def _outcome(
        self,
        idx: np.ndarray,
        done: list[Termination | None],
        n0: np.ndarray,
        v_d: np.ndarray,
        mean_sq: np.ndarray,
        ran_under: np.ndarray,
    ) -> FleetStep:
        """The observation, termination, reward and info of the step of the members ``idx``.
        After a simulator failure the observation (and x_G, xdot_G) stay those before the step;
        a terminal observation outside the box is clipped. In speed mode the stride's speed is
        rewarded against the target it ran under (``ran_under``, the target at the step's
        start): the task's lift-off hook may already have moved the target, which the
        observation then shows."""
        obs_ = self.observer
        rows = self.sims.io[idx]
        q, qd, K_v = rows[:, IO.QPOS : IO.QPOS + 6], rows[:, IO.QVEL : IO.QVEL + 6], rows[:, IO.K_V]
        target = self.target[idx]
        n_q = N_Q - int(obs_.exclude_x)
        raw = np.empty((len(idx), self.obs.shape[1]))
        raw[:, :n_q] = q[:, N_Q - n_q :]
        raw[:, n_q : n_q + N_Q] = qd
        x_G, xdot_G = rows[:, IO.X_G], rows[:, IO.XDOT_G]
        j = obs_.i_target
        raw[:, j - 2], raw[:, j - 1], raw[:, j] = rows[:, IO.PHASE], K_v, target
        strides = self._strides(idx, n0)
        if obs_.extras:
            for k, s in enumerate(strides):
                if s is not None:
                    self.stride_speed[idx[k]] = s["speed"]
            since = rows[:, IO.TIME] - self.t_prev[idx]
            raw[:, j + 1 :] = np.column_stack(obs_.select(xdot_G, self.stride_speed[idx], since))
        probe = x_G + xdot_G
        faults = _faults(q, qd, K_v, probe, obs_.exclude_x)
        looks = faults | self._unhealthy(idx, rows)
        if looks.any():
            for k in np.flatnonzero(looks).tolist():
                if done[k] is None:
                    fault = bool(faults[k])
                    done[k] = self._termination(int(idx[k]), raw[k], float(probe[k]), fault)
        terminated = np.array([d is not None for d in done], dtype=bool)
        failed = np.zeros(len(idx), dtype=bool)
        if terminated.any():
            failed[:] = [d is not None and d.kind == "simulation_error" for d in done]
            raw[failed] = self.obs[idx[failed]]
            clipped = np.clip(raw, obs_.low, obs_.high)
            raw = np.where((terminated & ~failed)[:, None], clipped, raw)
        ok = ~failed
        self.x_G[idx[ok]], self.xdot_G[idx[ok]] = x_G[ok], xdot_G[ok]
        self.obs[idx] = raw
        time = np.where(failed, self.t0[idx], rows[:, IO.TIME])
        if self.mode.to_liftoff:
            v = np.array([np.nan if s is None else s["speed"] for s in strides])
        else:
            self.windows.record(idx[ok], rows[ok, IO.TIME], x_G[ok])
            v = self.windows.speed(idx)
        terms = self._terms(v, ran_under if self.mode.to_liftoff else target, mean_sq, terminated)
        for i, d in zip(idx.tolist(), done):
            self.done[i] = d
        info = {
            "x_G": self.x_G[idx],
            "xdot_G": self.xdot_G[idx],
            "phase": raw[:, obs_.i_phase].astype(np.int64),
            "time": time,
            "target_speed": self.target[idx].copy(),
            "v_d": v_d,
            "x_velocity": v,
            "n_strides": self.n_strides[idx].copy(),
            **terms,
        }
        reward = terms["reward_track"] + terms["reward_survive"] + terms["reward_ctrl"]
        obs = obs_.scale.apply(raw)
        return FleetStep(obs, reward, terminated, done, info, strides)

    def _strides(self, idx: np.ndarray, n0: np.ndarray) -> list[dict[str, Any] | None]:
        """The stride each member completed in the step (its record as a dict), or None."""
        out: list[dict[str, Any] | None] = [None] * len(idx)
        for k in np.flatnonzero(self.n_strides[idx] > n0).tolist():
            stride = self.members[int(idx[k])].sim.last_stride
            out[k] = asdict(stride) if stride is not None else None
        return out

    def _terms(
        self, v: np.ndarray, target: np.ndarray, mean_sq: np.ndarray, terminated: np.ndarray
    ) -> dict[str, np.ndarray]:
        """:meth:`RewardWeights.terms <mjhop.env.rewards.RewardWeights.terms>` over the
        members (the same operations, elementwise)."""
        w = self.weights
        ctrl = -w.ctrl * mean_sq
        x = (v - target) / TRACK_MARGIN  # NaN where there is no speed yet: no warning
        tol = 1.0 / (x * x + 1.0)
        scores = ~terminated & np.isfinite(v)
        track = np.where(scores, w.track * tol, 0.0)
        survive = np.where(terminated, 0.0, w.survive)
        return {"reward_track": track, "reward_survive": survive, "reward_ctrl": ctrl}

    def _unhealthy(self, idx: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Where a member's state may leave the healthy ranges (:func:`unhealthy` names it;
        ``rows``: the members' ``io`` rows)."""
        q, qd = rows[:, IO.QPOS : IO.QPOS + 6], rows[:, IO.QVEL : IO.QVEL + 6]
        ground = self.ground[idx]
        hip = rows[:, IO.HIP_Z] - ground
        com = rows[:, IO.Z_G] - ground
        thigh = q[:, 2] + q[:, 3] + q[:, 4]
        gap = rows[:, IO.TIME] - self.t_prev[idx]
        out = (np.abs(qd[:, 2:]) > term.MAX_JOINT_RATE).any(axis=1)  # NaN compares False
        out |= ~(hip >= term.MIN_HIP_HEIGHT)
        out |= ~((term.COM_HEIGHT_RANGE[0] <= com) & (com <= term.COM_HEIGHT_RANGE[1]))
        lo, hi = term.THIGH_ATTITUDE_RANGE
        out |= ~((lo <= thigh) & (thigh <= hi))
        out |= ~(gap <= term.MAX_STRIDE_GAP)
        return np.asarray(out)

    def _termination(self, i: int, raw: np.ndarray, x: float, fault: bool) -> Termination | None:
        """The termination of member i's new state (``fault``: from :func:`_faults`):
        non-finite or outside the observation box, else outside the healthy ranges."""
        if fault:
            return self.observer.fault(raw, x)
        posture = self._posture(i, self.sims.io[i].tolist())
        return unhealthy(posture)


def _faults(
    q: np.ndarray, qd: np.ndarray, K_v: np.ndarray, x: np.ndarray, exclude_x: bool
) -> np.ndarray:
    """Where :meth:`Observer.observe <mjhop.env.observation.Observer.observe>` finds a state
    not finite or outside the raw box, or the probe x (x_G + xdot_G) is not finite."""
    checked = np.concatenate([q[:, 1:], qd], axis=1)
    # the bounds are finite, so an entry inside them is finite (NaN compares False)
    ok = ((checked >= -OBS_BOUND) & (checked <= OBS_BOUND)).all(axis=1) & np.isfinite(x)
    ok &= (K_v >= -OBS_BOUND) & (K_v <= OBS_BOUND)
    if not exclude_x:
        ok &= (q[:, 0] >= -X_A_BOUND) & (q[:, 0] <= X_A_BOUND)
    return np.asarray(~ok)


def _no_progress() -> Termination:
    return Termination("simulation_error", "no progress: too many events in one env step")
