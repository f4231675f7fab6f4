"""``robustness --feedback``: the robustness report of the stride feedback's closed loop.

A feedback that does nothing (K = 0, u* = the paper's gains) gives the open loop's trials,
terrain episodes and linear stride map bit for bit; the shipped feedback changes them; the
closed loop's linear GSN agrees with the brute-force response of the nonlinear closed loop (the
same check as the open loop's in test_robustness_gsn.py); a bad file is a one-line error.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from margins import assert_within

from mjhop.analysis.cli import main
from mjhop.analysis.maps.reference import ReferenceMap
from mjhop.analysis.robustness import disturbances as rb
from mjhop.analysis.robustness import gsn
from mjhop.analysis.robustness.mfpt import episode
from mjhop.feedback import StrideFeedback, load_feedback
from mjhop.params import Gains, asset
from mjhop.sim import Simulator

FEEDBACK = asset("feedback.json")


def zero_like(fb: StrideFeedback) -> StrideFeedback:
    """The law with K = 0 at the same nodes and orbits, u* = the paper's gains."""
    return StrideFeedback.zero(fb.inputs, fb.nodes, fb.x_star, Gains(), fb.du_max)


@pytest.fixture(scope="module")
def shipped() -> StrideFeedback:
    return load_feedback(FEEDBACK)


@pytest.fixture(scope="module")
def gait_b() -> rb.Gait:
    return rb.mujoco_gait(Gains(), 0.0)


def _strides(trial: rb.Trial) -> bytes:
    return np.array([[r.period, r.speed, r.toe_apex] for r in trial.strides]).tobytes()


@pytest.mark.parametrize(("step", "push"), [(0.01, 0.0), (0.0, -5.0)])
def test_zero_feedback_trials_are_the_open_loop_bit_for_bit(
    gait_b: rb.Gait, shipped: StrideFeedback, step: float, push: float
) -> None:
    closed = rb.Gait(gait_b.gains, gait_b.v_d, gait_b.x_hat, gait_b.period, zero_like(shipped))
    a = rb.run_trial(gait_b, step=step, push=push, strides=12)
    b = rb.run_trial(closed, step=step, push=push, strides=12)
    assert len(a.strides) == 12 and _strides(a) == _strides(b) and b.saturated == 0


def test_zero_feedback_terrain_episode_is_the_open_loop(
    gait_b: rb.Gait, shipped: StrideFeedback
) -> None:
    closed = rb.Gait(gait_b.gains, gait_b.v_d, gait_b.x_hat, gait_b.period, zero_like(shipped))
    ends = [episode(g, 0.015, np.random.default_rng(3), 30) for g in (gait_b, closed)]
    assert ends[0] == ends[1]


def test_closed_loop_gait_is_a_fixed_point_and_differs_from_the_open_loop(
    gait_b: rb.Gait, shipped: StrideFeedback
) -> None:
    """The closed loop's x* (Newton on the simulator's feedback) maps to itself to Newton's
    tolerance (1e-9, modulo x_A), and a push is answered differently from the open loop."""
    closed = rb.mujoco_gait(Gains(), 0.0, shipped)
    sim = Simulator(Gains(), 0.0)
    sim.feedback = shipped
    x_next, _ = sim.stride_map(closed.x_hat)
    residual = np.abs((x_next - closed.x_hat)[1:]).max()
    assert_within(residual, 1e-9, "closed-loop x*: |P_cl(x*) - x*| modulo x_A")
    a = rb.run_trial(gait_b, push=5.0, strides=10)
    b = rb.run_trial(closed, push=5.0, strides=10)
    speeds = [np.array([r.speed for r in t.strides]) for t in (a, b)]
    assert np.abs(speeds[0] - speeds[1]).max() > 1e-3  # m/s: the feedback acts


@pytest.mark.slow
def test_zero_feedback_linear_stride_map_is_the_open_loop(shipped: StrideFeedback) -> None:
    model = ReferenceMap.load(0.0)
    orbit = gsn.reference_orbit(0.0, model)
    a = gsn.linear_stride_map(model, orbit)
    b = gsn.linear_stride_map(model, orbit, zero_like(shipped))
    for name in ("A", "C", "b_step", "d_step"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
    for kind in gsn.DISTURBANCES:
        assert a.b0[kind].tobytes() == b.b0[kind].tobytes()


# Brute-force sizes: the closed loop's responses are more nonlinear than the open loop's (its
# gains are large): the push's central-difference error measured 2.9e-4, 2.6e-5 and 2.9e-6
# relative at 0.1, 0.03 and 0.01 N s (scaling as size^2, the cubic term), so 0.01 N s; the
# step's at 0.01 mm as the open loop's check.
@pytest.mark.slow
@pytest.mark.parametrize(("disturbance", "size"), [("step", 1e-5), ("push", 0.01)])
def test_closed_loop_gsn_matches_brute_force(
    shipped: StrideFeedback, disturbance: str, size: float
) -> None:
    """The closed loop's linear response (A - B K, central-difference inputs through the
    corrected strides) against the nonlinear closed loop iterated after +-size, at case A
    (v_d = +0.5 m/s). Tolerance as the open loop's check (test_robustness_gsn.py: 3e-4
    relative to the GSN); measured here 9.9e-7 (step) and 2.9e-6 (push): margins 300x and
    100x."""
    model = ReferenceMap.load(0.5)
    orbit = gsn.reference_orbit(0.5, model, shipped)
    lin = gsn.linear_stride_map(model, orbit, shipped)
    strides = 15  # the closed loop's slowest |mu| about 0.3: 0.3^15 = 1.4e-8
    brute = gsn.brute_force_response(model, orbit, disturbance, size, strides, shipped)
    linear = lin.response(disturbance, strides)
    rel = np.linalg.norm(brute - linear, axis=0) / np.linalg.norm(linear, axis=0)
    for name, r in zip(gsn.INDICATORS, rel, strict=True):
        assert_within(r, 3e-4, f"closed loop {disturbance} {name}: |brute - linear| / GSN")
    open_loop = gsn.linear_stride_map(model, gsn.reference_orbit(0.5, model))
    assert not np.allclose(lin.gsn(disturbance), open_loop.gsn(disturbance), rtol=0.05)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--feedback", "MISSING"], "cannot read feedback file"),
        (["--feedback", "BAD"], "missing key(s)"),
        (["--speed", "0.7", "--feedback", str(FEEDBACK)], "outside the feedback's nodes"),
    ],
)
def test_robustness_bad_feedback_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], needle: str
) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"kind": "mjhop.feedback"}))
    args = [str(bad) if a == "BAD" else str(tmp_path / "none.json") if a == "MISSING" else a
            for a in args]  # fmt: skip
    assert main(["robustness", "--only", "gsn", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1
