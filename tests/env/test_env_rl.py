"""``mjhop/Hopper-v0`` as an RL benchmark: reward bound, healthy ranges against the gait,
observation scales, tasks, the normalized speed action, check_env with render checks."""

from __future__ import annotations

import json
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from envs import ENV_ID, MODES, make
from gymnasium.utils.env_checker import check_env

from mjhop.env import SPEED_ACTION_BOUND, TASKS, HopperEnv, Termination
from mjhop.env import hopper as hopper_module
from mjhop.env.observation import GAIT_SCALES
from mjhop.env.rewards import TRACK_MARGIN, tolerance
from mjhop.env.tasks import GROUND_RANGE, MAX_TARGET_STEP, PUSH_DELAY, SCHEDULE_RANGE
from mjhop.env.termination import (
    COM_HEIGHT_RANGE,
    MAX_JOINT_RATE,
    MIN_HIP_HEIGHT,
    THIGH_ATTITUDE_RANGE,
)
from mjhop.gait import ORBITS_JSON, GaitTable
from mjhop.sim import Event, Simulator


def zero(env: HopperEnv) -> np.ndarray:
    if env.control == "speed":
        return np.array([env.target_speed], np.float32)
    return np.zeros(3, np.float32)


@pytest.fixture(scope="module")
def gait_envelope() -> dict[str, tuple[float, float]]:
    """Range of the healthy-range quantities and of the observation over every MuJoCo step of
    two strides on every fifth orbit of the packaged gait table (and its ends)."""
    table = GaitTable.from_json(json.loads(ORBITS_JSON.read_text()))
    picks = sorted({*range(0, len(table.v_d), 5), len(table.v_d) - 1})
    rows: dict[str, list[float]] = {k: [] for k in ("rate", "hip", "com", "thigh")}
    obs: list[np.ndarray] = []
    for i in picks:
        sim = Simulator(v_d=float(table.v_d[i]))
        sim.reset(table.x_hat[i])
        D = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_SITE, "D")
        n = 0
        while n < 2:
            n += sim.step() is Event.LIFTOFF
            d = sim.data
            rows["rate"].append(float(np.abs(d.qvel[2:]).max()))
            rows["hip"].append(float(d.site_xpos[D, 2]))
            rows["com"].append(float(d.subtree_com[1, 2]))
            rows["thigh"].append(float(d.qpos[2] + d.qpos[3] + d.qpos[4]))
            obs.append(np.r_[d.qpos[1:], d.qvel, sim.phase, sim.K_v, table.v_d[i]])
    out = {k: (min(v), max(v)) for k, v in rows.items()}
    o = np.array(obs)
    out.update({f"obs{j}": (float(o[:, j].min()), float(o[:, j].max())) for j in range(14)})
    return out


# ---------------------------------------------------------------------------- reward
def test_tolerance_is_the_long_tail_shape() -> None:
    """dm_control's long_tail sigmoid with value 0.5 at the margin: 1 / ((e/m)^2 + 1)."""
    e = np.linspace(-1.3, 1.3, 261)
    values = np.array([tolerance(float(x)) for x in e])
    assert tolerance(0.0) == 1.0 and tolerance(TRACK_MARGIN) == 0.5
    assert np.all(values > 0) and np.all(values <= 1)
    assert np.all(np.diff(values[e >= 0]) < 0)  # a slope everywhere in the range


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("mode", MODES)
def test_reward_stays_in_its_bound_under_random_actions(task: str, mode: str) -> None:
    """A short version of bench/bench_rl_reward.py: 600 random-action steps (60 strides in
    speed mode) per task and mode, every reward inside the documented bound, the terms adding
    up to it."""
    env = gym.make(ENV_ID, control=mode, task=task)
    inner = env.unwrapped
    assert isinstance(inner, HopperEnv)
    low, high = inner.weights.bounds()
    env.action_space.seed(1)
    env.reset(seed=1)
    for _ in range(60 if mode == "speed" else 600):
        _, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert low <= float(reward) <= high, info
        terms = info["reward_track"] + info["reward_survive"] + info["reward_ctrl"]
        assert reward == terms
        if terminated or truncated:
            assert info.get("termination") in (None, "fall", "unhealthy"), info
            env.reset()


def test_tracking_dominates_survival_on_the_gait() -> None:
    """The zero action on the gait: tracking earns about 1 per step, survival a tenth of it;
    the trailing-window speed matches the stride speeds."""
    env = make(target_speed=0.3)
    env.reset(seed=0)
    track, survive, strides, window = [], [], [], []
    for _ in range(300):
        _, _, terminated, _, info = env.step(zero(env))
        assert not terminated
        track.append(info["reward_track"])
        survive.append(info["reward_survive"])
        window.append(info["x_velocity"])
        if "stride" in info:
            strides.append(info["stride"]["speed"])
    assert np.mean(track) > 0.99 and np.mean(survive) == pytest.approx(0.1)
    # window 0.27 s, period 0.27-0.28 s: measured 3.4e-3 m/s (0.011 at 0.6 m/s, period 0.25 s)
    assert np.max(np.abs(np.array(window[30:]) - np.mean(strides))) < 0.02


# ---------------------------------------------------------------------------- termination
def test_healthy_ranges_hold_the_gait_with_their_margins(
    gait_envelope: dict[str, tuple[float, float]],
) -> None:
    """The documented margins, checked against the gait envelope recomputed here."""
    env = gait_envelope
    assert MAX_JOINT_RATE >= 2 * env["rate"][1]
    assert env["hip"][0] - MIN_HIP_HEIGHT >= 0.2
    assert env["com"][0] - COM_HEIGHT_RANGE[0] >= 0.2
    assert COM_HEIGHT_RANGE[1] - env["com"][1] >= 0.2
    assert env["thigh"][0] - THIGH_ATTITUDE_RANGE[0] >= 0.3
    assert THIGH_ATTITUDE_RANGE[1] - env["thigh"][1] >= 0.3


@pytest.mark.parametrize("target", [-0.65, 0.0, 0.65])
def test_the_paper_controller_is_healthy_at_every_supported_speed(target: float) -> None:
    env = make(target_speed=target)
    env.reset(seed=0)
    for _ in range(500):
        assert not env.step(zero(env))[2]


def test_termination_type() -> None:
    t = Termination("unhealthy", "hip height 0.5 m below 0.75")
    assert t.info() == {"termination": "unhealthy", "termination_detail": t.detail}
    with pytest.raises(ValueError, match="termination kind 'oops'"):
        Termination("oops", "")


# ---------------------------------------------------------------------------- observation
def test_observation_scales_cover_the_gait(gait_envelope: dict[str, tuple[float, float]]) -> None:
    """On the gait every scaled entry lies in [-1.1, 1.1] (the table is the rounded envelope),
    and each entry's gait range spans at least 80 % of [-1, 1]."""
    for j, (c, s) in enumerate(GAIT_SCALES):
        lo, hi = gait_envelope[f"obs{j}"]
        assert -1.1 <= (lo - c) / s and (hi - c) / s <= 1.1, j
        if j != 13:  # the target: only the picked speeds
            assert (hi - lo) / (2 * s) >= 0.8, j


def test_scaled_observation_is_the_affine_map_of_the_raw_one() -> None:
    raw, scaled = make(), make(scale_observation=True)
    o_raw, _ = raw.reset(seed=5)
    o_s, _ = scaled.reset(seed=5)
    c, s = np.array(GAIT_SCALES).T
    assert np.array_equal(o_s, (o_raw - c) / s)
    for _ in range(20):
        o_raw = raw.step(np.full(3, 0.1, np.float32))[0]
        o_s = scaled.step(np.full(3, 0.1, np.float32))[0]
    assert np.array_equal(o_s, (o_raw - c) / s)
    assert o_s in scaled.observation_space


# ---------------------------------------------------------------------------- actions
def test_normalized_speed_action_maps_onto_the_supported_range() -> None:
    env = make(control="speed", normalize_action=True, target_speed=0.2)
    assert env.action_space.low[0] == -1 and env.action_space.high[0] == 1
    env.reset(seed=0)
    info = env.step(np.array([0.5], np.float32))[4]
    assert info["v_d"] == 0.5 * SPEED_ACTION_BOUND
    with pytest.raises(ValueError, match="normalize_action=True applies to control='speed'"):
        make(normalize_action=True)


# ---------------------------------------------------------------------------- tasks
def test_schedule_moves_the_target_at_lift_offs_only() -> None:
    env = make(task="schedule")
    _, info = env.reset(seed=3)
    lo, hi = SCHEDULE_RANGE
    target, changes = info["target_speed"], 0
    for _ in range(1000):
        _, _, terminated, _, info = env.step(zero(env))
        assert not terminated
        if info["target_speed"] != target:
            changes += 1
            assert "stride" in info  # a lift-off in this step
            assert abs(info["target_speed"] - target) <= MAX_TARGET_STEP
            assert lo <= info["target_speed"] <= hi
            assert env.sim.v_d == info["target_speed"]
            target = info["target_speed"]
    assert changes >= 1  # 37 strides at probability 0.1


def test_push_changes_the_motion_after_its_delay_only() -> None:
    """The same seed on track and push: identical until the first push, then apart."""
    a, b = make(task="push", target_speed=0.2), make(task="track", target_speed=0.2)
    oa, _ = a.reset(seed=7)
    ob, _ = b.reset(seed=7)
    first = a.task.next_time
    assert first >= PUSH_DELAY
    while a.sim.time < first - 0.02:
        oa = a.step(zero(a))[0]
        ob = b.step(zero(b))[0]
        assert np.array_equal(oa, ob)
    for _ in range(5):
        oa = a.step(zero(a))[0]
        ob = b.step(zero(b))[0]
    assert not np.array_equal(oa, ob)
    assert a.task.next_time > first  # the next push is scheduled


def test_terrain_steps_the_ground_at_lift_offs() -> None:
    env = make(task="terrain", target_speed=0.1)
    env.reset(seed=2)
    heights = {0.0}
    for _ in range(500):
        _, _, terminated, _, info = env.step(zero(env))
        h = env.sim.ground_height
        if h not in heights:
            assert "stride" in info
            heights.add(h)
        if terminated:
            break
    assert len(heights) > 1
    assert all(GROUND_RANGE[0] <= h <= GROUND_RANGE[1] for h in heights)
    env.reset(seed=2)
    assert env.sim.ground_height == 0.0


@pytest.mark.parametrize("task", TASKS)
def test_same_seed_same_episode(task: str) -> None:
    runs = []
    for _ in range(2):
        env = make(task=task)
        obs = [env.reset(seed=11)[0]]
        rng = np.random.default_rng(0)
        for _ in range(150):
            obs.append(env.step(rng.uniform(-0.5, 0.5, 3).astype(np.float32))[0])
        runs.append(np.array(obs))
    assert np.array_equal(runs[0], runs[1])


# ---------------------------------------------------------------------------- checkers
@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("mode", MODES)
def test_check_env_with_render_checks(task: str, mode: str) -> None:
    kw = {"normalize_action": True} if mode == "speed" else {}
    env = make(control=mode, task=task, **kw)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    assert [str(w.message) for w in caught] == []
    env.close()


def test_check_env_passes_without_a_display(monkeypatch: pytest.MonkeyPatch) -> None:
    """No display: "human" is left out of render_modes, so check_env's render checks (which
    make the env in every listed mode) pass; asking for "human" fails clearly."""
    monkeypatch.setattr(hopper_module, "display_available", lambda: False)
    env = make()
    assert env.metadata["render_modes"] == ["rgb_array", "depth_array"]
    check_env(env)
    with pytest.raises(RuntimeError, match="needs a display"):
        make(render_mode="human")


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("mode", MODES)
def test_stable_baselines3_check_env(mode: str, task: str) -> None:
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    kw = {"normalize_action": True} if mode == "speed" else {}
    env = make(control=mode, task=task, **kw)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_checker.check_env(env)
    assert [str(w.message) for w in caught] == []


def test_speed_mode_rewards_a_stride_against_the_target_it_ran_under() -> None:
    """``schedule`` in speed mode, the paper's v_d = target: at the lift-off that ends a stride
    the task may move the target (the observation and info then show the new one), but the
    stride is rewarded against the target it ran under, in the single and the vector env."""
    env = make(control="speed", task="schedule")
    _, info = env.reset(seed=3)
    moved = 0
    for _ in range(120):
        before = info["target_speed"]
        _, reward, terminated, _, info = env.step(np.array([before], np.float32))
        assert not terminated, info
        moved += info["target_speed"] != before
        assert info["reward_track"] == tolerance(info["stride"]["speed"] - before)
    assert moved >= 3  # the check covered strides whose target moved
    vec = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                       control="speed", task="schedule")  # fmt: skip
    _, infos = vec.reset(seed=3)
    for _ in range(60):
        before = infos["target_speed"].copy()
        _, _, _, _, infos = vec.step(before.astype(np.float32)[:, None])
        want = [tolerance(v - t) for v, t in zip(infos["x_velocity"], before)]
        assert infos["reward_track"].tolist() == want
