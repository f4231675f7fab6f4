"""Issue 25, item 3: the optional observation entries (``observation_extras=``): xdot_G, the last
stride's speed, the time since lift-off. They are what the simulator says they are (the info's
xdot_G, the stride record's speed and lift-off time), they leave entries 0-13 bit for bit as
the default observation has them, the vector env gives them bit for bit as single envs do, and
a bad name gets a one-line error."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from envs import ENV_ID, make
from test_vector import N, _actions, _compare

from mjhop.env.observation import EXTRA_SCALES, OBSERVATION_EXTRAS

ALL = list(OBSERVATION_EXTRAS)


def _rollout(steps: int, **kwargs: Any) -> list[tuple[np.ndarray, dict[str, Any]]]:
    env = make(task="schedule", **kwargs)
    rows = [env.reset(seed=7)]
    for a in _actions(kwargs.get("control", "residual"), steps, 1)[:, 0] * 0.3:
        obs, _, terminated, _, info = env.step(a)
        rows.append((obs, info))
        assert not terminated
    return rows


def test_the_extras_are_the_simulators_numbers() -> None:
    rows = _rollout(120, observation_extras=ALL)
    dt = make().dt
    strides, t_liftoff = 0, 0.0  # an episode starts at a lift-off at t = 0
    (obs, info), last_speed = rows[0], rows[0][1]["target_speed"]
    assert obs.shape == (17,) and (obs[14], obs[15], obs[16]) == (info["xdot_G"], last_speed, 0.0)
    for obs, info in rows[1:]:
        xdot_G, speed, since = obs[14:]
        assert xdot_G == info["xdot_G"]
        if "stride" in info:
            strides += 1
            last_speed, t_liftoff = info["stride"]["speed"], info["stride"]["t_liftoff"]
            assert 0 <= since < dt
        assert since == info["time"] - t_liftoff and speed == last_speed
    assert strides >= 3


def test_entries_0_to_13_are_the_default_observations_bit_for_bit() -> None:
    plain, extra = _rollout(80), _rollout(80, observation_extras=["time_since_liftoff"])
    assert plain[0][0].shape == (14,) and extra[0][0].shape == (15,)
    for (a, ia), (b, ib) in zip(plain, extra):
        assert np.array_equal(a, b[:14]) and ia == ib


def test_the_scaled_extras_are_centred_and_scaled() -> None:
    raw = _rollout(30, observation_extras=ALL)
    scaled = _rollout(30, observation_extras=ALL, scale_observation=True)
    centre, scale = np.array([EXTRA_SCALES[n] for n in ALL]).T
    for (a, _), (b, _) in zip(raw, scaled):
        assert np.array_equal(b[14:], (a[14:] - centre) / scale)


@pytest.mark.parametrize(("control", "task", "steps", "limit"),
                         [("residual", "schedule", 200, 90), ("speed", "push", 14, 6)])  # fmt: skip
def test_the_vector_env_gives_them_bit_for_bit(
    control: str, task: str, steps: int, limit: int
) -> None:
    kwargs: dict[str, Any] = {"control": control, "task": task, "max_episode_steps": limit}
    kwargs["observation_extras"] = ALL
    venv = gym.make_vec(ENV_ID, N, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec(ENV_ID, N, vectorization_mode="sync", **kwargs)
    seen = _compare(venv, sync, _actions(control, steps, N))
    assert seen["resets"] >= 1 and seen["strides"] >= N, seen


def test_the_order_is_the_tables_and_the_space_holds_them() -> None:
    env = make(observation_extras=("time_since_liftoff", "xdot_G"))
    assert env.config.observation_extras == ("xdot_G", "time_since_liftoff")
    assert list(env.observation_structure)[-2:] == ["xdot_G", "time_since_liftoff"]
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)


@pytest.mark.parametrize(
    ("value", "match"),
    [
        (["xdot"], r"observation_extras=\['xdot'\]: each of xdot_G, stride_speed, "),
        (["xdot_G", "xdot_G"], "at most once"),
        (3, "must be a list of names of xdot_G"),
    ],
)
def test_bad_extras_get_one_line_errors(value: Any, match: str) -> None:
    with pytest.raises(ValueError, match=match) as err:
        make(observation_extras=value)
    assert "\n" not in str(err.value)
