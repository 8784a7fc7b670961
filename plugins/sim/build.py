"""The task's scene as a ``mujoco.MjSpec``: physics options, lights, the table, the task's two objects
(convex parts from the object library), the water particles and the stereo camera pair.

World frame: table top at z = 0, robot base at the origin, x away from the robot, z up. The target is
fixed (a mocap body named ``target``, so a drifting target can still be shown); the grasped object is
the body ``grasp`` on the free joint ``grasp_free``. Cameras: ``zed`` and ``zed_right``.
"""
from __future__ import annotations

import mujoco
import numpy as np

from plugins.sim import objects
from plugins.sim.primitives import rgba
from plugins.sim.camera import mj_camera_pose
from plugins.sim.particles import add_particles
from plugins.sim.task import target_pose
from registry import se3

TABLE_RGBA = (0.09, 0.09, 0.09, 1.0)


def add_object(spec: mujoco.MjSpec, body, obj: dict, prefix: str, mass: float | None = None, condim: int = 3,
               friction: float = 1.0) -> None:
    """The object's convex parts as geoms ``<prefix>/<i>`` of ``body`` (mass split by volume)."""
    mat = f"{prefix}_mat"
    spec.add_material(name=mat, rgba=rgba(obj["color"]), specular=0.15, shininess=0.2, reflectance=0.0)
    parts = objects.parts(obj)
    vol = sum(p.volume for p in parts)
    for i, p in enumerate(parts):
        kw = dict(name=f"{prefix}/{i}", pos=p.pos, quat=p.quat_wxyz, material=mat,
                  condim=condim, friction=[friction, 0.01, 0.0001])
        if p.kind == "box":
            kw.update(type=mujoco.mjtGeom.mjGEOM_BOX, size=list(p.size))
        else:
            kw.update(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[p.size[0], p.size[1], 0.0])
        if mass is not None:
            kw["mass"] = mass * p.volume / vol
        body.add_geom(**kw)


def _options_and_visual(spec: mujoco.MjSpec, width: int, height: int) -> None:
    spec.option.timestep = 0.002
    # an elliptic friction cone holds a parallel-jaw grasp without creeping (pyramidal lets the mug turn)
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0
    vis = spec.visual
    vis.global_.offwidth = max(width, 1280)
    vis.global_.offheight = max(height, 960)
    vis.quality.offsamples = 0
    vis.quality.shadowsize = 2048  # the key light casts shadows
    vis.headlight.ambient = [0.15, 0.15, 0.15]
    vis.headlight.diffuse = [0.12, 0.12, 0.12]
    vis.headlight.specular = [0.0, 0.0, 0.0]
    vis.rgba.haze = [0.0, 0.0, 0.0, 1.0]
    spec.stat.extent = 2.0
    spec.stat.center = [0.5, 0.0, 0.1]
    vis.map.znear = 0.01  # x extent: 2 cm
    vis.map.zfar = 5.0  # x extent: 10 m


def build_spec(task: dict, T_world_cam: np.ndarray, fovy: float, width: int, height: int,
               n_particles: int = 0, baseline: float = 0.12, free_target: bool = False) -> mujoco.MjSpec:
    """The scene of a loaded task (plugins.sim.task.load_task) with its camera at ``T_world_cam``
    (OpenCV) and the right camera ``baseline`` along its x. The target is a mocap body (the videos move
    it at will), or with ``free_target`` a free body of its mass (the rollout: a push moves it)."""
    spec = mujoco.MjSpec()
    spec.modelname = f"marionette_{task['name']}"
    _options_and_visual(spec, width, height)

    wb = spec.worldbody
    # a directional key light with shadows and a weak fill: objects have a lit and a shaded side, as under
    # a room's lamp (a segmenter must hold the shaded side, not only the lit one)
    for d, pos, level, shadow in (([0.3, 0.6, -1.0], [-0.3, -0.6, 2.0], 0.85, True),
                                  ([-0.4, 0.3, -1.0], [1.0, -0.6, 2.0], 0.2, False)):
        wb.add_light(name=f"light{len(spec.lights)}", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                     dir=d, pos=pos, diffuse=[level] * 3, specular=[0.05, 0.05, 0.05], castshadow=shadow)
    # table: an infinite collision plane at z = 0 (native multi-contact with boxes and cylinders)
    # drawn as a dark slab of finite size; beyond it the void renders black, depth invalid
    wb.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.6, 0.75, 0.01],
                pos=[0.5, 0.0, 0.0], rgba=TABLE_RGBA, friction=[1.0, 0.01, 0.0001], condim=4)
    wb.add_geom(name="table_slab", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.6, 0.75, 0.02],
                pos=[0.5, 0.0, -0.0205], rgba=TABLE_RGBA, contype=0, conaffinity=0)

    tgt = task["target"]
    p, q = se3.T_to_mj(target_pose(task))
    tb = wb.add_body(name="target", pos=p, quat=q, mocap=not free_target)
    if free_target:
        tb.add_freejoint(name="target_free")
    add_object(spec, tb, tgt, "target", mass=float(tgt["mass"]) if free_target else None,
               friction=float(tgt["friction"]), condim=4)

    g = task["grasp"]
    gb = wb.add_body(name="grasp", pos=[0.5, -0.15, 0.0])
    gb.add_freejoint(name="grasp_free")
    add_object(spec, gb, g, "grasp", mass=float(g["mass"]), condim=int(g["condim"]), friction=float(g["friction"]))

    add_particles(wb, task["particles"], n_particles)
    for name, T in (("zed", T_world_cam), ("zed_right", T_world_cam @ se3.trans(baseline))):
        p, q = se3.T_to_mj(mj_camera_pose(T))
        wb.add_camera(name=name, pos=p, quat=q, fovy=fovy)
    return spec
