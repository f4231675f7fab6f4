"""The K_v feed-forward (:attr:`mjhop.sim.Simulator.K_v_feedforward`): at constant v_d it leaves
the stride map (and so its multipliers) bit for bit the paper's; at a change of v_d it moves K_v
by the orbits' K_v*(new) - K_v*(old), so that the loop's state K_v - K_v*(v_d) evolves by
eq. (22) alone, through a step and through every stride of the ramp from the drop."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from margins import EPS, assert_within

from mjhop.analysis.cli import main as analyse_main
from mjhop.analysis.robustness.step_response import modal_speeds
from mjhop.gait import GaitTable, begin_run
from mjhop.params import Gains
from mjhop.sim import Simulator


@pytest.fixture(scope="module")
def table() -> GaitTable:
    return GaitTable.load(Gains())


def _sim(table: GaitTable | None, v_d: float, backend: str = "auto") -> Simulator:
    sim = Simulator(Gains(), v_d, backend=backend)
    if table is not None:
        sim.K_v_feedforward = table.K_v
    return sim


@pytest.mark.parametrize("backend", ["c", "python"])
def test_at_constant_v_d_the_map_is_the_papers_bit_for_bit(table: GaitTable, backend: str) -> None:
    """A perturbed start on the case-A gait, the stride map and 8 strides of a run: the same
    bytes with and without the feed-forward (v_d set, unchanged, between the strides). The
    feed-forward's table drifts by 1 mm at every call, so a K_v*(v) - K_v*(v) taken at an
    unchanged v_d would show."""
    x0 = table.state(0.5)
    x0[8:12] += np.array([0.05, -0.08, 0.1, -0.2])  # joint rates off the orbit
    x0[-1] += 0.004  # K_v off the orbit: the loop is at work in every stride
    calls = itertools.count()
    runs = []
    for drifting in (None, lambda v: table.K_v(v) + 1e-3 * next(calls)):
        sim = Simulator(Gains(), 0.5, backend=backend)
        sim.K_v_feedforward = drifting
        x1, rec = sim.stride_map(x0)
        sim.reset(x0)
        strides = []
        for _ in range(8):
            strides += sim.run(1).strides
            sim.v_d = 0.5
        runs.append((x1.tobytes(), rec, sim.x_hat().tobytes(), strides))
    assert runs[0] == runs[1]


def test_a_speed_the_table_lacks_is_refused_before_anything_moves(table: GaitTable) -> None:
    """v_d set, a ramp's target, or the feed-forward set under a ramp, beyond the gait table:
    one ValueError naming the speed and the range, before anything changes (a ramp's step
    inside a stride would otherwise stop it halfway); the run then goes on as if not asked."""
    beyond = float(table.v_d[-1]) + 0.1
    sim, plain = _sim(table, 0.6), _sim(table, 0.6)
    for s in (sim, plain):
        s.reset(table.state(0.6))
    for ask in (lambda: sim.ramp(beyond), lambda: setattr(sim, "v_d", np.float64(beyond))):
        with pytest.raises(ValueError, match=rf"^v_d={beyond} is outside the gait table's range"):
            ask()
    assert (sim.v_d, sim.v_target, sim.x_hat().tobytes()) == (0.6, 0.6, plain.x_hat().tobytes())
    assert sim.run(3).strides == plain.run(3).strides
    ramped = _sim(None, 0.6)
    ramped.ramp(beyond)
    with pytest.raises(ValueError, match=r"outside the gait table's range"):
        ramped.K_v_feedforward = table.K_v
    assert ramped.K_v_feedforward is None


def test_a_step_moves_K_v_onto_the_new_orbits(table: GaitTable) -> None:
    """On the orbit at 0, a step to +0.5 m/s gives K_v = K_v*(0.5) up to the rounding of
    K_v*(0) + (K_v*(0.5) - K_v*(0)) (three roundings of numbers below 0.1 m: 3 eps x 0.1 m,
    bounded by 4 eps x 0.1 m); without the feed-forward K_v stays."""
    for tab, expected in ((None, table.K_v(0.0)), (table, table.K_v(0.5))):
        sim = _sim(tab, 0.0)
        sim.reset(table.state(0.0))
        sim.v_d = 0.5
        assert_within(abs(sim.K_v - expected), 4 * EPS * 0.1, "K_v after the step")
    assert abs(table.K_v(0.5) - table.K_v(0.0)) > 0.07  # the step does move K_v*


def _loop_state_residuals(tab: GaitTable | None, table: GaitTable) -> np.ndarray:
    """Over the ramp from the drop to +0.5 m/s: per stride k, (K_v_k - K_v*(v_d of k + 1)) -
    (K_v_(k-1) - K_v*(v_d of k) - P_sigma sigma_k), from the stride records (K_v after the
    update, v_d the stride tracked)."""
    sim = _sim(tab, 0.5)
    begin_run(sim, "drop", 0.5)
    strides = sim.run(40).strides
    K_v = np.array([s.K_v for s in strides])
    v_d = np.array([s.v_d for s in strides])
    sigma = np.array([s.sigma for s in strides])
    star = np.array([table.K_v(v) for v in v_d])
    dev = K_v[:-1] - star[1:]
    return dev[1:] - (dev[:-1] - Gains().P_sigma * sigma[1:-1])


def test_through_the_ramp_the_loop_state_follows_eq_22_alone(table: GaitTable) -> None:
    """With the feed-forward, K_v - K_v*(v_d) changes only by -P_sigma sigma (eq. 22) while the
    ramp moves v_d every stride. Bound: about 8 roundings of numbers below 0.2 m, 8 eps x
    0.2 m. Without it the same quantity is off by the ramp's K_v* steps (about 3 mm per
    0.02 m/s stride), which the check sees."""
    with_ff = _loop_state_residuals(table, table)
    assert_within(np.abs(with_ff).max(), 8 * EPS * 0.2, "loop state residual")
    assert np.abs(_loop_state_residuals(None, table)).max() > 1e-3


def test_modal_speeds_bound_the_speed_error_and_name_each_floor() -> None:
    """A pair mu = 0.9 exp(+-0.4i) and a real 0.5 in a non-orthogonal basis: the modal terms
    bound the error, |c A^k e_0| <= sum_i m_i |mu_i|^k (the triangle inequality, with a rounding
    allowance of 1e-12, 1e4 x eps over the matrix powers' sizes of order 1), and each floor n
    solves m |mu|^n = band."""
    rot = 0.9 * np.array([[np.cos(0.4), -np.sin(0.4)], [np.sin(0.4), np.cos(0.4)]])
    T = np.array([[1.0, 0.3, -0.2], [0.1, 1.0, 0.4], [0.5, -0.3, 1.0]])
    A = T @ np.block([[rot, np.zeros((2, 1))], [np.zeros((1, 2)), 0.5]]) @ np.linalg.inv(T)
    c, e0, band = np.array([0.7, -0.2, 0.4]), np.array([0.3, 0.5, -0.6]), 0.005
    modes = modal_speeds(A, c, e0, band)
    assert [round(m["abs"], 12) for m in modes] == [0.9, 0.5]
    for k in range(60):
        error = abs(c @ np.linalg.matrix_power(A, k) @ e0)
        bound = sum(m["amplitude"] * m["abs"] ** k for m in modes)
        assert_within(error - bound, 1e-12, "error beyond the modal bound")
    for m in modes:
        assert m["amplitude"] > band
        assert m["amplitude"] * m["abs"] ** m["floor_strides"] == pytest.approx(band, rel=1e-12)
    # the pair's amplitude is its envelope: once the 0.5 mode has died out (0.5^40 ~ 1e-12), the
    # error over one turn (16 strides of 0.4 rad) reaches between cos(0.2) and 1 of it
    k = np.arange(40, 56)
    envelope = max(abs(c @ np.linalg.matrix_power(A, j) @ e0) / 0.9**j for j in k)
    assert np.cos(0.2) * modes[0]["amplitude"] <= envelope <= modes[0]["amplitude"] * (1 + 1e-9)


GSN_FILE = str(Path(__file__).resolve().parents[2] / "assets" / "gains_gsn.json")


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--compare", "noequals"], "expected LABEL=FILE"),
        (["--compare", f"default={GSN_FILE}"], "already taken"),
        (["--compare", f"x={GSN_FILE}", "--compare", f"x={GSN_FILE}"], "already taken"),
    ],
)
def test_step_response_compare_bad_input_is_an_error_naming_it(
    argv: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """A malformed or repeated ``--compare`` label ends the command before any run (status 2)."""
    try:
        code = analyse_main(["step-response", *argv])
    except SystemExit as exc:  # argparse's errors
        code = int(exc.code or 0)
    assert code == 2
    assert needle in capsys.readouterr().err.strip().splitlines()[-1]
