"""Single-env throughput of ``mjhop/Hopper-v0`` with ``contact="ideal"`` (the rigid engine) and
``contact="soft"``, against Gymnasium's ``Hopper-v5``, in one run.

Each env runs random actions (``action_space.sample()``, seeded), resetting when an episode
ends, in interleaved rounds (best of ``--repeat``); mjhop runs ``control="residual"``,
``task="schedule"`` (one env step = 0.01 s simulated: 100 MuJoCo steps of 1e-4 s soft, 20 of
the rigid engine's 5e-4 s), Hopper-v5 its defaults (0.008 s, 4 steps of 2e-3 s). Printed: env
steps/s, simulated seconds per wall second, and their ratios to Hopper-v5's and to soft
contact's in the same run.

    python bench/bench_rigid.py [--steps 3000] [--repeat 2]
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import gymnasium as gym

import mjhop  # noqa: F401  (registers mjhop/Hopper-v0)

CONFIGS: dict[str, tuple[str, dict[str, Any]]] = {
    "ideal": ("mjhop/Hopper-v0", {"control": "residual", "task": "schedule", "contact": "ideal"}),
    "soft": ("mjhop/Hopper-v0", {"control": "residual", "task": "schedule", "contact": "soft"}),
    "Hopper-v5": ("Hopper-v5", {}),
}


def single_rate(name: str, steps: int) -> tuple[float, float]:
    """Env steps/s of one env of the configuration, and its simulated time per env step."""
    env_id, kwargs = CONFIGS[name]
    env = gym.make(env_id, **kwargs)
    env.action_space.seed(0)
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    rate = steps / (time.perf_counter() - t0)
    dt = float(env.unwrapped.dt)  # type: ignore[attr-defined]
    env.close()
    return rate, dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000, help="env steps per measurement")
    ap.add_argument("--repeat", type=int, default=2, help="interleaved rounds (best kept)")
    args = ap.parse_args()
    if args.steps < 8 or args.repeat < 1:
        ap.error(f"--steps {args.steps} (>= 8) and --repeat {args.repeat} (>= 1)")
    best: dict[str, float] = {}
    dts: dict[str, float] = {}
    for _ in range(args.repeat):
        for name in CONFIGS:
            rate, dts[name] = single_rate(name, args.steps)
            best[name] = max(best.get(name, 0.0), rate)
    sim = {name: best[name] * dts[name] for name in CONFIGS}
    print(f"single env, random actions, best of {args.repeat} x {args.steps} steps")
    print(f"{'env':>10} {'steps/s':>9} {'sim s/s':>8} {'/ v5 steps':>10} {'/ v5 sim':>9} "
          f"{'/ soft sim':>10}")  # fmt: skip
    for name in CONFIGS:
        print(
            f"{name:>10} {best[name]:9.0f} {sim[name]:8.1f} "
            f"{best[name] / best['Hopper-v5']:10.2f} {sim[name] / sim['Hopper-v5']:9.2f} "
            f"{sim[name] / sim['soft']:10.2f}"
        )


if __name__ == "__main__":
    main()
