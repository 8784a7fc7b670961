"""mesh=sim: the true mesh of a task object from the object library, in the object frame."""
from __future__ import annotations

import numpy as np

from plugins.sim import objects
from registry import se3
from registry.artifacts import Capture, Masks, Mesh
from registry.contracts import MeshPlugin
from registry.options import NoOptions
from registry.options import InputError


def seen_at(capture: Capture, role: str) -> np.ndarray:
    """The object's true pose in the stereo scene's camera (the oracle's reference pose)."""
    tr = capture.truth
    T_world_obj = (tr["T_world_grasp"][capture.stereo_scene] if role == "grasp" else tr["T_world_target"])
    return se3.inv(np.asarray(tr["T_world_cam"])) @ np.asarray(T_world_obj, dtype=float)


class SimMesh(MeshPlugin):
    version = "2"

    Options = NoOptions

    def reconstruct(self, capture: Capture, masks: Masks | None, name: str) -> Mesh:
        task = (capture.truth or {}).get("task")
        if task is None:
            raise InputError("mesh=sim is an oracle: it needs a capture from capture=sim (capture.truth['task']), "
                             "which this capture does not carry; use mesh=rgbd or mesh=stereo for it")
        for role in ("grasp", "target"):
            obj = task[role]
            if name in (role, obj["name"]):
                m = objects.mesh(obj)
                return Mesh(name=obj["name"], vertices=np.asarray(m.vertices, dtype=np.float64),
                            faces=np.asarray(m.faces, dtype=np.int64), T_cam_mesh=seen_at(capture, role))
        raise KeyError(f"mesh=sim: no object '{name}' in task '{task['name']}' "
                       f"(known: {task['grasp']['name']}, {task['target']['name']})")
