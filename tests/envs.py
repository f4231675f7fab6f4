"""The registered environment, made as the env tests make it."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

import mjhop  # noqa: F401  (registers the environment)
from mjhop.env import HopperEnv

ENV_ID = "mjhop/Hopper-v0"
MODES = ("residual", "torque", "speed")


def make(**kwargs: Any) -> HopperEnv:
    """An unwrapped environment made through the registry (so that it has a spec)."""
    env = gym.make(ENV_ID, **kwargs).unwrapped
    assert isinstance(env, HopperEnv)
    return env
