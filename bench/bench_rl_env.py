"""Steps per second of ``mjhop/Hopper-v0`` as an RL env, against Gymnasium's ``Hopper-v5`` and
against the physics limit, all measured in the same run.

Every env runs random actions (``action_space.sample()``, seeded), resetting when an episode
ends, in the same process, in interleaved rounds (best of ``--repeat``):

* ``single``: ``gymnasium.make`` (with its wrappers), one env (mjhop's runs the native kernel
  with N = 1);
* ``sync N`` / ``async N``: ``gymnasium.make_vec`` with ``vectorization_mode`` sync / async
  (autoreset), counting N env steps per vector step;
* ``native N tT``: mjhop's native vector env (``vectorization_mode="vector_entry_point"``) of
  N envs on T threads; Hopper-v5 has none, its ``sync N`` is printed beside it.

mjhop runs ``control="residual"``, ``task="schedule"`` (one env step = 0.01 s simulated: 100
MuJoCo steps of the soft contact, or with ``--contact ideal`` 20 of the rigid engine's);
Hopper-v5 its defaults (0.008 s). The physics limit of one thread is 1 / (the steps of an env
step x the time of one step without the env), measured in the same run, in wall time and in CPU
time: for the soft contact the C core's own controlled step (``hop_controlled_steps``:
mj_step1, the law, mj_step2, nothing else); for the rigid contact the rigid engine's step in
the C kernel, events and all (a fleet of one ``RigidSimulator`` over 4 s of the gait: flight on
the core, impact and stance in ``_rigid.c``), its runs timed and the stride's close in Python at
each lift-off not. Printed per
row: env steps/s (wall) and their ratio to the limit times the threads; the process's CPU time
and env steps per CPU second with their ratio to the CPU-time limit (on a loaded machine the
CPU-time figures are the ones to judge: a thread that waits for a core costs wall time, not CPU
time); simulated seconds per wall second; for the native env, the share of env steps the
worker threads ran (0 % on one thread; on a machine with no free core the workers hardly get
to run, and the CPU-time scaling then says nothing). Then the issue's targets, each with its
figure.

With ``--contact ideal`` the targets printed are the rigid mode's: the native env on 2 threads
at least 2x Hopper-v5's simulated seconds per wall second (against its ``sync N`` in the same
row, and against its best layout).

    python bench/bench_rl_env.py [--steps 4000] [--repeat 2] [--contact soft|ideal] [--json PATH]
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import time
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np

import mjhop  # noqa: F401  (registers mjhop/Hopper-v0)
from mjhop.sim import Event
from mjhop.sim.backends import build
from mjhop.sim.backends.layout import IO, Code
from mjhop.sim.fleet import SimFleet

OURS, THEIRS = "mjhop/Hopper-v0", "Hopper-v5"
ENVS: dict[str, dict[str, Any]] = {OURS: {"control": "residual", "task": "schedule"}, THEIRS: {}}
#: (layout, N, threads); threads 0: not ours to choose
LAYOUTS = (
    ("single", 1, 0),
    ("sync", 8, 0),
    ("async", 8, 0),
    ("native", 8, 1),
    ("native", 8, 2),
    ("native", 64, 1),
    ("native", 64, 2),
)
#: the issue's targets
TARGET_OF_LIMIT, TARGET_VS_SINGLE, TARGET_SCALING, TARGET_SINGLE = 0.85, 2.5, 1.8, 0.8
#: the rigid mode's: simulated seconds per wall second over Hopper-v5's, 2 threads
TARGET_RIGID = 2.0


@dataclass
class Rate:
    """One measurement: env steps per wall second and per CPU second of this process."""

    wall: float
    cpu: float
    #: the share of the env steps run by threads other than the calling one (native env)
    others: float = float("nan")

    def best(self, other: Rate | None) -> Rate:
        """The better of two measurements (each figure on its own)."""
        if other is None:
            return self
        return Rate(
            max(self.wall, other.wall), max(self.cpu, other.cpu), max(self.others, other.others)
        )


def _timed(steps: int, body: Any) -> Rate:
    c0, t0 = time.process_time(), time.perf_counter()
    body()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return Rate(steps / wall, steps / cpu if cpu > 0 else float("nan"))


def physics_step() -> tuple[float, float]:
    """One step without the env, (wall s, CPU s), best of 5 runs from the env's reset state
    (the gait): the C core's own controlled step (soft), or the rigid engine's
    (:func:`rigid_step`)."""
    lib = build.load()
    if lib is None:
        raise SystemExit("the C core is not available (no C compiler?): no physics limit")
    if ENVS[OURS].get("contact") == "ideal":
        return rigid_step()
    env = gym.make(OURS, **ENVS[OURS])
    env.reset(seed=0)
    sim = env.unwrapped.sim  # type: ignore[attr-defined]
    args = (
        ctypes.c_void_p(sim.model._address),
        ctypes.c_void_p(sim.data._address),
        ctypes.byref(sim.workspace.const),
        ctypes.byref(sim.ev),
    )
    snap, n = sim.save(), 4000
    wall = cpu = float("inf")
    for _ in range(5):
        sim.restore(snap)
        c0, t0 = time.thread_time(), time.perf_counter()
        lib.hop_controlled_steps(*args, n)
        wall = min(wall, (time.perf_counter() - t0) / n)
        cpu = min(cpu, (time.thread_time() - c0) / n)
    env.close()
    return wall, cpu


def rigid_step() -> tuple[float, float]:
    """The rigid engine's own step in the C kernel, (wall s, CPU s): a fleet of the one
    ``RigidSimulator`` run over 4 s of the gait (the env's reset state, no extra torques), the
    kernel's runs timed (flight, touchdown, impact, stance, lift-off) and the stride's close in
    Python at each lift-off not, per step of its dt; best of 5."""
    env = gym.make(OURS, **ENVS[OURS])
    env.reset(seed=0)
    sim = env.unwrapped.sim  # type: ignore[attr-defined]
    snap, span = sim.save(), 4.0
    wall = cpu = float("inf")
    for _ in range(5):
        sim.restore(snap)
        fleet, one = SimFleet([sim], threads=1), np.zeros(1, dtype=np.intc)
        fleet.io[0, IO.T_PAUSE] = sim.time + span
        w = c = 0.0
        while True:
            c0, t0 = time.thread_time(), time.perf_counter()
            code = int(fleet.run(one)[0])
            w, c = w + time.perf_counter() - t0, c + time.thread_time() - c0
            if code == Code.RUNNING:
                break
            if sim.finish(Code(code)) is Event.FALL:
                raise SystemExit("the rigid engine fell on the gait: no physics limit")
        wall, cpu = min(wall, w * sim.dt / span), min(cpu, c * sim.dt / span)
    env.close()
    return wall, cpu


def single_rate(env_id: str, steps: int) -> Rate:
    """Env steps/s of one env."""
    env = gym.make(env_id, **ENVS[env_id])
    env.action_space.seed(0)
    env.reset(seed=0)
    actions = [env.action_space.sample() for _ in range(steps)]

    def run() -> None:
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()

    rate = _timed(steps, run)
    env.close()
    return rate


def vector_rate(env_id: str, mode: str, n: int, threads: int, steps: int) -> Rate:
    """Env steps/s (all sub-envs) of a vector env of n envs."""
    extra = {"num_threads": threads} if mode == "native" else {}
    vmode = "vector_entry_point" if mode == "native" else mode
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode=vmode, **ENVS[env_id], **extra)
    venv.action_space.seed(0)
    venv.reset(seed=0)
    venv.step(venv.action_space.sample())  # workers started and warm
    rounds = max(1, steps // n)
    actions = [venv.action_space.sample() for _ in range(rounds)]
    shared = [0]
    io = venv.unwrapped.fleet.sims.io if mode == "native" else None  # type: ignore[attr-defined]

    def run() -> None:
        for a in actions:
            venv.step(a)
            if io is not None:  # members the calling thread did not run
                shared[0] += int(np.count_nonzero(io[:, IO.THREAD]))

    rate = _timed(rounds * n, run)
    rate.others = shared[0] / (rounds * n)
    venv.close()
    if mode == "async":  # the work is in other processes: this one's CPU time says nothing
        rate.cpu = float("nan")
    return rate


def measure(steps: int, repeat: int) -> dict[str, Any]:
    """Every layout for both envs and the physics limit, interleaved, best of ``repeat``."""
    best: dict[tuple[str, str], Rate] = {}
    step_wall = step_cpu = float("inf")
    for _ in range(repeat):
        w, c = physics_step()
        step_wall, step_cpu = min(step_wall, w), min(step_cpu, c)
        for mode, n, threads in LAYOUTS:
            for env_id in ENVS:
                if env_id == THEIRS and mode == "native":
                    continue
                if mode == "single":
                    rate = single_rate(env_id, steps)
                else:
                    rate = vector_rate(env_id, mode, n, threads, steps)
                key = (env_id, _name(mode, n, threads))
                best[key] = rate.best(best.get(key))
        for n in sorted({n for mode, n, _ in LAYOUTS if mode == "native"} - {8}):
            key = (THEIRS, f"sync {n}")
            best[key] = vector_rate(THEIRS, "sync", n, 0, steps).best(best.get(key))
    per_env_step = round(_dt(OURS) / _sim_dt())
    return {
        "steps": steps,
        "repeat": repeat,
        "contact": ENVS[OURS].get("contact", "soft"),
        "load": list(os.getloadavg()),
        "core_step_wall_us": step_wall * 1e6,
        "core_step_cpu_us": step_cpu * 1e6,
        "steps_per_env_step": per_env_step,
        "limit_wall": 1.0 / (per_env_step * step_wall),
        "limit_cpu": 1.0 / (per_env_step * step_cpu),
        "dt": {OURS: _dt(OURS), THEIRS: _dt(THEIRS)},
        "rates": {f"{env_id}|{name}": asdict(r) for (env_id, name), r in best.items()},
    }


def _dt(env_id: str) -> float:
    env = gym.make(env_id, **ENVS[env_id])
    dt = float(env.unwrapped.dt)  # type: ignore[attr-defined]
    env.close()
    return dt


def _sim_dt() -> float:
    env = gym.make(OURS, **ENVS[OURS])
    dt = float(env.unwrapped.sim.dt)  # type: ignore[attr-defined]
    env.close()
    return dt


def _name(mode: str, n: int, threads: int) -> str:
    if mode == "single":
        return "single"
    return f"native {n} t{threads}" if mode == "native" else f"{mode} {n}"


def summary(res: dict[str, Any]) -> dict[str, Any]:
    """Per layout of mjhop's (its name with underscores): env steps/s, simulated seconds per
    wall second, Hopper-v5's beside it (its ``sync N`` for the native env) and the ratio; and
    Hopper-v5's best layout: the figures the docs quote, from the JSON.

    Parameters
    ----------
    res
        The measurements (:func:`measure`).

    Returns
    -------
    dict[str, Any]
        ``{"layouts": {name: {...}}, "v5_best_sim_per_wall": ..., "load": ...}``.
    """
    rates, dt = res["rates"], res["dt"]
    sim = {k: v["wall"] * dt[k.split("|")[0]] for k, v in rates.items()}
    best_v5 = max(v for k, v in sim.items() if k.startswith(THEIRS))
    layouts = {}
    for mode, n, threads in LAYOUTS:
        name = _name(mode, n, threads)
        beside = f"sync {n}" if mode == "native" else name
        ours, theirs = sim[f"{OURS}|{name}"], sim[f"{THEIRS}|{beside}"]
        layouts[name.replace(" ", "_")] = {
            "steps_per_s": rates[f"{OURS}|{name}"]["wall"],
            "sim_per_wall": ours,
            "v5_sim_per_wall": theirs,
            "vs_v5": ours / theirs,
            "vs_v5_best": ours / best_v5,
        }
    return {"layouts": layouts, "v5_best_sim_per_wall": best_v5, "load": res["load"][0]}


def report(res: dict[str, Any]) -> list[str]:
    """The table and the targets, as printed lines."""
    rates, dt = res["rates"], res["dt"]
    lim_w, lim_c = res["limit_wall"], res["limit_cpu"]
    lines = [
        f"contact {res['contact']}: env steps/s, best of {res['repeat']} ({res['steps']} steps; "
        f"load {res['load'][0]:.1f}). Physics limit per thread: {res['steps_per_env_step']} "
        f"steps of {res['core_step_wall_us']:.2f} us wall, {res['core_step_cpu_us']:.2f} us CPU "
        f"-> {lim_w:.0f} / {lim_c:.0f} env steps/s",
        f"{'layout':14s} {'mjhop/s':>8s} {'of lim':>6s} {'/CPU s':>7s} {'of lim':>6s} "
        f"{'Hopper-v5/s':>11s} {'ratio':>5s}  sim s/s: mjhop  Hopper-v5  by workers",
    ]
    for mode, n, threads in LAYOUTS:
        name = _name(mode, n, threads)
        ours = rates[f"{OURS}|{name}"]
        theirs = rates[f"{THEIRS}|{name if mode != 'native' else f'sync {n}'}"]
        t = max(threads, 1) if mode != "async" else 0
        of_lim = f"{ours['wall'] / (lim_w * t):6.2f}" if t else "     -"
        lines.append(
            f"{name:14s} {ours['wall']:8.0f} {of_lim} {ours['cpu']:7.0f} "
            f"{ours['cpu'] / lim_c:6.2f} {theirs['wall']:11.0f} "
            f"{ours['wall'] / theirs['wall']:5.2f}  {ours['wall'] * dt[OURS]:13.1f} "
            f"{theirs['wall'] * dt[THEIRS]:10.1f}  {_share(ours['others'])}"
        )
    return lines + _targets(res)


def _share(x: float) -> str:
    return "" if x != x else f"{100 * x:9.0f} %"


def _targets(res: dict[str, Any]) -> list[str]:
    rates, lim_w, lim_c = res["rates"], res["limit_wall"], res["limit_cpu"]
    r = {k.split("|")[1]: v for k, v in rates.items() if k.startswith(OURS)}
    out = ["targets (issue 25):"]
    for n in (8, 64):
        for t in (1, 2):
            x = r[f"native {n} t{t}"]
            out.append(
                f"  native {n} t{t}: {x['wall'] / (lim_w * t):.2f} of the limit x threads "
                f"(wall), {x['cpu'] / lim_c:.2f} (CPU); target {TARGET_OF_LIMIT}"
            )
    for n in (8, 64):
        x = r[f"native {n} t2"]["wall"] / r["single"]["wall"]
        out.append(
            f"  native {n} t2 vs single gym.make: {x:.2f}x (wall); target {TARGET_VS_SINGLE}"
        )
        one, two = r[f"native {n} t1"], r[f"native {n} t2"]
        out.append(
            f"  native {n} 1 -> 2 threads: {2 * two['cpu'] / one['cpu']:.2f}x in CPU time "
            f"(2 x steps per CPU s; the worker ran {100 * two['others']:.0f} % of the env "
            f"steps), {two['wall'] / one['wall']:.2f}x wall; target {TARGET_SCALING}"
        )
    s = r["single"]
    out.append(
        f"  single gym.make: {s['wall'] / lim_w:.2f} of the one-thread limit (wall), "
        f"{s['cpu'] / lim_c:.2f} (CPU); target {TARGET_SINGLE}"
    )
    return out + (_rigid_targets(res) if res["contact"] == "ideal" else [])


def _rigid_targets(res: dict[str, Any]) -> list[str]:
    """The rigid mode's target: the native env on 2 threads against Hopper-v5's simulated
    seconds per wall second, its ``sync N`` and its best layout."""
    sm = summary(res)
    lay, best_v5 = sm["layouts"], sm["v5_best_sim_per_wall"]
    out = []
    for n in (8, 64):
        x = lay[f"native_{n}_t2"]
        out.append(
            f"  rigid native {n} t2: {x['sim_per_wall']:.1f} sim s/s = {x['vs_v5']:.2f}x "
            f"Hopper-v5 sync {n}, {x['vs_v5_best']:.2f}x its best layout ({best_v5:.1f}); "
            f"target {TARGET_RIGID}"
        )
    out.append(f"  rigid single: {lay['single']['vs_v5']:.2f}x Hopper-v5 single")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=4000, help="env steps per measurement")
    ap.add_argument("--repeat", type=int, default=2, help="interleaved rounds (best kept)")
    ap.add_argument("--json", help="write the measurements to this JSON file")
    ap.add_argument(
        "--contact", choices=("soft", "ideal"), default="soft", help="mjhop's contact model"
    )
    args = ap.parse_args()
    if args.steps < 64 or args.repeat < 1:
        ap.error(f"--steps {args.steps} (>= 64) and --repeat {args.repeat} (>= 1)")
    if args.contact == "ideal":
        ENVS[OURS]["contact"] = "ideal"
    res = measure(args.steps, args.repeat)
    print("\n".join(report(res)))
    if args.json:
        command = f"python bench/bench_rl_env.py --contact {args.contact} --json PATH"
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump({"command": command, **res, "summary": summary(res)}, f, indent=1)
            f.write("\n")


if __name__ == "__main__":
    main()
