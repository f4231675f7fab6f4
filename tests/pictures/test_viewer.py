"""``mjhop view``: the key handling, the pacing, the mouse-perturbation path and log playback
against a stand-in for the viewer handle (headless), and the real window under Xvfb."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from mjhop.params import SUPPORTED_SPEEDS
from mjhop.pictures import viewer
from mjhop.pictures.viewer import (
    KEY_BACKSPACE,
    KEY_COMMA,
    KEY_DOWN,
    KEY_LEFT,
    KEY_PERIOD,
    KEY_RIGHT,
    KEY_SPACE,
    KEY_UP,
    HopperSession,
    LogPlayer,
    run_loop,
)
from mjhop.sim import FALL_KINDS, Simulator

MJHOP = [sys.executable, "-m", "mjhop.cli"]


class StandIn:
    """The viewer handle without a window: runs ``frames`` frames; ``sync`` writes the
    perturbation force ``push`` (body, force in N) into ``data.xfrc_applied`` during the frames
    ``push_frames``, as the viewer's mouse perturbation does, and zero otherwise; ``keys``
    (frame -> key codes) are delivered through the session's key callback, as the viewer's
    thread does."""

    def __init__(
        self,
        data: mujoco.MjData,
        on_key: Any,
        frames: int,
        keys: dict[int, list[int]] | None = None,
        push: tuple[int, float] | None = None,
        push_frames: range = range(0),
    ) -> None:
        self.data, self.on_key, self.frames = data, on_key, frames
        self.keys, self.push, self.push_frames = keys or {}, push, push_frames
        self.synced = 0
        self.texts: list[Any] = []
        self.locked = False

    def is_running(self) -> bool:
        for key in self.keys.get(self.synced, []):
            self.on_key(key)
        return self.synced < self.frames

    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        self.locked = True
        yield
        self.locked = False

    def sync(self) -> None:
        assert not self.locked
        self.data.xfrc_applied[:] = 0.0
        if self.push is not None and self.synced in self.push_frames:
            body, force = self.push
            self.data.xfrc_applied[body, 0] = force
        self.synced += 1

    def set_texts(self, texts: Any) -> None:
        self.texts = texts


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0
        self.slept = 0.0

    def __call__(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.slept += s
        self.now += s


def _session(start: str = "gait", v_d: float = 0.0, **kw: Any) -> HopperSession:
    return HopperSession(Simulator(None, v_d), start, v_d, **kw)


def _run(session: Any, handle: StandIn, clock: FakeClock | None = None) -> viewer.LoopReport:
    clock = clock or FakeClock()
    return run_loop(session, handle, clock=clock, sleep=clock.sleep)


def test_arrow_keys_ramp_v_d_in_steps_within_the_supported_range() -> None:
    s = _session()
    for key in [KEY_UP, KEY_UP, KEY_RIGHT]:
        s.on_key(key)
    s.handle_keys()
    assert s.target == pytest.approx(0.15) and s.sim.v_target == pytest.approx(0.15)
    assert s.sim.v_d == 0.0  # the ramp moves v_d at lift-offs, not at the key
    s.advance(1.0)
    assert 0.0 < s.sim.v_d <= 0.15 + 1e-12
    for _ in range(40):
        s.on_key(KEY_UP)
    s.handle_keys()
    assert s.target == SUPPORTED_SPEEDS[1]
    assert s.log[-1].startswith("v_d stays +0.65")
    for _ in range(5):
        s.on_key(KEY_DOWN)
    s.on_key(KEY_LEFT)
    s.handle_keys()
    assert s.target == pytest.approx(SUPPORTED_SPEEDS[1] - 0.3)


def test_a_schedule_range_bounds_the_arrow_keys() -> None:
    s = _session(speed_range=(-0.1, 0.1))
    for key in (KEY_UP, KEY_UP, KEY_UP):
        s.on_key(key)
    s.handle_keys()
    assert s.target == pytest.approx(0.1)


def test_push_keys_apply_the_push_tasks_impulse_forwards_and_backwards() -> None:
    from mjhop.env import tasks

    assert viewer.PUSH_SPEED == tasks.PUSH_SPEED
    s = _session()
    s.advance(0.05)
    sim = s.sim
    p_before = sim.mass * _com_velocity(sim)
    s.on_key(KEY_PERIOD)
    s.handle_keys()
    s.advance(0.0)
    assert s.log[-1] == f"push {sim.mass * tasks.PUSH_SPEED:+.1f} N s"
    in_flight = sim.phase == 0
    p_after = sim.mass * _com_velocity(sim)
    if in_flight:  # in flight the impulse is exactly the momentum change
        assert p_after - p_before == pytest.approx(sim.mass * tasks.PUSH_SPEED, rel=1e-6)
    else:
        assert p_after - p_before > 0
    s.on_key(KEY_COMMA)
    s.handle_keys()
    assert s.log[-1] == f"push {-sim.mass * tasks.PUSH_SPEED:+.1f} N s"


def _com_velocity(sim: Simulator) -> float:
    mujoco.mj_forward(sim.model, sim.data)
    mujoco.mj_subtreeVel(sim.model, sim.data)
    return float(sim.data.subtree_linvel[1, 0])


def test_pause_and_reset_keys() -> None:
    s = _session("drop")
    handle = StandIn(s.sim.data, s.on_key, 60, keys={10: [KEY_SPACE], 40: [KEY_SPACE]})
    report = _run(s, handle)
    assert s.log == ["paused", "running"]
    assert report.advanced == pytest.approx(30 * viewer.FRAME)  # 30 of 60 frames paused
    assert s.sim.time == pytest.approx(30 * viewer.FRAME, abs=s.sim.dt)  # within a step
    s.on_key(KEY_UP)
    s.on_key(KEY_BACKSPACE)
    s.handle_keys()
    assert s.sim.time == 0.0 and s.strides == 0 and s.target == 0.0
    assert not s.sim.data.xfrc_applied.any()


def test_pacing_is_real_time_times_the_slow_motion_factor() -> None:
    s = _session(slowmo=0.25)
    clock = FakeClock()
    report = _run(s, StandIn(s.sim.data, s.on_key, 120), clock)
    assert report.wall == pytest.approx(120 * viewer.FRAME)  # two seconds of wall time
    assert s.sim.time == pytest.approx(0.25 * 120 * viewer.FRAME, abs=s.sim.dt)
    assert clock.slept > 0


def test_a_slow_machine_does_not_rush_to_catch_up() -> None:
    s = _session()
    clock = FakeClock()

    class Slow(StandIn):
        def sync(self) -> None:
            super().sync()
            clock.now += 1.0  # each frame takes a second

    report = run_loop(s, Slow(s.sim.data, s.on_key, 5), clock=clock, sleep=clock.sleep)
    assert report.frames == 5 and clock.slept == 0.0


def test_the_overlay_shows_the_loop_and_the_fall() -> None:
    s = _session("gait", 0.3)
    handle = StandIn(s.sim.data, s.on_key, 90)
    _run(s, handle)
    ((_, _, names, values),) = handle.texts
    rows = dict(zip(names.split("\n"), values.split("\n")))
    assert rows["v_d"].startswith("+0.300 m/s")
    assert rows["strides"] == str(s.strides) and s.strides >= 4
    assert rows["stride speed"] == f"{s.last_speed:+.3f} m/s"
    assert rows["K_v"] == f"{1e3 * s.sim.K_v:+.2f} mm"
    assert rows["phase"] in ("flight", "stance") and rows["fall"] == "no"


def test_mouse_perturbation_acts_as_physics_and_a_fall_is_a_fall() -> None:
    def wheel_x(force: float, frames: range) -> tuple[float, HopperSession]:
        s = _session()
        wheel = mujoco.mj_name2id(s.sim.model, mujoco.mjtObj.mjOBJ_BODY, "wheel")
        _run(s, StandIn(s.sim.data, s.on_key, 30, push=(wheel, force), push_frames=frames))
        return float(s.sim.data.xpos[wheel, 0]), s

    x0, _ = wheel_x(0.0, range(0))
    ahead, s_fwd = wheel_x(150.0, range(0, 6))
    behind, _ = wheel_x(-150.0, range(0, 6))
    assert ahead - x0 > 0.01 and x0 - behind > 0.01  # 15 N s of push moves it cm in 0.5 s
    assert s_fwd.stopped is None
    _, s = wheel_x(3000.0, range(0, 30))
    assert s.stopped is not None and s.stopped.startswith("FELL (")
    assert s.sim.fall is not None and s.sim.fall.kind in FALL_KINDS
    # after the fall the session stays, and a reset brings the hopper back
    s.on_key(KEY_BACKSPACE)
    s.handle_keys()
    assert s.stopped is None and s.sim.fall is None


# ------------------------------------------------------------------------ log playback
@pytest.fixture(scope="module")
def log_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("view") / "run.mcap"
    subprocess.run([*MJHOP, "run", "--case", "B", "--hops", "8", "--out", str(out)],
                   check=True, capture_output=True, timeout=60)  # fmt: skip
    return out


def _player(log_file: Path) -> LogPlayer:
    from mjhop.params import load_model
    from mjhop.runlog import read_run

    log = read_run(log_file)
    model = load_model(log.mjcf)
    return LogPlayer(model, mujoco.MjData(model), log.state["time"], log.state["q"])


def test_log_playback_shows_the_logged_states_with_pause_seek_and_speed(log_file: Path) -> None:
    p = _player(log_file)
    handle = StandIn(p.data, p.on_key, 30)
    _run(p, handle)
    assert p.t == pytest.approx(30 * viewer.FRAME)
    np.testing.assert_array_equal(p.data.qpos, p.q[p.index])
    assert p.times[p.index] <= p.t < p.times[p.index + 1]
    p.on_key(KEY_UP)
    p.on_key(KEY_RIGHT)
    p.handle_keys()
    assert p.speed == 2.0 and p.t == pytest.approx(30 * viewer.FRAME + viewer.SEEK)
    p.on_key(KEY_LEFT)
    p.on_key(KEY_LEFT)
    p.on_key(KEY_DOWN)
    p.on_key(KEY_DOWN)
    p.handle_keys()
    assert p.t == p.times[0] and p.speed == 0.5
    p.on_key(KEY_SPACE)
    _run(p, StandIn(p.data, p.on_key, 10))
    assert p.paused and p.t == p.times[0]
    p.on_key(KEY_SPACE)
    p.seek(1e9)
    _run(p, StandIn(p.data, p.on_key, 3))
    assert p.paused and p.t == p.times[-1]  # the end: stays there, paused
    np.testing.assert_array_equal(p.data.qpos, p.q[-1])
    p.on_key(KEY_BACKSPACE)
    p.handle_keys()
    assert p.t == p.times[0]


# ------------------------------------------------------------------------ the command
def test_without_a_display_view_says_so_in_one_line(tmp_path: Path, log_file: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    for argv in (["view"], ["view", "--case", "A"], ["view", str(log_file)]):
        r = subprocess.run([*MJHOP, *argv], capture_output=True, text=True, env=env,
                           cwd=tmp_path, timeout=60)  # fmt: skip
        assert r.returncode == 2
        assert r.stderr.count("\n") == 1
        assert "mjhop render" in r.stderr and "MUJOCO_GL=egl" in r.stderr
        assert r.stdout == ""
    r = subprocess.run(
        [*MJHOP, "view"],
        capture_output=True,
        text=True,
        timeout=60,
        env={**env, "DISPLAY": ":987"},
        cwd=tmp_path,
    )  # no X server there
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert "cannot open a window on display ':987'" in r.stderr and "mjhop render" in r.stderr
    assert not list(tmp_path.iterdir())  # no MUJOCO_LOG.TXT either


def test_view_argument_errors_are_one_line(log_file: Path) -> None:
    for argv, says in (
        (["view", str(log_file), "--case", "A"], "give either a log FILE.mcap or --case"),
        (["view", "--slowmo", "0"], "'0' must be positive"),
    ):
        r = subprocess.run([*MJHOP, *argv], capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and r.stderr.count("\n") == 1 and says in r.stderr


# ------------------------------------------------------------------------ the real window
XVFB = shutil.which("Xvfb")


def _xwd_image(path: Path) -> np.ndarray:
    """An Xvfb ``-fbdir`` screen file (XWD, 24-bit TrueColor, 32 bits per pixel) as RGB."""
    raw = path.read_bytes()
    head = struct.unpack(">25I", raw[:100])
    header_size, width, height, byte_order = head[0], head[4], head[5], head[7]
    bits_per_pixel, bytes_per_line, ncolors = head[11], head[12], head[19]
    assert bits_per_pixel == 32
    start = header_size + 12 * ncolors
    px = np.frombuffer(raw, np.uint8, height * bytes_per_line, start)
    px = px.reshape(height, bytes_per_line)[:, : 4 * width].reshape(height, width, 4)
    return px[..., [2, 1, 0]] if byte_order == 0 else px[..., [1, 2, 3]]


def _hopper_pixels(img: np.ndarray) -> tuple[int, int]:
    """Pixels of the shank's blue and the thigh's green (the MJCF's materials, shaded); the
    floor's grey checker and the sky have neither."""
    r, g, b = (img[..., i].astype(int) for i in range(3))
    blue = (b > r + 60) & (b > g + 30)
    green = (g > r + 50) & (g > b + 10)
    return int(blue.sum()), int(green.sum())


@pytest.mark.slow
@pytest.mark.skipif(XVFB is None, reason="Xvfb is not installed (apt-get install xvfb)")
@pytest.mark.parametrize(("stop", "rc"), [(signal.SIGINT, 0), (signal.SIGTERM, 143)])
def test_the_real_viewer_under_xvfb_shows_the_hopper(tmp_path: Path, stop: int, rc: int) -> None:
    """The window opens, the hopper is drawn in it, and a Ctrl-C closes it as a quit (rc 0), a
    SIGTERM as a termination (rc 143, one line): the window's thread is joined first, so the
    exit never crashes under it (it did: SIGSEGV or a hang in about half the runs)."""
    display = f":{90 + os.getpid() % 100}"
    fb = tmp_path / "fb"
    fb.mkdir()
    xvfb = subprocess.Popen(
        [str(XVFB), display, "-screen", "0", "800x600x24", "-fbdir", str(fb), "-nolisten", "tcp"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    work = tmp_path / "cwd"
    work.mkdir()
    try:
        time.sleep(1.0)
        env = {**os.environ, "DISPLAY": display}
        env.pop("MUJOCO_GL", None)
        view = subprocess.Popen([*MJHOP, "view", "--start", "gait", "--speed", "0.3"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env=env, cwd=work)  # fmt: skip
        # start-up (slow on a loaded machine), then about a second or more of hopping: the
        # framebuffer is read until the hopper is in it, for at most a minute
        deadline, img = time.monotonic() + 60, None
        while time.monotonic() < deadline and view.poll() is None:
            time.sleep(1.0)
            img = _xwd_image(fb / "Xvfb_screen0")
            if min(_hopper_pixels(img)) > 200:
                break
        assert view.poll() is None and img is not None, view.communicate()
        view.send_signal(stop)  # it closes the window and quits
        stdout, stderr = view.communicate(timeout=30)
    finally:
        xvfb.terminate()
        xvfb.wait(timeout=10)
    assert view.returncode == rc, stderr
    assert stdout == ""  # and no MuJoCo or GLFW text reaches the user:
    assert stderr == ("" if rc == 0 else "mjhop view: terminated; no output completed\n")
    assert not list(work.iterdir())
    import imageio.v3 as iio

    iio.imwrite(tmp_path / "view.png", img)
    blue, green = _hopper_pixels(img)
    assert blue > 200 and green > 200, (blue, green)
    # and an empty screen has none: the check sees the hopper, not the screen
    assert _hopper_pixels(np.full_like(img, 200)) == (0, 0)


def test_view_live_serves_the_session_without_changing_its_physics() -> None:
    """``mjhop view --live``: the states the viewer steps reach a WebSocket client on localhost
    (the log's schemas), in order, and the hopper moves exactly as without the feed."""
    from foxglove_client import receive

    from mjhop.runlog.recorder import LiveFeed
    from mjhop.runlog.schema import STATE_TOPIC, decode_states

    plain = _session(start="gait", v_d=0.3)
    sim = Simulator(None, 0.3)
    got: list[tuple[int, bytes]] = []
    with LiveFeed(sim, 0) as feed:
        live = HopperSession(sim, "gait", 0.3, live=feed)
        client = threading.Thread(target=lambda: got.extend(receive(feed.port, STATE_TOPIC, 50)[1]))
        client.start()
        deadline = time.monotonic() + 60
        while client.is_alive() and time.monotonic() < deadline:
            live.advance(viewer.FRAME)
            plain.advance(viewer.FRAME)
            time.sleep(0.005)
        client.join(timeout=10)
    assert len(got) == 50
    times = [t for t, _ in got]
    assert times == sorted(times) and len(set(times)) == 50
    # each message is one state of the session, sampled at 1 kHz on its own clock
    q = [decode_states(data)["q"][0] for _, data in got]
    assert all(len(row) == sim.model.nq for row in q)
    assert np.all(np.diff(times) >= 999_000)
    assert live.strides == plain.strides and np.array_equal(sim.x_hat(), plain.sim.x_hat())


def test_view_takes_a_stride_feedback_file_and_the_hopper_keeps_hopping() -> None:
    """``mjhop view --feedback FILE``: the viewer's simulator runs the closed loop (the shipped
    assets/feedback.json): 3 s of hopping at +0.5 m/s with no fall, corrections applied; a log
    played back takes no feedback (one line)."""
    from mjhop.cli import build_parser, main
    from mjhop.feedback import load_feedback
    from mjhop.params import asset

    args = build_parser().parse_args(["view", "--feedback", str(asset("feedback.json"))])
    assert args.feedback == str(asset("feedback.json"))
    sim = Simulator(None, 0.5)
    sim.feedback = load_feedback(asset("feedback.json"))
    session = HopperSession(sim, "gait", 0.5)
    for _ in range(int(3.0 / viewer.FRAME)):
        session.advance(viewer.FRAME)
    assert session.stopped is None and session.strides >= 8
    assert session.last_speed is not None and abs(session.last_speed - 0.5) < 0.05
    assert main(["view", "x.mcap", "--feedback", str(asset("feedback.json"))]) == 2
