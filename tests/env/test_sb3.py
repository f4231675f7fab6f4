"""Issue 25, item 1: the SB3 adapter of the native vector env (skipped without the ``rl``
extra): the same steps as SB3's own ``DummyVecEnv`` of ``gym.make`` envs (same-step reset,
``terminal_observation``, ``TimeLimit.truncated``), bit for bit, and PPO trains on it."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from envs import ENV_ID

sb3 = pytest.importorskip("stable_baselines3")

from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

from mjhop.env.sb3 import HopperSB3VecEnv  # noqa: E402


def _same(a: Any, b: Any) -> bool:
    """Equal bit for bit (NaN equal to NaN), through dicts, lists and arrays."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(map(_same, a, b))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.dtype == b.dtype and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
    if isinstance(a, float) and isinstance(b, float) and a != a and b != b:
        return True
    return type(a) is type(b) and a == b


@pytest.mark.parametrize(("control", "steps", "limit"), [("torque", 30, 12), ("residual", 90, 40)])
def test_the_adapter_steps_as_dummy_vec_env(control: str, steps: int, limit: int) -> None:
    n = 3
    kwargs = {"control": control, "task": "push"}
    ours = HopperSB3VecEnv(n, max_episode_steps=limit, **kwargs)
    theirs = DummyVecEnv([lambda: gym.make(ENV_ID, max_episode_steps=limit, **kwargs)] * n)
    ours.seed(9)
    theirs.seed(9)
    assert _same(ours.reset(), theirs.reset())
    assert _same(ours.reset_infos, theirs.reset_infos)
    rng = np.random.default_rng(4)
    dones = 0
    for k in range(steps):
        act = rng.uniform(-1, 1, size=(n, 3)).astype(np.float32)
        a, b = ours.step(act), theirs.step(act)
        assert all(_same(x, y) for x, y in zip(a, b)), f"step {k}"
        assert _same(ours.reset_infos, theirs.reset_infos), f"step {k}"
        dones += int(b[2].sum())
    assert dones >= n  # episodes ended (falls or the time limit) and restarted at once
    ours.close()


def test_ppo_trains_on_the_vector_env() -> None:
    env = HopperSB3VecEnv(2, num_threads=2, max_episode_steps=64, task="schedule")
    model = sb3.PPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    assert model.num_timesteps >= 256
    obs = env.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (2, 3) and np.all(np.abs(action) <= 1.0)
    env.close()
