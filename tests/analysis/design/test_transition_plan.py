"""The transition planner (:mod:`mjhop.analysis.design.transition`): a small step planned by
shooting ends, when the simulator runs the written plan with the law's own gains, on the
target orbit within the residual the planner reports (two runs of the plan: the planner's
rollouts with K = 0 and the simulator's with K); and ``--plan`` rejects bad values in one
line."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from mjhop.analysis.cli.transition import planned_step
from mjhop.analysis.design.feedback import DEV_SCALE
from mjhop.analysis.design.transition import RESIDUAL_TOL, TARGET_COORDS, plan_transition
from mjhop.feedback import StrideFeedback
from mjhop.gait import GaitTable
from mjhop.params import Gains
from mjhop.sim import Simulator

INPUTS = ("K_v", "E0", "P_r", "D_r", "P")


def _law() -> StrideFeedback:
    t = GaitTable.load(Gains())
    nodes = (0.2, 0.3)
    fb = StrideFeedback.zero(INPUTS, nodes, np.array([t.state(v) for v in nodes]), Gains())
    K = np.zeros_like(fb.K)
    K[:, 0, 9] = 0.02
    return StrideFeedback(fb.inputs, fb.nodes, K, fb.x_star, fb.u_star,
                          np.array([0.02, 5.0, 50.0, 10.0, 500.0]))  # fmt: skip


@pytest.mark.slow
def test_a_planned_step_ends_on_the_target_orbit() -> None:
    law = _law()
    plan = plan_transition(law, Gains(), 0.2, 0.3, 3, limit=2.0)  # the shooting alone
    assert plan.residual <= RESIDUAL_TOL
    fb = StrideFeedback(law.inputs, law.nodes, law.K, law.x_star, law.u_star, law.du_max,
                        (plan.transition,))  # fmt: skip
    sim = Simulator(Gains(), 0.2)
    sim.feedback = fb
    sim.reset(fb.at(0.2)[1])
    sim.apply_feedback()
    sim.v_d = 0.3
    sim.run(3)
    idx = list(TARGET_COORDS)
    dev = (sim.landing.x_hat_paper() - fb.at(0.3)[1])[idx] / DEV_SCALE[idx]
    assert np.max(np.abs(dev)) <= plan.residual * (1 + 1e-9)
    assert plan.history[0] > 100 * plan.residual  # the law alone is far from the orbit


@pytest.mark.parametrize("text", ["0:0.5", "x:0.5:5", "0:0.5:0", "0:nan:5", "drop:0.5:-1"])
def test_bad_plan_values_are_one_line_errors(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError) as err:
        planned_step(text)
    assert text in str(err.value) and "\n" not in str(err.value)


def test_plan_values() -> None:
    assert planned_step("0:0.5:5") == (0.0, 0.5, 5)
    assert planned_step("drop:0.5:8") == ("drop", 0.5, 8)


@pytest.mark.slow
def test_the_committed_steps_are_what_the_shipped_file_does() -> None:
    """docs/feedback_steps.json's ``feedback`` set is the shipped file's measured steps (the
    same binary, deterministic: equal to the last bit), and they settle as the page says."""
    import json
    from pathlib import Path

    from mjhop.analysis.robustness.step_response import feedback_steps
    from mjhop.feedback import load_feedback
    from mjhop.params import asset

    root = Path(__file__).resolve().parents[3]
    doc = json.loads((root / "docs" / "feedback_steps.json").read_text())
    hold = len(doc["sets"]["feedback"]["gait"]["segments"][0]["speeds"])
    fresh = feedback_steps(Gains(), load_feedback(asset("feedback.json")), hold=hold)
    assert json.loads(json.dumps(fresh)) == doc["sets"]["feedback"]
    settle = [s["settling_strides"] for s in fresh["gait"]["segments"]]
    assert max(settle) <= 5 and fresh["drop"]["settling_strides"] <= 10
    assert all(s["fell"] is None and s["saturated_steps"] == 0
               for s in [*fresh["gait"]["segments"], fresh["drop"]])  # fmt: skip
