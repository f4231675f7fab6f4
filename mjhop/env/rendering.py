"""Frames of ``mjhop/Hopper-v0``: off-screen through :func:`mjhop.pictures.video.make_renderer`, or
MuJoCo's passive viewer (``"human"``, paced to real time)."""

from __future__ import annotations

import os
import sys
import time
from typing import Any

import mujoco
import numpy as np

from mjhop.quantities import ROOT_BODY
from mjhop.sim import Simulator

DEFAULT_CAMERA_CONFIG: dict[str, float] = {
    "trackbodyid": ROOT_BODY,
    "distance": 3.0,
    "azimuth": 90.0,
    "elevation": -5.0,
}


def display_available() -> bool:
    """Whether MuJoCo's viewer can open a window (on Linux it needs DISPLAY or WAYLAND_DISPLAY;
    without one it would end the process).

    Returns
    -------
    bool
        True off Linux, or on Linux when DISPLAY or WAYLAND_DISPLAY is set.
    """
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def make_camera(model: mujoco.MjModel, camera: str | int | None) -> int | mujoco.MjvCamera:
    """The camera for the renderer.

    Parameters
    ----------
    model
        The MuJoCo model (its cameras).
    camera
        ``None``: a camera tracking the CoM from the side; a name or id: an MJCF camera (-1:
        MuJoCo's free camera).

    Returns
    -------
    int | mujoco.MjvCamera
        The camera id, or for ``None`` a tracking :class:`mujoco.MjvCamera` set from
        :data:`DEFAULT_CAMERA_CONFIG`.

    Raises
    ------
    ValueError
        If the name is not a camera of the MJCF, or the id is outside -1 .. ncam - 1.
    """
    if camera is None:
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        cam.trackbodyid = int(DEFAULT_CAMERA_CONFIG["trackbodyid"])
        cam.distance = DEFAULT_CAMERA_CONFIG["distance"]
        cam.azimuth = DEFAULT_CAMERA_CONFIG["azimuth"]
        cam.elevation = DEFAULT_CAMERA_CONFIG["elevation"]
        return cam
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)]
    if isinstance(camera, str):
        cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if cid < 0:
            raise ValueError(f"camera={camera!r} is not in the MJCF; cameras: {names}")
        return int(cid)
    if not -1 <= int(camera) < model.ncam:
        raise ValueError(f"camera={camera!r}: ids run from -1 (free) to {model.ncam - 1}")
    return int(camera)


class View:
    """The env's renderer and viewer, created on first use.

    Parameters
    ----------
    sim
        The simulator whose model and data are drawn.
    width
        Frame width (pixels).
    height
        Frame height (pixels).
    camera
        The camera, as for :func:`make_camera`.
    dt
        The env step (s): ``"human"`` frames are paced to one per ``dt`` of wall time.

    Raises
    ------
    ValueError
        If ``camera`` names no camera of the MJCF (:func:`make_camera`).
    """

    def __init__(
        self, sim: Simulator, width: int, height: int, camera: str | int | None, dt: float
    ) -> None:
        self.sim, self.width, self.height, self.dt = sim, width, height, dt
        self.camera = make_camera(sim.model, camera)
        self._renderer: mujoco.Renderer | None = None
        self._viewer: Any = None
        self._last_frame_wall = 0.0

    def _offscreen(self) -> mujoco.Renderer:
        if self._renderer is None:
            from mjhop.pictures.video import make_renderer

            self._renderer = make_renderer(self.sim.model, self.width, self.height)
        self._renderer.update_scene(self.sim.data, camera=self.camera)
        return self._renderer

    def render(self, mode: str) -> np.ndarray | None:
        """A frame in ``mode`` (``None`` in ``"human"``).

        Parameters
        ----------
        mode
            ``"rgb_array"``, ``"depth_array"`` or ``"human"`` (sync the passive viewer).

        Returns
        -------
        numpy.ndarray | None
            (height, width, 3) uint8 for ``"rgb_array"``, (height, width) float32 depth (m)
            for ``"depth_array"``, ``None`` for ``"human"``.
        """
        if mode == "human":
            self._human()
            return None
        r = self._offscreen()
        if mode == "depth_array":
            r.enable_depth_rendering()
        else:
            r.disable_depth_rendering()
            r.disable_segmentation_rendering()
        frame: np.ndarray = r.render()
        return frame

    def segmentation(self) -> np.ndarray:
        """A segmentation frame of the current state.

        Returns
        -------
        numpy.ndarray
            (height, width, 2) int32: per pixel the object id and type (mjtObj), -1 if none.
        """
        r = self._offscreen()
        r.enable_segmentation_rendering()
        frame: np.ndarray = r.render()
        r.disable_segmentation_rendering()
        return frame

    def _human(self) -> None:
        if self._viewer is None:
            import mujoco.viewer

            self._viewer = mujoco.viewer.launch_passive(self.sim.model, self.sim.data)
        self._viewer.sync()
        wait = self.dt - (time.perf_counter() - self._last_frame_wall)
        if wait > 0:
            time.sleep(wait)
        self._last_frame_wall = time.perf_counter()

    def close(self) -> None:
        """Close the renderer and the viewer, if open; safe to call twice."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
