"""Planned transitions of the stride feedback in the simulator (:mod:`mjhop.transition`):
armed by a step of v_d at a lift-off that one covers, its corrections are exactly du_plan on
its planned path (the tracking term is -K 0) and the plan is its own rollout bit for bit; it
ends after N lift-offs (the law again) or when v_d leaves its v_to; both backends agree on it
bit for bit; the file keeps it (version 2) and still reads version 1."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mjhop.analysis.design.transition import Shooter, response_du
from mjhop.feedback import FeedbackError, StrideFeedback, feedback_from_doc, load_feedback
from mjhop.gait import GaitTable
from mjhop.params import Gains
from mjhop.sim import Simulator
from mjhop.transition import Transition

INPUTS = ("K_v", "E0", "P_r", "D_r", "P")
V_FROM, V_TO, N = 0.2, 0.3, 3


def _law() -> StrideFeedback:
    t = GaitTable.load(Gains())
    nodes = (0.2, 0.3, 0.4)
    fb = StrideFeedback.zero(INPUTS, nodes, np.array([t.state(v) for v in nodes]), Gains())
    K = np.zeros_like(fb.K)
    K[:, 0, 9] = 0.02  # K_v from the th12 rate (m per rad/s)
    K[:, 1, 11] = 2.0  # E0 from the wheel rate (J per rad/s)
    box = np.array([0.02, 5.0, 50.0, 10.0, 500.0])
    return StrideFeedback(fb.inputs, fb.nodes, K, fb.x_star, fb.u_star, box)


def _du() -> np.ndarray:
    du = np.zeros((N, len(INPUTS)))
    du[:, 0] = [0.004, 0.002, -0.001]  # K_v (m)
    du[:, 1] = [5.0, -3.0, 1.0]  # E0 (J)
    du[1, 4] = 100.0  # P
    return du


def _planned(law: StrideFeedback) -> StrideFeedback:
    """The law with the transition V_FROM -> V_TO whose path is the rollout of _du()."""
    out = Shooter(law, Gains(), V_FROM, V_TO, 1.5).run(_du())
    assert out is not None
    return replace(law, transitions=(Transition(V_FROM, V_TO, _du(), out[0].states),))


def _step(fb: StrideFeedback, backend: str = "c", x_kick: float = 0.0) -> Simulator:
    sim = Simulator(Gains(), V_FROM, backend=backend)
    sim.feedback = fb
    x0 = fb.at(V_FROM)[1].copy()
    x0[9] += x_kick
    sim.reset(x0)
    sim.apply_feedback()
    sim.v_d = V_TO
    return sim


def test_the_plan_is_its_own_rollout_bit_for_bit() -> None:
    """With the law's gains, from the plan's start, each lift-off's du is du_plan exactly and
    the states are the planned ones bit for bit; after N lift-offs the law is back."""
    fb = _planned(_law())
    tr = fb.transitions[0]
    sim = _step(fb)
    assert sim.landing.last_du is not None and sim.landing.last_du.tobytes() == tr.du[0].tobytes()
    for k in range(1, N + 2):
        sim.run(1)
        x = sim.landing.x_hat_paper()
        du = sim.landing.last_du
        assert du is not None
        if k < N:
            assert x.tobytes() == tr.x_hat[k].tobytes()
            assert du.tobytes() == tr.du[k].tobytes()
        else:  # the plan is over: the law's correction about x_hat*(v_to)
            assert sim.run_state.transition is None
            assert du.tobytes() == fb.correction(x, V_TO)[0].tobytes()


def test_the_transition_tracks_a_start_off_the_plan() -> None:
    """Off the plan's start, du_k = du_plan_k + sat(-K (x_k - x_plan_k)) (not du_plan_k)."""
    fb = _planned(_law())
    tr = fb.transitions[0]
    sim = _step(fb, x_kick=0.3)
    x = sim.landing.x_hat_paper()
    expected, _ = fb.planned_correction(tr, 0, x, V_TO)
    assert sim.landing.last_du is not None
    assert sim.landing.last_du.tobytes() == expected.tobytes()
    assert not np.array_equal(expected, tr.du[0])


def test_a_step_without_a_transition_and_a_change_of_v_d_end_it() -> None:
    fb = _planned(_law())
    sim = _step(fb)
    assert sim.run_state.transition is fb.transitions[0]
    sim.run(1)
    sim.v_d = 0.4  # a new step: no transition 0.3 -> 0.4, the law at once
    assert sim.run_state.transition is None
    x = sim.landing.x_hat_paper()
    assert sim.landing.last_du is not None
    assert sim.landing.last_du.tobytes() == fb.correction(x, 0.4)[0].tobytes()
    other = _step(replace(fb, transitions=()))
    assert other.run_state.transition is None


def test_backends_agree_on_a_transition() -> None:
    fb = _planned(_law())
    c, py = _step(fb, "c", 0.1), _step(fb, "python", 0.1)
    rc, rp = c.run(N + 1), py.run(N + 1)
    assert c.x_hat().tobytes() == py.x_hat().tobytes()
    assert [s.t_liftoff for s in rc.strides] == [s.t_liftoff for s in rp.strides]


def test_a_zero_transition_of_a_zero_law_is_the_open_loop() -> None:
    """K = 0 and du_plan = 0: the step runs as the paper's controller, bit for bit."""
    law = _law()
    zero = replace(law, K=np.zeros_like(law.K))
    tr = Transition(V_FROM, V_TO, np.zeros((N, 5)), np.zeros((N, 13)))
    with_tr = _step(replace(zero, transitions=(tr,)))
    assert with_tr.run_state.transition is tr
    open_loop = Simulator(Gains(), V_FROM)
    open_loop.reset(zero.at(V_FROM)[1])
    open_loop.v_d = V_TO
    a, b = with_tr.run(N + 1), open_loop.run(N + 1)
    assert with_tr.x_hat().tobytes() == open_loop.x_hat().tobytes()
    assert [s.t_liftoff for s in a.strides] == [s.t_liftoff for s in b.strides]


def test_the_law_guess_is_the_law_s_corrections() -> None:
    law = _law()
    du = response_du(law, Gains(), V_FROM, V_TO, 2)
    sim = _step(law)
    first = sim.landing.last_du
    sim.run(1)
    assert first is not None and sim.landing.last_du is not None
    assert du.tobytes() == np.array([first, sim.landing.last_du]).tobytes()


def test_file_round_trip_version_2_and_version_1(tmp_path: Path) -> None:
    fb = _planned(_law())
    path = tmp_path / "fb.json"
    fb.write(path)
    back = load_feedback(path)
    assert back.transitions[0].du.tobytes() == fb.transitions[0].du.tobytes()
    assert back.transitions[0].x_hat.tobytes() == fb.transitions[0].x_hat.tobytes()
    assert back.transition(V_FROM, V_TO) is not None and back.transition("drop", V_TO) is None
    doc = json.loads(path.read_text())
    assert doc["version"] == 2
    v1 = {k: v for k, v in doc.items() if k != "transitions"} | {"version": 1}
    assert feedback_from_doc(v1).transitions == ()


@pytest.mark.parametrize(
    "edit, needle",
    [
        (lambda d: d.update(version=3), "expected 'mjhop.feedback'/1 or 2"),
        (lambda d: d.update(version=1), "unknown key(s) ['transitions']"),
        (lambda d: d["transitions"][0].update(v_to=0.9), "v_d=0.9 lies outside"),
        (lambda d: d["transitions"][0].update(source="run"), "source 'run'"),
        (lambda d: [r.pop() for r in d["transitions"][0]["du"]], "du has 4 columns"),
        (lambda d: d["transitions"][0]["du"][0].pop(), "rectangular tables"),
        (lambda d: d["transitions"][0]["x_hat"].pop(), "x_hat must have shape (3, 13)"),
        (lambda d: d["transitions"][0]["du"][1].__setitem__(0, float("nan")), "non-finite"),
        (lambda d: d["transitions"].append(d["transitions"][0]), "given twice"),
        (lambda d: d["transitions"][0].update(extra=1), "unknown key(s) ['extra']"),
    ],
)
def test_bad_transitions_are_one_line_errors(tmp_path: Path, edit, needle: str) -> None:  # noqa: ANN001
    path = tmp_path / "fb.json"
    doc = _planned(_law()).as_doc()
    edit(doc)
    path.write_text(json.dumps(doc))
    with pytest.raises(FeedbackError) as err:
        load_feedback(path)
    assert needle in str(err.value) and "\n" not in str(err.value)
