"""Off-nominal robustness of ``mjhop/Hopper-v0``: how random-action episodes end.

For every env mode (residual, torque, speed) and action distribution (``uniform``:
``action_space.sample()``; ``bang``: a random corner of the action box at every step), run the
episodes of seeds 0..N-1 (the seed resets the env and seeds the actions) and count how each one
ended: truncated, or terminated with ``info["termination"]`` (for a fall, with its kind,
:data:`mjhop.sim.FALL_KINDS`). A ``simulation_error`` is a bug: the script exits with 1 if
any occurs. Episode lengths are reported in env steps.

Every episode covers about 10 s of simulated time: 1000 env steps of 0.01 s in the torque
modes, 40 strides (about 0.27 s each) in speed mode (``--speed-steps``).

Usage: ``python bench/bench_random_actions.py [--episodes 1000] [--workers 2] [--json out.json]``.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import gymnasium as gym
import numpy as np

import mjhop  # noqa: F401  (registers the environment)
from mjhop.files import check_output, write_text

MODES = ("residual", "torque", "speed")
DISTRIBUTIONS = ("uniform", "bang")
TORQUE_STEPS = 1000


def run_episodes(mode: str, dist: str, seeds: range, steps: int) -> list[tuple[str, int]]:
    """(outcome, length) of each episode."""
    env = gym.make("mjhop/Hopper-v0", control=mode, max_episode_steps=steps)
    low, high = env.action_space.low, env.action_space.high
    out = []
    for seed in seeds:
        env.reset(seed=seed)
        env.action_space.seed(seed)
        rng = np.random.default_rng(seed)
        n = 0
        while True:
            if dist == "uniform":
                a = env.action_space.sample()
            else:
                a = np.where(rng.random(low.shape) < 0.5, low, high).astype(np.float32)
            _, _, terminated, truncated, info = env.step(a)
            n += 1
            if terminated or truncated:
                break
        if not terminated:
            outcome = "truncated"
        elif info["termination"] == "fall":
            fall = env.unwrapped.sim.fall  # type: ignore[attr-defined]
            outcome = f"fall: {fall.kind}"
        else:
            outcome = info["termination"]
        out.append((outcome, n))
    env.close()
    return out


def summarize(results: list[tuple[str, int]]) -> dict[str, Any]:
    lengths = np.array([n for _, n in results])
    return {
        "episodes": len(results),
        "outcomes": dict(collections.Counter(o for o, _ in results).most_common()),
        "length_mean": float(lengths.mean()),
        "length_median": float(np.median(lengths)),
        "length_min": int(lengths.min()),
        "length_max": int(lengths.max()),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=1000, help="seeds 0..N-1 per mode and dist")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--speed-steps", type=int, default=40, help="strides per speed-mode episode")
    p.add_argument("--modes", default=",".join(MODES))
    p.add_argument("--json", help="write the table as JSON here (checked before the run)")
    args = p.parse_args(argv)
    modes = args.modes.split(",")
    unknown = [m for m in modes if m not in MODES]
    if unknown:
        p.error(f"--modes {args.modes}: unknown {unknown}; choose from {', '.join(MODES)}")
    if min(args.episodes, args.workers, args.speed_steps) < 1:
        p.error("--episodes, --workers and --speed-steps must be >= 1")
    try:
        out = check_output(args.json, (".json",), kind="table") if args.json else None
    except ValueError as exc:
        p.error(str(exc))
    chunk = max(1, args.episodes // (4 * args.workers))
    t0 = time.perf_counter()
    table: dict[str, dict[str, Any]] = {}
    with ProcessPoolExecutor(args.workers) as pool:
        jobs = {
            (mode, dist): [
                pool.submit(
                    run_episodes,
                    mode,
                    dist,
                    range(s, min(s + chunk, args.episodes)),
                    args.speed_steps if mode == "speed" else TORQUE_STEPS,
                )
                for s in range(0, args.episodes, chunk)
            ]
            for mode in modes
            for dist in DISTRIBUTIONS
        }
        for (mode, dist), futures in jobs.items():
            results = [r for f in futures for r in f.result()]
            table[f"{mode}/{dist}"] = summary = summarize(results)
            print(f"{mode:8s} {dist:7s} {summary}", flush=True)
    wall = time.perf_counter() - t0
    errors = sum(
        n for row in table.values() for o, n in row["outcomes"].items()
        if o.startswith("simulation_error")
    )  # fmt: skip
    print(f"wall time {wall:.0f} s; simulation_error episodes: {errors}")
    if out is not None:
        record = {"episodes": args.episodes, "speed_steps": args.speed_steps, "wall_time": wall,
                  "date": time.strftime("%Y-%m-%d", time.gmtime()), "table": table}  # fmt: skip
        write_text(out, json.dumps(record, indent=1))
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
