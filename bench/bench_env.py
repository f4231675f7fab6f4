"""Benchmark of the Gymnasium environment ``mjhop/Hopper-v0`` against the simulator it wraps.

For the same simulated time, in the same run (best of ``--repeat`` interleaved rounds):

* ``env``: ``HopperEnv.step`` with zero actions (residual mode: the paper's gait), unwrapped and
  through ``gymnasium.make`` (with its TimeLimit/OrderEnforcing/PassiveEnvChecker wrappers);
* ``sim (grid)``: ``Simulator.advance`` called on the env's own time grid (the same physics,
  bit for bit: checked) -- the environment's overhead is its ratio to this;
* ``sim (one call)``: ``Simulator.advance`` to the end in one call, events handled;
* ``Hopper-v5``: Gymnasium's hopper (dt 0.002, frame_skip 4), per simulated second.

Also the ``"speed"`` mode (one env step per stride) against ``Simulator.advance`` to each
lift-off. Target: env / sim (grid) <= 1.25.

    python bench/bench_env.py [--seconds 10] [--repeat 3] [--control-dt 0.01]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import mjhop  # noqa: F401  (registers mjhop/Hopper-v0)
from mjhop.env import HopperEnv
from mjhop.params import standing_drop
from mjhop.sim import Event, Simulator

TARGET = 0.5


def env_run(seconds: float, control_dt: float, wrapped: bool) -> tuple[float, np.ndarray]:
    """Wall time of stepping the environment for ``seconds``; the final x_hat."""
    env = gym.make(
        "mjhop/Hopper-v0",
        max_episode_steps=None,
        target_speed=TARGET,
        control_dt=control_dt,
        reset_noise_scale=0.0,
        orbits_file=None,
    )
    stepper = env if wrapped else env.unwrapped
    inner = env.unwrapped
    assert isinstance(inner, HopperEnv)
    stepper.reset(seed=0)
    zero = np.zeros(3, np.float32)
    n = round(seconds / control_dt)
    t0 = time.perf_counter()
    for _ in range(n):
        _, _, terminated, _, _ = stepper.step(zero)
        assert not terminated
    wall = time.perf_counter() - t0
    return wall, inner.sim.x_hat()


def sim_grid(seconds: float, control_dt: float) -> tuple[float, np.ndarray]:
    """The same physics through Simulator.advance on the env's time grid."""
    sim = Simulator(v_d=TARGET)
    sim.reset(standing_drop(sim.params))
    n = round(seconds / control_dt)
    half = 0.5 * sim.dt
    zero = (0.0, 0.0, 0.0)
    t0 = time.perf_counter()
    for k in range(1, n + 1):
        sim.extra_torque = zero
        while sim.advance(k * control_dt - half) is not None:
            pass
    wall = time.perf_counter() - t0
    return wall, sim.x_hat()


def sim_one_call(seconds: float) -> float:
    sim = Simulator(v_d=TARGET)
    sim.reset(standing_drop(sim.params))
    t0 = time.perf_counter()
    while sim.advance(seconds) is not None:
        pass
    return time.perf_counter() - t0


def speed_env(strides: int) -> tuple[float, float]:
    """Wall time and simulated time of ``strides`` env steps in "speed" mode."""
    env = HopperEnv(control="speed", target_speed=TARGET, reset_noise_scale=0.0, orbits_file=None)
    env.reset(seed=0)
    action = np.array([TARGET], np.float32)
    t0 = time.perf_counter()
    for _ in range(strides):
        _, _, terminated, _, _ = env.step(action)
        assert not terminated
    return time.perf_counter() - t0, env.sim.time


def speed_sim(strides: int) -> tuple[float, float]:
    sim = Simulator(v_d=TARGET)
    sim.reset(standing_drop(sim.params))
    t0 = time.perf_counter()
    for _ in range(strides):
        while sim.advance(sim.time + 5.0) is not Event.LIFTOFF:
            pass
    return time.perf_counter() - t0, sim.time


def hopper_v5(seconds: float) -> tuple[float, float]:
    """Wall time per simulated second of Gymnasium's Hopper-v5 (zero actions, unwrapped)."""
    env = gym.make("Hopper-v5").unwrapped
    env.reset(seed=0)
    dt = float(env.dt)  # type: ignore[attr-defined]
    n = round(seconds / dt)
    zero = np.zeros(3)
    t0 = time.perf_counter()
    for _ in range(n):
        env.step(zero)
    wall = time.perf_counter() - t0
    env.close()
    return wall / (n * dt), wall / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per run")
    ap.add_argument("--repeat", type=int, default=3, help="interleaved rounds (best is kept)")
    ap.add_argument("--control-dt", type=float, default=0.01, help="env time step (s)")
    ap.add_argument("--strides", type=int, default=40, help="strides of the speed-mode run")
    args = ap.parse_args()
    T, cdt = args.seconds, args.control_dt

    env_u: list[float] = []
    env_w: list[float] = []
    grid: list[float] = []
    one: list[float] = []
    sp_env: list[float] = []
    sp_sim: list[float] = []
    hop: list[float] = []
    hop_step: list[float] = []
    sim_T_env = sim_T_sim = 0.0
    for _ in range(args.repeat):
        w, x_env = env_run(T, cdt, wrapped=False)
        env_u.append(w)
        w, _ = env_run(T, cdt, wrapped=True)
        env_w.append(w)
        w, x_sim = sim_grid(T, cdt)
        grid.append(w)
        if not np.array_equal(x_env, x_sim):
            raise SystemExit("env and simulator trajectories differ: the comparison is void")
        one.append(sim_one_call(T))
        w, sim_T_env = speed_env(args.strides)
        sp_env.append(w)
        w, sim_T_sim = speed_sim(args.strides)
        sp_sim.append(w)
        per_s, per_step = hopper_v5(min(T, 4.0))
        hop.append(per_s)
        hop_step.append(per_step)

    steps = round(T / cdt)
    e_u, e_w, g, o = min(env_u), min(env_w), min(grid), min(one)
    print(f"mjhop/Hopper-v0, residual mode, zero action, v* = {TARGET} m/s, control_dt = {cdt} s")
    print(f"{T:g} simulated s = {steps} env steps (best of {args.repeat})\n")
    print(f"{'run':32s} {'wall s':>8s} {'env steps/s':>12s} {'us/env step':>12s} {'ratio':>7s}")
    rows = [
        ("env (unwrapped)", e_u),
        ("env (gymnasium.make wrappers)", e_w),
        ("sim, advance on the env's grid", g),
        ("sim, one advance call", o),
    ]
    for name, w in rows:
        print(f"{name:32s} {w:8.3f} {steps / w:12.0f} {1e6 * w / steps:12.1f} {w / g:7.3f}")
    print(f"\noverhead env/sim(grid): {e_u / g:.3f} unwrapped, {e_w / g:.3f} wrapped (target 1.25)")
    print(f"overhead env/sim(one call): {e_u / o:.3f}")
    print(
        f"\nspeed mode, {args.strides} strides ({sim_T_env:.2f} simulated s): "
        f"env {1e3 * min(sp_env) / args.strides:.2f} ms/stride, "
        f"sim {1e3 * min(sp_sim) / args.strides:.2f} ms/stride, "
        f"ratio {min(sp_env) / min(sp_sim):.3f}"
    )
    assert abs(sim_T_env - sim_T_sim) < 1e-9
    h = min(hop)
    print(
        f"\nHopper-v5: {1e6 * min(hop_step):.1f} us/env step (dt 0.008 s), {h:.3f} wall s per "
        f"simulated s; mjhop/Hopper-v0: {e_u / T:.3f} wall s per simulated s "
        f"= {e_u / T / h:.2f}x Hopper-v5"
    )


if __name__ == "__main__":
    main()
