"""What the Foxglove 3D view shows of a run: the body frames (``foxglove.FrameTransforms``)
and the segment shapes in them (``foxglove.SceneUpdate``), from the MuJoCo model."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from mjhop.kinematics import Kinematics
from mjhop.params import BODIES
from mjhop.runlog.schema import WORLD_FRAME, stamp


class FrameProbe:
    """Body poses at a configuration q, computed by ``mj_kinematics`` on a separate ``MjData``,
    so that logging cannot perturb the simulation (the simulator's own derived fields are one
    step stale after ``mj_step2``; the state's derived quantities come from the simulator's
    :class:`~mjhop.sim.Sampler`, on a separate ``MjData`` too). The numpy views are made once:
    each attribute access builds a new one."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.kinematics = Kinematics(model)
        p = self.kinematics.data
        self.bodies = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in BODIES]
        self._xpos, self._xquat = p.xpos, p.xquat

    def update(self, qpos: np.ndarray | list[float]) -> None:
        """Set q and compute the body poses."""
        self.kinematics.pose(qpos)

    def transforms(self, t: float) -> dict[str, Any]:
        """foxglove.FrameTransforms: world -> each body frame."""
        ts = stamp(t)
        xpos, xquat = self._xpos.tolist(), self._xquat.tolist()
        out = []
        for name, i in zip(BODIES, self.bodies):
            x, y, z = xpos[i]
            w, qx, qy, qz = xquat[i]
            out.append(
                {
                    "timestamp": ts,
                    "parent_frame_id": WORLD_FRAME,
                    "child_frame_id": name,
                    "translation": {"x": x, "y": y, "z": z},
                    "rotation": {"x": qx, "y": qy, "z": qz, "w": w},
                }
            )
        return {"transforms": out}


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
    the body's frame, shown until replaced (lifetime 0)."""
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
