"""The native vector env as a Stable-Baselines3 ``VecEnv`` (:class:`HopperSB3VecEnv`), so that
SB3 trains on it directly: ``PPO("MlpPolicy", HopperSB3VecEnv(8, task="schedule"))``.

SB3 resets an env in the step that ends its episode (the returned observation is the next
episode's first, the last one is ``info["terminal_observation"]``, and
``info["TimeLimit.truncated"]`` tells a truncation from a termination); the vector env resets
it at the next step (Gymnasium's NEXT_STEP autoreset). The adapter converts: after a step it
resets the envs that are done at once. Infos are a list of one dict per env, as SB3 has them.
Rewards are float32, as SB3's ``DummyVecEnv`` hands them out.

Stable-Baselines3 is the optional ``rl`` extra (``pip install mjhop[rl]``): this module imports
it, and nothing else in mjhop imports this module.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from mjhop.env.vector import HopperVectorEnv


def unbatch(infos: dict[str, Any], n: int) -> list[dict[str, Any]]:
    """A vector env's infos (arrays with ``_key`` masks, as ``SyncVectorEnv`` batches them) as
    one dict per env.

    Parameters
    ----------
    infos
        The batched infos.
    n
        The number of envs.

    Returns
    -------
    list[dict[str, Any]]
        Env i's entries (plain Python values; nested dicts unbatched too).
    """
    out: list[dict[str, Any]] = [{} for _ in range(n)]
    for key, values in infos.items():
        if key.startswith("_"):
            continue
        mask = infos[f"_{key}"]
        rows = unbatch(values, n) if isinstance(values, dict) else None
        for i in np.flatnonzero(mask).tolist():
            if rows is not None:
                out[i][key] = rows[i]
            else:
                value = values[i]
                out[i][key] = value.item() if isinstance(value, np.generic) else value
    return out


class HopperSB3VecEnv(VecEnv):
    """N ``mjhop/Hopper-v0`` envs (a :class:`~mjhop.env.vector.HopperVectorEnv`) with SB3's
    same-step reset (see the module docstring).

    Parameters
    ----------
    num_envs
        The number of envs (ignored with ``venv``).
    venv
        A vector env to adapt; ``None``: one made from ``num_envs`` and ``kwargs``.
    **kwargs
        The arguments of :class:`~mjhop.env.vector.HopperVectorEnv` (``num_threads``,
        ``max_episode_steps``, the env's arguments).
    """

    def __init__(
        self, num_envs: int = 1, venv: HopperVectorEnv | None = None, **kwargs: Any
    ) -> None:
        self.venv = venv if venv is not None else HopperVectorEnv(num_envs, **kwargs)
        self._actions: np.ndarray | None = None
        v = self.venv
        super().__init__(v.num_envs, v.single_observation_space, v.single_action_space)

    def reset(self) -> np.ndarray:
        """Reset every env (with the seeds and options of :meth:`seed` and
        :meth:`set_options`, which hold for this reset only).

        Returns
        -------
        numpy.ndarray
            The first observations.
        """
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        options = self._options[0] if self._options and self._options[0] else None
        obs, infos = self.venv.reset(seed=seeds, options=options)
        self.reset_infos = unbatch(infos, self.num_envs)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Keep the actions for :meth:`step_wait`.

        Parameters
        ----------
        actions
            The actions, shape (N, action size).
        """
        self._actions = np.asarray(actions)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """One step of every env; the envs that are done are reset at once.

        Returns
        -------
        tuple[numpy.ndarray, numpy.ndarray, numpy.ndarray, list[dict[str, Any]]]
            Observations (the next episode's first where done), rewards (float32), dones,
            and one info per env (with ``TimeLimit.truncated``, and ``terminal_observation``
            where done), as SB3's ``DummyVecEnv`` has them.
        """
        assert self._actions is not None, "step_async first"
        obs, rewards, terminated, truncated, infos = self.venv.step(self._actions)
        dones = terminated | truncated
        per_env = unbatch(infos, self.num_envs)
        time_limit = (truncated & ~terminated).tolist()
        for i, info in enumerate(per_env):
            info["TimeLimit.truncated"] = time_limit[i]
        done_idx = np.flatnonzero(dones)
        for i in done_idx.tolist():
            per_env[i]["terminal_observation"] = obs[i].copy()
        if len(done_idx):
            first, reset_infos = self.venv.reset_done(done_idx)
            obs[done_idx] = first
            for i, info in zip(done_idx.tolist(), reset_infos):
                self.reset_infos[i] = info
        return obs, rewards.astype(np.float32), dones, per_env

    def close(self) -> None:
        """Close the vector env."""
        self.venv.close()

    def _envs(self, indices: None | int | Iterable[int]) -> list[Any]:
        return [self.venv.envs[i] for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: None | int | Iterable[int] = None) -> list[Any]:
        """An attribute of the envs.

        Parameters
        ----------
        attr_name
            The attribute.
        indices
            The envs (``None``: all).

        Returns
        -------
        list[Any]
            The attribute of each env.
        """
        return [getattr(env, attr_name) for env in self._envs(indices)]

    def set_attr(
        self, attr_name: str, value: Any, indices: None | int | Iterable[int] = None
    ) -> None:
        """Set an attribute of the envs.

        Parameters
        ----------
        attr_name
            The attribute.
        value
            Its value.
        indices
            The envs (``None``: all).
        """
        for env in self._envs(indices):
            setattr(env, attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: None | int | Iterable[int] = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        """Call a method of the envs.

        Parameters
        ----------
        method_name
            The method.
        *method_args
            Its positional arguments.
        indices
            The envs (``None``: all).
        **method_kwargs
            Its keyword arguments.

        Returns
        -------
        list[Any]
            What each call returned.
        """
        envs = self._envs(indices)
        return [getattr(env, method_name)(*method_args, **method_kwargs) for env in envs]

    def env_is_wrapped(
        self, wrapper_class: type[Any], indices: None | int | Iterable[int] = None
    ) -> list[bool]:
        """Whether the envs are wrapped in ``wrapper_class``: never (the vector env steps the
        bare envs).

        Parameters
        ----------
        wrapper_class
            The wrapper class.
        indices
            The envs (``None``: all).

        Returns
        -------
        list[bool]
            False for each env.
        """
        return [False for _ in self._envs(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """No frames: the vector env does not render.

        Returns
        -------
        Sequence[numpy.ndarray | None]
            None for each env.
        """
        return [None] * self.num_envs
