"""Contact queries a robot handle answers on its MuJoCo model (shared by every MuJoCo robot plugin)."""
from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np


def prefixed_bodies(model, prefix: str) -> set[int]:
    """Ids of the bodies whose names start with ``prefix`` (the bodies of one attached robot)."""
    return {i for i in range(model.nbody) if model.body(i).name.startswith(prefix)}


def fingers_touch(model, data, finger_bodies: Sequence[int], body_id: int) -> bool:
    """Whether every finger body is in contact with body ``body_id``."""
    hit = set()
    for c in data.contact[: data.ncon]:
        b1, b2 = model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2]
        for fb in finger_bodies:
            if (b1 == fb and b2 == body_id) or (b2 == fb and b1 == body_id):
                hit.add(fb)
    return len(hit) == len(finger_bodies) and len(hit) > 0


def arm_collides(model, data, qadr: np.ndarray, q: np.ndarray, robot_bodies: set[int],
                 finger_bodies: Iterable[int], ignore_bodies: Iterable[int]) -> bool:
    """Whether the arm set kinematically at ``q`` (qpos addresses ``qadr``) penetrates anything outside
    the robot (fingers excepted, bodies in ``ignore_bodies`` too); the state is restored after."""
    import mujoco

    fingers, ignore = {int(b) for b in finger_bodies}, {int(b) for b in ignore_bodies}
    saved = data.qpos.copy()
    data.qpos[qadr] = q
    mujoco.mj_forward(model, data)
    hit = False
    for c in data.contact[: data.ncon]:
        if c.dist >= 0:
            continue
        b1, b2 = int(model.geom_bodyid[c.geom1]), int(model.geom_bodyid[c.geom2])
        for a, b in ((b1, b2), (b2, b1)):
            if a in robot_bodies and a not in fingers and b not in robot_bodies and b not in ignore:
                hit = True
    data.qpos[:] = saved
    mujoco.mj_forward(model, data)
    return hit
