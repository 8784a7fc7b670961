"""A minimal pick scene for the robot tests (independent of plugins/sim): table, mug, one robot."""
from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
import trimesh
import conf

from registry import se3
from registry.artifacts import Mesh

CONF = Path(__file__).resolve().parents[2] / "conf"

MUG_R, MUG_H, MUG_WALL, MUG_MASS = 0.032, 0.09, 0.006, 0.15
N_WALL = 16


def robot_options(name: str = "panda") -> dict:
    return conf.options("robot", name)


def make_robot(name: str = "panda", **overrides):
    from plugins.robot.urdf import UrdfRobot

    return UrdfRobot(**{**robot_options(name), **overrides})


def add_mug(spec, name: str = "mug", friction: float = 1.2):
    """A hollow-ish mug from convex pieces: bottom disc, 16 wall boxes, a handle of three boxes."""
    body = spec.worldbody.add_body(name=name, pos=[0.5, -0.12, 0.0])
    body.add_freejoint()
    kw = dict(friction=[friction, 0.01, 0.0001], condim=4, rgba=[0.55, 0.2, 0.7, 1])
    m_bottom, m_handle = 0.03, 0.02
    m_wall = (MUG_MASS - m_bottom - m_handle) / N_WALL
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[MUG_R, 0.003, 0], pos=[0, 0, 0.003],
                  mass=m_bottom, **kw)
    r_mid = MUG_R - MUG_WALL / 2
    half_chord = MUG_R * np.tan(np.pi / N_WALL)
    for k in range(N_WALL):
        a = 2 * np.pi * k / N_WALL
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[MUG_WALL / 2, half_chord, MUG_H / 2],
                      pos=[r_mid * np.cos(a), r_mid * np.sin(a), MUG_H / 2],
                      quat=[np.cos(a / 2), 0, 0, np.sin(a / 2)], mass=m_wall, **kw)
    hx = MUG_R + 0.025
    for pos, size in (([hx, 0, 0.045], [0.004, 0.005, 0.025]),
                      ([MUG_R + 0.0125, 0, 0.07], [0.0125, 0.005, 0.004]),
                      ([MUG_R + 0.0125, 0, 0.02], [0.0125, 0.005, 0.004])):
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=size, pos=pos, mass=m_handle / 3, **kw)
    return body


def mug_mesh() -> Mesh:
    """What a reconstruction would give: the closed outer shell (a 16-gon prism) and the handle."""
    prism = trimesh.creation.cylinder(radius=MUG_R / np.cos(np.pi / N_WALL), height=MUG_H, sections=N_WALL)
    prism.apply_transform(se3.rot("z", np.pi / N_WALL))  # flats where the wall boxes are
    prism.apply_translation([0, 0, MUG_H / 2])
    handle = trimesh.creation.box([0.008, 0.01, 0.05])
    handle.apply_translation([MUG_R + 0.025, 0, 0.045])
    both = trimesh.util.concatenate([prism, handle])
    return Mesh("purple mug", both.vertices, both.faces)


def box_mesh(extents, name="target") -> Mesh:
    b = trimesh.creation.box(extents)
    return Mesh(name, b.vertices, b.faces)


def build_scene(robot, elliptic: bool = True):
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.002
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    if elliptic:
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        spec.option.impratio = 10.0
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.6, 0.6, 0.02], pos=[0.4, 0, -0.02],
                            friction=[0.8, 0.01, 0.0001], rgba=[0.6, 0.5, 0.4, 1])
    add_mug(spec)
    robot.attach(spec, np.eye(4))
    model = spec.compile()
    data = mujoco.MjData(model)
    return model, data


def body_pose(model, data, name: str) -> np.ndarray:
    b = model.body(name).id
    return se3.make(data.xmat[b].reshape(3, 3), data.xpos[b])


def set_free_pose(model, data, name: str, T: np.ndarray) -> None:
    j = model.body(name).jntadr[0]
    adr = model.jnt_qposadr[j]
    pos, quat = se3.T_to_mj(T)
    data.qpos[adr:adr + 3] = pos
    data.qpos[adr + 3:adr + 7] = quat
    data.qvel[model.jnt_dofadr[j]:model.jnt_dofadr[j] + 6] = 0.0
    mujoco.mj_forward(model, data)


def grasp_mug(robot, yaw: float, grasp_plugin=None, elliptic: bool = True, xy=(0.5, -0.12)):
    """The scene with the mug at ``xy``, ``yaw``, grasped by the first antipodal grasp IK reaches.
    Returns ``(out, sim)``: ``out`` as ``pick_and_carry`` fills it; ``sim`` (model, data, handle, step,
    T_g, T_ee_obj), or None when no grasp was reached."""
    from plugins.grasp.antipodal import AntipodalGrasp
    from plugins.robot import motion

    model, data = build_scene(robot, elliptic)
    h = robot.bind(model, data)
    h.reset()
    T_obj0 = se3.trans(xy[0], xy[1], 0.0) @ se3.rot("z", yaw)
    set_free_pose(model, data, "mug", T_obj0)

    def step():
        mujoco.mj_step(model, data)

    motion.hold(step, h, 0.2)
    T_obj0 = body_pose(model, data, "mug")
    gp = grasp_plugin or AntipodalGrasp()
    far = se3.trans(3.0, 3.0, 0.05)
    lifted = T_obj0.copy()
    lifted[2, 3] += 0.2
    grasps = gp.propose(mug_mesh(), T_obj0, box_mesh([0.1, 0.1, 0.1]), far, np.tile(lifted, (5, 1, 1)),
                        robot.gripper)
    out = {"n_grasps": len(grasps), "ok": False, "stage": "grasp"}
    chosen = None
    for g in grasps:
        T_g = T_obj0 @ g.T_obj_ee
        T_pre = T_g @ se3.trans(z=-0.10)
        q_pre = h.ik(T_pre, h.home_q)
        if q_pre is None:
            continue
        if motion.plan_ee_linear(h, T_pre, T_g, 8, q_init=q_pre) is None:
            continue
        chosen = (g, T_g, T_pre, q_pre)
        break
    if chosen is None:
        out["stage"] = "ik"
        return out, None
    g, T_g, T_pre, q_pre = chosen
    out["grasp"] = g
    motion.move_to(step, h, q_pre, duration=1.5)
    if not motion.move_ee_linear(step, h, h.ee_pose(), T_g, duration=1.0, n_waypoints=8):
        out["stage"] = "approach"
        return out, None
    out["approach_err"] = se3.distance(h.ee_pose(), T_g)
    motion.actuate_gripper(step, h, True, 0.6)
    out["opening_closed"] = h.gripper_opening()
    out["touching"] = h.touching(model.body("mug").id)
    T_ee_obj = se3.inv(h.ee_pose()) @ body_pose(model, data, "mug")
    return out, (model, data, h, step, T_g, T_ee_obj)


def pick_and_carry(robot, yaw: float, grasp_plugin=None, elliptic: bool = True, xy=(0.5, -0.12)) -> dict:
    """Grasp the mug, lift 20 cm, carry 20 cm sideways while turning the wrist 30 deg, release."""
    from plugins.robot import motion

    out, sim = grasp_mug(robot, yaw, grasp_plugin, elliptic, xy)
    if sim is None:
        return out
    model, data, h, step, T_g, T_ee_obj = sim
    # lift, then carry sideways while turning 30 deg about world z
    T_up = se3.trans(z=0.2) @ T_g
    out["stage"] = "lift"
    if not motion.move_ee_linear(step, h, h.ee_pose(), T_up, duration=1.5, n_waypoints=10):
        return out
    c = T_up[:3, 3]
    T_carry = se3.trans(*(c + [0.0, 0.2, 0.0])) @ se3.rot("z", np.deg2rad(30)) @ se3.trans(*(-c)) @ T_up
    out["stage"] = "carry"
    if not motion.move_ee_linear(step, h, h.ee_pose(), T_carry, duration=2.0, n_waypoints=12):
        return out
    motion.hold(step, h, 0.3)
    T_obj = body_pose(model, data, "mug")
    expected = T_carry @ T_ee_obj  # where the mug would be if it had not moved in the hand
    out["carry_err"] = se3.distance(T_obj, expected)
    out["slip"] = se3.distance(se3.inv(h.ee_pose()) @ T_obj, T_ee_obj)
    out["z_held"] = float(T_obj[2, 3])
    motion.actuate_gripper(step, h, False, 1.0)
    out["z_released"] = float(body_pose(model, data, "mug")[2, 3])
    out["stage"] = "done"
    out["ok"] = bool(out["carry_err"][0] < 0.015 and out["z_released"] < 0.08)
    return out
