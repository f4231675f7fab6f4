"""``contact="ideal"``: the env on the rigid-contact engine (:mod:`mjhop.sim.rigid`)."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pytest
from envs import make

from mjhop.params import CASES
from mjhop.sim import FALL_KINDS
from mjhop.sim.rigid import RIGID_DT, RigidSimulator


def test_a_bad_contact_is_one_line() -> None:
    for bad in ("rigid", "", None, 1):
        with pytest.raises(ValueError, match=r"^contact=.*: choose one of soft, ideal$"):
            make(contact=bad)


def test_the_default_is_soft_contact() -> None:
    env = make()
    assert env.config.contact == "soft" and not isinstance(env.sim, RigidSimulator)
    rigid = make(contact="ideal")
    assert isinstance(rigid.sim, RigidSimulator) and rigid.sim.dt == RIGID_DT


@pytest.mark.parametrize("name", sorted(CASES))
def test_the_nominal_gait_runs_at_v_d(name: str) -> None:
    """The zero action (the paper's controller) from the gait table: 2000 env steps (20 s, over
    70 strides) without a termination, and the last strides' speed at v_d: the rigid orbit
    (K_v constant, sigma = 0) has speed v_d exactly, and the start on the soft orbit converges
    to it (|mu| up to 0.91); measured within 7.5e-6 m/s after 20 s at A, B, C; asserted 1e-3
    (130x)."""
    v_d = CASES[name].v_d
    env = make(contact="ideal", target_speed=v_d, max_episode_steps=2000)
    env.reset(seed=0)
    speeds = []
    for _ in range(2000):
        _, _, terminated, truncated, info = env.step(np.zeros(3, np.float32))
        assert not terminated, info.get("termination_detail")
        if "stride" in info:
            speeds.append(info["stride"]["speed"])
    assert len(speeds) > 70
    assert max(abs(v - v_d) for v in speeds[-3:]) < 1e-3


def _rollout(env: Any, actions: np.ndarray) -> list[tuple[np.ndarray, float, bool]]:
    out = []
    for a in actions:
        obs, reward, terminated, _, _ = env.step(a)
        out.append((obs, float(reward), terminated))
        if terminated:
            break
    return out


def test_the_rigid_env_is_deterministic_and_copies_replay() -> None:
    """Same seed and actions: the same observations, bit for bit; a deep copy made mid-episode
    (mid-stance and mid-flight alike) continues as the original does."""
    actions = np.random.default_rng(3).uniform(-0.3, 0.3, (120, 3)).astype(np.float32)
    runs = []
    for _ in range(2):
        env = make(contact="ideal", task="push", target_speed=0.2)
        env.reset(seed=7)
        runs.append(_rollout(env, actions))
    assert len(runs[0]) == len(runs[1]) > 50
    for (o1, r1, t1), (o2, r2, t2) in zip(*runs, strict=True):
        np.testing.assert_array_equal(o1, o2)
        assert (r1, t1) == (r2, t2)
    env = make(contact="ideal", target_speed=0.2)
    env.reset(seed=7)
    _rollout(env, actions[:13])
    phases = set()
    for k in range(6):
        twin = copy.deepcopy(env)
        phases.add(int(env.sim.ev.phase))
        tail = actions[13 + 5 * k : 13 + 5 * k + 20]
        for (o1, r1, _), (o2, r2, _) in zip(_rollout(env, tail[:5]), _rollout(twin, tail[:5])):
            np.testing.assert_array_equal(o1, o2)
            assert r1 == r2
    assert phases == {0, 1}


def test_a_stance_that_needs_more_friction_ends_as_a_slip() -> None:
    """Full ankle torque on top of the law (residual box at its edge, 40 N m) drives the foot
    forward in stance: the pinned tiptoe would need |lambda_x| / lambda_z above the MJCF's 1.5."""
    env = make(contact="ideal", target_speed=CASES["A"].v_d)
    env.reset(seed=0)
    for _ in range(300):
        _, reward, terminated, _, info = env.step(np.array([1.0, 0.0, 0.0], np.float32))
        if terminated:
            break
    assert terminated
    assert (info["termination"], info["fall_kind"]) == ("fall", "slip")
    assert "friction 1.5" in info["termination_detail"]
    ratio = float(info["termination_detail"].split("lambda_z = ")[1].split()[0])
    assert ratio > env.sim.friction


def test_speed_mode_strides_on_rigid_contact() -> None:
    env = make(contact="ideal", control="speed", target_speed=0.3)
    env.reset(seed=1)
    for v in (0.3, 0.35, 0.3, 0.25, 0.3):
        _, _, terminated, _, info = env.step(np.array([v], np.float32))
        assert not terminated
        assert info["stride"]["v_d"] == pytest.approx(v, abs=1e-6)


@pytest.mark.parametrize("control", ["torque", "residual"])
def test_bang_actions_end_in_physical_falls_and_print_nothing(control: str, capfd: Any) -> None:
    """Corners of the action box at random, on the push task: every episode ends as a fall of
    the simulator's kinds (measured: runaway in torque mode, slip in residual mode), never as a
    simulation error, and MuJoCo writes nothing to the terminal."""
    env = make(contact="ideal", control=control, task="push")
    rng = np.random.default_rng(0)
    kinds = set()
    for seed in range(4):
        env.reset(seed=seed)
        for _ in range(400):
            action = rng.choice([-1.0, 1.0], size=3).astype(np.float32)
            _, _, terminated, _, info = env.step(action)
            if terminated:
                assert info["termination"] != "simulation_error", info["termination_detail"]
                kinds.add(info.get("fall_kind"))
                break
    assert kinds and kinds <= set(FALL_KINDS)
    out, err = capfd.readouterr()
    assert err == "" and out == ""
