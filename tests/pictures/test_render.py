"""``mjhop render`` and ``mjhop plot``: files of the requested type, size and frame count, frames
that show the hopper, the tracking camera, MCAP sources, one-line errors for bad input."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import imageio.v2 as imageio_v2
import imageio.v3 as iio
import mujoco
import numpy as np
import pytest
from margins import assert_within

from mjhop import cli, gait
from mjhop.gait import GaitTable
from mjhop.params import BODIES, Gains, HopperParams, load_gains, load_model, standing_drop
from mjhop.pictures import video as render
from mjhop.pictures.logplot import plot_run, stance_intervals
from mjhop.runlog import read_run, record_run
from mjhop.sim import Simulator

HOPPER_GEOMS = ("foot", "shank", "thigh", "wheel")


@pytest.fixture(scope="module")
def drop_traj() -> render.Trajectory:
    """The first 10 frames (0.36 s at 25 fps) after the standing drop: fall, stance, flight."""
    return render.simulate(0.0, 2, 25.0, start="drop", max_frames=10)


@pytest.fixture(scope="module")
def log_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("log") / "run.mcap"
    record_run(path, v_d=0.5, hops=3, case="A")
    return path


def _geom_ids(model: mujoco.MjModel) -> set[int]:
    return {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in HOPPER_GEOMS}


def _hopper_pixels(seg: np.ndarray, model: mujoco.MjModel) -> np.ndarray:
    is_geom = seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)
    return is_geom & np.isin(seg[..., 0], list(_geom_ids(model)))


def test_simulated_trajectory_samples_real_time_frames(drop_traj: render.Trajectory) -> None:
    # measured equal (the same binary on the same inputs in one process); 1e-12 s is 4500 eps
    assert_within(np.abs(drop_traj.t - np.arange(10) / 25.0).max(), 1e-12, "frame times")
    # the drop: the tiptoe starts 5 cm up, lands (z_A ~ 0) and lifts off again
    z_A = drop_traj.qpos[:, 1]
    assert z_A[0] == pytest.approx(0.05)
    assert abs(z_A.min()) < 1e-3 and z_A[-1] > 0.01
    # the samples are the simulator's states at those times
    sim = Simulator(v_d=0.0)
    sim.reset(standing_drop(sim.params))
    for t, q in zip(drop_traj.t[1:], drop_traj.qpos[1:]):
        while sim.time < t:
            sim.advance(t)
        np.testing.assert_array_equal(sim.data.qpos, q)


def test_gif_has_the_requested_size_frame_count_and_rate(
    drop_traj: render.Trajectory, tmp_path: Path
) -> None:
    out = tmp_path / "hop.gif"
    path, n, fps = render.render_video(
        drop_traj, out, view=render.View(96, 64), max_frames=10, progress=False
    )
    assert (path, n, fps) == (out, 10, 25.0)
    frames = iio.imread(out, index=None)
    assert frames.shape[:3] == (10, 64, 96)
    assert iio.immeta(out, index=0)["duration"] == pytest.approx(40.0)  # ms: real time at 25 fps
    # every frame shows something (not a uniform colour), and the hopper moves between frames
    assert all(float(f[..., :3].std()) > 10.0 for f in frames)
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).max() > 50


def test_mp4_has_the_requested_size_and_frame_count(
    drop_traj: render.Trajectory, tmp_path: Path
) -> None:
    out = tmp_path / "hop.mp4"
    _, n, fps = render.render_video(
        drop_traj, out, view=render.View(128, 96), max_frames=10, progress=False
    )
    assert (n, fps) == (10, 30.0)
    reader = imageio_v2.get_reader(out, format="FFMPEG")
    try:
        frames = [np.asarray(f) for f in reader]
        assert reader.get_meta_data()["fps"] == pytest.approx(30.0)
    finally:
        reader.close()
    assert len(frames) == 10
    assert frames[0].shape == (96, 128, 3)
    assert float(frames[5].std()) > 10.0


def test_segmentation_render_contains_the_hopper(drop_traj: render.Trajectory) -> None:
    model = render.render_model()
    seg = next(
        render.frames(drop_traj, 25.0, render.View(160, 120), model=model, max_frames=1,
                      progress=False, segmentation=True)
    )  # fmt: skip
    assert seg.shape == (120, 160, 2)
    is_geom = seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)
    seen = set(np.unique(seg[..., 0][is_geom]).tolist())
    assert _geom_ids(model) <= seen, f"geoms seen: {seen}"


@pytest.mark.parametrize("camera", ["follow", "track"])
def test_tracking_camera_keeps_the_hopper_in_view(camera: str) -> None:
    """The hopper moved 2 m between two samples: both frames show all of its segments; the
    follow camera keeps it near the image centre."""
    q0 = standing_drop(HopperParams.from_model(load_model()))[:6]
    q1 = q0.copy()
    q1[0] += 2.0
    traj = render.Trajectory(np.array([0.0, 1.0]), np.stack([q0, q1]))
    model = render.render_model()
    view = render.View(160, 120, camera=camera)
    segs = list(render.frames(traj, 1.0, view, model=model, progress=False, segmentation=True))
    assert len(segs) == 2
    for seg in segs:
        mask = _hopper_pixels(seg, model)
        assert set(np.unique(seg[..., 0][mask]).tolist()) == _geom_ids(model)
        if camera == "follow":
            cols = np.nonzero(mask.any(axis=0))[0]
            assert abs(0.5 * (cols.min() + cols.max()) - 80) < 16


def test_render_from_a_log_uses_its_state_samples(log_path: Path, tmp_path: Path) -> None:
    traj, model = render.trajectory_from_mcap(log_path)
    state = read_run(log_path).state
    np.testing.assert_array_equal(traj.qpos, state["q"])
    assert traj.t == pytest.approx(state["time"] - state["time"][0])
    assert traj.v_d == 0.5 and "case A" in traj.label
    assert model.nq == 6 and model.ntex >= 2  # the log's MJCF plus the render sky
    out = tmp_path / "log.gif"
    _, n, _ = render.render_video(
        traj, out, view=render.View(96, 64), max_frames=10, model=model, progress=False
    )
    assert n == 10 and iio.imread(out, index=None).shape[:3] == (10, 64, 96)


def test_gait_start_uses_a_fresh_orbit_table(monkeypatch: pytest.MonkeyPatch) -> None:
    sim = Simulator(v_d=0.5)
    drop = standing_drop(sim.params)
    other = drop.copy()
    other[8] = 0.1  # a different foot rate
    table = GaitTable(np.array([-0.3, 0.5]), np.stack([other, drop]), np.array([0.3, 0.3]),
                      "sha", Gains().as_dict())  # fmt: skip
    monkeypatch.setattr(gait, "load_gait", lambda gains: table)
    x_hat, how = gait.gait_start(sim)
    assert how == "the periodic orbit of assets/orbits.json"
    np.testing.assert_array_equal(x_hat, drop)
    sim.v_d = 0.1  # between the grid points: interpolated, then settled for a few hops
    x_hat, how = gait.gait_start(sim)
    assert "interpolated" in how and sim.time == 0.0
    check = Simulator(v_d=0.1)
    check.reset(table.state(0.1))
    check.run(gait.SETTLE_FROM_ORBIT)
    np.testing.assert_array_equal(x_hat, check.x_hat())
    monkeypatch.setattr(gait, "load_gait", lambda gains: None)
    x_hat, how = gait.gait_start(sim, case="B", settle_hops=2)
    assert how == "2 hops from the standing drop"


def test_plot_of_a_log(log_path: Path, tmp_path: Path) -> None:
    out = tmp_path / "run.png"
    path, series = plot_run(log_path, out)
    assert path == out
    image = iio.imread(out)
    assert image.shape[0] > 600 and image.shape[1] > 600 and float(image.std()) > 10
    log = read_run(log_path)
    # the plotted series are the log's: times, tiptoe height, torques, one K_v per stride
    np.testing.assert_array_equal(series["t"], log.state["time"])
    np.testing.assert_array_equal(series["z_A"], log.state["q"][:, 1])
    np.testing.assert_array_equal(series["K_v"], log.strides["K_v"])
    assert len(series["stride_t"]) == 3 and len(series["stance"]) == 3
    # the CoM height is the model's subtree_com at the logged q
    m = load_model()
    d = mujoco.MjData(m)
    d.qpos[:] = log.state["q"][100]
    mujoco.mj_forward(m, d)
    root = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, BODIES[0])
    # measured equal (the same binary on the same inputs in one process); 1e-12 m is 4500 eps
    assert_within(abs(series["z_G"][100] - d.subtree_com[root, 2]), 1e-12, "z_G")


def test_stance_intervals() -> None:
    t = np.arange(8.0)
    phase = np.array([0, 0, 1, 1, 0, 1, 1, 1])
    assert stance_intervals(t, phase) == [(1.0, 3.0), (4.0, 7.0)]


def _main(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = cli.main(args)
    out, err = capsys.readouterr()
    return rc, out, err


def test_cli_render_and_plot_write_their_files(
    log_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gif = tmp_path / "b.gif"
    rc, out, err = _main(["render", "--case", "B", "--hops", "2", "--settle", "1", "--frames",
                          "10", "--width", "96", "--height", "64", "--out", str(gif), "--quiet"],
                         capsys)  # fmt: skip
    assert rc == 0, err
    assert iio.imread(gif, index=None).shape[:3] == (10, 64, 96)
    assert "10 frames" in out
    png = tmp_path / "p.png"
    rc, out, err = _main(["plot", str(log_path), "--out", str(png)], capsys)
    assert rc == 0, err
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


DESIGNED = Path(__file__).resolve().parents[2] / "assets" / "gains_designed.json"


def test_simulate_runs_the_strides_of_the_given_gains() -> None:
    """From the drop at +0.5 m/s, 10 frames (0.36 s: fall, stance, flight): the samples are
    a simulator's with the gains file's gains, state for state, and not the paper's gains'."""
    gains = load_gains(DESIGNED)
    traj = render.simulate(0.5, 2, 25.0, start="drop", max_frames=10, gains=gains)
    sim = Simulator(gains, 0.5)
    gait.begin_run(sim, "drop", 0.5)
    for t, q in zip(traj.t[1:], traj.qpos[1:]):
        while sim.time < t:
            sim.advance(t)
        np.testing.assert_array_equal(sim.data.qpos, q)
    paper = render.simulate(0.5, 2, 25.0, start="drop", max_frames=10)
    assert np.abs(paper.qpos - traj.qpos).max() > 1e-3  # the stance law differs


def test_cli_render_takes_a_gains_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``mjhop render --gains FILE``: the frames are those of the file's gains' run, not the
    paper's gains'."""
    argv = ["render", "--speed", "0.5", "--start", "drop", "--hops", "2", "--frames", "10",
            "--width", "96", "--height", "64", "--quiet"]  # fmt: skip
    gifs = {}
    for name, extra in (("paper", []), ("designed", ["--gains", str(DESIGNED)])):
        gifs[name] = tmp_path / f"{name}.gif"
        rc, _, err = _main([*argv, *extra, "--out", str(gifs[name])], capsys)
        assert rc == 0, err
    traj = render.simulate(0.5, 2, 25.0, start="drop", max_frames=10, gains=load_gains(DESIGNED))
    expected = tmp_path / "expected.gif"
    render.render_video(traj, expected, view=render.View(96, 64), max_frames=10, progress=False)
    frames = {name: iio.imread(path, index=None) for name, path in gifs.items()}
    np.testing.assert_array_equal(frames["designed"], iio.imread(expected, index=None))
    assert np.abs(frames["designed"].astype(int) - frames["paper"].astype(int)).max() > 50


@pytest.mark.parametrize(
    "args, needle",
    [
        (["render", "--case", "D", "--out", "{tmp}/x.gif"], "unknown case 'D'"),
        (["render", "--case", "A", "--out", "{tmp}/missing/x.gif"], "does not exist"),
        (["render", "--case", "A", "--out", "{tmp}/x.avi"], "unsupported output extension"),
        (["render", "{tmp}/corrupt.mcap", "--out", "{tmp}/x.gif"], "not an MCAP file"),
        (["render", "{tmp}/truncated.mcap", "--out", "{tmp}/x.gif"], "incomplete"),
        (["render", "{log}", "--case", "A", "--out", "{tmp}/x.gif"], "not both"),
        (["render", "{log}", "--gains", str(DESIGNED), "--out", "{tmp}/x.gif"], "not for a log"),
        (["plot", "{tmp}/corrupt.mcap"], "not an MCAP file"),
        (["plot", "{tmp}/truncated.mcap", "--out", "{tmp}/t.png"], "incomplete"),
        (["plot", "{tmp}/nothere.mcap"], "not found"),
        (["plot", "{log}", "--out", "{tmp}/x.jpg"], "unsupported figure extension"),
        (["plot", "{log}", "--out", "{tmp}/missing/x.png"], "does not exist"),
    ],
)
def test_cli_bad_input_is_one_line(
    args: list[str],
    needle: str,
    log_path: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    (tmp_path / "corrupt.mcap").write_bytes(np.random.default_rng(0).bytes(2000))
    (tmp_path / "truncated.mcap").write_bytes(log_path.read_bytes()[:30000])
    argv = [a.format(tmp=tmp_path, log=log_path) for a in args]
    rc, _, err = _main(argv, capsys)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], err
    assert not (tmp_path / "x.gif").exists()


def test_entry_point_renders_headless(tmp_path: Path) -> None:
    """The installed command, in a fresh process where MuJoCo is imported before the renderer."""
    out = tmp_path / "c.gif"
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    proc = subprocess.run(
        [sys.executable, "-m", "mjhop.cli", "render", "--case", "C", "--hops", "1", "--start",
         "drop", "--frames", "3", "--width", "64", "--height", "48", "--out", str(out)],
        capture_output=True, text=True, timeout=120, env=env,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "rendering" in proc.stderr  # the progress bar
    assert iio.imread(out, index=None).shape[:3] == (3, 48, 64)


@pytest.mark.parametrize("exc", [KeyboardInterrupt, RuntimeError])
def test_an_interrupted_render_keeps_the_previous_video_whole(
    exc: type[BaseException],
    drop_traj: render.Trajectory,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Issue 23, finding 3: the video is written under a temporary name and renamed; Ctrl-C
    while frames are written leaves the previous video as it was, one line, rc 130, no
    imageio "Exception ignored" text, no temporary file left."""
    out = tmp_path / "v.gif"
    render.render_video(drop_traj, out, view=render.View(96, 64), max_frames=4, progress=False)
    before = out.read_bytes()
    frames = render.frames

    def interrupted(*args: object, **kwargs: object) -> object:
        for i, image in enumerate(frames(*args, **kwargs)):  # type: ignore[arg-type]
            if i == 3:
                raise exc("stopped by the test")
            yield image

    monkeypatch.setattr(render, "frames", interrupted)
    argv = ["render", "--start", "drop", "--hops", "2", "--width", "96", "--height", "64",
            "--quiet", "--out", str(out)]  # fmt: skip
    if exc is KeyboardInterrupt:
        assert cli.main(argv) == 130
    else:
        with pytest.raises(RuntimeError):
            cli.main(argv)
    import gc

    gc.collect()
    err = capsys.readouterr().err
    if exc is KeyboardInterrupt:
        assert err == "mjhop render: interrupted; no output completed\n", err
    assert "Exception ignored" not in err
    assert out.read_bytes() == before and [p.name for p in tmp_path.iterdir()] == ["v.gif"]
