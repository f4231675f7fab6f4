"""The reward bound of ``mjhop/Hopper-v0`` under random actions, per task and mode.

For every task and control mode (or those of ``--tasks``, ``--modes``): ``--steps``
random-action env steps (``action_space.sample()``, seeded; reset when an episode ends), and
the smallest and largest single-step reward against the documented bound
``[-ctrl_cost_weight, track_weight + healthy_reward]`` (:mod:`mjhop.env.rewards`), with how
the episodes ended. Exits 1 if any reward is outside.

    python bench/bench_rl_reward.py [--steps 100000] [--speed-steps 100000] [--workers 2]
        [--tasks track,schedule,push,terrain] [--modes residual,torque,speed]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import gymnasium as gym

import mjhop  # noqa: F401  (registers mjhop/Hopper-v0)
from mjhop.env import CONTROL_MODES, TASKS, HopperEnv


def run(task: str, mode: str, steps: int, seed: int = 0) -> dict[str, Any]:
    """Reward extremes and episode ends of ``steps`` random-action steps."""
    env = gym.make("mjhop/Hopper-v0", control=mode, task=task)
    inner = env.unwrapped
    assert isinstance(inner, HopperEnv)
    env.action_space.seed(seed)
    env.reset(seed=seed)
    lo = hi = None
    ends: Counter[str] = Counter()
    t0 = time.perf_counter()
    for _ in range(steps):
        _, reward, terminated, truncated, info = env.step(env.action_space.sample())
        r = float(reward)
        lo = r if lo is None else min(lo, r)
        hi = r if hi is None else max(hi, r)
        if terminated or truncated:
            ends[info.get("fall_kind") or info.get("termination", "truncated")] += 1
            env.reset()
    return {
        "task": task,
        "mode": mode,
        "steps": steps,
        "min": lo,
        "max": hi,
        "bound": inner.weights.bounds(),
        "ends": dict(ends),
        "wall": time.perf_counter() - t0,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100_000, help="steps per task, torque modes")
    ap.add_argument("--speed-steps", type=int, default=100_000, help="strides, speed mode")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--tasks", default=",".join(TASKS), help="comma-separated")
    ap.add_argument("--modes", default=",".join(CONTROL_MODES), help="comma-separated")
    args = ap.parse_args()
    if min(args.steps, args.speed_steps, args.workers) < 1:
        ap.error("--steps, --speed-steps and --workers must be >= 1")
    tasks, modes = args.tasks.split(","), args.modes.split(",")
    for flag, given, known in (("--tasks", tasks, TASKS), ("--modes", modes, CONTROL_MODES)):
        unknown = [x for x in given if x not in known]
        if unknown:
            ap.error(f"{flag}: unknown {unknown}; choose from {', '.join(known)}")
    jobs = [
        (task, mode, args.speed_steps if mode == "speed" else args.steps)
        for task in tasks
        for mode in modes
    ]
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(run, *zip(*jobs)))
    bad = 0
    print(f"{'task':9s} {'mode':9s} {'steps':>7s} {'min':>8s} {'max':>7s}  bound          ends")
    for r in results:
        lo_b, hi_b = r["bound"]
        ok = lo_b <= r["min"] and r["max"] <= hi_b
        bad += not ok
        print(
            f"{r['task']:9s} {r['mode']:9s} {r['steps']:7d} {r['min']:8.4f} {r['max']:7.4f}  "
            f"[{lo_b}, {hi_b}] {'ok ' if ok else 'OUT'} {r['ends']} ({r['wall']:.0f} s)"
        )
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
