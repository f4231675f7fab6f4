"""Issue 25, item 1: the native vector env (``vectorization_mode="vector_entry_point"``) against
Gymnasium's ``SyncVectorEnv`` of N ``gym.make`` envs: the same observations, rewards,
terminations, truncations and infos, bit for bit, step by step, in every control mode and task,
over episodes that include strides, pushes, falls, truncations and NEXT_STEP autoresets; and
the same with 1 and 2 threads."""

from __future__ import annotations

import math
from collections import Counter
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from envs import ENV_ID
from gymnasium.vector import AutoresetMode, VectorEnv

from mjhop.env import TASKS
from mjhop.env.vector import HopperVectorEnv
from mjhop.params import asset

N = 3


def _same(a: Any, b: Any, path: str = "") -> str | None:
    """None if equal bit for bit (NaN equal to NaN, dtypes too), recursively; else where not."""
    if isinstance(a, dict):
        if not isinstance(b, dict) or a.keys() != b.keys():
            return f"{path}: keys {sorted(a)} != {sorted(b) if isinstance(b, dict) else b}"
        for k in a:
            where = _same(a[k], b[k], f"{path}.{k}")
            if where:
                return where
        return None
    if isinstance(a, tuple):
        if not isinstance(b, tuple) or len(a) != len(b):
            return f"{path}: {a} != {b}"
        return next(
            (w for k, (x, y) in enumerate(zip(a, b)) if (w := _same(x, y, f"{path}[{k}]"))), None
        )
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype != b.dtype or a.shape != b.shape:
        return f"{path}: {a.dtype}{a.shape} != {b.dtype}{b.shape}"
    if a.dtype == object:
        return (
            None if all(x == y for x, y in zip(a.tolist(), b.tolist())) else f"{path}: {a} != {b}"
        )
    return None if np.array_equal(a, b, equal_nan=True) else f"{path}: {a} != {b}"


def _actions(control: str, steps: int, n: int) -> np.ndarray:
    """Random actions (seeded); in ``residual`` mode large enough to make some falls, in
    ``torque`` mode the hopper falls within a few steps."""
    rng = np.random.default_rng(11)
    if control == "speed":
        return rng.uniform(-0.6, 0.6, size=(steps, n, 1)).astype(np.float32)
    return rng.uniform(-1.0, 1.0, size=(steps, n, 3)).astype(np.float32)


def _compare(venv: VectorEnv[Any, Any, Any], sync: VectorEnv[Any, Any, Any], actions: np.ndarray):
    """Step both with the same actions; the counts of what the run saw."""
    seen: Counter[str] = Counter()
    got, want = venv.reset(seed=40), sync.reset(seed=40)
    assert _same(got, want) is None, _same(got, want)
    for k, act in enumerate(actions):
        got, want = venv.step(act), sync.step(act)
        where = _same(got, want)
        assert where is None, f"step {k}: {where}"
        _, _, terminated, truncated, info = want
        seen["terminated"] += int(terminated.sum())
        seen["truncated"] += int(truncated.sum())
        seen["strides"] += int(info.get("_stride", np.zeros(1, bool)).sum())
        seen["resets"] += int(info.get("_reset_from", np.zeros(1, bool)).sum())
        seen["falls"] += int((info.get("termination", np.array([])) == "fall").sum())
    return seen


#: (control, task, steps, max_episode_steps): every mode and task the env has
CASES = [
    *[("residual", task, 260, 120) for task in TASKS],
    *[("torque", task, 40, 15) for task in TASKS],
    *[("speed", task, 14, 6) for task in TASKS],
]


@pytest.mark.parametrize(("control", "task", "steps", "limit"), CASES)
def test_the_vector_env_equals_sync_vector_env_bit_for_bit(
    control: str, task: str, steps: int, limit: int
) -> None:
    kwargs: dict[str, Any] = {"control": control, "task": task, "max_episode_steps": limit}
    venv = gym.make_vec(ENV_ID, N, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec(ENV_ID, N, vectorization_mode="sync", **kwargs)
    try:
        assert isinstance(venv.unwrapped, HopperVectorEnv)
        assert venv.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
        seen = _compare(venv, sync, _actions(control, steps, N))
    finally:
        venv.close()
        sync.close()
    # the episodes ended and restarted (autoreset), and the gait went on through strides
    assert seen["truncated"] + seen["terminated"] >= 1 and seen["resets"] >= 1, seen
    if control != "torque":
        assert seen["strides"] >= N, seen
    if control == "torque":
        assert seen["falls"] + seen["terminated"] >= N, seen


@pytest.mark.parametrize(
    ("control", "task", "steps", "limit"),
    [("residual", "push", 150, 60), ("torque", "schedule", 30, 12), ("speed", "terrain", 10, 4)],
)
def test_the_rigid_contact_too(control: str, task: str, steps: int, limit: int) -> None:
    """``contact="ideal"``: the rigid engine steps in the fleet's C kernel (contact mode 1: the
    impact, the pinned stance and the lift-off of ``_rigid.c``, on the threads); the vector env
    equals single envs bit for bit."""
    kwargs: dict[str, Any] = {"control": control, "task": task, "max_episode_steps": limit}
    kwargs["contact"] = "ideal"
    venv = gym.make_vec(ENV_ID, N, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec(ENV_ID, N, vectorization_mode="sync", **kwargs)
    seen = _compare(venv, sync, _actions(control, steps, N))
    assert seen["resets"] >= 1, seen


def test_with_the_stride_feedback_too() -> None:
    """The stride feedback's correction at every lift-off (``feedback=``), a gain schedule's
    setting in Python, steps in the fleet as in single envs."""
    kwargs: dict[str, Any] = {"task": "schedule", "max_episode_steps": 100}
    kwargs["feedback"] = asset("feedback.json")
    venv = gym.make_vec(ENV_ID, N, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec(ENV_ID, N, vectorization_mode="sync", **kwargs)
    seen = _compare(venv, sync, _actions("residual", 130, N) * 0.3)
    assert seen["strides"] >= N and seen["resets"] >= N, seen


@pytest.mark.parametrize("contact", ["soft", "ideal"])
def test_the_threads_do_not_move_a_bit(contact: str) -> None:
    actions = _actions("residual", 120, 4)
    out = []
    for threads in (1, 2):
        kwargs: dict[str, Any] = {"task": "push", "max_episode_steps": 50, "contact": contact}
        venv = HopperVectorEnv(4, num_threads=threads, **kwargs)
        assert venv.num_threads == threads
        rows = [venv.reset(seed=3)]
        rows += [venv.step(a) for a in actions]
        out.append(rows)
    for k, (a, b) in enumerate(zip(*out, strict=True)):
        assert _same(a, b) is None, f"step {k}: {_same(a, b)}"


def test_reset_seeds_env_i_with_s_plus_i() -> None:
    venv = HopperVectorEnv(3, task="schedule")
    obs, info = venv.reset(seed=5)
    for i in range(3):
        single = gym.make(ENV_ID, task="schedule")
        o, inf = single.reset(seed=5 + i)
        assert np.array_equal(obs[i], o) and info["target_speed"][i] == inf["target_speed"]
    with pytest.raises(ValueError, match="2 seeds for 3 envs"):
        venv.reset(seed=[1, 2])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"num_envs": 0}, "num_envs=0 must be a positive integer"),
        ({"num_envs": 2, "num_threads": 0}, "num_threads=0 must be a positive integer"),
        ({"num_envs": 2.5}, "num_envs=2.5 must be a positive integer"),
        ({"num_envs": 2, "render_mode": "rgb_array"}, "does not render"),
    ],
)
def test_bad_arguments_get_one_line_errors(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match) as err:
        HopperVectorEnv(**kwargs)
    assert "\n" not in str(err.value)


def test_bad_actions_name_the_env_and_what_is_allowed() -> None:
    venv = HopperVectorEnv(2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(3,\), expected \(2, 3\)"):
        venv.step(np.zeros(3))
    bad = np.zeros((2, 3))
    bad[1, 2] = math.nan
    with pytest.raises(ValueError, match="of env 1 has non-finite entries"):
        venv.step(bad)
    bad[1, 2] = 1.5
    with pytest.raises(ValueError, match="of env 1 is outside the action space"):
        venv.step(bad)
