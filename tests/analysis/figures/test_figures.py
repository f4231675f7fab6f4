"""Figures: Fig. 3 plots the simulator's own paths; the sweep and convergence plots are written
from rows; bad input is a clear error."""

from __future__ import annotations

import math
from pathlib import Path

import imageio.v3 as iio
import mujoco
import numpy as np
import pytest
from margins import assert_within

from mjhop.analysis.cli import main as analyse
from mjhop.analysis.figures import paper as figures
from mjhop.gait import begin_run
from mjhop.params import BODIES, SITES
from mjhop.sim import Event, Simulator

SETTLE = 12
HOPS = 2


@pytest.fixture(scope="module")
def fig3_data(tmp_path_factory: pytest.TempPathFactory) -> figures.Fig3Data:
    out = tmp_path_factory.mktemp("fig") / "fig3.png"
    return figures.fig3(out, cases="AC", hops=HOPS, settle_hops=SETTLE)


def _direct(v_d: float, hops: int) -> dict[str, np.ndarray]:
    """An independent run: settle SETTLE hops from the drop (v_d ramped up from rest), then
    step one step at a time and compute G and the sites after every step with a fresh
    mj_forward."""
    sim = Simulator()
    begin_run(sim, "drop", v_d)
    sim.run(SETTLE)
    x0 = sim.x_hat()
    sim.v_d = v_d
    sim.reset(x0)
    m = sim.model
    d = mujoco.MjData(m)
    root = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, BODIES[0])
    sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s) for s in SITES]
    t, com, pts, lo = [], [], [], []

    def sample() -> None:
        d.qpos[:] = sim.data.qpos
        mujoco.mj_forward(m, d)
        t.append(sim.time)
        com.append(d.subtree_com[root, [0, 2]].copy())
        pts.append(d.site_xpos[sites][:, [0, 2]].copy())

    sample()
    while len(lo) < hops:
        event = sim.step()
        sample()
        if event is Event.LIFTOFF:  # landed on by redoing the previous step, shortened
            lo.append(sim.time)
            while t[-2] > sim.time:
                del t[-2], com[-2], pts[-2]
    return {"x0": x0, "t": np.array(t), "com": np.array(com), "points": np.array(pts),
            "liftoffs": np.array(lo)}  # fmt: skip


def test_fig3_plots_the_simulators_paths(fig3_data: figures.Fig3Data) -> None:
    for name, v_d in (("A", 0.5), ("C", -0.3)):
        p = fig3_data.cases[name]
        ref = _direct(v_d, HOPS)
        np.testing.assert_array_equal(p.x_hat0, ref["x0"])
        # the same binary on the same inputs in one process: measured equal; 1e-12 s (m) is
        # 4500 eps of the data's scale, room for an equivalent order of operations
        assert_within(np.abs(p.liftoffs - ref["liftoffs"]).max(), 1e-12, "lift-off times")
        # every plotted sample is a step of the direct run, with the same G and A, B, C, D
        idx = np.searchsorted(ref["t"], p.t - 1e-12)
        assert_within(np.abs(ref["t"][idx] - p.t).max(), 1e-12, "sample times")
        assert_within(np.abs(p.com - ref["com"][idx]).max(), 1e-12, "G")
        assert_within(np.abs(p.points - ref["points"][idx]).max(), 1e-12, "A, B, C, D")
        np.testing.assert_array_equal(p.toe, p.points[:, 0])
        # dense enough to draw the paths: a sample at least every millisecond
        assert np.diff(p.t).max() <= figures.SAMPLE_DT + 1e-9
        assert np.diff(p.t).min() > 0
        # the blue path is G, the red one the tiptoe: G hovers about a metre up, A touches 0
        assert 0.85 < p.com[:, 1].min() and p.com[:, 1].max() < 1.05
        assert abs(p.toe[:, 1].min()) < 1e-3 and 0.01 < p.toe[:, 1].max() < 0.1
        # moving in the direction of v_d
        assert np.sign(p.com[-1, 0] - p.com[0, 0]) == np.sign(v_d)


def test_fig3_stick_figures_once_per_period_at_increasing_phase(
    fig3_data: figures.Fig3Data,
) -> None:
    p = fig3_data.cases["A"]
    assert len(p.strobe) == HOPS
    starts = np.concatenate([[0.0], p.liftoffs[:-1]])
    phases = (p.t[p.strobe] - starts) / (p.liftoffs - starts)
    assert phases == pytest.approx([k / HOPS for k in range(HOPS)], abs=0.01)
    # the wheel angle drawn is the absolute one, th1 + th12 + th23 + th_r
    assert p.wheel_angle == pytest.approx(p.qpos[:, 2:6].sum(axis=1))


def test_fig3_image_has_equal_axis_scales(fig3_data: figures.Fig3Data) -> None:
    assert fig3_data.out is not None
    image = iio.imread(fig3_data.out)
    assert image.shape[1] > image.shape[0] > 300 and float(image.std()) > 10
    fig = figures.plot_fig3(fig3_data, 0.15, None)
    axes = fig.axes
    assert len(axes) == 2
    for ax in axes:
        assert ax.get_aspect() == 1.0
    widths = {round(float(np.diff(ax.get_xlim())[0]), 9) for ax in axes}
    assert len(widths) == 1  # the same x scale in every panel
    colours = [line.get_color() for line in axes[0].get_lines()]
    assert figures.COM_COLOUR in colours and figures.TOE_COLOUR in colours


def test_fig3_reference_overlay_follows_the_simulator() -> None:
    data = figures.fig3(None, cases="C", hops=HOPS, reference=True, settle_hops=SETTLE)
    p = data.cases["C"]
    ref = p.reference
    assert ref is not None and ref["com"].shape == (len(ref["t"]), 2)
    # rigid and soft contact: the same gait to within millimetres over the two hops
    assert ref["t"][-1] == pytest.approx(p.t[-1], abs=5e-3)
    for j in (0, 1):
        mj = np.interp(ref["t"], p.t, p.com[:, j])
        assert np.abs(ref["com"][:, j] - mj).max() < 5e-3
    # measured 5.9e-18 m: the pinned tiptoe's height is round-off of its kinematics
    assert_within(abs(ref["toe"][:, 1].min()), 1e-9, "z_A")  # the rigid tiptoe rests on z = 0


def _sweep_rows() -> dict[str, list[dict[str, object]]]:
    def row(v: float, mu: float, stable: bool, error: str | None = None) -> dict[str, object]:
        return {"v_d": v, "period": 0.28, "toe_apex": 0.045, "max_internal_abs": mu,
                "controlled_abs": 0.8, "internal_stable": mu < 1, "orbit_stable": stable,
                "error": error}  # fmt: skip

    mujoco_rows = [row(-0.4, 1.2, False), row(-0.3, 0.9, True), row(0.0, 0.7, True),
                   row(0.5, 0.95, True), row(0.7, 1.1, False)]  # fmt: skip
    reference_rows = [row(-0.3, 0.88, True), row(0.0, 0.69, True), row(0.7, math.nan, False,
                      "no orbit: fell")]  # fmt: skip
    return {"mujoco": mujoco_rows, "reference": reference_rows}


def test_stability_diagram(tmp_path: Path) -> None:
    out = tmp_path / "stability.png"
    plotted = figures.stability_diagram(_sweep_rows(), out)
    assert iio.imread(out).shape[0] > 300
    assert plotted["mujoco"]["bands"] == [(-0.3, 0.5)]
    assert plotted["reference"]["bands"] == [(-0.3, 0.0)]
    assert plotted["reference"]["ok"].tolist() == [True, True, False]


def test_stable_bands_split_at_unstable_points() -> None:
    v = np.array([0.3, -0.2, 0.0, 0.1, 0.2])
    stable = np.array([True, True, True, False, True])
    assert figures.stable_bands(v, stable) == [(-0.2, 0.0), (0.2, 0.3)]


def test_convergence_plot(tmp_path: Path) -> None:
    rows = [
        {"rung": "k1e5", "stiffness": 1e5, "dt": 2e-4, "radius": 0.4, "max_nontrivial_diff": 3e-2,
         "wall": 2.0},
        {"rung": "k1e6", "stiffness": 1e6, "dt": 1e-4, "radius": 0.4, "max_nontrivial_diff": 1e-2,
         "wall": 4.0},
        {"rung": "ideal", "stiffness": None, "dt": 1e-4, "radius": 0.4,
         "max_nontrivial_diff": 2e-3, "wall": 3.0},
        {"rung": "reference", "stiffness": None, "dt": None, "radius": 0.4,
         "max_nontrivial_diff": 0.0, "wall": 5.0},
    ]  # fmt: skip
    out = tmp_path / "convergence.svg"
    plotted = figures.convergence_plot(rows, out)
    assert out.read_text().lstrip().startswith(("<?xml", "<svg"))
    assert plotted["stiffness"].tolist() == [1e5, 1e6]
    assert plotted["diff"].tolist() == [3e-2, 1e-2]
    assert [r["rung"] for r in plotted["rigid"]] == ["ideal", "reference"]


@pytest.mark.parametrize(
    "call, needle",
    [
        (lambda d: figures.fig3(d / "f.png", cases="AD"), "unknown case 'D'"),
        (lambda d: figures.fig3(d / "f.jpg"), "unsupported figure extension"),
        (lambda d: figures.fig3(d / "no" / "f.png"), "does not exist"),
        (lambda d: figures.stability_diagram({}, d / "s.png"), "no sweep rows"),
        (lambda d: figures.convergence_plot([], d / "c.png"), "no convergence rows"),
    ],
)
def test_bad_figure_input(call: object, needle: str, tmp_path: Path) -> None:
    with pytest.raises(figures.FigureError, match=needle):
        call(tmp_path)  # type: ignore[operator]


def test_figure_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "b.png"
    rc = analyse(["figure", "fig3", "--cases", "B", "--hops", "1", "--settle", "2",
                  "--out", str(out)])  # fmt: skip
    assert rc == 0 and out.read_bytes()[:4] == b"\x89PNG"
    assert "case B: 2 hops from the standing drop" in capsys.readouterr().out
    rows = tmp_path / "rows.json"
    import json

    # the analyser's `sweep --json` layout
    doc = {"models": {k: {"rows": v, "stable_range": None} for k, v in _sweep_rows().items()}}
    rows.write_text(json.dumps(doc))
    rc = analyse(["figure", "stability", "--rows", str(rows), "--out", str(tmp_path / "s.png")])
    assert rc == 0 and (tmp_path / "s.png").exists()
    for argv, needle in (
        (["fig3", "--cases", "X", "--out", str(out)], "unknown case 'X'"),
        (["stability", "--out", str(out)], "needs --rows"),
        (["stability", "--rows", str(tmp_path / "none.json")], "cannot read"),
    ):
        assert analyse(["figure", *argv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0]
