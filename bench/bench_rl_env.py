"""Steps per second of ``mjhop/Hopper-v0`` as an RL env, against Gymnasium's ``Hopper-v5``.

Both envs run random actions (``action_space.sample()``, seeded), resetting when an episode
ends, in the same process and run, in interleaved rounds (best of ``--repeat``):

* ``single``: ``gymnasium.make`` (with its wrappers), one env;
* ``sync N`` / ``async N``: ``gymnasium.make_vec`` with ``vectorization_mode`` sync / async and
  N = 2 and 8 envs (autoreset), counting N env steps per vector step.

mjhop runs ``control="residual"``, ``task="schedule"`` (one env step = 0.01 s simulated);
Hopper-v5 its defaults (one env step = 0.008 s). Printed: env steps/s for both, their ratio,
and simulated seconds per wall second.

    python bench/bench_rl_env.py [--steps 4000] [--repeat 2]
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import gymnasium as gym

import mjhop  # noqa: F401  (registers mjhop/Hopper-v0)

ENVS: dict[str, dict[str, Any]] = {
    "mjhop/Hopper-v0": {"control": "residual", "task": "schedule"},
    "Hopper-v5": {},
}
LAYOUTS = (("single", 1), ("sync", 2), ("async", 2), ("sync", 8), ("async", 8))


def single_rate(env_id: str, steps: int) -> tuple[float, float]:
    """Env steps/s of one env, and its simulated time per env step."""
    env = gym.make(env_id, **ENVS[env_id])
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


def vector_rate(env_id: str, mode: str, n: int, steps: int) -> float:
    """Env steps/s (all sub-envs) of a vector env of n envs."""
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode=mode, **ENVS[env_id])
    venv.action_space.seed(0)
    venv.reset(seed=0)
    venv.step(venv.action_space.sample())  # workers started and warm
    rounds = max(1, steps // n)
    t0 = time.perf_counter()
    for _ in range(rounds):
        venv.step(venv.action_space.sample())
    rate = rounds * n / (time.perf_counter() - t0)
    venv.close()
    return rate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=4000, help="env steps per measurement")
    ap.add_argument("--repeat", type=int, default=2, help="interleaved rounds (best kept)")
    args = ap.parse_args()
    if args.steps < 8 or args.repeat < 1:
        ap.error(f"--steps {args.steps} (>= 8) and --repeat {args.repeat} (>= 1)")
    best: dict[tuple[str, str], float] = {}
    dts: dict[str, float] = {}
    for _ in range(args.repeat):
        for mode, n in LAYOUTS:
            for env_id in ENVS:
                if mode == "single":
                    rate, dts[env_id] = single_rate(env_id, args.steps)
                else:
                    rate = vector_rate(env_id, mode, n, args.steps)
                key = (env_id, f"{mode} {n}" if mode != "single" else "single")
                best[key] = max(best.get(key, 0.0), rate)
    ours, theirs = ENVS
    print(f"env steps/s, best of {args.repeat} (random actions, {args.steps} steps)")
    print(f"{'layout':10s} {ours:>16s} {theirs:>10s}  ratio  sim s/s: mjhop  Hopper-v5")
    for mode, n in LAYOUTS:
        name = f"{mode} {n}" if mode != "single" else "single"
        a, b = best[(ours, name)], best[(theirs, name)]
        print(
            f"{name:10s} {a:16.0f} {b:10.0f}  {a / b:5.2f}  "
            f"{a * dts[ours]:13.1f} {b * dts[theirs]:10.1f}"
        )


if __name__ == "__main__":
    main()
