"""The robot alone as a ``mujoco.MjSpec``: the URDF (as ``description.mujoco_urdf`` gives it) with
position actuators, gravity compensation, finger friction, a ``grasp`` site and, for URDFs without a
hand, an added parallel-jaw gripper of boxes (``add_parallel_jaw``).

A joint without limits (a URDF ``continuous`` joint) is a MuJoCo hinge without range; its actuator's
control is then unlimited too.
"""
from __future__ import annotations

import numpy as np

from registry import se3
from registry.options import ConfigError

from plugins.robot.options import AddedGripper, UrdfRobotOptions


def per_joint(v, n: int) -> list:
    """One value per joint from a number or a per-joint tuple."""
    return list(v) if isinstance(v, (list, tuple)) else [v] * n


def build_spec(text: str, o: UrdfRobotOptions, finger_joints: list[str], q_open: list[float],
               q_closed: list[float], T_ee_grasp: np.ndarray):
    """The MjSpec of the robot (base at the origin, names unprefixed)."""
    import mujoco

    child = mujoco.MjSpec.from_string(text)
    a, g, n = o.arm, o.gripper, len(o.arm_joints)
    kp, kv = per_joint(a.kp, n), per_joint(a.kv, n)
    damping, armature = per_joint(a.damping, n), per_joint(a.armature, n)

    if g.add:
        add_parallel_jaw(child, o.ee_frame, T_ee_grasp, finger_joints, g.add, q_open, g.max_opening)

    # gravity compensation on every robot body; optional self-collision off (visual geoms stay visual)
    for body in child.bodies:
        if body.name != "world" and a.gravcomp:
            body.gravcomp = 1.0
    for geom in child.geoms:
        if geom.contype == 0 and geom.conaffinity == 0:
            continue
        if not a.self_collision:
            geom.contype, geom.conaffinity = 2, 1  # robot-robot: no contact; robot-world: contact
        if a.rgba is not None:
            geom.rgba = list(a.rgba)

    for i, jn in enumerate(o.arm_joints):
        j = child.joint(jn)
        if j is None:
            raise ConfigError(f"robot.arm_joints: '{jn}' is not in the MuJoCo model of {o.description}")
        j.damping = [damping[i], 0.0, 0.0] if np.ndim(j.damping) else damping[i]
        j.armature = armature[i]
        act = child.add_actuator()
        act.name = f"act_{jn}"
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.target = jn
        act.set_to_position(kp=float(kp[i]), kv=float(kv[i]) if kv[i] > 0 else -1)
        if _limited(j):
            act.ctrllimited = 1
            act.ctrlrange = list(j.range)
        else:
            act.ctrllimited = 0

    _fingers(child, o, finger_joints, q_open, q_closed)

    ee = child.body(o.ee_frame)
    if ee is None:
        raise ConfigError(f"robot.ee_frame: '{o.ee_frame}' is not a body of the MuJoCo model")
    site = ee.add_site()
    site.name = "grasp"
    site.pos, site.quat = se3.T_to_mj(T_ee_grasp)
    site.size = [0.005, 0.005, 0.005]
    site.group = 4
    return child


def _limited(j) -> bool:
    import mujoco

    if j.limited == mujoco.mjtLimited.mjLIMITED_TRUE:
        return True
    if j.limited == mujoco.mjtLimited.mjLIMITED_FALSE:
        return False
    return bool(j.range[1] > j.range[0])  # auto: limited when a range is given


def _fingers(child, o: UrdfRobotOptions, finger_joints, q_open, q_closed) -> None:
    """Fingers: friction for holding by contact, position actuators with a force limit.

    ``couple: true`` keeps (or adds) a joint equality finger2 = finger1 and drives finger1 only; false
    drives every finger with its own actuator (each pushes with ``force``) and drops the URDF's mimic
    equalities, whose softness on light fingers lets the pads pass through thin walls."""
    import mujoco

    g = o.gripper
    fingers = set(finger_joints)
    joint_eqs = [e for e in child.equalities if e.type == mujoco.mjtEq.mjEQ_JOINT
                 and (e.name1 in fingers or e.name2 in fingers)]
    if g.couple:
        slaved = {e.name1 for e in joint_eqs}
        if len(finger_joints) == 2 and not slaved:
            _centre(child, finger_joints)
            slaved = {finger_joints[1]}
    else:
        for e in joint_eqs:
            child.delete(e)
        slaved = set()
        if g.centred and len(finger_joints) == 2:
            _centre(child, finger_joints)
    finger_bodies = set()
    for i, fj in enumerate(finger_joints):
        j = child.joint(fj)
        if j is None:
            raise ConfigError(f"robot.gripper.joints: '{fj}' is not in the MuJoCo model of {o.description}")
        j.damping = [g.damping, 0.0, 0.0] if np.ndim(j.damping) else g.damping
        j.armature = g.armature  # reflected inertia of the finger drive
        finger_bodies.add(j.parent.name)
        if fj in slaved:
            continue
        act = child.add_actuator()
        act.name = f"act_{fj}"
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.target = fj
        act.set_to_position(kp=float(g.kp))
        lo, hi = sorted([q_open[i], q_closed[i]])
        act.ctrllimited = 1
        act.ctrlrange = [lo, hi]
        act.forcelimited = 1
        act.forcerange = [-float(g.force), float(g.force)]
    for geom in child.geoms:
        if geom.parent is not None and geom.parent.name in finger_bodies:
            if geom.contype == 0 and geom.conaffinity == 0:
                continue  # a visual
            geom.friction = list(g.friction)
            geom.condim = int(g.condim)
            geom.priority = int(g.priority)  # the pads' friction and solref win
            if g.solref is not None:
                geom.solref = list(g.solref)
            if g.solimp is not None:
                geom.solimp = list(g.solimp)
            if g.rgba is not None:
                geom.rgba = list(g.rgba)


def _centre(child, finger_joints) -> None:
    """Hold two separately driven fingers symmetric (finger2 = finger1), as a real hand's geared fingers
    are (``gripper.centred``): both push at their force limit on a held object, so without it the pair has
    no preferred place along the closing axis and drifts with the object under a steady sideways load.
    The actuators still press; the equality only centres. Off by default: with it a finger blocked on
    release keeps the other from opening, and in the rollout that cost more than the drift did."""
    import mujoco

    e = child.add_equality()
    e.type = mujoco.mjtEq.mjEQ_JOINT
    e.name1, e.name2 = finger_joints[1], finger_joints[0]


def add_parallel_jaw(child, ee_frame: str, T_ee_grasp: np.ndarray, names: list[str], add: AddedGripper,
                     q_open: list[float], max_opening: float) -> None:
    """Build a two-finger prismatic gripper from boxes on ``ee_frame`` (for URDFs without a hand).

    ``palm`` (half sizes, box centred on the grasp z axis, its far face ``finger`` length behind the
    grasp origin), ``finger`` half sizes of each finger box, ``mass`` of palm and fingers, ``tip``: how
    far the fingertips reach beyond the grasp origin (default ``finger`` z: the pads' centre is the
    origin; small values pinch thin objects lying on a table).
    Fingers slide along the grasp y axis; joint value = half opening.
    """
    import mujoco

    ee = child.body(ee_frame)
    fx, fy, fz = add.finger
    px, py, pz = add.palm
    mass = float(add.mass)
    tip = float(fz if add.tip is None else add.tip)
    # palm box: centred on the approach axis, its front face at the fingers' back end (z_grasp = tip - 2 fz)
    palm_c = T_ee_grasp @ np.array([0.0, 0.0, tip - 2 * fz - pz, 1.0])
    palm = ee.add_body()
    palm.name = "gripper_palm"
    palm.pos, palm.quat = palm_c[:3], se3.T_to_mj(T_ee_grasp)[1]
    palm.mass = mass * 0.7
    palm.inertia = [1e-4, 1e-4, 1e-4]
    palm.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[px, py, pz], rgba=[0.2, 0.2, 0.2, 1])
    qo = float(max(q_open))
    for side, name in zip((1.0, -1.0), names):
        f = palm.add_body()
        f.name = name + "_link"
        f.pos = [0.0, 0.0, pz]  # finger bodies at the palm's front face
        f.mass = mass * 0.15
        f.inertia = [1e-5, 1e-5, 1e-5]
        j = f.add_joint()
        j.name = name
        j.type = mujoco.mjtJoint.mjJNT_SLIDE
        j.axis = [0.0, side, 0.0]
        j.range = [0.0, max(qo, float(max_opening) / 2)]
        # box inner face at y = side * q at q = 0 (touching the axis)
        f.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[fx, fy, fz], pos=[0.0, side * fy, fz],
                   rgba=[0.3, 0.3, 0.3, 1])
