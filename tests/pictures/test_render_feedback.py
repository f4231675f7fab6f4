"""``mjhop render --feedback``: the video of the stride feedback's closed loop."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mjhop.cli import main
from mjhop.feedback import StrideFeedback, load_feedback
from mjhop.params import Gains, asset
from mjhop.pictures import video as render

FEEDBACK = asset("feedback.json")


def _q(start: str, feedback: StrideFeedback | None) -> bytes:
    return render.simulate(0.5, 3, 25.0, start=start, case="A", feedback=feedback).qpos.tobytes()


@pytest.mark.parametrize("start", ["gait", "drop"])
def test_zero_feedback_video_is_the_paper_s_and_the_shipped_one_differs(start: str) -> None:
    fb = load_feedback(FEEDBACK)
    zero = StrideFeedback.zero(fb.inputs, fb.nodes, fb.x_star, Gains(), fb.du_max)
    paper = _q(start, None)
    assert _q(start, zero) == paper
    if start == "drop":  # from the drop the correction acts from the first lift-off
        assert _q(start, fb) != paper


def test_render_feedback_bad_input_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"kind": "mjhop.feedback"}))
    out = str(tmp_path / "v.gif")
    for argv, needle in (
        (["--case", "A", "--feedback", str(bad)], "missing key(s)"),
        (["--speed", "0.7", "--feedback", str(FEEDBACK)], "outside the feedback's nodes"),
        (["some.mcap", "--feedback", str(FEEDBACK)], "--feedback is for a simulated run"),
    ):
        assert main(["render", *argv, "--out", out, "--quiet"]) == 2
        err = capsys.readouterr().err.strip()
        assert needle in err and len(err.splitlines()) == 1
    assert not Path(out).exists()
