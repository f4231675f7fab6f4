"""The Gymnasium environment ``mjhop/Hopper-v0``: API, physics, determinism, errors."""

from __future__ import annotations

import json
import math
import pickle
import subprocess
import sys
import warnings
from collections import Counter
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from envs import ENV_ID, MODES, make
from gymnasium.utils.env_checker import check_env

from mjhop.env import (
    DEFAULT_CONTROL_DT,
    NOMINAL_STRIDE_PERIOD,
    RESIDUAL_TORQUE_SCALE,
    HopperEnv,
)
from mjhop.env.rewards import tolerance
from mjhop.gait import ORBITS_JSON, GaitTable, load_gait, mjcf_sha256
from mjhop.params import MODEL_XML, SUPPORTED_SPEEDS, Gains, standing_drop
from mjhop.sim import FALL_KINDS, Event, SimulationError, Simulator
from mjhop.sim.backends.layout import Code


@pytest.fixture(scope="module")
def orbits_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An ``orbits.json`` written by :class:`mjhop.gait.GaitTable`, with lift-off states made by
    hopping 120 strides from the standing drop (the speed loop has settled by then)."""
    speeds, states, periods = [], [], []
    for v_d in (-0.3, 0.0, 0.5):
        sim = Simulator(v_d=v_d)
        sim.reset(standing_drop(sim.params))
        result = sim.run(120)
        assert result.fall is None
        speeds.append(v_d)
        states.append(sim.x_hat())
        periods.append(result.strides[-1].period)
    table = GaitTable(
        v_d=np.array(speeds),
        x_hat=np.array(states),
        period=np.array(periods),
        mjcf_sha256=mjcf_sha256(MODEL_XML),
        gains=Gains().as_dict(),
    )
    path = tmp_path_factory.mktemp("orbits") / "orbits.json"
    table.write(path)
    return path


def rollout(env: gym.Env[Any, Any], actions: np.ndarray, seed: int, **reset: Any) -> list[Any]:
    """Observations, rewards, terminations and infos of a fixed action sequence."""
    obs, info = env.reset(seed=seed, **reset)
    out: list[Any] = [obs, info]
    for a in actions:
        step = env.step(a)
        out.append(step)
        if step[2] or step[3]:
            break
    return out


def same(a: Any, b: Any) -> bool:
    """Exact equality of nested observations/infos (arrays bit for bit)."""
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.shape == b.shape and bool(np.all(a == b))
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return bool(a == b)


# ---------------------------------------------------------------------------- registration
def test_make_in_a_fresh_interpreter() -> None:
    code = (
        "import gymnasium, sys\n"
        "env = gymnasium.make('mjhop:mjhop/Hopper-v0')\n"
        "obs, info = env.reset(seed=0)\n"
        "assert obs.shape == (14,), obs.shape\n"
        "print(env.spec.max_episode_steps, type(env.unwrapped).__name__)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["1000", "HopperEnv"]


def test_registered_on_import() -> None:
    spec = gym.spec(ENV_ID)
    assert spec.entry_point == "mjhop.env:HopperEnv"
    assert spec.max_episode_steps == 1000


# ---------------------------------------------------------------------------- API
@pytest.mark.parametrize("mode", MODES)
def test_check_env_without_warnings(mode: str) -> None:
    env = make(control=mode)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    assert [str(w.message) for w in caught] == []
    env.close()


def test_spaces_and_metadata() -> None:
    env = make()
    assert env.observation_space.shape == (14,)
    assert np.all(np.isfinite(env.observation_space.low))
    assert np.all(np.isfinite(env.observation_space.high))
    assert env.action_space.shape == (3,) and env.action_space.dtype == np.float32
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    assert env.dt == pytest.approx(DEFAULT_CONTROL_DT)
    assert env.metadata["render_fps"] == pytest.approx(1 / DEFAULT_CONTROL_DT)
    assert sum(env.observation_structure.values()) == 15  # 14 + the skipped x_A

    with_x = make(exclude_current_positions_from_observation=False, control_dt=0.005)
    obs, _ = with_x.reset(seed=1)
    assert obs.shape == (15,)
    assert obs[0] == with_x.sim.data.qpos[0]
    assert with_x.metadata["render_fps"] == pytest.approx(200.0)

    speed = make(control="speed")
    assert speed.action_space.shape == (1,)
    assert speed.action_space.low[0] <= SUPPORTED_SPEEDS[0]
    assert speed.action_space.high[0] >= SUPPORTED_SPEEDS[1]
    assert speed.metadata["render_fps"] == pytest.approx(1 / NOMINAL_STRIDE_PERIOD)


def test_observation_layout_and_info() -> None:
    env = make(target_speed=0.25, reset_noise_scale=0.0, orbits_file=None)
    obs, info = env.reset(seed=0)
    d = env.sim.data
    assert np.array_equal(obs[:5], d.qpos[1:])
    assert np.array_equal(obs[5:11], d.qvel)
    assert list(obs[11:]) == [0.0, 0.0, 0.25]  # flight, K_v = 0 at the drop, the target
    assert info["reset_from"] == "standing_drop"
    assert info["x_G"] == pytest.approx(0.0, abs=1e-12)  # x_A placed so: measured 6e-17 m
    strides = []
    for _ in range(100):
        obs, reward, terminated, truncated, info = env.step(np.zeros(3, np.float32))
        assert not terminated and not truncated
        assert obs[11] == info["phase"] == int(env.sim.phase)
        assert obs[12] == env.sim.K_v
        terms = info["reward_track"] + info["reward_survive"] + info["reward_ctrl"]
        assert reward == terms  # the same three additions
        assert info["reward_track"] == tolerance(info["x_velocity"] - 0.25)
        if "stride" in info:
            strides.append(info["stride"])
            assert info["stride"]["index"] == info["n_strides"]
    # 1 s of hopping: three or four strides, each reported once, with its record
    assert [s["index"] for s in strides] == list(range(1, len(strides) + 1))
    assert 3 <= len(strides) <= 4
    assert set(strides[0]) >= {"speed", "period", "sigma", "K_v", "toe_apex", "com_apex"}


def test_info_com_is_current() -> None:
    """x_G, xdot_G in info belong to the state of the observation (not one step stale)."""
    env = make(target_speed=0.5)
    env.reset(seed=3)
    for _ in range(7):
        _, _, _, _, info = env.step(np.zeros(3, np.float32))
    m = env.sim.model
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = env.sim.data.qpos, env.sim.data.qvel
    mujoco.mj_forward(m, d)
    mujoco.mj_subtreeVel(m, d)
    # the same computation in one process: measured equal (1e-12 is 4500 eps of a metre)
    assert info["x_G"] == pytest.approx(d.subtree_com[1, 0], abs=1e-12)
    assert info["xdot_G"] == pytest.approx(d.subtree_linvel[1, 0], abs=1e-12)


def test_pickle_round_trip() -> None:
    env = make(control="speed", target_speed=0.1)
    clone = pickle.loads(pickle.dumps(env))
    assert clone.control == "speed" and clone.target_speed == 0.1


# ---------------------------------------------------------------------------- rendering
def test_render_rgb_and_depth_at_requested_size() -> None:
    rgb = make(render_mode="rgb_array", width=200, height=150)
    rgb.reset(seed=0)
    rgb.step(np.zeros(3, np.float32))
    frame = rgb.render()
    assert isinstance(frame, np.ndarray)
    assert frame.shape == (150, 200, 3) and frame.dtype == np.uint8
    assert frame.std() > 5.0  # not uniform
    seg = rgb.render_segmentation()
    assert seg.shape == (150, 200, 2)
    geom_ids = set(np.unique(seg[..., 0][seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM]).tolist())
    m = rgb.sim.model
    hopper = {
        mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in ("shank", "thigh", "wheel")
    }
    assert hopper <= geom_ids
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor") in geom_ids
    again = rgb.render()  # segmentation mode is switched off again
    assert isinstance(again, np.ndarray) and again.shape == (150, 200, 3)
    rgb.close()
    rgb.close()

    depth = make(render_mode="depth_array", width=160, height=120)
    depth.reset(seed=0)
    d = depth.render()
    assert isinstance(d, np.ndarray)
    assert d.shape == (120, 160) and d.dtype == np.float32
    assert np.all(np.isfinite(d)) and d.std() > 0.05
    depth.close()


def test_render_larger_than_the_mjcf_framebuffer_and_mjcf_camera() -> None:
    env = make(render_mode="rgb_array", width=1400, height=100, camera="track")
    env.reset(seed=0)
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.shape == (100, 1400, 3)
    env.close()
    with pytest.raises(ValueError, match="camera='nope'"):
        make(camera="nope")


def test_human_mode_without_a_display_fails_clearly(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    with pytest.raises(RuntimeError, match="needs a display"):
        HopperEnv(render_mode="human")


# ---------------------------------------------------------------------------- physics
@pytest.mark.slow
@pytest.mark.parametrize("target", [0.5, 0.0, -0.3])
def test_residual_zero_action_hops_stably_from_the_standing_drop(target: float) -> None:
    """2000 steps of the default control_dt (20 s): no termination, mean xdot_G over the last
    1000 steps at the target."""
    _assert_zero_residual_holds(
        make(target_speed=target, orbits_file=None), "standing_drop", target
    )


def _assert_zero_residual_holds(env: Any, start: str, target: float) -> None:
    """2000 zero-action steps from ``start``: no termination, mean xdot_G of the last 1000
    within 0.02 m/s of the target."""
    _, info = env.reset(seed=0)
    assert info["reset_from"] == start
    xdot = []
    for _ in range(2000):
        _, _, terminated, _, info = env.step(np.zeros(3, np.float32))
        assert not terminated, info
        xdot.append(info["xdot_G"])
    assert abs(np.mean(xdot[-1000:]) - target) < 0.02


@pytest.mark.slow
@pytest.mark.parametrize("target", [0.5, 0.0, -0.3])
def test_residual_zero_action_hops_stably_from_the_gait(target: float, orbits_file: Path) -> None:
    """Reset on the gait (orbits.json): the same at a 5x finer control_dt (2000 steps = 4 s)."""
    env = make(target_speed=target, orbits_file=orbits_file, control_dt=0.002)
    _assert_zero_residual_holds(env, "gait", target)


def test_zero_residual_is_the_bare_simulator_bit_for_bit() -> None:
    env = make(target_speed=0.5, reset_noise_scale=0.0, orbits_file=None)
    env.reset(seed=0)
    for _ in range(150):
        env.step(np.zeros(3, np.float32))
    sim = Simulator(v_d=0.5)
    sim.reset(standing_drop(sim.params))
    while sim.advance(1.5 - 0.5 * sim.dt) is not None:
        pass
    assert np.array_equal(env.sim.x_hat(), sim.x_hat())
    assert env.sim.time == sim.time


def test_residual_action_is_an_extra_torque_on_the_law() -> None:
    """A residual action a is the simulator's extra_torque a * torque_scale, bit for bit."""
    env = make(target_speed=0.0, reset_noise_scale=0.0, orbits_file=None)
    env.reset(seed=0)
    a = np.array([0.5, -0.25, 1.0], np.float32)
    for _ in range(30):
        env.step(a)
    sim = Simulator(v_d=0.0)
    sim.reset(standing_drop(sim.params))
    sim.extra_torque = np.asarray(a, float) * np.array(RESIDUAL_TORQUE_SCALE)
    while sim.advance(30 * DEFAULT_CONTROL_DT - 0.5 * sim.dt) is not None:
        pass
    assert np.array_equal(env.sim.x_hat(), sim.x_hat())
    assert env.sim.extra_torque == pytest.approx((20.0, -10.0, 25.0))


def test_torque_mode_applies_the_action_alone() -> None:
    env = make(control="torque", target_speed=0.0, reset_noise_scale=0.0)
    env.reset(seed=0)
    a = np.array([0.1, -0.2, 0.3], np.float32)
    env.step(a)
    # the action box maps onto the motors' torque limits (the MJCF's ctrlrange)
    expected = np.asarray(a, float) * np.array(env.sim.torque_limits)
    assert env.sim.torque_limits == (500.0, 500.0, 400.0)
    assert np.allclose(env.sim.data.ctrl, expected)
    assert np.allclose(env.sim.data.actuator_force, expected)


@pytest.mark.slow
def test_speed_mode_follows_a_schedule(orbits_file: Path) -> None:
    """0 -> +0.5 -> -0.3 m/s, 40 strides each: every stride after the 30th at a target is
    within 0.02 m/s of it."""
    env = make(control="speed", target_speed=0.0, orbits_file=orbits_file)
    env.reset(seed=0)
    for target in (0.0, 0.5, -0.3):
        speeds = []
        for _ in range(40):
            _, reward, terminated, _, info = env.step(np.array([target], np.float32))
            assert not terminated, info
            assert info["v_d"] == pytest.approx(target, abs=1e-7)
            assert info["stride"]["index"] == info["n_strides"]
            assert 0.2 < info["stride"]["period"] < 0.35
            speeds.append(info["stride"]["speed"])
            # the env's target stays 0: the reward tracks it, whatever v_d the action asks
            assert reward == 0.1 + tolerance(info["stride"]["speed"] - 0.0)
        errors = np.abs(np.array(speeds) - target)
        assert errors[30:].max() < 0.02, (target, errors.round(4))


def test_actions_outside_the_box_raise_instead_of_being_clipped() -> None:
    env = make(control="speed", target_speed=0.0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"outside the action space"):
        env.step(np.array([SUPPORTED_SPEEDS[0] - 0.1], np.float32))
    _, _, _, _, info = env.step(0.1)  # a plain float is accepted
    assert info["v_d"] == pytest.approx(0.1)
    env = make(control="torque", target_speed=0.0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"outside the action space"):
        env.step(np.array([0.0, 1.5, 0.0]))


# ---------------------------------------------------------------------------- resets
def test_reset_on_the_gait_interpolates(orbits_file: Path) -> None:
    table = load_gait(Gains(), MODEL_XML, orbits_file)
    assert table is not None
    mid = table.state(0.25)
    assert np.allclose(mid, 0.5 * (table.x_hat[1] + table.x_hat[2]))

    env = make(target_speed=0.25, orbits_file=orbits_file, reset_noise_scale=0.0)
    obs, info = env.reset(seed=0)
    assert info["reset_from"] == "gait"
    assert obs[12] == pytest.approx(mid[-1])  # K_v of the interpolated gait
    assert info["x_G"] == pytest.approx(0.0, abs=1e-12)  # measured 1.5e-16 m
    speeds = []
    for _ in range(100):
        _, _, terminated, _, info = env.step(np.zeros(3, np.float32))
        assert not terminated
        if "stride" in info:
            speeds.append(info["stride"]["speed"])
    assert len(speeds) >= 3 and max(abs(v - 0.25) for v in speeds) < 0.05


@pytest.mark.skipif(not ORBITS_JSON.is_file(), reason="assets/orbits.json not written yet")
def test_the_packaged_gait_table_is_used_by_default() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = make(target_speed=0.5)
    assert env.gait is not None
    assert env.reset(seed=0)[1]["reset_from"] == "gait"


def test_orbits_for_another_model_or_gains_are_ignored(tmp_path: Path, orbits_file: Path) -> None:
    doc = json.loads(orbits_file.read_text())
    doc["mjcf_sha256"] = "0" * 64
    bad = tmp_path / "orbits.json"
    bad.write_text(json.dumps(doc))
    with pytest.warns(UserWarning, match="another MJCF"):
        env = make(orbits_file=bad)
    assert env.reset(seed=0)[1]["reset_from"] == "standing_drop"
    with pytest.warns(UserWarning, match="other gains"):
        make(orbits_file=orbits_file, gains={"P_E": 11.0})
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # P_sigma does not change the orbit
        env = make(orbits_file=orbits_file, gains={"P_sigma": 0.3})
    assert env.sim.gains.P_sigma == 0.3
    bad.write_text("{not json")
    with pytest.warns(UserWarning, match="ignoring"):
        make(orbits_file=bad)


def test_reset_noise_and_target_sampling() -> None:
    env = make(orbits_file=None)  # default target: the whole supported range
    targets = set()
    for seed in range(5):
        obs, info = env.reset(seed=seed)
        assert SUPPORTED_SPEEDS[0] <= info["target_speed"] <= SUPPORTED_SPEEDS[1]
        assert obs[13] == info["target_speed"]
        targets.add(info["target_speed"])
        drop = standing_drop(env.sim.params)
        assert obs[0] >= drop[1]  # the tiptoe is never pushed towards the floor
        assert 0 < np.abs(env.sim.x_hat()[2:12] - drop[2:12]).max() <= 5e-3
    assert len(targets) == 5
    _, info = env.reset(options={"target_speed": -0.1})
    assert info["target_speed"] == -0.1
    assert env.reset()[1]["target_speed"] != -0.1  # the option holds for one episode only


# ---------------------------------------------------------------------------- determinism
def test_same_seed_same_trajectory() -> None:
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.3, size=(150, 3)).astype(np.float32)
    env = make()
    first = rollout(env, actions, seed=7)
    second = rollout(env, actions, seed=7)
    assert same(first, second)
    opts = {"options": {"target_speed": 0.2}}
    third = rollout(env, actions, seed=7, **opts)
    fourth = rollout(env, actions, seed=7, **opts)
    assert same(third, fourth) and not same(first, third)
    assert not same(first, rollout(env, actions, seed=8))


def test_two_environments_in_one_process() -> None:
    rng = np.random.default_rng(1)
    actions = rng.uniform(-0.3, 0.3, size=(100, 3)).astype(np.float32)
    alone = rollout(make(), actions, seed=3)
    a, b = make(), make()
    out_a: list[Any] = list(a.reset(seed=3))
    b.reset(seed=4)
    for act in actions:
        out_a.append(a.step(act))
        b.step(-act)
    assert same(alone, out_a)


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_vector_env_matches_single_envs(mode: str) -> None:
    rng = np.random.default_rng(2)
    actions = rng.uniform(-0.3, 0.3, size=(60, 2, 3)).astype(np.float32)
    singles = [rollout(make(), actions[:, i], seed=20 + i) for i in range(2)]
    venv = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode=mode)
    try:
        obs, _ = venv.reset(seed=20)
        for i in range(2):
            assert np.array_equal(obs[i], singles[i][0])
        for k, act in enumerate(actions):
            obs, reward, terminated, truncated, _ = venv.step(act)
            for i in range(2):
                s_obs, s_rew, s_term, s_trunc, _ = singles[i][2 + k]
                assert np.array_equal(obs[i], s_obs)
                assert reward[i] == s_rew and terminated[i] == s_term
    finally:
        venv.close()


# ---------------------------------------------------------------------------- robustness
@pytest.mark.slow
@pytest.mark.parametrize("mode", ["residual", "torque", "speed"])
def test_random_actions(mode: str) -> None:
    """20 episodes of up to 1000 steps (40 strides in speed mode): no exception, finite
    observations in the box, and every episode truncated or ended by a fall or an
    unhealthy state, never by a simulator failure (bench/bench_random_actions.py runs 1000 seeds per
    mode and action distribution)."""
    steps = 40 if mode == "speed" else 1000
    env = gym.make(ENV_ID, control=mode, max_episode_steps=steps)
    env.action_space.seed(0)
    ends: Counter[str] = Counter()
    for episode in range(20):
        obs, _ = env.reset(seed=episode)
        for _ in range(steps):
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            assert np.all(np.isfinite(obs)) and obs in env.observation_space
            assert math.isfinite(reward)
            if terminated:
                assert info["termination"] in ("fall", "unhealthy"), info
                if info["termination"] == "fall":
                    assert info["fall_kind"] in FALL_KINDS
                    assert info["termination_detail"].split(":")[0] == info["fall_kind"]
                ends[info["termination"]] += 1
                break
            assert "termination" not in info
            if truncated:
                ends["truncated"] += 1
                break
    assert sum(ends.values()) == 20
    if mode == "torque":  # random torques without the paper's law do not hop
        assert ends["truncated"] == 0
    print(mode, dict(ends))


def test_simulator_failure_terminates(monkeypatch: pytest.MonkeyPatch) -> None:
    env = make()
    obs0, _ = env.reset(seed=0)

    def boom(code: Code) -> Event | None:
        raise SimulationError("MuJoCo instability at t=0.01 s (test)")

    # the fleet's core hands the env back at a health check, whose landing raises
    monkeypatch.setattr(env._fleet.sims, "run", lambda idx: np.full(len(idx), int(Code.HEALTH)))
    monkeypatch.setattr(env.sim, "finish", boom)
    obs, reward, terminated, truncated, info = env.step(np.zeros(3, np.float32))
    assert terminated and not truncated
    assert info["termination"] == "simulation_error" and "test" in info["termination_detail"]
    assert np.array_equal(obs, obs0) and reward == 0.0
    with pytest.warns(UserWarning, match="after the episode terminated"):
        again = env.step(np.zeros(3, np.float32))
    assert again[2] is True and again[4]["termination"] == "simulation_error"
    monkeypatch.undo()
    env.reset(seed=0)
    assert not env.step(np.zeros(3, np.float32))[2]


@pytest.mark.parametrize("bad", [(np.inf, -np.inf), (np.nan, 0.0), (2e3, 0.0)])
def test_non_finite_or_out_of_range_state_terminates(
    bad: tuple[float, float], monkeypatch: pytest.MonkeyPatch
) -> None:
    env = make()
    obs0, _ = env.reset(seed=0)
    sims = env._fleet.sims

    def stay(idx: np.ndarray) -> np.ndarray:  # the step reaches its end where it is
        sims.observe(idx)
        return np.zeros(len(idx), dtype=int)

    monkeypatch.setattr(sims, "run", stay)
    env.sim.data.qvel[3], env.sim.data.qvel[4] = bad
    obs, _, terminated, _, info = env.step(np.zeros(3, np.float32))
    assert terminated and np.all(np.isfinite(obs)) and obs in env.observation_space
    finite = bool(np.all(np.isfinite(bad)))
    assert info["termination"] == ("unhealthy" if finite else "simulation_error")
    if not finite:
        assert np.array_equal(obs, obs0)  # the last finite observation


def test_full_torques_end_unhealthy() -> None:
    """The torque limits at full scale throw the light foot round: the hinge-rate range ends
    the episode (long before the simulator's runaway fall), with a finite observation."""
    env = make(control="torque")
    env.reset(seed=0)
    for _ in range(200):
        obs, _, terminated, _, info = env.step(np.ones(3, np.float32))
        assert np.all(np.isfinite(obs)) and obs in env.observation_space
        if terminated:
            break
    assert terminated and info["termination"] == "unhealthy"
    assert info["termination_detail"].startswith("hinge rate")


def test_torque_scale_beyond_the_limits_is_refused() -> None:
    with pytest.raises(ValueError, match="exceeds the motors' torque limits"):
        make(control="torque", torque_scale=(501.0, 1.0, 1.0))


def test_a_fall_of_the_simulator_terminates() -> None:
    """v_d stepped from 0 to 0.65 m/s (the speed loop overshoots; see the schedule task's
    range): the leg collapses inside a stride, which the simulator reports as a fall."""
    env = make(control="speed", target_speed=0.0)
    env.reset(seed=0)
    for _ in range(40):
        _, reward, terminated, _, info = env.step(np.array([0.65], np.float32))
        if terminated:
            break
    assert terminated and info["termination"] == "fall"
    assert info["fall_kind"] in FALL_KINDS
    assert info["termination_detail"].startswith(f"{info['fall_kind']}: ")
    assert info["reward_survive"] == info["reward_track"] == 0.0


# ---------------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    ("action", "match"),
    [
        (np.array([np.nan, 0, 0]), "non-finite"),
        (np.array([0, np.inf, 0]), "non-finite"),
        (np.zeros(2), r"shape \(2,\)"),
        (np.zeros((3, 1)), r"shape \(3, 1\)"),
        ("abc", "not an array of numbers"),
    ],
)
def test_bad_actions_raise(action: Any, match: str) -> None:
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)


def test_bad_speed_action_raises() -> None:
    env = make(control="speed")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="non-finite"):
        env.step(np.array([np.nan]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"control": "pid"}, "control='pid': choose one of residual, torque, speed"),
        ({"target_speed": 0.9}, "outside the supported speed range"),
        ({"target_speed": (-0.7, 0.0)}, "outside the supported speed range"),
        ({"target_speed": (0.3, 0.1)}, "low <= high"),
        ({"target_speed": "fast"}, "must be a speed in m/s"),
        ({"control_dt": 0.00015}, "multiple of the model's time step"),
        ({"control_dt": 0.0}, "multiple of the model's time step"),
        ({"gains": {"Q": 1.0}}, "unknown gain"),
        ({"render_mode": "ascii"}, "render_mode='ascii'"),
        ({"task": "walk"}, "task='walk': choose one of track, schedule, push, terrain"),
        ({"width": 0}, "width=0 must be an integer in 1..8192 pixels"),
        ({"healthy_reward": -1.0}, "healthy_reward=-1.0 must be a finite, non-negative"),
        ({"control": "speed", "torque_scale": "x"}, "torque_scale='x' must be one or three"),
        ({"torque_scale": -1.0}, "torque_scale"),
        ({"xml_file": "/nonexistent.xml"}, "xml_file='/nonexistent.xml' is not a file"),
    ],
)
def test_bad_construction_fails_clearly(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        HopperEnv(**kwargs)


def test_bad_reset_options_fail_clearly() -> None:
    env = make()
    with pytest.raises(ValueError, match="outside the supported speed range"):
        env.reset(options={"target_speed": -1.0})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"speed": 0.1})


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"gains": {"P": -1}}, "nonphysical P=-1"),
        ({"gains": {"Q": 1.0}}, "unknown gain(s) ['Q']"),
        ({"orbits_file": "/nonexistent.json"}, "orbits_file='/nonexistent.json' does not exist"),
        ({"reset_noise_scale": 1e6}, "reset_noise_scale=1000000.0 must be at most 1"),
    ],
)
def test_env_refuses_what_the_command_line_refuses(kwargs: dict[str, Any], needle: str) -> None:
    """Issue 23, findings 11 and 12: one-line ValueErrors, never a silent fallback."""
    with pytest.raises(ValueError) as exc:
        HopperEnv(**kwargs)
    assert needle in str(exc.value) and "\n" not in str(exc.value)


#: Hostile constructor arguments: strings for numbers, None, negative, NaN, inf, an int beyond
#: the largest float, bools, wrong types. Each is a one-line ValueError naming the argument.
HOSTILE_ENV_ARGS: list[tuple[str, Any]] = [
    ("target_speed", 10**400),
    ("target_speed", True),
    ("target_speed", "0.1"),
    ("target_speed", (0.1, "x")),
    ("target_speed", (0.1, 0.2, 0.3)),
    ("target_speed", {"low": 0.1}),
    ("control", None),
    ("control", ["speed"]),
    ("task", 0),
    ("control_dt", "0.01"),
    ("control_dt", None),
    ("control_dt", 10**400),
    ("control_dt", float("inf")),
    ("control_dt", True),
    ("control_dt", 1e9),
    ("control_dt", 1j),
    ("xml_file", 1),
    ("xml_file", b"hopper.xml"),
    ("xml_file", ""),
    ("reset_noise_scale", "0.1"),
    ("reset_noise_scale", None),
    ("reset_noise_scale", 10**400),
    ("reset_noise_scale", float("nan")),
    ("reset_noise_scale", True),
    ("width", 1.5),
    ("width", "480"),
    ("width", True),
    ("width", 10**400),
    ("height", 10**9),
    ("height", None),
    ("camera", float("nan")),
    ("camera", [0]),
    ("camera", True),
    ("gains", 1),
    ("gains", [1, 2]),
    ("gains", {"P": 10**400}),
    ("torque_scale", "1"),
    ("torque_scale", True),
    ("torque_scale", 10**400),
    ("torque_scale", [1.0, 2.0, "x"]),
    ("normalize_action", "yes"),
    ("scale_observation", 2),
    ("scale_observation", None),
    ("exclude_current_positions_from_observation", "no"),
    ("healthy_reward", 10**400),
    ("healthy_reward", True),
    ("track_weight", None),
    ("ctrl_cost_weight", 1j),
    ("orbits_file", 1),
    ("orbits_file", float("nan")),
]


@pytest.mark.parametrize(("name", "value"), HOSTILE_ENV_ARGS)
def test_a_hostile_env_argument_is_a_one_line_value_error_naming_it(name: str, value: Any) -> None:
    """Issue 23, finding 12: no AttributeError, OverflowError or TypeError from inside."""
    with pytest.raises(ValueError) as exc:
        HopperEnv(**{name: value})
    message = str(exc.value)
    assert "\n" not in message and message.startswith((f"{name}=", "gains: ")), message


def test_env_refuses_a_complex_or_overflowing_action() -> None:
    env = HopperEnv()
    env.reset(seed=0)
    shape = env.action_space.shape
    assert shape is not None
    for action in (np.zeros(shape, dtype=complex), [10**400] * shape[0]):
        with pytest.raises(ValueError, match="complex|not an array of numbers|non-finite"):
            env.step(action)
    env.close()
