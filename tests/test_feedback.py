"""The stride feedback file (mjhop.feedback): round trip, interpolation, the box, and bad
files as one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mjhop.feedback import FeedbackError, StrideFeedback, load_feedback
from mjhop.params import Gains

INPUTS = ("K_v", "E0", "P_r")


def _law(K_scale: float = 1.0) -> StrideFeedback:
    rng = np.random.default_rng(0)
    x_star = rng.normal(size=(2, 13))
    fb = StrideFeedback.zero(INPUTS, (-0.5, 0.5), x_star, Gains(), du_max=(0.01, 5.0, 20.0))
    K = K_scale * rng.normal(size=fb.K.shape)
    return StrideFeedback(fb.inputs, fb.nodes, K, fb.x_star, fb.u_star, fb.du_max)


def test_round_trip_and_interpolation(tmp_path: Path) -> None:
    fb = _law()
    fb.write(tmp_path / "fb.json")
    back = load_feedback(tmp_path / "fb.json")
    assert back.inputs == fb.inputs and back.nodes == fb.nodes
    assert np.array_equal(back.K, fb.K) and np.array_equal(back.x_star, fb.x_star)
    K, x = back.at(0.0)
    assert np.allclose(K, fb.K.mean(axis=0), rtol=0, atol=1e-15)
    assert np.allclose(x, fb.x_star.mean(axis=0), rtol=0, atol=1e-15)
    assert np.array_equal(back.at(0.5)[0], fb.K[1])


def test_correction_saturates_and_ignores_x_A() -> None:
    fb = _law(K_scale=1e3)
    _, x_star = fb.at(0.2)
    x = x_star + 0.1
    du, clipped = fb.correction(x, 0.2)
    assert clipped and np.all(np.abs(du) <= fb.du_max)
    x2 = x.copy()
    x2[0] += 5.0  # x_A is cyclic
    assert np.array_equal(fb.raw(x2, 0.2), fb.raw(x, 0.2))
    small, clipped = fb.correction(x_star, 0.2)
    assert not clipped and np.array_equal(small, np.zeros(3))
    g = fb.corrected_gains(Gains(), np.array([0.001, 1.0, -2.0]))
    assert g.E0 == Gains().E0 + 1.0 and g.P_r == Gains().P_r - 2.0 and g.P == Gains().P


def _write(tmp_path: Path, doc: object) -> Path:
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(doc))
    return p


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (lambda d: d.update(version=7), "kind/version"),
        (lambda d: d.update(extra=1), "unknown key"),
        (lambda d: d.pop("du_max"), "missing key"),
        (lambda d: d.update(inputs=["K_v", "bogus", "P_r"]), "inputs"),
        (lambda d: d["nodes"]["K"][0].pop(), "K must have"),
        (lambda d: d["nodes"]["x_hat"][1].append(0.0), "x_hat must have"),
        (lambda d: d["nodes"]["K"][1][0].__setitem__(3, float("nan")), "non-finite"),
        (lambda d: d["nodes"].update(v_d=[0.5, -0.5]), "strictly increasing"),
        (lambda d: d.update(du_max=[0.01, 5.0, 200.0]), "keep its sign"),
        (lambda d: d.update(du_max=[0.0, 5.0, 20.0]), "positive"),
    ],
)
def test_bad_files_are_one_line_errors(tmp_path: Path, edit, needle: str) -> None:  # noqa: ANN001
    doc = _law().as_doc()
    edit(doc)
    path = _write(tmp_path, doc)
    with pytest.raises(FeedbackError) as info:
        load_feedback(path)
    text = str(info.value)
    assert needle in text and "\n" not in text and str(path) in text


def test_v_d_outside_the_nodes() -> None:
    with pytest.raises(FeedbackError, match=r"outside the feedback's nodes"):
        _law().at(0.6)
