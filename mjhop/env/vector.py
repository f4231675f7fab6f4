"""The native vector env of ``mjhop/Hopper-v0``: ``gym.make_vec("mjhop/Hopper-v0", num_envs=N,
vectorization_mode="vector_entry_point")`` (:class:`HopperVectorEnv`).

It steps its N envs with one call into the C core per env step, on a pool of threads with the
GIL released (:mod:`mjhop.env.fleet`), and behaves as Gymnasium's ``SyncVectorEnv`` of N
``gym.make`` envs: the same observations, rewards, terminations, truncations (the spec's
``max_episode_steps``, as the ``TimeLimit`` wrapper does) and infos, bit for bit, with
``NEXT_STEP`` autoreset (the step after an episode's end resets that env and returns its first
observation, reward 0 and the reset's info), and ``reset(seed=s)`` seeding env i with s + i.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from mjhop.env.fleet import EnvFleet, FleetStep
from mjhop.env.hopper import HopperEnv


class HopperVectorEnv(VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """N ``mjhop/Hopper-v0`` envs stepped together (see the module docstring).

    Parameters
    ----------
    num_envs
        The number of envs N.
    num_threads
        Threads per env step (the calling one included); ``None``: the usable cores, at most
        N.
    max_episode_steps
        Steps after which an episode is truncated (``gym.make_vec`` passes the spec's);
        ``None``: never.
    **kwargs
        The arguments of :class:`~mjhop.env.hopper.HopperEnv`, the same for every env.

    Raises
    ------
    ValueError
        If ``num_envs``, ``num_threads`` or ``max_episode_steps`` is not a positive integer,
        ``render_mode`` is set (render a single env instead), or an env argument is not
        allowed.
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        num_threads: int | None = None,
        max_episode_steps: int | None = None,
        **kwargs: Any,
    ) -> None:
        _positive("num_envs", num_envs)
        if num_threads is not None:
            _positive("num_threads", num_threads)
        if max_episode_steps is not None:
            _positive("max_episode_steps", max_episode_steps)
        if kwargs.get("render_mode") is not None:
            raise ValueError(
                f"render_mode={kwargs['render_mode']!r}: the vector env does not render; "
                "render a single env (gym.make)"
            )
        self.envs = [HopperEnv(**kwargs) for _ in range(num_envs)]
        self.fleet = EnvFleet(self.envs, num_threads)
        first = self.envs[0]
        self.num_envs = num_envs
        self.max_episode_steps = max_episode_steps
        self.single_observation_space = first.observation_space
        self.single_action_space: spaces.Box = first.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.metadata = {**first.metadata, "autoreset_mode": AutoresetMode.NEXT_STEP}
        self.render_mode = None
        self._elapsed = np.zeros(num_envs, dtype=np.int64)
        self._autoreset = np.zeros(num_envs, dtype=bool)
        self._obs = np.zeros((num_envs, *self.single_observation_space.shape))

    @property
    def num_threads(self) -> int:
        """The threads of an env step."""
        return self.fleet.sims.threads

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every env (``seed``: an int s seeds env i with s + i; a list, one per env).

        Parameters
        ----------
        seed
            None, an int, or a list of N seeds (or None).
        options
            The options of :meth:`HopperEnv.reset <mjhop.env.hopper.HopperEnv.reset>`, for
            every env.

        Returns
        -------
        tuple[numpy.ndarray, dict[str, Any]]
            The first observations and the infos (as ``SyncVectorEnv`` batches them).

        Raises
        ------
        ValueError
            If a list of seeds does not have N entries.
        """
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"{len(seeds)} seeds for {self.num_envs} envs: give one per env")
        infos: dict[str, Any] = {}
        for i, (env, s) in enumerate(zip(self.envs, seeds)):
            self._obs[i], info = env.reset(seed=s, options=options)
            infos = self._add_info(infos, info, i)
        self._elapsed[:] = 0
        self._autoreset[:] = False
        return self._obs.copy(), infos

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One step of every env; an env whose episode ended at the last step is reset
        instead (``NEXT_STEP`` autoreset: its first observation, reward 0, the reset's info).

        Parameters
        ----------
        actions
            The actions, shape (N, action size) (``"speed"`` mode: (N,) too), each in the
            action box.

        Returns
        -------
        tuple[numpy.ndarray, numpy.ndarray, numpy.ndarray, numpy.ndarray, dict[str, Any]]
            Observations, rewards, terminations, truncations and infos, as ``SyncVectorEnv``
            returns them.

        Raises
        ------
        ValueError
            If the actions have the wrong shape, or a stepped env's action is not finite or
            outside the action box (nothing is clipped).
        """
        a = self._check(actions)
        n = self.num_envs
        reset = self._autoreset.copy()
        stepped = np.flatnonzero(~reset)
        rewards = np.zeros(n)
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        out = self.fleet.step(a[stepped], stepped) if len(stepped) else None
        reset_infos: dict[int, dict[str, Any]] = {}
        for i in np.flatnonzero(reset).tolist():
            self._obs[i], reset_infos[i] = self.envs[i].reset()
            self._elapsed[i] = 0
        if out is not None:
            self._obs[stepped] = out.obs
            rewards[stepped] = out.reward
            terminated[stepped] = out.terminated
            self._elapsed[stepped] += 1
            if self.max_episode_steps is not None:
                truncated[stepped] = self._elapsed[stepped] >= self.max_episode_steps
        infos = self._infos(stepped, out, reset_infos)
        self._autoreset = terminated | truncated
        return self._obs.copy(), rewards, terminated, truncated, infos

    def reset_done(self, idx: np.ndarray) -> tuple[np.ndarray, list[dict[str, Any]]]:
        """Reset the envs ``idx`` now (their episodes have ended), instead of at their next
        step: what a same-step autoreset (SB3's, :mod:`mjhop.env.sb3`) does.

        Parameters
        ----------
        idx
            The envs (int array).

        Returns
        -------
        tuple[numpy.ndarray, list[dict[str, Any]]]
            Their first observations and their reset infos.
        """
        infos = []
        for i in np.asarray(idx).tolist():
            self._obs[i], info = self.envs[i].reset()
            infos.append(info)
            self._elapsed[i] = 0
            self._autoreset[i] = False
        return self._obs[idx].copy(), infos

    def _check(self, actions: Any) -> np.ndarray:
        """The actions as float64 (N, action size); ValueError naming a wrong shape, or the env
        and entries of a non-finite action or one outside the box (nothing is clipped)."""
        shape = self.single_action_space.shape
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"actions {actions!r} are not an array of numbers") from None
        if a.shape == (self.num_envs,) and shape == (1,):
            a = a.reshape(self.num_envs, 1)
        if a.shape != (self.num_envs, *shape):
            raise ValueError(f"actions have shape {a.shape}, expected {(self.num_envs, *shape)}")
        live = ~self._autoreset
        finite = np.asarray(np.isfinite(a).all(axis=1))
        if not finite[live].all():
            i = int(np.flatnonzero(live & ~finite)[0])
            raise ValueError(f"action {a[i].tolist()} of env {i} has non-finite entries")
        low, high = self.single_action_space.low, self.single_action_space.high
        inside = np.asarray(((a >= low) & (a <= high)).all(axis=1))
        if not inside[live].all():
            i = int(np.flatnonzero(live & ~inside)[0])
            raise ValueError(
                f"action {a[i].tolist()} of env {i} is outside the action space "
                f"[{low.tolist()}, {high.tolist()}]; it is not clipped"
            )
        return np.where(np.isfinite(a), a, 0.0)

    def _infos(
        self, stepped: np.ndarray, out: FleetStep | None, reset_infos: dict[int, dict[str, Any]]
    ) -> dict[str, Any]:
        """The infos as ``SyncVectorEnv`` batches them: a key's array (the dtype of its first
        env's value) and its mask ``_key``; ``stride`` a dict of such."""
        n = self.num_envs
        infos: dict[str, Any] = {}
        if out is not None:
            for key, values in out.info.items():
                infos[key] = np.zeros(n, dtype=values.dtype)
                infos[key][stepped] = values
                infos[f"_{key}"] = _mask(n, stepped)
            for k, stride in enumerate(out.strides):
                if stride is not None:
                    infos = self._add_info(infos, {"stride": stride}, int(stepped[k]))
            for k, done in enumerate(out.done):
                if done is not None:
                    infos = self._add_info(infos, done.info(), int(stepped[k]))
        for i, info in reset_infos.items():
            infos = self._add_info(infos, info, i)
        return infos

    def close_extras(self, **kwargs: Any) -> None:
        """Close the envs.

        Parameters
        ----------
        **kwargs
            Not used.
        """
        for env in self.envs:
            env.close()


def _mask(n: int, idx: np.ndarray) -> np.ndarray:
    mask = np.zeros(n, dtype=bool)
    mask[idx] = True
    return mask


def _positive(name: str, value: Any) -> None:
    """ValueError unless ``value`` is a positive integer."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name}={value!r} must be a positive integer")
