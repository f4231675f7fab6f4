"""Videos of the hopper: ``mjhop render``.

Frames are rendered headless with :class:`mujoco.Renderer` (``MUJOCO_GL=egl``, set here unless
the caller chose a backend) at a real-time frame rate: frame ``k`` shows the state at
``t0 + k / fps``, and the file plays at ``fps``, so one second of video is one simulated second.
The default camera ``"follow"`` looks along +y (x to the right, z up, the paper's view) and
follows the centre of mass G horizontally at a fixed height, so that the hops stay visible;
``"track"`` is the MJCF's ``trackcom`` camera. GIF is written with imageio (Pillow), MP4 with
imageio-ffmpeg. A tqdm bar shows the rendering progress.

Sources of motion:

* :func:`simulate` runs the simulator (the paper's gains, or a gains file's: ``--gains``) for a
  number of hops, from the standing drop or from the periodic gait
  (:func:`mjhop.gait.gait_start`: ``assets/orbits.json`` when it matches the MJCF and the
  gains, otherwise settled by simulation), and samples q on the frame times;
* :func:`trajectory_from_mcap` reads the ``/hopper/state`` q samples of a logged run.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import math  # noqa: E402
from collections.abc import Iterator, Sequence  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from mjhop import files  # noqa: E402
from mjhop.feedback import StrideFeedback  # noqa: E402
from mjhop.gait import begin_run, gait_start  # noqa: E402
from mjhop.kinematics import Kinematics  # noqa: E402
from mjhop.messages import first_line  # noqa: E402
from mjhop.params import N_Q, Gains, MjcfSource, load_spec  # noqa: E402
from mjhop.sim import Event, Sampler, Simulator, stepping  # noqa: E402

#: Output formats and their writers.
FORMATS = (".gif", ".mp4")
#: Default frame rates: GIF stores frame durations in 10 ms ticks, so 25 fps is exact there.
DEFAULT_FPS = {".gif": 25.0, ".mp4": 30.0}
CAMERAS = ("follow", "track")
#: Shadow map size (px) of the render model: MuJoCo's 4096 doubles the software-GL frame time.
SHADOW_SIZE = 2048


class RenderError(ValueError):
    """Bad input for a render (format, path, source): reported in one line by the CLI."""


# --------------------------------------------------------------------------------- headless GL
def _ensure_gl_backend() -> None:
    """Make :class:`mujoco.Renderer` use EGL when ``MUJOCO_GL=egl``.

    MuJoCo picks its GL backend when it is first imported. If ``mujoco`` was imported before this
    module set ``MUJOCO_GL`` (e.g. by :mod:`mjhop.params` in the CLI), it picked GLFW, which
    needs a display; switch the context class to EGL in that case only.
    """
    if os.environ.get("MUJOCO_GL", "").lower() != "egl":
        return
    try:
        from mujoco.rendering.classic import gl_context
    except ImportError:  # pragma: no cover - other MuJoCo layouts choose at import as well
        return
    if getattr(gl_context, "_MUJOCO_GL", "egl") != "egl":
        from mujoco.egl import GLContext

        gl_context.GLContext = GLContext


def make_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """A headless renderer, with the offscreen buffer enlarged when the size needs it.

    Parameters
    ----------
    model
        The model to render; its offscreen buffer size is raised to the frame size.
    width
        Frame width (pixels), at least 16.
    height
        Frame height (pixels), at least 16.

    Returns
    -------
    mujoco.Renderer
        The renderer.

    Raises
    ------
    RenderError
        If the frame is smaller than 16x16, or no offscreen OpenGL context can be created.
    """
    _ensure_gl_backend()
    if width < 16 or height < 16:
        raise RenderError(f"frame size {width}x{height} is too small (at least 16x16)")
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # noqa: BLE001 - GL setup fails in backend-specific ways
        backend = os.environ.get("MUJOCO_GL", "(unset)")
        raise RenderError(
            f"cannot create an offscreen OpenGL context (MUJOCO_GL={backend}): {first_line(exc)}"
        ) from None


def render_model(xml: MjcfSource = None) -> mujoco.MjModel:
    """The hopper MJCF (:func:`mjhop.params.load_spec`) with a light gradient sky added and a
    smaller shadow map, for pictures.

    Only looks change: bodies, joints and geoms are the simulator's, so any q of the simulator
    renders as it is.

    Parameters
    ----------
    xml
        A file (default None: the package's) or the text of one, e.g. a log's attachment.

    Returns
    -------
    mujoco.MjModel
        The compiled render model.
    """
    spec = load_spec(xml)
    spec.add_texture(
        name="mjhop_render_sky",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=[0.95, 0.96, 0.98],
        rgb2=[0.80, 0.86, 0.93],
        width=64,
        height=64,
    )
    model = spec.compile()
    model.vis.quality.shadowsize = min(int(model.vis.quality.shadowsize), SHADOW_SIZE)
    return model


# --------------------------------------------------------------------------------- trajectories
@dataclass(frozen=True)
class Trajectory:
    """Sampled motion, with the target speed and a label for the frame overlay.

    Attributes
    ----------
    t
        Sample times (s), shape (N,), non-decreasing.
    qpos
        The configuration q at each time, shape (N, 6) (m, rad).
    v_d
        Target speed (m/s), or None if unknown.
    label
        Text of the frame overlay.

    Raises
    ------
    RenderError
        If the shapes do not match, a value is not finite, or the times decrease.
    """

    t: np.ndarray
    qpos: np.ndarray
    v_d: float | None = None
    label: str = ""

    def __post_init__(self) -> None:
        t, q = np.asarray(self.t, dtype=float), np.asarray(self.qpos, dtype=float)
        if t.ndim != 1 or q.shape != (t.size, N_Q) or t.size < 1:
            raise RenderError(f"a trajectory needs N times and N x {N_Q} positions, got "
                              f"{t.shape} and {q.shape}")  # fmt: skip
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
            raise RenderError("the trajectory has non-finite times or positions")
        if np.any(np.diff(t) < 0):
            raise RenderError("the trajectory's times are not increasing")

    @property
    def duration(self) -> float:
        """Time from the first sample to the last (s)."""
        return float(self.t[-1] - self.t[0])

    def at(self, times: np.ndarray) -> np.ndarray:
        """q at ``times`` (linear interpolation between samples).

        Parameters
        ----------
        times
            The times (s), shape (M,).

        Returns
        -------
        numpy.ndarray
            q at each time, shape (len(times), 6).
        """
        return np.stack([np.interp(times, self.t, self.qpos[:, j]) for j in range(N_Q)], axis=1)


def simulate(
    v_d: float,
    hops: int,
    fps: float,
    *,
    start: str = "gait",
    case: str | None = None,
    settle_hops: int | None = None,
    xml_path: str | Path | None = None,
    max_frames: int | None = None,
    gains: Gains | None = None,
    feedback: StrideFeedback | None = None,
) -> Trajectory:
    """Simulate ``hops`` strides at ``v_d`` with ``gains`` (default the paper's) and sample q at
    the frame times ``k / fps``; with a stride ``feedback``, the closed loop (from the drop
    from the first lift-off; on the gait, from the paper's gait, the state the feedback's
    x_hat* describes, corrected at its lift-off).

    Sampling stops at the last lift-off, or after ``max_frames`` frames.

    Parameters
    ----------
    v_d
        Target speed (m/s).
    hops
        Strides to simulate, at least 1.
    fps
        Frame rate (frames per simulated second), 1 to 240.
    start
        ``"gait"`` (the periodic gait, :func:`mjhop.gait.gait_start`) or ``"drop"`` (the
        standing drop).
    case
        The paper case the speed is (for the gait start and the label), or None.
    settle_hops
        With ``start="gait"``: settle this many hops from the standing drop instead of taking
        ``assets/orbits.json``; None: the orbit file when it matches.
    xml_path
        The MJCF file (None: the package's).
    max_frames
        The most frames to sample (None: no limit).
    gains
        The controller's gains (None: the defaults).
    feedback
        The stride feedback (:mod:`mjhop.feedback`; None: the paper's controller).

    Returns
    -------
    Trajectory
        The sampled motion, times from 0.

    Raises
    ------
    RenderError
        If ``start`` is unknown, ``hops`` is below 1 or ``fps`` is out of range.
    FeedbackError
        If v_d lies outside the feedback's nodes.
    """
    if start not in ("gait", "drop"):
        raise RenderError(f"unknown start {start!r}; choose 'gait' or 'drop'")
    if hops < 1:
        raise RenderError(f"hops={hops} must be at least 1")
    _check_fps(fps)
    sim = Simulator(gains, v_d=v_d, xml_path=xml_path)
    if feedback is not None:
        feedback.check(v_d)
    if start == "gait":
        gait_start(sim, settle_hops, case)
        if feedback is not None:  # the gait's lift-off, corrected as every later one
            sim.feedback = feedback
            sim.apply_feedback()
    else:
        if feedback is not None:
            sim.feedback = feedback
        begin_run(sim, "drop", v_d)
    t0 = sim.time
    # frame k is the state at the end of the first step that ends at or after t0 + k / fps
    sampler = Sampler(sim, fps, cap=max_frames or 256, t0=t0, lead=0.0)
    rows, liftoffs = [], 0
    for stop in stepping(sim, math.inf, sampler):
        rows.append(stop.rows[:, 1 : 1 + sim.model.nq])
        liftoffs += stop.event is Event.LIFTOFF
        n = sum(len(r) for r in rows)
        if liftoffs >= hops or (max_frames is not None and n >= max_frames):
            break
    qs = np.concatenate(rows)[:max_frames]
    label = f"v_d = {v_d:+.2f} m/s" + (f" (case {case})" if case else "")
    return Trajectory((t0 + np.arange(len(qs)) / fps) - t0, qs, v_d, label)


def trajectory_from_mcap(
    path: str | Path, allow_incomplete: bool = False
) -> tuple[Trajectory, mujoco.MjModel]:
    """The ``/hopper/state`` q samples of a logged run (:func:`mjhop.runlog.read_run`) and a
    render model compiled from the MJCF the log carries.

    Parameters
    ----------
    path
        The run log (.mcap).
    allow_incomplete
        Whether a truncated log is read as far as it goes.

    Returns
    -------
    tuple[Trajectory, mujoco.MjModel]
        The motion (times from 0) and the render model (:func:`render_model`).

    Raises
    ------
    RenderError
        If the log has no ``/hopper/state`` samples.
    """
    from mjhop.pictures.logplot import read_log

    p = Path(path)
    log = read_log(p, allow_incomplete)
    state = log.channels.get("/hopper/state", {})
    if "time" not in state or "q" not in state or len(state["time"]) == 0:
        raise RenderError(f"{p} has no /hopper/state samples to render")
    t = np.asarray(state["time"], dtype=float)
    q = np.asarray(state["q"], dtype=float)
    v_d = log.run.get("v_d")
    case = log.run.get("case")
    label = f"{p.name}" + (f"  v_d = {float(v_d):+.2f} m/s" if v_d is not None else "")
    label += f" (case {case})" if case else ""
    traj = Trajectory(t - t[0], q, None if v_d is None else float(v_d), label)
    return traj, render_model(log.mjcf)


@dataclass(frozen=True)
class View:
    """Frame size (pixels), camera and the ``follow`` camera's distance / height (m).

    Attributes
    ----------
    width
        Frame width (pixels).
    height
        Frame height (pixels).
    camera
        ``"follow"`` (side view following G) or ``"track"`` (the MJCF's trackcom camera).
    distance
        Distance of the ``follow`` camera from its look-at point (m).
    height_m
        Height of the ``follow`` camera's look-at point (m).
    elevation
        Elevation of the ``follow`` camera (degrees; negative: looking down).
    overlay
        Whether the time and the trajectory's label are drawn on each frame.
    """

    width: int = 640
    height: int = 480
    camera: str = "follow"
    distance: float = 2.0
    height_m: float = 0.55
    elevation: float = -8.0
    overlay: bool = True


def frame_times(traj: Trajectory, fps: float, max_frames: int | None = None) -> np.ndarray:
    """Real-time frame times ``t0 + k / fps`` covering the trajectory.

    Parameters
    ----------
    traj
        The motion; ``t0`` is its first time.
    fps
        Frame rate (frames per second), 1 to 240.
    max_frames
        The most frames (None: as many as the trajectory covers).

    Returns
    -------
    numpy.ndarray
        The frame times (s).

    Raises
    ------
    RenderError
        If ``fps`` is out of range.
    """
    _check_fps(fps)
    n = int(math.floor(traj.duration * fps + 1e-9)) + 1
    if max_frames is not None:
        n = min(n, max_frames)
    return traj.t[0] + np.arange(n) / fps


def frames(
    traj: Trajectory,
    fps: float,
    view: View = View(),
    *,
    model: mujoco.MjModel | None = None,
    max_frames: int | None = None,
    progress: bool = True,
    segmentation: bool = False,
) -> Iterator[np.ndarray]:
    """Render the trajectory at ``fps``.

    Parameters
    ----------
    traj
        The motion.
    fps
        Frame rate (frames per second), 1 to 240.
    view
        Frame size and camera.
    model
        The render model (None: :func:`render_model` of the package MJCF).
    max_frames
        The most frames (None: the whole trajectory).
    progress
        Whether a tqdm bar shows the progress.
    segmentation
        Whether segmentation frames are rendered instead of RGB.

    Yields
    ------
    numpy.ndarray
        A uint8 RGB frame (h, w, 3), or a (h, w, 2) int32 segmentation frame: object id and
        object type per pixel.

    Raises
    ------
    RenderError
        If the camera is unknown, ``fps`` is out of range or no renderer can be made.
    """
    from tqdm import tqdm

    if view.camera not in CAMERAS:
        raise RenderError(f"unknown camera {view.camera!r}; choose one of {list(CAMERAS)}")
    model = model if model is not None else render_model()
    kinematics = Kinematics(model)
    times = frame_times(traj, fps, max_frames)
    qs = traj.at(times)
    renderer = make_renderer(model, view.width, view.height)
    if segmentation:
        renderer.enable_segmentation_rendering()
    cam = _camera(model, view)
    try:
        for t, q in tqdm(
            zip(times, qs), total=len(times), desc="rendering", unit="frame", disable=not progress
        ):
            data = kinematics.at_rest(q)
            if isinstance(cam, mujoco.MjvCamera):
                cam.lookat[:] = (data.subtree_com[kinematics.root, 0], 0.0, view.height_m)
            renderer.update_scene(data, camera=cam)
            image = renderer.render()
            if view.overlay and not segmentation:
                image = _overlay(image, f"t = {t - times[0]:5.2f} s   {traj.label}")
            yield image
    finally:
        renderer.close()


def _camera(model: mujoco.MjModel, view: View) -> mujoco.MjvCamera | str:
    if view.camera == "track":
        return "track"
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.distance = view.distance
    cam.azimuth = 90.0  # looking along +y: x to the right, z up
    cam.elevation = view.elevation
    return cam


def _overlay(image: np.ndarray, text: str) -> np.ndarray:
    from PIL import Image, ImageDraw

    pil = Image.fromarray(image)
    ImageDraw.Draw(pil).text((8, 6), text, fill=(20, 20, 20))
    return np.asarray(pil)


# --------------------------------------------------------------------------------- files
def check_output(out: str | Path, formats: Sequence[str] = FORMATS) -> Path:
    """The output path, if its extension is supported and its folder exists and is writable.

    Parameters
    ----------
    out
        The output file.
    formats
        The allowed extensions.

    Returns
    -------
    Path
        ``out`` as a Path.

    Raises
    ------
    RenderError
        Naming the path, for an unsupported extension or a target that cannot be written.
    """
    return files.check_output(out, formats, RenderError)


def gif_fps(fps: float) -> float:
    """The frame rate a GIF can store exactly: frame durations are whole 10 ms ticks.

    Parameters
    ----------
    fps
        The frame rate asked for (frames per second).

    Returns
    -------
    float
        The nearest rate of whole ticks (at most 100).
    """
    ticks = max(1, round(100.0 / fps))
    return 100.0 / ticks


def write_video(images: Iterator[np.ndarray] | Sequence[np.ndarray], out: Path, fps: float) -> int:
    """Write frames to ``out`` (.gif or .mp4) at ``fps``.

    Parameters
    ----------
    images
        The frames (uint8 RGB).
    out
        The video file; its extension chooses the format.
    fps
        Frame rate (frames per second).

    Returns
    -------
    int
        The number of frames written.

    Raises
    ------
    RenderError
        If the extension is not .gif or .mp4, or there are no frames (the file is removed).
    """
    import imageio.v2 as imageio

    ext = out.suffix.lower()
    n = 0
    if ext == ".gif":
        writer = imageio.get_writer(out, mode="I", duration=1000.0 / fps, loop=0)
    elif ext == ".mp4":
        writer = imageio.get_writer(
            out, fps=fps, codec="libx264", quality=7, pixelformat="yuv420p", macro_block_size=2
        )
    else:
        raise RenderError(f"unsupported output extension {ext!r}")
    try:
        for image in images:
            writer.append_data(image)
            n += 1
    except BaseException:
        _close_quietly(writer)  # the error wins; the half-written file is removed by the caller
        raise
    writer.close()
    if n == 0:
        out.unlink(missing_ok=True)
        raise RenderError("no frames to write")
    return n


def _close_quietly(writer: Any) -> None:
    """Close an imageio writer after an error without its own errors or "Exception ignored"
    text (ffmpeg killed by the same Ctrl-C): the writer is closed here, so it has nothing left
    to do when it is collected."""
    try:
        writer.close()
    except BaseException:  # noqa: BLE001 - the error being raised wins
        pass
    gen = getattr(writer, "_write_gen", None)  # imageio-ffmpeg's generator
    if gen is not None:
        try:
            gen.close()
        except BaseException:  # noqa: BLE001
            pass
        writer._write_gen = None


def render_video(
    traj: Trajectory,
    out: str | Path,
    *,
    fps: float | None = None,
    view: View = View(),
    max_frames: int | None = None,
    progress: bool = True,
    model: mujoco.MjModel | None = None,
) -> tuple[Path, int, float]:
    """Render ``traj`` to ``out`` at real-time speed.

    The video is written under a temporary name beside ``out`` and renamed when whole.

    Parameters
    ----------
    traj
        The motion.
    out
        The video file, .gif or .mp4.
    fps
        Frame rate (None: :data:`DEFAULT_FPS` of the format); for a GIF, rounded by
        :func:`gif_fps`.
    view
        Frame size and camera.
    max_frames
        The most frames (None: the whole trajectory).
    progress
        Whether a tqdm bar shows the progress.
    model
        The render model (None: :func:`render_model` of the package MJCF).

    Returns
    -------
    tuple[Path, int, float]
        The video's path, its number of frames and its frame rate.

    Raises
    ------
    RenderError
        If the output is not writable or its format unsupported, ``fps`` is out of range, an
        MP4's frame size is odd, or the camera is unknown.
    """
    path = check_output(out)
    ext = path.suffix.lower()
    rate = fps if fps is not None else DEFAULT_FPS[ext]
    _check_fps(rate)
    if ext == ".gif":
        rate = gif_fps(rate)
    if ext == ".mp4" and (view.width % 2 or view.height % 2):
        raise RenderError(f"MP4 needs an even frame size, got {view.width}x{view.height}")
    if view.camera not in CAMERAS:
        raise RenderError(f"unknown camera {view.camera!r}; choose one of {list(CAMERAS)}")
    images = frames(traj, rate, view, model=model, max_frames=max_frames, progress=progress)
    # a temporary name beside the video, renamed when whole: an error or Ctrl-C leaves the
    # previous video as it was, and SIGKILL no partial file under the final name
    with files.atomic_write(path) as part:
        n = write_video(images, part, rate)
    return path, n, rate


def _check_fps(fps: float) -> None:
    if not (math.isfinite(fps) and 1.0 <= fps <= 240.0):
        raise RenderError(f"fps={fps!r} must be between 1 and 240")
