"""``continue`` and ``chart`` with ``--feedback``: the stride feedback's closed loop as a
continuation family. A feedback that does nothing (K = 0, u* = the paper's gains) evaluates to
the open loop bit for bit; the shipped one changes the multipliers; what its nodes do not cover
is a one-line error, not an extrapolation."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mjhop.analysis.cli import main
from mjhop.analysis.continuation.branches import Request, default_settings, known_orbit, run_request
from mjhop.analysis.continuation.family import GaitFamily, Setting, check_covered, parameter_path
from mjhop.feedback import FeedbackError, StrideFeedback, load_feedback
from mjhop.params import Gains, asset

FEEDBACK = asset("feedback.json")


@pytest.fixture(scope="module")
def shipped() -> StrideFeedback:
    return load_feedback(FEEDBACK)


def test_zero_feedback_family_is_the_open_loop_bit_for_bit(shipped: StrideFeedback) -> None:
    zero = StrideFeedback.zero(shipped.inputs, shipped.nodes, shipped.x_star, Gains())
    _, x0 = known_orbit("reference", 0.2)
    path = parameter_path(Setting(0.0), "v_d")
    fams = [GaitFamily("reference", path, x0, feedback=fb) for fb in (None, zero)]
    a, b = (fam.evaluate(x0[fam.idx], 0.2) for fam in fams)
    assert a.F_u is not None and b.F_u is not None and a.F_p is not None and b.F_p is not None
    assert a.residual.tobytes() == b.residual.tobytes() and a.F_u.tobytes() == b.F_u.tobytes()
    assert a.F_p.tobytes() == b.F_p.tobytes() and a.multipliers.tobytes() == b.multipliers.tobytes()


@pytest.mark.slow
def test_closed_loop_branch_has_the_feedback_s_multipliers(shipped: StrideFeedback) -> None:
    """A short v_d branch of the reference closed loop: its worst nontrivial |mu| is far below
    the open loop's (the paper's controller: its controlled pair near 0.8 at v_d = 0.3)."""
    settings = default_settings(0.3, 0.32)
    reps = [
        run_request(
            Request("reference", "v_d", 0.3, 0.32, settings=settings, switch=False, feedback=fb)
        )  # fmt: skip
        for fb in (None, shipped)
    ]
    assert all(rep["error"] is None for rep in reps)
    worst = [max(p["max_abs"] for p in rep["branches"][0]["points"]) for rep in reps]
    assert worst[1] < 0.5 < worst[0]
    ends = [rep["branches"][0]["end"] for rep in reps]
    assert ends[1] == ends[0]


def test_check_covered(shipped: StrideFeedback) -> None:
    check_covered(shipped, "v_d", [-0.65, 0.65])
    check_covered(shipped, "P_sigma", [0.1, 0.3])  # the law does not depend on it
    with pytest.raises(FeedbackError, match=r"v_d=0.9 lies outside the feedback's nodes"):
        check_covered(shipped, "v_d", [0.0, 0.9])
    with pytest.raises(FeedbackError, match=r"P_r = 90 .. 110 is not covered"):
        check_covered(shipped, "P_r", [90.0, 110.0])


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["continue", "--param", "v_d", "--from", "0", "--to", "0.9"], "v_d=0.9 lies outside"),
        (["continue", "--param", "E0", "--from", "680", "--to", "700"], "E0 = 680 .. 700 is not"),
        (
            ["continue", "--param", "P_sigma", "--from", "0.2", "--to", "0.3", "--speed", "0.8"],
            "v_d=0.8 lies outside",
        ),  # fmt: skip
        (["chart", "--x", "v_d:0:0.7:3", "--y", "P_sigma:0.1:0.3:3"], "v_d=0.7 lies outside"),
        (["chart", "--x", "P:900:1100:3", "--y", "P_sigma:0.1:0.3:3"], "P = 900 .. 1100 is not"),
        (
            ["chart", "--x", "D:50:70:3", "--y", "P_sigma:0.1:0.3:3", "--feedback", "BAD"],
            "missing key(s)",
        ),  # fmt: skip
    ],
)
def test_uncovered_or_bad_feedback_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], needle: str
) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"kind": "mjhop.feedback"}))
    if "--feedback" not in argv:
        argv = [*argv, "--feedback", str(FEEDBACK)]
    argv = [str(bad) if a == "BAD" else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1
