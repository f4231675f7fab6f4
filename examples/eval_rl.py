"""Evaluate the shipped RL policies (``examples/policies/``) against the paper's controller on
the held-out seeds, and write ``docs/rl.json`` and the learning-curve figure ``docs/rl_curves.png``.

Every policy and the paper's controller run the same held-out seeds 1000 + i (never seen in
training; the training curves use the validation seeds 2000 + i) with deterministic actions on
the native vector env, which gives single ``gym.make`` envs' numbers bit for bit. Per episode:
the mean over its strides of |v - target| (v the stride speed, eq. 18; target the one that
stride ran under), the return, and whether it fell (terminated before the time limit). A policy
*beats* the paper when its mean |v - target| is at least 10 % below the paper's and it falls no
more often.

    pip install -e ".[rl]"
    python examples/eval_rl.py [--episodes 20] [--json docs/rl.json] [--figure docs/rl_curves.png]

The evaluation is deterministic: the same binaries give the same JSON bit for bit (only the
``train`` entries, copied from the training runs' files, hold wall times).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

import mjhop  # noqa: F401  (registers mjhop/Hopper-v0)
from mjhop.env.config import NOMINAL_STRIDE_PERIOD
from mjhop.env.modes import SPEED_ACTION_BOUND
from mjhop.env.observation import GAIT_SCALES
from mjhop.env.vector import HopperVectorEnv

HERE = Path(__file__).resolve().parent
POLICIES = HERE / "policies"
DOCS = HERE.parent / "docs"
#: the first held-out seed (the final evaluation) and the first validation seed (the curves)
EVAL_SEED0, VALIDATION_SEED0 = 1000, 2000
#: an episode's simulated length (s): the spec's 1000 env steps of 0.01 s
EPISODE_SECONDS = 10.0
#: the improvement over the paper's mean |v - target| that counts as beating it
WIN_MARGIN = 0.10
#: the issue's budget: 2M env steps on each of 5 seeds (the hours it takes at the measured rate)
FULL_BUDGET = {"steps": 2_000_000, "seeds": 5}
#: the observation entries a mode's runs use by default (see docs/rl.md for why)
DEFAULT_EXTRAS = {
    "residual": ("xdot_G", "stride_speed", "time_since_liftoff"),
    "speed": ("xdot_G", "stride_speed"),
}

#: speed mode: the policy's action a in [-1, 1] is v_d = target + GOVERNOR_RANGE * a (m/s),
#: clipped to the supported range (a reference governor around the paper's v_d = target)
GOVERNOR_RANGE = 0.3
#: the target's index and scale in the scaled observation (centre 0)
I_TARGET, TARGET_SCALE = 13, GAIT_SCALES[13][1]

#: a policy: (scaled observations, current targets) -> actions, for a batch of envs
Policy = Callable[[np.ndarray, np.ndarray], np.ndarray]


def env_kwargs(task: str, mode: str, extras: Sequence[str]) -> dict[str, Any]:
    """The env's arguments for a run: scaled observations, speed mode's normalised action."""
    kw: dict[str, Any] = {"task": task, "control": mode, "scale_observation": True}
    kw["observation_extras"] = tuple(extras)
    kw["normalize_action"] = mode == "speed"
    return kw


def episode_steps(mode: str) -> int:
    """Env steps of an episode of :data:`EPISODE_SECONDS`: one stride a step in speed mode."""
    dt = NOMINAL_STRIDE_PERIOD if mode == "speed" else 0.01
    return round(EPISODE_SECONDS / dt)


def paper_policy(mode: str) -> Policy:
    """The paper's controller: the zero residual, or v_d = the target (normalised)."""
    if mode == "speed":
        return lambda obs, target: (target / SPEED_ACTION_BOUND)[:, None]
    return lambda obs, target: np.zeros((len(obs), 3), np.float32)


def governed(obs: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Speed mode's env action (normalised v_d) from the governor's action ``a`` (see
    :data:`GOVERNOR_RANGE`) and the target in the scaled observation."""
    v_d = obs[:, I_TARGET] * TARGET_SCALE + GOVERNOR_RANGE * a[:, 0]
    return np.clip(v_d / SPEED_ACTION_BOUND, -1.0, 1.0)[:, None]


def sb3_policy(model: Any, mode: str) -> Policy:
    """A Stable-Baselines3 model's deterministic actions (in speed mode through the governor)."""

    def act(obs: np.ndarray, target: np.ndarray) -> np.ndarray:
        a = np.asarray(model.predict(obs, deterministic=True)[0], np.float32)
        return governed(obs, a) if mode == "speed" else a

    return act


def evaluate(
    policy: Policy, task: str, mode: str, extras: Sequence[str], episodes: int, seed0: int
) -> dict[str, Any]:
    """One episode on each seed seed0 + i, all at once on the vector env (one thread).

    Returns
    -------
    dict[str, Any]
        ``speed_error`` (the mean over episodes of the mean |v - target| over its strides,
        m/s), ``return`` (mean), ``falls`` (episodes terminated), ``episodes``, and the
        per-episode ``errors``.
    """
    limit = episode_steps(mode)
    venv = HopperVectorEnv(
        episodes, num_threads=1, max_episode_steps=limit, **env_kwargs(task, mode, extras)
    )
    obs, info = venv.reset(seed=seed0)
    target = info["target_speed"].copy()
    live = np.ones(episodes, bool)
    err_sum, n_strides = np.zeros(episodes), np.zeros(episodes)
    returns, fell = np.zeros(episodes), np.zeros(episodes, bool)
    while live.any():
        obs, reward, terminated, truncated, info = venv.step(policy(obs, target))
        returns += np.where(live, reward, 0.0)
        if "stride" in info:
            got = info["_stride"] & live
            speed = np.where(got, info["stride"]["speed"], target)
            err_sum += np.abs(speed - target) * got
            n_strides += got
        fell |= terminated & live
        live &= ~(terminated | truncated)
        target = info["target_speed"].copy()
    venv.close()
    errors = np.where(n_strides > 0, err_sum / np.maximum(n_strides, 1), np.nan)
    return {
        "speed_error": float(np.nanmean(errors)),
        "return": float(returns.mean()),
        "falls": int(fell.sum()),
        "episodes": episodes,
        "errors": [float(e) for e in errors],
    }


def beats(run: dict[str, Any], paper: dict[str, Any]) -> bool:
    """At least :data:`WIN_MARGIN` below the paper's mean |v - target|, with no more falls."""
    return bool(
        run["speed_error"] <= (1.0 - WIN_MARGIN) * paper["speed_error"]
        and run["falls"] <= paper["falls"]
    )


def _runs(folder: Path) -> list[dict[str, Any]]:
    """The policies' training records (``<name>.json`` beside ``<name>.zip``) in ``folder``."""
    runs = []
    for meta in sorted(folder.glob("*.json")):
        if meta.with_suffix(".zip").is_file() and not meta.name.endswith(".curve.json"):
            runs.append({"name": meta.stem, "folder": folder, **json.loads(meta.read_text())})
    return runs


def _load(run: dict[str, Any]) -> Any:
    from stable_baselines3 import PPO, SAC

    algo = {"ppo": PPO, "sac": SAC}[run["algo"]]
    return algo.load(run["folder"] / f"{run['name']}.zip", device="cpu")


def evaluate_all(folder: Path, episodes: int) -> dict[str, Any]:
    """Every policy in ``folder`` and, once per group (task, mode, observation, algorithm),
    the paper's controller, on the held-out seeds."""
    import torch

    torch.set_num_threads(1)
    groups: dict[str, dict[str, Any]] = {}
    for run in _runs(folder):
        key = f"{run['task']}_{run['mode']}_{run['algo']}"
        group = groups.setdefault(
            key,
            {
                "task": run["task"],
                "mode": run["mode"],
                "extras": run["extras"],
                "algo": run["algo"],
                "runs": [],
            },
        )
        if group["extras"] != run["extras"]:
            raise ValueError(f"{run['name']}: extras {run['extras']} differ in group {key}")
        if "paper" not in group:
            group["paper"] = evaluate(
                paper_policy(run["mode"]),
                run["task"],
                run["mode"],
                run["extras"],
                episodes,
                EVAL_SEED0,
            )
        result = evaluate(
            sb3_policy(_load(run), run["mode"]),
            run["task"],
            run["mode"],
            run["extras"],
            episodes,
            EVAL_SEED0,
        )
        result["beats_paper"] = beats(result, group["paper"])
        result["improvement"] = 1.0 - result["speed_error"] / group["paper"]["speed_error"]
        group["runs"].append(
            {"name": run["name"], "seed": run["seed"], "train": run["train"], **result}
        )
    for group in groups.values():
        rs = group["runs"]
        group["wins"] = sum(r["beats_paper"] for r in rs)
        group["seeds"] = len(rs)
        group["mean_speed_error"] = float(np.mean([r["speed_error"] for r in rs]))
        group["mean_improvement"] = float(np.mean([r["improvement"] for r in rs]))
        group["train_steps"] = rs[0]["train"]["steps"]
        group["steps_per_second"] = float(np.mean([r["train"]["steps_per_second"] for r in rs]))
        group["train_wall_total"] = float(sum(r["train"]["wall"] for r in rs))
        steps = FULL_BUDGET["steps"] * FULL_BUDGET["seeds"]
        group["full_budget_hours"] = steps / group["steps_per_second"] / 3600.0
    return {
        "eval_seeds": f"{EVAL_SEED0}-{EVAL_SEED0 + episodes - 1}",
        "episodes": episodes,
        "episode_seconds": EPISODE_SECONDS,
        "win_margin": WIN_MARGIN,
        "full_budget": FULL_BUDGET,
        "groups": groups,
    }


def figure(folder: Path, path: Path) -> None:
    """Return and |v - target| against training steps: each group's seeds' mean and range, and
    the paper's controller on the same validation seeds as a line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    curves: dict[str, list[dict[str, Any]]] = {}
    for run in _runs(folder):
        curve = json.loads((folder / f"{run['name']}.curve.json").read_text())
        key = f"{run['task']}, {run['mode']} mode, {run['algo'].upper()}"
        curves.setdefault(key, []).append(curve)
    fig, axes = plt.subplots(2, len(curves), figsize=(4.2 * len(curves), 6), squeeze=False)
    for col, (key, runs) in enumerate(sorted(curves.items())):
        n = min(len(c["points"]) for c in runs)
        steps = np.array([p["steps"] for p in runs[0]["points"][:n]])
        for row, (field, label) in enumerate(
            (("return", "return per episode"), ("speed_error", "mean |v - target| (m/s)"))
        ):
            ax = axes[row, col]
            y = np.array([[p[field] for p in c["points"][:n]] for c in runs])
            ax.fill_between(steps, y.min(0), y.max(0), alpha=0.3, label=f"range, {len(runs)} seeds")
            ax.plot(steps, y.mean(0), label="mean over seeds")
            ax.axhline(runs[0]["paper"][field], color="k", ls="--", label="paper's controller")
            ax.set_xlabel("training env steps")
            ax.xaxis.set_major_locator(MaxNLocator(4))
            ax.set_ylabel(label)
            if row == 0:
                ax.set_title(key)
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=20, help="held-out episodes (seeds 1000+i)")
    ap.add_argument("--policies", type=Path, default=POLICIES, help="the policies' folder")
    ap.add_argument("--json", type=Path, default=DOCS / "rl.json")
    ap.add_argument("--figure", type=Path, default=DOCS / "rl_curves.png")
    args = ap.parse_args()
    if args.episodes < 1:
        ap.error(f"--episodes {args.episodes}: need >= 1")
    if not _runs(args.policies):
        ap.error(f"no policies (<name>.zip with <name>.json) in {args.policies}")
    out = evaluate_all(args.policies, args.episodes)
    args.json.write_text(json.dumps(out, indent=1, allow_nan=False) + "\n")
    figure(args.policies, args.figure)
    for key, g in out["groups"].items():
        p = g["paper"]
        print(f"{key}: paper {p['speed_error']:.4f} m/s, {p['falls']} falls")
        for r in g["runs"]:
            print(
                f"  seed {r['seed']}: {r['speed_error']:.4f} m/s ({100 * r['improvement']:+.1f} %),"
                f" {r['falls']} falls, beats: {r['beats_paper']}"
            )
        print(f"  {g['wins']}/{g['seeds']} beat the paper by >= {100 * WIN_MARGIN:.0f} %")
    assert all(math.isfinite(g["mean_speed_error"]) for g in out["groups"].values())


if __name__ == "__main__":
    main()
