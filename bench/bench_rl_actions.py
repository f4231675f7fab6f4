"""What random residual actions cost ``mjhop/Hopper-v0`` against the zero action.

Two envs (residual mode, one task), one stepped with the zero action (the paper's controller),
one with random actions (``action_space.sample()``, seeded, drawn before the timed block: the
sampling is not the env's cost), in interleaved rounds of ``--block`` env steps in the same
process (so that the machine's load falls on both alike), each reset when its episode ends.
Printed per policy: env steps/s, and per env step the MuJoCo steps the cores took
(``ev.n_steps``, event-landing steps not counted), the strides (lift-offs) and the split
stances (``ev.n_split``); then the ratio of the time per env step.

    python bench/bench_rl_actions.py [--task schedule] [--rounds 10] [--block 500]
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from typing import Any

import gymnasium as gym
import numpy as np

import mjhop  # noqa: F401  (registers mjhop/Hopper-v0)
from mjhop.env import TASKS, HopperEnv

POLICIES = ("zero", "random")


class Runner:
    """One env under one policy, with its time and the simulator's counters."""

    def __init__(self, policy: str, task: str, seed: int) -> None:
        self.policy = policy
        self.env = gym.make("mjhop/Hopper-v0", control="residual", task=task)
        inner = self.env.unwrapped
        assert isinstance(inner, HopperEnv)
        self.sim = inner.sim
        self.env.action_space.seed(seed)
        self.env.reset(seed=seed)
        self.zero = np.zeros(self.env.action_space.shape, np.float32)
        self.totals: Counter[str] = Counter()
        self.wall = 0.0

    def _counters(self) -> dict[str, int]:
        """The simulator's counters since the episode's reset."""
        ev, rs = self.sim.ev, self.sim.run_state
        return {"mujoco steps": ev.n_steps, "strides": rs.n_strides, "split stances": ev.n_split}

    def block(self, steps: int) -> None:
        """``steps`` env steps; the counters of episodes ended on the way are banked."""
        env = self.env
        draw = env.action_space.sample
        actions = [self.zero if self.policy == "zero" else draw() for _ in range(steps)]
        t0 = time.perf_counter()
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                self.totals.update(self._counters())
                env.reset()
        self.wall += time.perf_counter() - t0
        self.totals["env steps"] += steps

    def summary(self) -> dict[str, Any]:
        totals = self.totals + Counter(self._counters())
        n = totals["env steps"]
        per_step = {k: totals[k] / n for k in ("mujoco steps", "strides", "split stances")}
        return {"steps/s": n / self.wall, "us/step": 1e6 * self.wall / n, **per_step}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="schedule", choices=TASKS)
    ap.add_argument("--rounds", type=int, default=10, help="interleaved rounds")
    ap.add_argument("--block", type=int, default=500, help="env steps per policy and round")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if args.rounds < 1 or args.block < 1:
        ap.error(f"--rounds {args.rounds} and --block {args.block} must be >= 1")
    runners = [Runner(p, args.task, args.seed) for p in POLICIES]
    for _ in range(args.rounds):
        for r in runners:
            r.block(args.block)
    rows = {r.policy: r.summary() for r in runners}
    n = args.rounds * args.block
    print(f"residual mode, task {args.task}, {n} env steps per policy ({args.rounds} rounds)")
    print(f"{'policy':8s} {'steps/s':>8s} {'us/step':>8s}  per env step: mujoco steps  strides"
          "  split stances")  # fmt: skip
    for policy, s in rows.items():
        print(
            f"{policy:8s} {s['steps/s']:8.0f} {s['us/step']:8.0f}  {s['mujoco steps']:26.2f} "
            f"{s['strides']:8.4f} {s['split stances']:14.4f}"
        )
    ratio = rows["random"]["us/step"] / rows["zero"]["us/step"]
    print(f"time per env step, random / zero: {ratio:.2f}")


if __name__ == "__main__":
    main()
