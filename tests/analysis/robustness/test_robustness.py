"""mjhop.analysis.robustness.disturbances and mjhop.analysis.robustness.step_response: the
disturbed MuJoCo runs and their metrics."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from margins import assert_within

from mjhop.analysis.cli import main
from mjhop.analysis.maps.reference import dynamics as dy
from mjhop.analysis.robustness import disturbances as rb
from mjhop.analysis.robustness.step_response import SETTLE_TOL, settling_stride
from mjhop.params import Gains
from mjhop.sim import TOUCHDOWN_TARGET, Event, Simulator, StrideRecord


@pytest.fixture(scope="module")
def gait_a() -> rb.Gait:
    return rb.mujoco_gait(Gains(), 0.5)


@pytest.mark.parametrize("h", [-0.01, 0.005])
def test_step_touchdown_lands_on_the_new_ground(gait_a: rb.Gait, h: float) -> None:
    """The step set at the CoM apex moves the guard: the touchdown is located at z_A = h
    (the simulator's event tolerance: the landing step aims TOUCHDOWN_TARGET below it)."""
    sim = rb.disturbed(gait_a, step=h)
    assert sim.ground_height == h
    assert sim.advance(sim.time + 1.0) is Event.TOUCHDOWN
    assert_within(abs(sim.data.qpos[1] - (h + TOUCHDOWN_TARGET)), -TOUCHDOWN_TARGET, "z_A - h")


def test_a_step_above_the_tiptoe_trips(gait_a: rb.Gait) -> None:
    trial = rb.run_trial(gait_a, step=0.5)
    assert trial.strides == [] and trial.fall is not None and "tripped" in trial.fall
    assert not rb.returned(trial, gait_a)


def test_the_undisturbed_gait_returns(gait_a: rb.Gait) -> None:
    assert rb.returned(rb.run_trial(gait_a), gait_a)


@pytest.mark.slow
def test_basin_is_deterministic_under_a_seed(gait_a: rb.Gait) -> None:
    """Same seed: the same starts and the same runs bit for bit, in one process or two;
    another seed: other starts."""
    one = rb.basin(gait_a, samples=3, scale=0.05, seed=7, workers=1)
    two = rb.basin(gait_a, samples=3, scale=0.05, seed=7, workers=2)
    assert one == two
    a = rb.basin_starts(gait_a, 3, 0.05, 7)
    assert a.tobytes() == rb.basin_starts(gait_a, 3, 0.05, 7).tobytes()
    assert not np.array_equal(a, rb.basin_starts(gait_a, 3, 0.05, 8))
    # only the angles, the joint rates and K_v are perturbed
    moved = np.flatnonzero(np.any(a != gait_a.x_hat, axis=0))
    assert tuple(moved) == tuple(sorted(rb.ANGLES_KV + rb.RATES))


@pytest.mark.slow
def test_gsn_check_in_mujoco_agrees_with_the_reference(gait_a: rb.Gait) -> None:
    """MuJoCo's measured indicator responses against the reference model's linear ones: a
    model comparison, not round-off (measured worst 0.036, the step's speed; the multipliers of
    the two models differ by up to 0.0064 at case A)."""
    doc = rb.gsn_report(gait_a)
    for name in ("step", "push"):
        for ind, rel in doc[name]["check"]["relative_difference"].items():
            assert_within(rel, 0.1, f"{name} {ind}: MuJoCo vs reference linear")


def test_largest_bisects_to_the_edge() -> None:
    edge = 0.3137
    res = rb.largest(lambda w: None if w <= edge else "too big", 1.0, 1e-3)
    assert res["value"] <= edge < res["first_failure"] <= res["value"] + 1e-3
    assert res["failure"] == "too big"
    assert rb.largest(lambda w: None, 1.0, 1e-3)["first_failure"] is None


def test_settling_stride() -> None:
    assert settling_stride([0.0, 0.3, 0.52, 0.498, 0.501], 0.5, 0.5) == 3
    assert settling_stride([0.5, 0.5], 0.5, 0.5) == 0
    assert settling_stride([0.5, 0.4], 0.5, 0.5) is None


def _exit_code(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse's errors
        return int(exc.code or 0)


@pytest.mark.parametrize(
    ("argv", "needle", "code"),
    [
        (["--only", "gsn,wrong"], "wrong", 2),
        (["--samples", "0", "--only", "basin"], "--samples 0", 2),
        (["--scale", "nan", "--only", "basin"], "nan", 2),
        (["--png", "x.bmp3"], "x.bmp3", 1),
    ],
)
def test_robustness_bad_input_is_one_line(
    argv: list[str], needle: str, code: int, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _exit_code(["robustness", *argv]) == code
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err


def test_basin_rates_carry_the_stated_kinetic_energy(gait_a: rb.Gait) -> None:
    """The rate perturbations' kinetic energy 1/2 dqdot^T H dqdot averages scale^2 dK: over
    2000 samples, chi-square with 4 x 2000 degrees of freedom, relative spread sqrt(2/8000) =
    1.6 %; 8 % is five sigma."""
    scale, n = 0.05, 2000
    starts = rb.basin_starts(gait_a, n, scale, 1)
    _, dK = rb.envelope(gait_a)
    rc = dy.RodChain.from_params(Simulator(gait_a.gains, gait_a.v_d).params)
    idx = np.array(rb.RATES)
    H = dy.mass_matrix(rc, gait_a.x_hat[:6])[np.ix_(idx - 6, idx - 6)]
    d = starts[:, idx] - gait_a.x_hat[idx]
    energy = 0.5 * np.einsum("ni,ij,nj->n", d, H, d)
    assert_within(abs(energy.mean() / (scale**2 * dK) - 1), 0.08, "mean energy / scale^2 dK - 1")
    assert math.isfinite(dK) and dK > 0


@pytest.mark.slow
def test_step_response_takes_a_gains_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``step-response --gains FILE``: the defaults and the file's set, side by side; each
    segment's settling stride is where its speeds stay within 1 % of the step."""
    path = tmp_path / "stiff_loop.json"
    Gains().with_(P_sigma=0.15).write(path)
    assert main(["step-response", "--gains", str(path), "--label", "stiff_loop", "--json"]) == 0
    docs = json.loads(capsys.readouterr().out)
    assert list(docs) == ["default", "stiff_loop"]
    assert docs["stiff_loop"]["gains"]["P_sigma"] == 0.15
    for doc in docs.values():
        for seg in doc["gait"]["segments"]:
            k = seg["settling_strides"]
            assert k is not None
            tol = SETTLE_TOL * abs(seg["v_to"] - seg["v_from"])
            assert all(abs(v - seg["v_to"]) <= tol for v in seg["speeds"][k:])
            assert abs(seg["speeds"][k - 1] - seg["v_to"]) > tol
    assert docs["default"]["gait"] != docs["stiff_loop"]["gait"]


def _records(periods: list[float], speeds: list[float]) -> list[StrideRecord]:
    return [
        StrideRecord(k, 0.0, T, 0.03, 1.0, v, 0.0, 0.0, 0.15, T - 0.15, 0.5)
        for k, (T, v) in enumerate(zip(periods, speeds, strict=True))
    ]


def test_failure_names_what_did_not_return() -> None:
    """The 1 % criterion on strides RETURN_STRIDE .. + CHECK_STRIDES - 1 (synthetic strides)."""
    gait = rb.Gait(Gains(), 0.5, np.zeros(13), 0.26)
    n = rb.RETURN_STRIDE + rb.CHECK_STRIDES
    tol_v = rb.RETURN_TOL * rb.SPEED_SCALE
    ok = rb.Trial(_records([0.26] * n, [0.5 + 0.9 * tol_v] * n), None, 0.0)
    assert rb.failure(ok, gait) is None
    slow = rb.Trial(_records([0.26] * n, [0.5 + 1.1 * tol_v] * n), None, 0.0)
    assert "speed" in str(rb.failure(slow, gait))
    other = rb.Trial(_records([0.24] * n, [0.5] * n), None, 0.0)
    assert "period" in str(rb.failure(other, gait))
    assert rb.failure(other, gait, settled_period=True) is None  # a step's new gait
    short = rb.Trial(_records([0.26] * (n - 1), [0.5] * (n - 1)), None, 0.0)
    assert "strides" in str(rb.failure(short, gait))
    fell = rb.Trial(ok.strides, "collapsed: ...", 0.0)
    assert rb.failure(fell, gait) == "collapsed: ..."
