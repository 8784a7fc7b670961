"""The pour task's water: free spheres, built for evaluation only (the generated videos show the vessel's
motion; what it carries decides success, not what the policy learns). ``task.particles`` configures them
(plugins/sim/task.py: count, radius, mass, friction, damping, color)."""
from __future__ import annotations

import mujoco
import numpy as np

from plugins.sim.primitives import rgba
from plugins.sim.vessels import vessel_dims


def add_particles(worldbody, cfg: dict, n: int) -> None:
    """``n`` spheres named ``particle<i>`` on free joints of the same name, parked below the table."""
    r = float(cfg["radius"])
    for i in range(n):
        b = worldbody.add_body(name=f"particle{i}", pos=[0.0, 0.0, -1.0 - 0.1 * i])
        j = b.add_freejoint(name=f"particle{i}")
        # viscous drag: a crude stand-in for water's viscosity, so the stream leaves the lip slowly
        # instead of the spheres rolling out down the tilted pitcher like balls down a chute
        j.damping[0] = float(cfg["damping"])  # the linear term (mujoco 4 allows a polynomial)
        b.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[r, 0, 0], mass=float(cfg["mass"]),
                   rgba=rgba(cfg["color"]), friction=[float(cfg["friction"]), 0.005, 0.0001],
                   condim=3, priority=1)  # the particles' friction wins over the vessel's (MuJoCo takes the max)


def joint_addresses(model, n: int) -> tuple[list[int], list[int]]:
    """(qpos address of each particle, every particle dof index)."""
    pj = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"particle{i}") for i in range(n)]
    return [int(model.jnt_qposadr[j]) for j in pj], [int(model.jnt_dofadr[j]) + k for j in pj for k in range(6)]


def fill_positions(vessel: dict, radius: float, n: int) -> np.ndarray:
    """Rest positions (n x 3, the vessel's frame) of ``n`` spheres in layers from the vessel's bottom up,
    each layer a ring touching the wall."""
    r = float(radius)
    v = vessel_dims(vessel)
    r_in = v["bottom"] - v["wall"]
    rr = max(r_in - 1.1 * r, 0.0)
    ring = max(1, min(6, int(2 * np.pi * rr / (2.2 * r))))  # particles per layer
    pts = []
    for i in range(n):
        layer, k = divmod(i, ring)
        a = 2 * np.pi * k / ring + 0.5 * layer
        pts.append([rr * np.cos(a), rr * np.sin(a), v["wall"] + r * (1.2 + 2.2 * layer)])
    return np.asarray(pts, dtype=float).reshape(-1, 3)
