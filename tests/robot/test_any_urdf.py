"""Any URDF arm by YAML: a description written here (box meshes MuJoCo cannot read, continuous joints)
builds, compiles, agrees with Pinocchio and solves IK; descriptions the plugin cannot use fail at
construction with one line naming the robot YAML key.

trimesh exports COLLADA only with ``pycollada``, which the project does not install: the ``.dae`` case
runs where it is there; ``.ply`` and ``.off`` (also unreadable by MuJoCo) always run.
"""
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import importlib.util

import mujoco
import numpy as np
import pytest
import trimesh

from plugins.robot.urdf import UrdfRobot
from registry import se3
from registry.options import ConfigError

HAS_COLLADA = importlib.util.find_spec("collada") is not None

INERTIAL = ('<inertial><mass value="{m}"/><inertia ixx="{i}" iyy="{i}" izz="{i}" ixy="0" ixz="0" iyz="0"/>'
            '</inertial>')
# name, type, parent, child, origin xyz, axis
JOINTS = [("j1", "revolute", "base", "l1", "0 0 0.1", "0 0 1"),
          ("j2", "continuous", "l1", "l2", "0 0 0.1", "0 1 0"),
          ("j3", "revolute", "l2", "l3", "0 0 0.3", "0 1 0"),
          ("j4", "continuous", "l3", "l4", "0 0 0.25", "0 0 1"),
          ("j5", "revolute", "l4", "l5", "0 0 0.05", "0 1 0"),
          ("j6", "continuous", "l5", "tool", "0 0 0.05", "0 0 1")]
ARM = [j[0] for j in JOINTS]


def write_arm(folder, ext: str = "ply", mesh_bytes: bytes | None = None, visual_ext: str | None = None) -> str:
    """A 6-joint arm (3 continuous joints) whose links' collision meshes are boxes in ``.<ext>`` files."""
    box = trimesh.creation.box([0.05, 0.05, 0.1])
    box.apply_translation([0, 0, 0.05])
    mesh = folder / f"link.{ext}"
    if mesh_bytes is None:
        box.export(mesh)
    else:
        mesh.write_bytes(mesh_bytes)
    links = []
    for name in ["base", "l1", "l2", "l3", "l4", "l5", "tool"]:
        geo = f'<geometry><mesh filename="{mesh.name}"/></geometry>' if name != "tool" else \
              '<geometry><box size="0.02 0.02 0.02"/></geometry>'
        vis = ""
        if visual_ext and name != "tool":
            box.export(folder / f"visual.{visual_ext}")
            vis = f'<visual><geometry><mesh filename="visual.{visual_ext}"/></geometry></visual>'
        links.append(f'<link name="{name}">{vis}<collision>{geo}</collision>{INERTIAL.format(m=0.5, i=0.005)}</link>')
    joints = []
    for n, t, p, c, xyz, axis in JOINTS:
        lim = '<limit lower="-2.5" upper="2.5" effort="100" velocity="2"/>' if t == "revolute" else ""
        joints.append(f'<joint name="{n}" type="{t}"><parent link="{p}"/><child link="{c}"/>'
                      f'<origin xyz="{xyz}"/><axis xyz="{axis}"/>{lim}</joint>')
    path = folder / "arm.urdf"
    path.write_text(f'<robot name="testarm">{"".join(links)}{"".join(joints)}</robot>')
    return str(path)


def options(urdf: str, **over) -> dict:
    o = {
        "label": "testarm", "description": urdf, "ee_frame": "tool", "arm_joints": ARM,
        "home": [0.0, 0.5, 1.0, 0.0, 1.2, 0.0], "grasp_offset": {"xyz": [0.0, 0.0, 0.1]},
        "arm": {"kp": 500.0, "damping": 20.0, "armature": 0.05},
        "gripper": {"add": {"palm": [0.02, 0.05, 0.015], "finger": [0.008, 0.005, 0.03], "mass": 0.2},
                    "open": 0.04, "closed": 0.0, "max_opening": 0.08, "spheres": [[0, 0, 0, 0.02]]},
    }
    o.update(over)
    return o


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MARIONETTE_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _compiled(robot, T_wb=np.eye(4)):
    spec = mujoco.MjSpec()
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 2, 0.1], pos=[0, 0, -0.5])
    robot.attach(spec, T_wb)
    model = spec.compile()
    data = mujoco.MjData(model)
    return model, data, robot.bind(model, data)


@pytest.mark.parametrize("ext", ["ply", "off", pytest.param("dae", marks=pytest.mark.skipif(
    not HAS_COLLADA, reason="trimesh needs pycollada to write and read .dae"))])
def test_converted_meshes_continuous_joints_fk_ik(tmp_path, cache, ext):
    robot = UrdfRobot(**options(write_arm(tmp_path, ext)))
    converted = list((cache / "meshes").glob("*.stl"))
    assert len(converted) == 1  # one source file, converted once
    assert str(converted[0]) in robot.mj_text and f"link.{ext}" not in robot.mj_text
    assert robot.kin.continuous.tolist() == [False, True, False, True, False, True]
    assert np.isinf(robot.kin.lower[1]) and np.isinf(robot.kin.upper[1])
    model, data, h = _compiled(robot, se3.trans(0.1, -0.2, 0.3) @ se3.rot("z", 0.4))
    j2 = model.joint("testarm/j2").id
    assert not model.jnt_limited[j2] and model.jnt_limited[model.joint("testarm/j1").id]
    assert not model.actuator_ctrllimited[model.actuator("testarm/act_j2").id]
    assert model.ngeom >= 6 + 3  # the six link meshes, the tool box, the added palm and fingers
    rng = np.random.default_rng(0)
    for _ in range(10):
        q = rng.uniform(-2.4, 2.4, 6)
        q[[1, 3, 5]] = rng.uniform(-6.0, 6.0, 3)  # continuous joints beyond +-pi
        h.reset(q)
        assert np.allclose(h.q(), q)
        dt, dr = se3.distance(h.fk(q), h.ee_pose())
        assert dt < 1e-6 and dr < 1e-6
    for _ in range(5):
        q_true = rng.uniform(-1.5, 1.5, 6)
        T = h.fk(q_true)
        q = h.ik(T, h.home_q)
        assert q is not None
        assert np.array_equal(q, h.ik(T, h.home_q))  # deterministic: restarts seeded per call
        h.reset(q)
        dt, dr = se3.distance(h.ee_pose(), T)
        assert dt < 0.005 and dr < np.deg2rad(3.0)
    h.command(np.full(6, 4.0))  # continuous joints take targets beyond pi, limited ones are clipped
    assert h.target()[1] == pytest.approx(4.0) and h.target()[0] == pytest.approx(2.5)


def test_conversion_is_cached(tmp_path, cache, monkeypatch):
    urdf = write_arm(tmp_path, "ply")
    UrdfRobot(**options(urdf))
    stl = next((cache / "meshes").glob("*.stl"))
    mtime = stl.stat().st_mtime_ns

    def no_load(*a, **k):
        raise AssertionError("converted again")

    monkeypatch.setattr(trimesh, "load", no_load)
    robot = UrdfRobot(**options(urdf))
    assert stl.stat().st_mtime_ns == mtime and str(stl) in robot.mj_text
    assert not [p for p in (cache / "meshes").iterdir() if p.suffix != ".stl"]  # no temporary left


def test_visuals_kept_on_request_and_never_collide(tmp_path):
    robot = UrdfRobot(**options(write_arm(tmp_path, "stl", visual_ext="off"), visuals=True))
    model, data, h = _compiled(robot)
    visual = [g for g in range(model.ngeom) if model.geom_group[g] == 1]
    assert len(visual) == 6
    assert all(model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0 for g in visual)


def _one_line_error(exc, opts, start: str):
    with pytest.raises(exc) as e:
        UrdfRobot(**opts)
    msg = str(e.value)
    assert "\n" not in msg, msg
    assert msg.startswith(start), msg
    return msg


def test_bad_descriptions_fail_at_construction_in_one_line(tmp_path):
    urdf = write_arm(tmp_path, "ply")
    msg = _one_line_error(ConfigError, options(str(tmp_path / "nope.urdf")), "robot.description: file not found")
    assert msg.endswith("nope.urdf")
    _one_line_error(ConfigError, options(urdf, arm_joints=ARM[:5] + ["j9"]),
                    "robot.arm_joints: 'j9' is not a joint of arm.urdf")
    _one_line_error(ConfigError, options(urdf, ee_frame="hand"), "robot.ee_frame: 'hand' is not a link of arm.urdf")
    _one_line_error(ConfigError, options(urdf, home=[0.0] * 5), "robot.home: 5 values for 6 arm joints")
    _one_line_error(ConfigError, options(urdf, arm={"kp": [1.0, 2.0]}), "robot.arm.kp: 2 values for 6 arm joints")
    _one_line_error(ConfigError, options(urdf, gripper={"jaws": 2}), "robot.gripper.jaws: not an option")
    no_ee = options(urdf)
    del no_ee["ee_frame"]
    _one_line_error(ConfigError, no_ee, "robot.ee_frame: required")


def test_unreadable_or_missing_mesh_fails_in_one_line(tmp_path):
    bad = tmp_path / "bad"
    bad.mkdir()
    urdf = write_arm(bad, "ply", mesh_bytes=b"ply\nthis is not\x00 a mesh\n")
    _one_line_error(ConfigError, options(urdf), f"robot.description: cannot read mesh {bad / 'link.ply'}")
    gone = tmp_path / "gone"
    gone.mkdir()
    urdf = write_arm(gone, "stl")
    (gone / "link.stl").unlink()
    _one_line_error(FileNotFoundError, options(urdf), "robot.description: mesh not found")
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'>")
    _one_line_error(ConfigError, options(str(broken)), "robot.description: not a readable URDF")
