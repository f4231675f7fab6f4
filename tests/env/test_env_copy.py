"""Issue 23, finding 8: a copied env keeps its state.

``pickle`` and ``copy.deepcopy`` of a reset and stepped env (unwrapped, or as ``gym.make``
wraps it) give a copy whose next steps equal the original's bit for bit, and which is
independent of the original afterwards. (Gymnasium's Hopper-v5 restarts from its constructor:
its copy's next step is a fall.)
"""

from __future__ import annotations

import copy
import math
import pickle
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from envs import ENV_ID

from mjhop.env import HopperEnv

#: (control, task): every mode on ``track``, every task in a mode that sees it.
CASES = [
    ("residual", "track"),
    ("residual", "push"),
    ("residual", "terrain"),
    ("residual", "schedule"),
    ("torque", "track"),
    ("speed", "track"),
    ("speed", "push"),
    ("speed", "schedule"),
]
#: Env steps before the copy and after it: in ``residual`` mode 0.6 s (past the first push at
#: 0.5 s and a lift-off), in ``speed`` mode strides. Without the law (``torque``) the hopper
#: falls in its second step (a hinge rate above the healthy range): that step is compared.
STEPS = {"residual": 60, "torque": 1, "speed": 4}


def _action(control: str, k: int) -> np.ndarray:
    """A deterministic action sequence that keeps the hopper up in each mode."""
    if control == "speed":
        return np.array([0.1 + 0.05 * (k % 3)], np.float32)
    if control == "torque":
        return np.full(3, 0.01 * ((k % 5) - 2), np.float32)
    return np.full(3, 0.05 * ((k % 5) - 2), np.float32)


def _same(a: Any, b: Any) -> bool:
    """Equal bit for bit (NaN equal to NaN), recursively through dicts, sequences, arrays."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True) and (
            np.asarray(a).dtype == np.asarray(b).dtype
        )
    if isinstance(a, list | tuple):
        return type(a) is type(b) and len(a) == len(b) and all(map(_same, a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(type(a) is type(b) and a == b)


def _make(control: str, task: str, wrapped: bool) -> gym.Env[Any, Any]:
    env = gym.make(ENV_ID, control=control, task=task)
    return env if wrapped else env.unwrapped


def _copy(env: gym.Env[Any, Any], how: str) -> gym.Env[Any, Any]:
    return pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)


def _run(env: gym.Env[Any, Any], control: str, start: int, n: int) -> list[tuple[Any, ...]]:
    return [env.step(_action(control, k)) for k in range(start, start + n)]


@pytest.mark.parametrize("wrapped", [False, True], ids=["unwrapped", "wrapped"])
@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
@pytest.mark.parametrize(("control", "task"), CASES)
def test_a_copy_steps_as_the_original_bit_for_bit(
    control: str, task: str, how: str, wrapped: bool
) -> None:
    env = _make(control, task, wrapped)
    env.reset(seed=7)
    n = STEPS[control]
    before = _run(env, control, 0, n)
    assert not any(step[2] for step in before), "the episode ended before the copy"
    twin = _copy(env, how)
    assert isinstance(twin.unwrapped, HopperEnv) and twin.unwrapped is not env.unwrapped
    ours, theirs = _run(env, control, n, n), _run(twin, control, n, n)
    for k, (a, b) in enumerate(zip(ours, theirs, strict=True)):
        assert _same(a, b), f"step {k} after the copy differs:\n{a}\n{b}"


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_copy_is_independent_of_the_original(how: str) -> None:
    """Stepping a copy elsewhere (and drawing from its RNG) leaves the original as a second
    copy taken at the same time; the original's RNG is its own."""
    env = _make("residual", "push", wrapped=True)
    env.reset(seed=3)
    _run(env, "residual", 0, 30)
    away, witness = _copy(env, how), _copy(env, how)
    away.unwrapped.np_random.uniform(size=100)
    away.step(np.ones(3, np.float32))
    away.unwrapped.sim.ground_height = 0.02
    for k in range(30):
        a = _action("residual", k + 30)
        assert _same(env.step(a), witness.step(a)), f"step {k}"
    assert not np.array_equal(away.unwrapped.sim.data.qpos, env.unwrapped.sim.data.qpos)


def test_a_copy_renders_with_its_own_renderer() -> None:
    env = gym.make(ENV_ID, render_mode="rgb_array", width=64, height=48)
    env.reset(seed=0)
    env.step(np.zeros(3, np.float32))
    frame = env.render()
    twin = copy.deepcopy(env)
    again = twin.render()
    # MuJoCo's positions after mj_step are one step stale; the copy's restore runs mj_forward,
    # so its frame shows the current state (measured: at most 2 of 255 levels apart)
    assert isinstance(again, np.ndarray) and isinstance(frame, np.ndarray)
    assert again.shape == frame.shape and np.abs(again.astype(int) - frame).max() <= 8
    assert twin.unwrapped._view is not env.unwrapped._view
    twin.close()
    env.close()
