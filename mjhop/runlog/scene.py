"""What the Foxglove 3D view shows of a run: the body frames (``foxglove.FrameTransforms``)
and the segment shapes in them (``foxglove.SceneUpdate``), from the MuJoCo model."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from mjhop.params import BODIES
from mjhop.runlog.schema import WORLD_FRAME, dumps, stamp

#: Body-frame columns of a frame: translation x, y, z, then the rotation x, y, z, w (``xquat``
#: is w, x, y, z), in the order of ``foxglove.FrameTransform``.
_POSE_COLUMNS = (0, 1, 2, 4, 5, 6, 3)


def frame_transforms(sec: Any, nsec: Any, poses: Sequence[Sequence[Any]]) -> dict[str, Any]:
    """foxglove.FrameTransforms: world -> each body of :data:`~mjhop.params.BODIES`, stamped
    {sec, nsec}, a body's pose being [x, y, z, qx, qy, qz, qw].

    Parameters
    ----------
    sec
        The stamp's whole seconds.
    nsec
        The stamp's nanoseconds.
    poses
        One pose [x, y, z, qx, qy, qz, qw] (m; unit quaternion) per body of
        :data:`~mjhop.params.BODIES`, in that order.

    Returns
    -------
    dict[str, Any]
        The ``foxglove.FrameTransforms`` message, ready for
        :func:`~mjhop.runlog.schema.dumps`.

    Raises
    ------
    ValueError
        ``poses`` does not have one pose per body.
    """
    ts = {"sec": sec, "nsec": nsec}
    return {
        "transforms": [
            {
                "timestamp": ts,
                "parent_frame_id": WORLD_FRAME,
                "child_frame_id": name,
                "translation": {"x": x, "y": y, "z": z},
                "rotation": {"x": qx, "y": qy, "z": qz, "w": w},
            }
            for name, (x, y, z, qx, qy, qz, w) in zip(BODIES, poses, strict=True)
        ]
    }


def _frames_template() -> bytes:
    """:func:`frame_transforms` as :func:`~mjhop.runlog.schema.dumps` writes it, to be filled in
    two steps: ``%d`` for each body's stamp (sec, nsec), then ``%s`` for each number. Every
    message has the same keys in the same order, so only the numbers change."""
    numbers = [["\0s"] * len(_POSE_COLUMNS)] * len(BODIES)
    text = dumps(frame_transforms("\0d", "\0d", numbers)).replace(b"%", b"%%%%")
    text = text.replace(b'"\\u0000d"', b"%d").replace(b'"\\u0000s"', b"%%s")
    assert text.count(b"%d") == 2 * len(BODIES)
    assert text.count(b"%%s") == len(BODIES) * len(_POSE_COLUMNS)
    return text


#: one frame's template and a NUL after it, which no message holds
_TEMPLATE = _frames_template() + b"\0"


def frame_messages(times: Sequence[float], poses: np.ndarray) -> list[bytes]:
    """The ``foxglove.FrameTransforms`` JSON message of each time and body poses (N, bodies, 7),
    the bytes of ``dumps(frame_transforms(*stamp(t).values(), poses[i]))``: the numbers are
    formatted by one :func:`~mjhop.runlog.schema.dumps` call, and all the frames are filled in
    at once, a NUL after each.

    Parameters
    ----------
    times
        The simulated times (s), N of them.
    poses
        The body poses at each time, shape (N, bodies, 7): x, y, z, qx, qy, qz, qw.

    Returns
    -------
    list[bytes]
        One JSON message per time (empty if there are no times).
    """
    if not len(times):
        return []
    numbers = dumps(np.asarray(poses, dtype=float).ravel().tolist())[1:-1].split(b",")
    stamps = tuple(v for t in times for v in tuple(stamp(t).values()) * len(BODIES))
    text = (_TEMPLATE * len(times)) % stamps % tuple(numbers)
    return text.split(b"\0")[:-1]


class FrameProbe:
    """The body frames at configurations q (:meth:`messages`), computed by ``mj_kinematics`` on
    ``data``, a scratch ``MjData`` of ``model`` (default a new one; when logging, the sampler's
    probe, :attr:`mjhop.sim.Sampler.probe`), so that logging cannot perturb the simulation (the
    simulator's own derived fields are one step stale after ``mj_step2``). The numpy views are
    made once: each attribute access builds a new one.

    Parameters
    ----------
    model
        The hopper's MuJoCo model.
    data
        A scratch data of ``model`` (None: a new one).
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData | None = None) -> None:
        self.model = model
        self.data = mujoco.MjData(model) if data is None else data
        self.bodies = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in BODIES]
        self._qpos, self._xpos, self._xquat = self.data.qpos, self.data.xpos, self.data.xquat

    def poses(self, qpos: np.ndarray) -> np.ndarray:
        """The body poses (N, bodies, 7: x, y, z, qx, qy, qz, qw) at each row of qpos (N, nq).

        Parameters
        ----------
        qpos
            The configurations q, shape (N, nq).

        Returns
        -------
        numpy.ndarray
            The poses of the bodies of :data:`~mjhop.params.BODIES`, shape (N, bodies, 7).
        """
        m, d = self.model, self.data
        xpos = np.empty((len(qpos), *self._xpos.shape))
        xquat = np.empty((len(qpos), *self._xquat.shape))
        for i, q in enumerate(qpos):
            self._qpos[:] = q
            mujoco.mj_kinematics(m, d)
            xpos[i] = self._xpos
            xquat[i] = self._xquat
        return np.concatenate((xpos, xquat), axis=2)[:, self.bodies][:, :, _POSE_COLUMNS]

    def messages(self, times: Sequence[float], qpos: np.ndarray) -> list[bytes]:
        """The ``foxglove.FrameTransforms`` JSON message at each (t, q).

        Parameters
        ----------
        times
            The simulated times (s), N of them.
        qpos
            The configurations q at those times, shape (N, nq).

        Returns
        -------
        list[bytes]
            One JSON message per time (:func:`frame_messages`).
        """
        return frame_messages(times, self.poses(qpos))


def _xyz(x: float, y: float, z: float) -> dict[str, float]:
    return {"x": x, "y": y, "z": z}


def _geom_pose(model: mujoco.MjModel, g: int, offset: float = 0.0) -> dict[str, Any]:
    """foxglove.Pose of geom g (or of the point ``offset`` along its axis) in its body frame."""
    quat = model.geom_quat[g]
    shift = np.zeros(3)
    mujoco.mju_rotVecQuat(shift, np.array([0.0, 0.0, offset]), quat)
    w, qx, qy, qz = quat.tolist()
    return {
        "position": _xyz(*(model.geom_pos[g] + shift).tolist()),
        "orientation": {"x": qx, "y": qy, "z": qz, "w": w},
    }


def _geom_primitives(model: mujoco.MjModel, g: int) -> dict[str, list[dict[str, Any]]]:
    """Geom g as Foxglove primitives: a capsule is a cylinder and two spheres; the floor plane
    a thin 40 m x 1 m slab under z = its height."""
    mat = int(model.geom_matid[g])
    r, gr, b, a = (model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]).tolist()
    color = {"r": r, "g": gr, "b": b, "a": a}
    size = model.geom_size[g].tolist()
    typ = int(model.geom_type[g])
    out: dict[str, list[dict[str, Any]]] = {"cubes": [], "spheres": [], "cylinders": []}
    if typ == mujoco.mjtGeom.mjGEOM_PLANE:
        x, y, z = model.geom_pos[g].tolist()
        level = {
            "position": _xyz(x, y, z - 0.001),
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
        }
        out["cubes"].append({"pose": level, "size": _xyz(40.0, 1.0, 0.002), "color": color})
    elif typ == mujoco.mjtGeom.mjGEOM_SPHERE:
        d = 2 * size[0]
        out["spheres"].append({"pose": _geom_pose(model, g), "size": _xyz(d, d, d), "color": color})
    elif typ in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER):
        d, h = 2 * size[0], 2 * size[1]
        out["cylinders"].append(
            {
                "pose": _geom_pose(model, g),
                "size": _xyz(d, d, h),
                "bottom_scale": 1.0,
                "top_scale": 1.0,
                "color": color,
            }
        )
        if typ == mujoco.mjtGeom.mjGEOM_CAPSULE:
            for end in (-size[1], size[1]):
                pose = _geom_pose(model, g, end)
                out["spheres"].append({"pose": pose, "size": _xyz(d, d, d), "color": color})
    elif typ == mujoco.mjtGeom.mjGEOM_BOX:
        dims = _xyz(*(2 * s for s in size))
        out["cubes"].append({"pose": _geom_pose(model, g), "size": dims, "color": color})
    return out


def scene(model: mujoco.MjModel) -> dict[str, Any]:
    """foxglove.SceneUpdate: one entity per body (and the world), its geoms as primitives in
    the body's frame, shown until replaced (lifetime 0).

    Parameters
    ----------
    model
        The MuJoCo model whose geoms are shown (planes, spheres, capsules, cylinders, boxes).

    Returns
    -------
    dict[str, Any]
        The ``foxglove.SceneUpdate`` message, stamped at time 0.
    """
    prims: dict[int, dict[str, list[dict[str, Any]]]] = {}
    for g in range(model.ngeom):
        lists = prims.setdefault(
            int(model.geom_bodyid[g]), {"cubes": [], "spheres": [], "cylinders": []}
        )
        for kind, items in _geom_primitives(model, g).items():
            lists[kind].extend(items)
    entities = []
    for body, lists in prims.items():
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body) if body else WORLD_FRAME
        entities.append(
            {
                "timestamp": stamp(0.0),
                "frame_id": name,
                "id": name,
                "lifetime": {"sec": 0, "nsec": 0},
                "frame_locked": True,
                "metadata": [],
                "arrows": [],
                **lists,
                "lines": [],
                "triangles": [],
                "texts": [],
                "models": [],
            }
        )
    return {"deletions": [], "entities": entities}
