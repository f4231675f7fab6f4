"""Regenerate the result files of the docs that no other command writes.

- ``docs/floquet.json``: ``mjhop-analyse floquet --case X --json`` for A, B, C;
- ``docs/continuation_vd.json``: the bifurcations and ends of the reference model's v_d
  continuation from 0 to +-0.9 m/s (``mjhop-analyse continue ... --json``, without the points);
- ``docs/derived.json``: figures the pages quote that are a maximum, an interval or a label
  lookup over the other committed JSON (``python docs/regenerate.py derived``, instant; a fast
  test recomputes it);
- ``docs/tasks_zero_action.json``: the zero action (the paper's controller) on each RL task, the
  held-out seeds of ``examples/eval_rl.py`` (``python docs/regenerate.py tasks``, about
  10 min: it is not part of the default run nor of the tests);
- ``docs/robustness_{A,B,C}_feedback.json`` and ``_feedback_mfpt.json``: ``mjhop-analyse
  robustness --feedback assets/feedback.json`` at A, B, C (the default parts, then MFPT on the
  15 mm terrain), and the MFPT at B and C of the paper's gains and the GSN set beside them
  (``python docs/regenerate.py robustness-feedback``, about 30 min with two processes of one
  worker each; not part of the default run nor of the tests). The files keep the CLI's output
  as it is, ``seconds`` included, as the other ``robustness_*.json``. Then
  ``docs/robustness_feedback_why.json``: what limits the feedback where it does worse (the
  speed offset a ground step leaves, the box's clipping in the failed trials; a few minutes).
- ``docs/rigid_dt.json``: the rigid engine's multipliers against the reference model's over its
  time step at A, B, C, and the largest dt within 0.01 (``python docs/regenerate.py rigid``, about
  3 min; :mod:`mjhop.analysis.floquet.timestep`).

``python docs/regenerate.py`` rewrites the first two; ``tests/test_docs.py`` (slow) compares fresh
runs against them. The wall-clock ``seconds`` fields are dropped: the rest is deterministic.
"""

from __future__ import annotations

import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
FLOQUET_JSON = HERE / "floquet.json"
CONTINUATION_JSON = HERE / "continuation_vd.json"
TASKS_JSON = HERE / "tasks_zero_action.json"
DERIVED_JSON = HERE / "derived.json"
WHY_JSON = HERE / "robustness_feedback_why.json"
RIGID_DT_JSON = HERE / "rigid_dt.json"
CONTINUATION = "continue --param v_d --from 0 --to 0.9 --to=-0.9 --model reference --workers 2"
CASES = ("A", "B", "C")
#: The stride feedback the robustness table measures, and the GSN-designed gains beside it
#: (relative to the checkout, where the commands run: the outputs record the path).
FEEDBACK_FILE = "assets/feedback.json"
GSN_GAINS = "assets/gains_gsn.json"
MFPT = ("--only", "mfpt", "--spread", "0.015")


def without_seconds(value: Any) -> Any:
    """``value`` with every ``seconds`` key removed, at any depth."""
    if isinstance(value, dict):
        return {k: without_seconds(v) for k, v in value.items() if k != "seconds"}
    if isinstance(value, list):
        return [without_seconds(v) for v in value]
    return value


def analyse_command() -> list[str]:
    """The ``mjhop-analyse`` of the running interpreter's environment."""
    script = Path(sys.executable).parent / "mjhop-analyse"
    return [str(script)] if script.exists() else ["mjhop-analyse"]


def analyse(*args: str) -> Any:
    """The ``--json`` output of one ``mjhop-analyse`` command."""
    command = [*analyse_command(), *args, "--json"]
    return json.loads(subprocess.run(command, check=True, capture_output=True, text=True).stdout)


def continuation_summary(output: dict[str, Any]) -> dict[str, Any]:
    """The bifurcations and branch ends of a ``continue --json`` output, without the points."""
    bifurcations, ends = [], []
    for run in output["runs"]:
        for branch in run["branches"]:
            ends.append({"target": run["to"], "end": branch["end"]})
            for found in branch["bifurcations"]:
                mu = found["multiplier"] or {}
                bifurcations.append(
                    {
                        "target": run["to"],
                        "name": found["name"],
                        "p": found["p"],
                        "re": mu.get("re"),
                        "im": mu.get("im"),
                        "angle": found["angle"],
                    }
                )
    return {
        "command": f"mjhop-analyse {CONTINUATION} --json",
        "bifurcations": bifurcations,
        "ends": ends,
    }


def continuation() -> dict[str, Any]:
    """``docs/continuation_vd.json`` from a fresh run."""
    return continuation_summary(analyse(*CONTINUATION.split()))


def floquet_case(case: str) -> dict[str, Any]:
    """The Floquet result of one case as ``docs/floquet.json`` holds it."""
    return without_seconds(analyse("floquet", "--case", case))


def floquet() -> dict[str, Any]:
    """The Floquet results of cases A, B, C as ``docs/floquet.json`` holds them."""
    cases = {case: floquet_case(case) for case in CASES}
    return {"command": "mjhop-analyse floquet --case A|B|C --json", "cases": cases}


def _load(name: str) -> Any:
    return json.loads((HERE / name).read_text(encoding="utf-8"))


def _crossing(points: list[dict[str, Any]], above: Any) -> list[float] | None:
    """The last v_d before and the first at which ``above(point)`` holds, walking ``points``."""
    for before, after in zip(points, points[1:]):
        if not above(before) and above(after):
            return [before["v_d"], after["v_d"]]
    return None


def derived() -> dict[str, Any]:
    """``docs/derived.json``, from the committed JSON only."""
    gsn_check = {}
    for label, suffix in (("default", ""), ("designed", "_designed")):
        gsn_check[label] = max(
            value
            for case in CASES
            for kind in ("step", "push")
            for value in _load(f"robustness_{case}{suffix}.json")["gsn"][kind]["check"][
                "relative_difference"
            ].values()
        )
    controlled = [
        m["abs"]
        for m in _load("floquet.json")["cases"]["A"]["models"]["reference"]["multipliers"]
        if m["label"] == "controlled"
    ]
    schedule = sorted(_load("design_schedule.json")["points"], key=lambda p: p["v_d"])
    stable = [
        p["v_d"]
        for p in schedule
        if p["mujoco_worst"] is not None and p["reference_worst"] < 1 and p["mujoco_worst"] < 1
    ]
    backward = sorted(_load("schedule_backward.json")["points"], key=lambda p: -p["v_d"])
    backward = [p for p in backward if p["v_d"] <= schedule[0]["v_d"]]
    nodes = sorted(_load("schedule_backward.json")["nodes"])
    last = backward[-1]["v_d"]
    return {
        "command": "python docs/regenerate.py derived",
        "gsn_check_max_relative_difference": gsn_check,
        "case_A_reference_controlled_abs": max(controlled),
        "schedule_stable_both_models": [min(stable), max(stable)],
        "schedule_backward": {
            "internal_leaves_unit_circle": _crossing(
                backward, lambda p: p["reference_internal"] >= 1
            ),
            "M_D_passes_its_limit": _crossing(
                backward,
                lambda p: p["limits"]["peak_torques"][2] > p["limits"]["torque_limits"][2],
            ),
            "last_orbit_and_next_node": [last, max(n for n in nodes if n < last)],
        },
    }


def zero_action_tasks(episodes: int = 20) -> dict[str, Any]:
    """``docs/tasks_zero_action.json``: the zero action on every task, residual mode, the seeds
    and the metric of ``examples/eval_rl.py`` (mean over episodes of the mean stride-speed
    error), with each episode's ending."""
    import gymnasium as gym
    import numpy as np

    sys.path.insert(0, str(HERE.parent / "examples"))
    import eval_rl  # noqa: PLC0415  (gymnasium, numpy, mjhop only at import)

    from mjhop.env import TASKS

    tasks: dict[str, Any] = {}
    for task in TASKS:
        env: gym.Env[Any, Any] = gym.make(
            "mjhop/Hopper-v0", **eval_rl.env_kwargs(task, "residual", ())
        )
        errors, endings = [], []
        for i in range(episodes):
            env.reset(seed=eval_rl.EVAL_SEED0 + i)
            stride_err = []
            while True:
                _, _, terminated, truncated, info = env.step(np.zeros(3, np.float32))
                if "stride" in info:
                    stride_err.append(abs(info["stride"]["speed"] - info["stride"]["v_d"]))
                if terminated or truncated:
                    ending = "survived" if truncated and not terminated else info["termination"]
                    if info.get("fall_kind"):
                        ending += f": {info['fall_kind']}"
                    endings.append(ending)
                    break
            errors.append(float(np.mean(stride_err)) if stride_err else float("nan"))
        env.close()
        tasks[task] = {
            "episodes": episodes,
            "survived": endings.count("survived"),
            "endings": {e: endings.count(e) for e in sorted(set(endings))},
            "speed_error": float(np.nanmean(errors)),
        }
    return {
        "command": "python docs/regenerate.py tasks",
        "seeds": f"{eval_rl.EVAL_SEED0}-{eval_rl.EVAL_SEED0 + episodes - 1}",
        "tasks": tasks,
    }


def robustness_runs() -> dict[Path, list[str]]:
    """The ``robustness`` commands of the feedback's table: file -> its arguments."""
    fb = ("--feedback", FEEDBACK_FILE)
    runs: dict[Path, list[str]] = {}
    for case in CASES:
        at = ("robustness", "--case", case, "--workers", "1", "--json")
        runs[HERE / f"robustness_{case}_feedback.json"] = [*at, *fb]
        runs[HERE / f"robustness_{case}_feedback_mfpt.json"] = [*at, *fb, *MFPT]
        if case != "A":  # A's MFPT of the paper's gains and the GSN set are committed already
            runs[HERE / f"robustness_{case}_mfpt.json"] = [*at, *MFPT]
            runs[HERE / f"robustness_{case}_gsn_mfpt.json"] = [*at, "--gains", GSN_GAINS, *MFPT]
    return runs


def robustness_feedback(jobs: int = 2) -> None:
    """Run :func:`robustness_runs`, ``jobs`` at a time, each output written as printed."""

    def run(item: tuple[Path, list[str]]) -> None:
        path, args = item
        command = [*analyse_command(), *args]
        out = subprocess.run(command, check=True, capture_output=True, cwd=HERE.parent)
        path.write_bytes(out.stdout)
        print(f"wrote {path.name}", flush=True)

    with ThreadPoolExecutor(jobs) as pool:
        list(pool.map(run, robustness_runs().items()))
    write_why()


#: The ground steps (m) whose steady speed offset the why-file measures, and the strides the
#: offset is averaged over (the last 5 of 100).
WHY_STEP, WHY_STRIDES = 0.005, 100


def _step_offsets(gait: Any) -> dict[str, float]:
    """The mean speed of strides 95-99 less v_d (m/s) after a step of -+WHY_STEP."""
    from mjhop.analysis.robustness.disturbances import run_trial

    out = {}
    for h in (-WHY_STEP, WHY_STEP):
        trial = run_trial(gait, step=h, strides=WHY_STRIDES)
        speeds = [r.speed for r in trial.strides[-5:]]
        out[f"{h:+g}"] = sum(speeds) / len(speeds) - gait.v_d if trial.fall is None else None
    return out


def _clipped(gait: Any, **disturbance: Any) -> dict[str, Any]:
    """A trial's fall, strides and the lift-offs whose correction the box clipped."""
    from mjhop.analysis.robustness.disturbances import run_trial

    trial = run_trial(gait, **disturbance)
    return {"fall": trial.fall, "strides": len(trial.strides), "saturated": trial.saturated}


def feedback_why(case: str) -> dict[str, Any]:
    """What limits the feedback at one case: the steady speed offset after a ground step (the
    paper's gains, the feedback, the feedback with K's z_A column zeroed; the reference model's
    linear closed loop), the first failing step of each sign and the failed basin samples, each
    with the lift-offs the box clipped."""
    from dataclasses import replace

    from mjhop.analysis.maps.reference import ReferenceMap
    from mjhop.analysis.robustness import gsn
    from mjhop.analysis.robustness.disturbances import basin_starts, mujoco_gait
    from mjhop.feedback import load_feedback
    from mjhop.params import Gains, get_case

    fb = load_feedback(HERE.parent / FEEDBACK_FILE)
    v_d, doc = get_case(case).v_d, _load(f"robustness_{case}_feedback.json")
    gait = mujoco_gait(Gains(), v_d, fb, workers=1)
    no_z = replace(fb, K=fb.K * (np.arange(fb.K.shape[2]) != 1))
    model = ReferenceMap.load(v_d)
    lin = gsn.linear_stride_map(model, gsn.reference_orbit(v_d, model, fb), fb)
    survival, b = doc["survival"], doc["basin"]
    starts = basin_starts(gait, b["samples"], b["scale"], b["seed"])
    failed = [
        {"sample": i, **_clipped(gait, start=starts[i])}
        for i, why in enumerate(b["outcomes"])
        if why is not None
    ]
    return {
        "v_d": v_d,
        "step_speed_offset": {
            "paper": _step_offsets(mujoco_gait(Gains(), v_d)),
            "feedback": _step_offsets(gait),
            "feedback_without_z_A_column": _step_offsets(replace(gait, feedback=no_z)),
        },
        "reference_linear_steady_speed_per_step": float(lin.steady_step()[1][2]),
        "gsn_check_worst": max(
            v
            for kind in ("step", "push")
            for v in doc["gsn"][kind]["check"]["relative_difference"].values()
        ),
        "first_failure": {
            name: _clipped(gait, step=sign * survival[name]["first_failure"])
            for name, sign in (("step_down", -1.0), ("step_up", 1.0))
        },
        "basin_failures": failed,
        # the failed samples whose correction the box clipped at every lift-off, the start's too
        "basin_failures_clipped_throughout": sum(
            f["saturated"] == f["strides"] + 1 for f in failed
        ),
    }


def write_why() -> None:
    """``docs/robustness_feedback_why.json`` (:func:`feedback_why` at A, B, C), from the
    committed ``robustness_*_feedback.json``."""
    cases = {case: feedback_why(case) for case in CASES}
    write(WHY_JSON, {"command": "python docs/regenerate.py robustness-feedback", **cases})


def write(path: Path, data: dict[str, Any]) -> None:
    path.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    if sys.argv[1:] == ["tasks"]:
        write(TASKS_JSON, zero_action_tasks())
    elif sys.argv[1:] == ["robustness-feedback"]:
        robustness_feedback()
    elif sys.argv[1:] == ["robustness-feedback-why"]:  # its last step alone
        write_why()
    elif sys.argv[1:] == ["derived"]:
        write(DERIVED_JSON, derived())
    elif sys.argv[1:] == ["rigid"]:
        from mjhop.analysis.floquet.timestep import timestep_table

        write(RIGID_DT_JSON, {"command": "python docs/regenerate.py rigid", **timestep_table()})
    else:
        write(FLOQUET_JSON, floquet())
        write(CONTINUATION_JSON, continuation())
