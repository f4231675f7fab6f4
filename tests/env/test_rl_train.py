"""Issue 25, items 3-4: the RL scripts (``examples/train_rl.py``, ``examples/eval_rl.py``) when
the ``rl`` extra is installed (skipped otherwise): SB3's PPO trains a few hundred steps on the
native vector env through the SB3 adapter, and the evaluation of the tiny policy it saves runs
and gives the same numbers twice, bit for bit. Without the extra: the speed-mode governor at
zero is the paper's controller, stride for stride and bit for bit."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from envs import ENV_ID

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))
import eval_rl  # noqa: E402


def test_the_paper_v_d_in_speed_mode_is_the_residual_zero_action_bit_for_bit() -> None:
    """Speed mode with v_d = the target (the governor's zero, eval_rl.paper_policy) and
    residual mode with the zero action step the same strides: the same RNG draws, the same v_d
    set at the same lift-off, the same physics (measured: 30 strides, difference 0.0)."""
    speed = gym.make(ENV_ID, **eval_rl.env_kwargs("schedule", "speed", ()))
    residual = gym.make(ENV_ID, **eval_rl.env_kwargs("schedule", "residual", ()))
    obs, info = speed.reset(seed=3)
    residual.reset(seed=3)
    paper = eval_rl.paper_policy("speed")
    got = []
    for _ in range(12):
        act = paper(obs[None], np.array([info["target_speed"]]))[0]
        obs, _, _, _, info = speed.step(act)
        got.append(info["stride"])
    want = []
    while len(want) < len(got):
        *_, info = residual.step(np.zeros(3, np.float32))
        if "stride" in info:
            want.append(info["stride"])
    assert got == want


@pytest.mark.parametrize("mode", ["speed", "residual"])
def test_ppo_trains_on_the_vector_env_and_its_policy_evaluates(
    tmp_path: Path, mode: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip("stable_baselines3")
    import train_rl

    monkeypatch.setattr(eval_rl, "EPISODE_SECONDS", 1.0)  # short episodes: a fast test

    envs = 1 if mode == "speed" else 2
    steps = 64 if mode == "speed" else 512  # one PPO rollout at the mode's n_steps
    train_rl.HYPER["ppo"] = {
        **train_rl.HYPER["ppo"],
        "residual": {"n_steps": 256, "batch_size": 128},
    }
    args = argparse.Namespace(
        task="schedule", mode=mode, algo="ppo", steps=steps, seed=0, obs=None, envs=envs,
        threads=1, eval_every=steps, eval_episodes=1, out=str(tmp_path / f"tiny-{mode}"),
    )  # fmt: skip
    train_rl.train(args)
    record = json.loads((tmp_path / f"tiny-{mode}.json").read_text())
    assert record["train"]["steps"] >= steps and record["extras"] == list(
        eval_rl.DEFAULT_EXTRAS[mode]
    )
    curve = json.loads((tmp_path / f"tiny-{mode}.curve.json").read_text())
    assert [p["steps"] for p in curve["points"]][0] <= 2 and len(curve["points"]) >= 2
    first = eval_rl.evaluate_all(tmp_path, 2)
    assert first == eval_rl.evaluate_all(tmp_path, 2)  # deterministic, bit for bit
    (group,) = first["groups"].values()
    assert group["seeds"] == 1 and np.isfinite(group["runs"][0]["speed_error"])
    eval_rl.figure(tmp_path, tmp_path / "curves.png")
    assert (tmp_path / "curves.png").stat().st_size > 0


def test_docs_rl_json_is_of_the_shipped_policies_and_its_verdicts_add_up() -> None:
    """docs/rl.json (``python examples/eval_rl.py``): one entry per shipped policy, and each
    verdict and count is the criterion applied to the numbers beside it."""
    doc = json.loads((Path(eval_rl.DOCS) / "rl.json").read_text())
    shipped = {r["name"] for r in eval_rl._runs(eval_rl.POLICIES)}
    runs = [run for g in doc["groups"].values() for run in g["runs"]]
    assert {r["name"] for r in runs} == shipped
    for group in doc["groups"].values():
        for run in group["runs"]:
            assert run["beats_paper"] == eval_rl.beats(run, group["paper"])
            assert run["speed_error"] == float(np.nanmean(run["errors"]))
        assert group["wins"] == sum(r["beats_paper"] for r in group["runs"])
        assert group["seeds"] == len(group["runs"])
