"""Train a policy on ``mjhop/Hopper-v0`` with Stable-Baselines3 on the native vector env, with a
learning curve on fixed validation seeds.

PPO or SAC, in ``residual`` mode (torques added to the paper's law), ``torque`` mode or
``speed`` mode (a reference governor: the policy picks each stride's v_d), on one task
(``schedule``, ``push``, ...). The envs are ``mjhop.env.sb3.HopperSB3VecEnv`` (the C fleet,
``--threads`` threads) with episodes of 10 s (1000 env steps; 37 strides in speed mode).
Every ``--eval-every`` steps the policy (deterministic) and, once, the paper's controller run
the validation seeds 2000 + i; the curve (return, mean |v - target|, falls against steps, wall
time) goes to ``<out>.curve.json`` and ``<out>.curve.csv``, the policy to ``<out>.zip`` (a
checkpoint at every evaluation, so a stopped run loses nothing before it) and the run's record
to ``<out>.json``. ``examples/eval_rl.py`` evaluates the policies on the held-out seeds.

    pip install -e ".[rl]"
    python examples/train_rl.py --task schedule --mode speed --algo ppo --steps 50000 \\
        --seed 0 --out examples/policies/schedule-speed-ppo-s0
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path
from typing import Any

from eval_rl import (
    DEFAULT_EXTRAS,
    VALIDATION_SEED0,
    env_kwargs,
    episode_steps,
    evaluate,
    governed,
    paper_policy,
    sb3_policy,
)

from mjhop.env import TASKS
from mjhop.env.config import CONTROL_MODES
from mjhop.env.observation import OBSERVATION_EXTRAS

#: each algorithm's settings per mode (SB3's defaults otherwise); log_std_init -1: SB3's 0 is a
#: residual of +-100 % of torque_scale, which mostly shakes the gait
HYPER: dict[str, dict[str, dict[str, Any]]] = {
    "ppo": {
        "residual": {"n_steps": 512, "batch_size": 256, "policy_kwargs": {"log_std_init": -1.0}},
        "torque": {"n_steps": 512, "batch_size": 256},
        "speed": {
            "n_steps": 64,
            "batch_size": 64,
            "gamma": 0.95,
            "policy_kwargs": {"log_std_init": -1.0},
        },
    },
    "sac": {
        "residual": {"learning_starts": 5000},
        "torque": {"learning_starts": 5000},
        "speed": {"learning_starts": 400, "gamma": 0.95, "gradient_steps": -1},
    },
}


def _extras(text: str | None, mode: str) -> tuple[str, ...]:
    if text is None:
        return DEFAULT_EXTRAS.get(mode, ())
    names = tuple(n for n in text.split(",") if n and n != "none")
    bad = [n for n in names if n not in OBSERVATION_EXTRAS]
    if bad:
        raise SystemExit(f"--obs {text!r}: choose names of {', '.join(OBSERVATION_EXTRAS)} or none")
    return names


class Curve:
    """The learning curve: validation points, written out at each one (nothing is lost)."""

    def __init__(self, out: Path, args: argparse.Namespace, extras: tuple[str, ...]) -> None:
        self.out, self.args, self.extras = out, args, extras
        self.points: list[dict[str, Any]] = []
        self.t0 = time.perf_counter()
        self.eval_wall = 0.0
        self.paper = self._validate(paper_policy(args.mode))

    def _validate(self, policy: Any) -> dict[str, Any]:
        t = time.perf_counter()
        a = self.args
        r = evaluate(policy, a.task, a.mode, self.extras, a.eval_episodes, VALIDATION_SEED0)
        self.eval_wall += time.perf_counter() - t
        r.pop("errors")
        return r

    def point(self, model: Any, steps: int, complete: bool = False) -> None:
        """Validate the model at ``steps``; checkpoint it and the run's record; write the curve
        (the wall times: since the start, and without the validations)."""
        r = self._validate(sb3_policy(model, self.args.mode))
        wall = time.perf_counter() - self.t0
        train_wall = wall - self.eval_wall
        self.points.append({"steps": steps, "wall": wall, "train_wall": train_wall, **r})
        model.save(self.out.with_suffix(".zip"))
        a = self.args
        record = {
            "task": a.task, "mode": a.mode, "algo": a.algo, "seed": a.seed,
            "extras": list(self.extras), "envs": a.envs, "threads": a.threads,
            "hyper": HYPER[a.algo][a.mode], "complete": complete,
            "train": {"steps": steps, "wall": wall, "train_wall": train_wall,
                      "steps_per_second": steps / train_wall},
        }  # fmt: skip
        self.out.with_suffix(".json").write_text(json.dumps(record, indent=1) + "\n")
        doc = {"paper": self.paper, "validation_seed0": VALIDATION_SEED0, "points": self.points}
        self.out.with_suffix(".curve.json").write_text(json.dumps(doc, indent=1) + "\n")
        with self.out.with_suffix(".curve.csv").open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(self.points[0]))
            w.writeheader()
            w.writerows(self.points)
        print(
            f"{steps:>9d} steps {wall:7.0f} s  |v - target| {r['speed_error']:.4f} "
            f"(paper {self.paper['speed_error']:.4f})  return {r['return']:.1f}  "
            f"falls {r['falls']}",
            flush=True,
        )


def _governor(venv: Any) -> Any:
    """Speed mode: the policy acts through :func:`eval_rl.governed` (zero: the paper's v_d)."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class Governor(VecEnvWrapper):
        def reset(self) -> Any:
            self.obs = self.venv.reset()
            return self.obs

        def step_async(self, actions: Any) -> None:
            self.venv.step_async(governed(self.obs, actions))

        def step_wait(self) -> Any:
            obs, rewards, dones, infos = self.venv.step_wait()
            self.obs = obs
            return obs, rewards, dones, infos

    return Governor(venv)


def train(args: argparse.Namespace) -> None:
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import BaseCallback

    from mjhop.env.sb3 import HopperSB3VecEnv

    torch.set_num_threads(1)  # small networks: threads cost more than they give on 2 cores
    extras = _extras(args.obs, args.mode)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    venv = HopperSB3VecEnv(
        args.envs,
        num_threads=args.threads,
        max_episode_steps=episode_steps(args.mode),
        **env_kwargs(args.task, args.mode, extras),
    )
    if args.mode == "speed":
        venv = _governor(venv)
    algo = {"ppo": PPO, "sac": SAC}[args.algo]
    hyper = HYPER[args.algo][args.mode]
    model = algo("MlpPolicy", venv, seed=args.seed, device="cpu", verbose=0, **hyper)
    curve = Curve(out, args, extras)

    class Validate(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.next = 0

        def _on_step(self) -> bool:
            if self.next <= self.num_timesteps < args.steps:
                curve.point(self.model, self.num_timesteps)
                self.next += args.eval_every
            return True

    model.learn(total_timesteps=args.steps, callback=Validate(), progress_bar=False)
    curve.point(model, model.num_timesteps, complete=True)
    venv.close()
    last = curve.points[-1]
    print(
        f"done: {last['steps']} steps in {last['wall']:.0f} s ({last['train_wall']:.0f} s "
        f"training, {last['steps'] / last['train_wall']:.0f} steps/s)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", choices=TASKS, default="schedule")
    ap.add_argument("--mode", choices=CONTROL_MODES, default="residual")
    ap.add_argument("--algo", choices=("ppo", "sac"), default="ppo")
    ap.add_argument("--steps", type=int, default=300_000, help="training env steps")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--obs",
        help="observation extras, comma-separated (or none); default: "
        + "; ".join(f"{m}: {','.join(e)}" for m, e in DEFAULT_EXTRAS.items()),
    )
    ap.add_argument("--envs", type=int, default=8, help="envs in the vector env")
    ap.add_argument("--threads", type=int, default=1, help="the vector env's threads")
    ap.add_argument("--eval-every", type=int, default=50_000, help="env steps between points")
    ap.add_argument("--eval-episodes", type=int, default=10, help="validation episodes")
    ap.add_argument("--out", required=True, help="path stem of the policy, curve and record")
    args = ap.parse_args()
    for name in ("steps", "envs", "threads", "eval_every", "eval_episodes"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} {getattr(args, name)}: need >= 1")
    train(args)


if __name__ == "__main__":
    main()
