"""``mjhop view``: the controlled hopper in MuJoCo's passive viewer, live, or a run log played
back in it.

The logic lives here apart from the window, so that it runs headless against a stand-in for
the viewer handle (:class:`ViewerHandle`: ``is_running``, ``lock``, ``sync``, ``set_texts``):

- :class:`HopperSession`: the simulator, stepped frame by frame; the keys (arrows: v_d by
  :data:`V_STEP` within the allowed range, the speed ramp applies; ``.`` / ``,``: a push of the
  upper body forwards / backwards with the push task's largest impulse; space: pause;
  backspace: reset to the start); the overlay (v_d, the last stride's speed, K_v, strides, the
  phase, a fall and its kind). The viewer's mouse perturbation reaches the simulator as
  physics: the handle's ``sync`` writes it into ``data.xfrc_applied``, which MuJoCo's
  ``mj_step1``/``mj_step2`` (the simulator's stepping) apply like any force; a fall it causes
  is reported as a fall.
- :class:`LogPlayer`: a log's states (``/hopper/state`` q) shown in order (space: pause,
  right/left: seek by :data:`SEEK` s, up/down: playback speed x2 / /2, backspace: restart).
- :func:`run_loop`: one frame every :data:`FRAME` s of wall time, each advancing the session
  by ``FRAME`` times its speed (real time times the slow-motion factor), until the window
  closes.

The key callback runs on the viewer's thread: keys are queued and handled in the loop, under
the viewer's lock, between frames.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from dataclasses import dataclass
from typing import Any, Protocol

import mujoco
import numpy as np

from mjhop.control import Phase
from mjhop.gait import begin_run
from mjhop.params import SUPPORTED_SPEEDS
from mjhop.runlog.recorder import LiveFeed
from mjhop.signals import Terminated
from mjhop.sim import Event, SimulationError, Simulator

# GLFW key codes, as MuJoCo's viewer passes them to the key callback
KEY_SPACE, KEY_COMMA, KEY_PERIOD = 32, 44, 46
KEY_BACKSPACE, KEY_RIGHT, KEY_LEFT, KEY_DOWN, KEY_UP = 259, 262, 263, 264, 265
#: v_d change per arrow key, m/s.
V_STEP = 0.05
#: The largest CoM speed change of the push task (:data:`mjhop.env.tasks.PUSH_SPEED`), m/s: a
#: push key applies this times the hopper's mass.
PUSH_SPEED = 0.3
#: Wall time per frame, s (60 frames per second).
FRAME = 1.0 / 60.0
#: Log playback: seek step, s, and the playback speed range.
SEEK = 1.0
PLAY_SPEEDS = (1.0 / 16.0, 16.0)
#: The help line of the overlay.
HELP_LIVE = "arrows v_d +-0.05 | . , push fwd/back | space pause | backspace reset"
HELP_LOG = "space pause | right/left seek 1 s | up/down speed x2 /2 | backspace restart"


class ViewerHandle(Protocol):
    """What :func:`run_loop` uses of ``mujoco.viewer.Handle``."""

    def is_running(self) -> bool:
        """Whether the window is still open.

        Returns
        -------
        bool
            False once the window is closed.
        """
        ...

    def lock(self) -> AbstractContextManager[Any]:
        """The viewer's lock, held while the model and data are changed.

        Returns
        -------
        contextlib.AbstractContextManager
            The lock, as a context manager.
        """
        ...

    def sync(self) -> None:
        """Show the data's current state; write the mouse perturbation into the data."""
        ...

    def set_texts(self, texts: Any) -> None:
        """Set the overlay texts.

        Parameters
        ----------
        texts
            A list of ``(font, grid position, left text, right text)``.
        """
        ...

    def close(self) -> None:
        """Close the window (its thread ends soon after)."""
        ...


class Session(Protocol):
    """A thing the viewer shows: keys in, frames advanced, an overlay out."""

    paused: bool
    speed: float

    def on_key(self, key: int) -> None:
        """Queue a key (called on the viewer's thread).

        Parameters
        ----------
        key
            The GLFW key code.
        """
        ...

    def handle_keys(self) -> None:
        """Apply the queued keys (under the viewer's lock)."""
        ...

    def advance(self, dt: float) -> None:
        """Advance the session.

        Parameters
        ----------
        dt
            The session time to advance (s): a frame's wall time times ``speed``.
        """
        ...

    def overlay(self) -> tuple[str, str]:
        """The overlay's two columns: names and values.

        Returns
        -------
        names : str
            The left column, one line per row.
        values : str
            The right column, one line per row.
        """
        ...


class _Keys:
    """Keys queued by the viewer's thread, handled by the loop's (a deque's append and popleft
    are atomic)."""

    def __init__(self) -> None:
        self._queue: deque[int] = deque()

    def on_key(self, key: int) -> None:
        self._queue.append(int(key))

    def pending(self) -> Iterator[int]:
        while self._queue:
            yield self._queue.popleft()


# ------------------------------------------------------------------------ the live hopper
class HopperSession(_Keys):
    """The hopper simulated for the viewer.

    Parameters
    ----------
    sim
        The simulator (its ``data`` is what the viewer shows).
    start
        ``"drop"`` or ``"gait"`` (:func:`mjhop.gait.begin_run`): where a reset goes.
    v_d
        The target speed at the start, m/s.
    mjcf
        The MJCF's bytes, for the gait table of ``"gait"`` (None: the package's).
    speed_range
        The range the arrow keys move v_d in (default: the supported speeds; a gain
        schedule's nodes where one is given).
    slowmo
        Simulated seconds per wall second (1: real time).
    ramp
        From the drop, ramp v_d up from rest (:func:`mjhop.gait.begin_run`).
    live
        Serve the run's channels live as it is stepped (``mjhop view --live``), or None.

    Raises
    ------
    mjhop.gait.GaitError
        ``"gait"`` unless the gait table fits and covers v_d.
    """

    def __init__(
        self,
        sim: Simulator,
        start: str,
        v_d: float,
        *,
        mjcf: bytes | None = None,
        speed_range: tuple[float, float] = SUPPORTED_SPEEDS,
        slowmo: float = 1.0,
        ramp: bool = True,
        live: LiveFeed | None = None,
    ) -> None:
        super().__init__()
        self.sim, self.start, self.v_start, self.mjcf = sim, start, v_d, mjcf
        self.live = live
        self.ramp = ramp
        self.speed_range = speed_range
        self.speed = slowmo
        self.paused = False
        self.log: list[str] = []  # what the keys did, for the overlay and the tests
        self.reset()

    def reset(self) -> None:
        """Back to the start (the standing drop, the v_d ramp from rest; or the gait).

        Raises
        ------
        mjhop.gait.GaitError
            ``"gait"`` unless the gait table fits and covers v_d.
        """
        self.sim.data.xfrc_applied[:] = 0.0
        begin_run(self.sim, self.start, self.v_start, ramp=self.ramp, mjcf=self.mjcf)
        mujoco.mj_forward(self.sim.model, self.sim.data)
        self.target = self.v_start
        self.t_goal = self.sim.time
        self.strides = 0
        self.last_speed: float | None = None
        self.stopped: str | None = None  # why stepping stopped (a fall, a simulation error)
        if self.live is not None:
            self.live.restart()  # the live grids start again with the time

    def handle_keys(self) -> None:
        """Apply the queued keys (under the viewer's lock)."""
        for key in self.pending():
            if key in (KEY_UP, KEY_RIGHT):
                self.set_target(self.target + V_STEP)
            elif key in (KEY_DOWN, KEY_LEFT):
                self.set_target(self.target - V_STEP)
            elif key in (KEY_PERIOD, KEY_COMMA):
                self.push(1.0 if key == KEY_PERIOD else -1.0)
            elif key == KEY_SPACE:
                self.paused = not self.paused
                self.log.append("paused" if self.paused else "running")
            elif key == KEY_BACKSPACE:
                self.reset()
                self.log.append("reset")

    def set_target(self, v: float) -> None:
        """Ramp v_d towards ``v`` (rounded to the V_STEP grid), kept within ``speed_range``.

        Parameters
        ----------
        v
            The new target speed (m/s).
        """
        lo, hi = self.speed_range
        v = min(max(round(v / V_STEP) * V_STEP, lo), hi)
        v = round(v, 10)
        if v == self.target:
            self.log.append(f"v_d stays {v:+.2f} m/s (range {lo:+g} .. {hi:+g})")
            return
        self.target = v
        self.sim.ramp(v)
        self.log.append(f"v_d -> {v:+.2f} m/s")

    def push(self, sign: float) -> None:
        """The push task's largest impulse on the upper body, forwards (+) or backwards (-).

        Parameters
        ----------
        sign
            1.0 forwards, -1.0 backwards (scales the impulse ``mass * PUSH_SPEED``, N s).
        """
        if self.stopped:
            return
        p_x = sign * self.sim.mass * PUSH_SPEED
        self.sim.apply_impulse(p_x)
        self.log.append(f"push {p_x:+.1f} N s")

    def advance(self, dt: float) -> None:
        """Simulate ``dt`` s (events and all); after a fall or a simulation error, nothing.

        Parameters
        ----------
        dt
            Simulated time to advance (s).
        """
        if self.stopped:
            return
        sim = self.sim
        self.t_goal += dt  # the session's clock: events do not make the frames drift
        t_stop = self.t_goal
        try:
            while sim.time < t_stop:
                events = [sim.advance(t_stop)] if self.live is None else self.live.advance(t_stop)
                for event in events:
                    if event is Event.LIFTOFF and sim.last_stride is not None:
                        self.strides += 1
                        self.last_speed = sim.last_stride.speed
                    elif event is Event.FALL:
                        fall = sim.fall
                        assert fall is not None
                        self.stopped = f"FELL ({fall.kind}): {fall.reason}"
                        return
        except SimulationError as exc:  # MuJoCo gave up (a huge perturbation): say so
            self.stopped = f"simulation stopped: {exc}"

    def overlay(self) -> tuple[str, str]:
        """The overlay's two columns: names and values.

        Returns
        -------
        names : str
            The left column, one line per row.
        values : str
            The right column, one line per row.
        """
        sim = self.sim
        rows = [
            ("v_d", f"{sim.v_d:+.3f} m/s (target {self.target:+.2f})"),
            ("stride speed", "-" if self.last_speed is None else f"{self.last_speed:+.3f} m/s"),
            ("K_v", f"{1e3 * sim.K_v:+.2f} mm"),
            ("strides", str(self.strides)),
            ("phase", Phase(sim.phase).name.lower()),
            ("time", f"{sim.time:.2f} s (x{self.speed:g})"),
            ("fall", self.stopped or "no"),
        ]
        if self.paused:
            rows.append(("", "PAUSED"))
        rows.append(("keys", HELP_LIVE))
        return "\n".join(n for n, _ in rows), "\n".join(v for _, v in rows)


# ------------------------------------------------------------------------ log playback
class LogPlayer(_Keys):
    """A log's states played back on ``data`` (``qpos`` from the ``/hopper/state`` rows).

    Parameters
    ----------
    model, data
        The log's model and a data for it.
    times, q
        The state rows' times (s, increasing) and their q (N x 6).
    speed
        Playback speed (1: the log's simulated time at real time).

    Raises
    ------
    ValueError
        ``times`` is empty (no state messages to play).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        times: np.ndarray,
        q: np.ndarray,
        speed: float = 1.0,
    ) -> None:
        super().__init__()
        if len(times) == 0:
            raise ValueError("the log has no state messages to play")
        self.model, self.data = model, data
        self.times, self.q = np.asarray(times, float), np.asarray(q, float)
        self.speed = speed
        self.paused = False
        self.t = float(self.times[0])
        self.show()

    @property
    def index(self) -> int:
        """The row shown: the last at or before the playback time."""
        return max(int(np.searchsorted(self.times, self.t, side="right")) - 1, 0)

    def show(self) -> None:
        """Put the row of the playback time on ``data``."""
        self.data.qpos[:] = self.q[self.index]
        self.data.qvel[:] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def handle_keys(self) -> None:
        """Apply the queued keys (under the viewer's lock), then show the row."""
        lo, hi = PLAY_SPEEDS
        for key in self.pending():
            if key == KEY_SPACE:
                self.paused = not self.paused
            elif key in (KEY_RIGHT, KEY_LEFT):
                self.seek(self.t + (SEEK if key == KEY_RIGHT else -SEEK))
            elif key == KEY_UP:
                self.speed = min(self.speed * 2.0, hi)
            elif key == KEY_DOWN:
                self.speed = max(self.speed / 2.0, lo)
            elif key == KEY_BACKSPACE:
                self.seek(float(self.times[0]))
        self.show()

    def seek(self, t: float) -> None:
        """Go to playback time ``t``, clipped to the log's span.

        Parameters
        ----------
        t
            The playback time (s, on the log's clock).
        """
        self.t = min(max(t, float(self.times[0])), float(self.times[-1]))

    def advance(self, dt: float) -> None:
        """Play ``dt`` s of the log; at the end, stay there, paused.

        Parameters
        ----------
        dt
            Log time to play (s): wall time times the playback speed.
        """
        if self.paused:
            return
        self.seek(self.t + dt)
        if self.t >= self.times[-1]:
            self.paused = True
        self.show()

    def overlay(self) -> tuple[str, str]:
        """The overlay's two columns: names and values.

        Returns
        -------
        names : str
            The left column, one line per row.
        values : str
            The right column, one line per row.
        """
        rows = [
            ("log time", f"{self.t:.3f} / {self.times[-1]:.3f} s"),
            ("speed", f"x{self.speed:g}" + (" PAUSED" if self.paused else "")),
            ("keys", HELP_LOG),
        ]
        return "\n".join(n for n, _ in rows), "\n".join(v for _, v in rows)


# ------------------------------------------------------------------------ the loop
@dataclass
class LoopReport:
    """What :func:`run_loop` did: frames shown, wall time (s), session time advanced (s).

    Attributes
    ----------
    frames
        Frames shown.
    wall
        Wall time of the loop (s).
    advanced
        Session time advanced (s).
    """

    frames: int
    wall: float
    advanced: float


def run_loop(
    session: Session,
    handle: ViewerHandle,
    *,
    frame: float = FRAME,
    max_frames: int | None = None,
    clock: Callable[[], float] = time.perf_counter,
    sleep: Callable[[float], None] = time.sleep,
    stop: threading.Event | None = None,
) -> LoopReport:
    """Show ``session`` in ``handle`` until the window closes (or ``max_frames``).

    Parameters
    ----------
    session
        A :class:`HopperSession` or a :class:`LogPlayer`.
    handle
        The viewer (``mujoco.viewer.launch_passive``'s handle, or a stand-in).
    frame
        Wall seconds per frame; each advances the session by ``frame * session.speed``.
    max_frames
        Stop after this many frames (None: when the window closes).
    clock, sleep
        The wall clock and sleep (stand-ins in tests).
    stop
        Set (by a signal handler: Ctrl-C, SIGTERM) to end the loop between frames.

    Returns
    -------
    LoopReport
        Frames shown, wall time and session time advanced.
    """
    t0 = clock()
    due = t0
    frames, advanced = 0, 0.0
    font = mujoco.mjtFontScale.mjFONTSCALE_100
    corner = mujoco.mjtGridPos.mjGRID_TOPLEFT
    stopped = stop.is_set if stop is not None else (lambda: False)
    while handle.is_running() and not stopped() and (max_frames is None or frames < max_frames):
        with handle.lock():
            session.handle_keys()
            if not session.paused:
                dt = frame * session.speed
                session.advance(dt)
                advanced += dt
        handle.set_texts([(font, corner, *session.overlay())])
        handle.sync()  # the viewer's mouse perturbation goes into data.xfrc_applied here
        frames += 1
        due += frame
        delay = due - clock()
        if delay > 0:
            sleep(delay)
        elif delay < -0.25:  # far behind (a slow machine): do not rush to catch up
            due = clock()
    return LoopReport(frames, clock() - t0, advanced)


# ------------------------------------------------------------------------ the window
class NoDisplayError(RuntimeError):
    """No display to open the viewer's window on."""


NO_DISPLAY = (
    "no display to open the viewer on (DISPLAY is not set); to see the hopper without one, "
    "render it to a file: mjhop render ... (with MUJOCO_GL=egl)"
)


def check_display() -> None:
    """Raise :class:`NoDisplayError` (one line naming ``mjhop render`` and ``MUJOCO_GL=egl``)
    unless a window can be opened: on Linux, DISPLAY or WAYLAND_DISPLAY must name a display
    that GLFW can connect to.

    Raises
    ------
    NoDisplayError
        Where no window can be opened.
    """
    if sys.platform.startswith("linux"):
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise NoDisplayError(NO_DISPLAY)
    try:
        import glfw
    except ImportError as exc:
        raise NoDisplayError(f"the viewer needs glfw ({exc}); or use mjhop render") from None
    glfw.ERROR_REPORTING = "ignore"  # GLFW's own text must not reach the user
    if not glfw.init():
        shown = os.environ.get("DISPLAY", os.environ.get("WAYLAND_DISPLAY", ""))
        raise NoDisplayError(
            f"cannot open a window on display {shown!r}; to see the hopper without one, "
            "render it to a file: mjhop render ... (with MUJOCO_GL=egl)"
        )
    glfw.terminate()


def launch(model: mujoco.MjModel, data: mujoco.MjData, session: Session) -> ViewerHandle:
    """MuJoCo's passive viewer on ``model``/``data``, keys to ``session``; the camera looks at
    the hopper's plane (x-z) from the side and follows the upper body.

    Parameters
    ----------
    model
        The model to show.
    data
        Its data, which the viewer shows.
    session
        The session the keys go to.

    Returns
    -------
    ViewerHandle
        The viewer's handle.

    Raises
    ------
    NoDisplayError
        Where no window can be opened (:func:`check_display`).
    """
    import mujoco.viewer

    check_display()
    # the side panels hidden (Tab and Shift-Tab show them): room for the overlay
    handle = mujoco.viewer.launch_passive(model, data, key_callback=session.on_key,
                                          show_left_ui=False, show_right_ui=False)  # fmt: skip
    with handle.lock():
        cam = handle.cam
        cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        cam.trackbodyid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "thigh")
        cam.distance, cam.azimuth, cam.elevation = 2.2, 90.0, -10.0
    return handle


def view(session: Session, model: mujoco.MjModel, data: mujoco.MjData) -> LoopReport:
    """Open the window and run the loop until it is closed; the window is closed on the way
    out (also on ctrl-C).

    Parameters
    ----------
    session
        A :class:`HopperSession` or a :class:`LogPlayer`.
    model
        The model to show.
    data
        The data the session advances, which the viewer shows.

    Returns
    -------
    LoopReport
        Frames shown, wall time and session time advanced.

    Raises
    ------
    NoDisplayError
        Where no window can be opened (:func:`check_display`).
    mjhop.signals.Terminated
        After a SIGTERM, once the window is closed (Ctrl-C just ends the loop).
    """
    before = set(threading.enumerate())
    handle = launch(model, data, session)
    window_threads = [t for t in threading.enumerate() if t not in before]
    stop, caught = threading.Event(), list[int]()
    with _signals_stop(stop, caught):
        try:
            report = run_loop(session, handle, stop=stop)
        finally:
            handle.close()  # then wait for the window's thread: exiting under it crashes GLFW
            for thread in window_threads:
                thread.join(timeout=10)
    if signal.SIGTERM in caught:
        raise Terminated()
    return report


@contextlib.contextmanager
def _signals_stop(stop: threading.Event, caught: list[int]) -> Iterator[None]:
    """For the block, Ctrl-C and SIGTERM set ``stop`` (noting which in ``caught``) instead of
    raising where they land: inside the viewer's lock or its sync, an exception would leave the
    window's thread rendering while the interpreter exits."""

    def handler(signum: int, frame: Any) -> None:
        caught.append(signum)
        stop.set()

    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
