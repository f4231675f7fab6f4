"""``mjhop batch --feedback``: every run the stride feedback's closed loop, logged with the
``mjhop.feedback`` metadata as ``mjhop run --out`` logs it, and replayed bit for bit."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from mjhop import batch
from mjhop.cli import main
from mjhop.feedback import StrideFeedback, load_feedback
from mjhop.params import Gains, asset
from mjhop.runlog import read_run, replay
from mjhop.runlog.schema import FEEDBACK_META

FEEDBACK = asset("feedback.json")
SPEEDS = "0.1,0.4"


def _batch(out: Path, *extra: str, start: str = "gait", hops: str = "6") -> list[dict[str, Any]]:
    argv = ["batch", "--speeds", SPEEDS, "--hops", hops, "--start", start, "--workers", "1"]
    assert main([*argv, "--out", str(out), *extra]) == 0
    return json.loads((out / batch.SUMMARY_JSON).read_text())["runs"]


def _strides(out: Path, row: dict[str, Any]) -> list[Any]:
    result = read_run(out / row["file"]).result
    assert result is not None
    return list(result["strides"])


@pytest.mark.parametrize("start", ["gait", "drop"])
def test_feedback_runs_are_logged_with_the_law_and_replay_match(tmp_path: Path, start: str) -> None:
    fb = load_feedback(FEEDBACK)
    rows = _batch(tmp_path / "fb", "--feedback", str(FEEDBACK), start=start)
    summary = json.loads((tmp_path / "fb" / batch.SUMMARY_JSON).read_text())
    assert summary["feedback"] == fb.as_doc()
    plain = _batch(tmp_path / "plain", start=start)
    for row, open_row in zip(rows, plain, strict=True):
        log = read_run(tmp_path / "fb" / row["file"])
        assert log.metadata[FEEDBACK_META]["file"] == fb.as_doc()
        assert replay(tmp_path / "fb" / row["file"]).match
        assert isinstance(row["saturated_strides"], int) and "saturated_strides" not in open_row
        # the law acts: the closed loop's strides are not the paper's
        assert _strides(tmp_path / "fb", row) != _strides(tmp_path / "plain", open_row)


def test_zero_feedback_batch_is_the_open_loop_bit_for_bit(tmp_path: Path) -> None:
    fb = load_feedback(FEEDBACK)
    zero = StrideFeedback.zero(fb.inputs, fb.nodes, fb.x_star, Gains(), fb.du_max)
    zero.write(tmp_path / "zero.json")
    rows = _batch(tmp_path / "zero", "--feedback", str(tmp_path / "zero.json"))
    plain = _batch(tmp_path / "plain")
    for row, open_row in zip(rows, plain, strict=True):
        assert _strides(tmp_path / "zero", row) == _strides(tmp_path / "plain", open_row)
        assert row["summary"] == open_row["summary"] and row["saturated_strides"] == 0


def test_resume_refuses_a_log_of_another_feedback(tmp_path: Path) -> None:
    out = tmp_path / "b"
    _batch(out, hops="2")  # the paper's controller
    specs = batch.make_grid([0.1, 0.4], {}, 2, "gait")
    with pytest.raises(batch.BatchError, match=r"feedback differ"):
        batch.run_batch(specs, out, workers=1, resume=True, progress=False,
                        feedback=load_feedback(FEEDBACK))  # fmt: skip


@pytest.mark.parametrize(
    ("speeds", "file", "needle"),
    [
        ("0.1", "MISSING", "cannot read feedback file"),
        ("0.1", "BAD", "missing key(s)"),
        ("0.1,0.7", str(FEEDBACK), "v_d=0.7 lies outside the feedback's nodes"),
    ],
)
def test_bad_feedback_is_one_line_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], speeds: str, file: str, needle: str
) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"kind": "mjhop.feedback"}))
    file = {"MISSING": str(tmp_path / "none.json"), "BAD": str(bad)}.get(file, file)
    out = tmp_path / "out"
    argv = ["batch", "--speeds", speeds, "--hops", "2", "--out", str(out), "--feedback", file]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1
    assert not out.exists()
