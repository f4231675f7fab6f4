"""Train a residual policy on ``mjhop/Hopper-v0`` with Stable-Baselines3 and compare it with the
zero action (the paper's controller).

PPO in ``control="residual"`` mode on one task (``schedule`` by default; ``push``, ...), then
both policies run the same held-out seeds (1000 + i, never seen in training) and the script
prints, for each: the mean over episodes of the mean |v - v_target| over its strides (the
stride speed, eq. 18, against the target of that stride), the mean return, the survival rate
(episodes truncated rather than terminated) and the wall times.

    pip install -e ".[rl]"
    python examples/train_residual.py --task schedule --steps 300000 [--save policy.zip]

The evaluation is deterministic (``predict(deterministic=True)``) and not tuned.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

import mjhop  # noqa: F401  (registers mjhop/Hopper-v0)
from mjhop.env import TASKS

EVAL_SEED0 = 1000


def make_env(task: str) -> gym.Env[Any, Any]:
    return gym.make("mjhop/Hopper-v0", control="residual", task=task, scale_observation=True)


def evaluate(
    task: str, policy: Callable[[np.ndarray], np.ndarray], episodes: int
) -> dict[str, float]:
    """Mean stride-speed error, return and survival over the held-out seeds."""
    env = make_env(task)
    errors, returns, survived = [], [], 0
    for i in range(episodes):
        obs, _ = env.reset(seed=EVAL_SEED0 + i)
        total, stride_err = 0.0, []
        while True:
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            total += float(reward)
            if "stride" in info:
                s = info["stride"]
                stride_err.append(abs(s["speed"] - s["v_d"]))
            if terminated or truncated:
                survived += int(truncated and not terminated)
                break
        errors.append(float(np.mean(stride_err)) if stride_err else float("nan"))
        returns.append(total)
    env.close()
    return {
        "speed_error": float(np.nanmean(errors)),
        "return": float(np.mean(returns)),
        "survival": survived / episodes,
    }


def report(name: str, r: dict[str, float], wall: float) -> None:
    print(
        f"{name:12s} mean |v - target| {r['speed_error']:.4f} m/s  return {r['return']:7.1f}  "
        f"survival {r['survival']:.2f}  ({wall:.0f} s)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", choices=TASKS, default="schedule")
    ap.add_argument("--steps", type=int, default=300_000, help="training env steps")
    ap.add_argument("--envs", type=int, default=2, help="parallel training envs")
    ap.add_argument("--episodes", type=int, default=20, help="held-out evaluation episodes")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--log-std-init",
        type=float,
        default=-1.0,
        help="initial log standard deviation of the Gaussian policy (SB3's default 0 is a "
        "residual of +-100 %% of torque_scale, which mostly shakes the gait)",
    )
    ap.add_argument("--save", help="write the trained policy here (.zip)")
    ap.add_argument("--verbose", action="store_true", help="SB3's training log")
    args = ap.parse_args()
    if args.steps < 1 or args.envs < 1 or args.episodes < 1:
        ap.error(f"--steps {args.steps}, --envs {args.envs}, --episodes {args.episodes}: need >= 1")

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(1)  # small networks: threads cost more than they give on 2 cores

    t0 = time.perf_counter()
    venv = make_vec_env(lambda: make_env(args.task), n_envs=args.envs, seed=args.seed)
    model = PPO(
        "MlpPolicy",
        venv,
        seed=args.seed,
        device="cpu",
        verbose=int(args.verbose),
        policy_kwargs={"log_std_init": args.log_std_init},
    )
    model.learn(total_timesteps=args.steps, progress_bar=False)
    train_wall = time.perf_counter() - t0
    venv.close()
    if args.save:
        model.save(args.save)
    print(
        f"task {args.task}: PPO (log_std_init {args.log_std_init}), {args.steps} steps on "
        f"{args.envs} envs, {train_wall:.0f} s"
    )

    def trained(obs: np.ndarray) -> np.ndarray:
        action, _ = model.predict(obs, deterministic=True)
        return np.asarray(action, dtype=np.float32)

    def zero(obs: np.ndarray) -> np.ndarray:
        return np.zeros(3, np.float32)

    for name, policy in (("zero action", zero), ("trained", trained)):
        t0 = time.perf_counter()
        r = evaluate(args.task, policy, args.episodes)
        report(name, r, time.perf_counter() - t0)


if __name__ == "__main__":
    main()
