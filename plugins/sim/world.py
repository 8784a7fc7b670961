"""The embedded MuJoCo world: the task's scene (plugins/sim/build.py) compiled, with its state and a lazy
renderer.

World frame: table top at z = 0, robot base at the origin, x away from the robot, z up. The target is
a mocap body (so a drifting target can still be shown) or, with ``free_target`` (the rollout), on a free
joint like the grasped object.
The camera is handed out in the OpenCV convention (plugins/sim/camera.py).

Rendering is lazy (one ``mujoco.Renderer`` per world) and runs under ``render.GL_LOCK``, so worlds may
render from several threads.
"""
from __future__ import annotations

import os
from typing import Callable

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from plugins.sim import objects, render  # noqa: E402
from plugins.sim.build import build_spec  # noqa: E402
from plugins.sim.camera import intrinsics, look_at, mj_camera_pose  # noqa: E402
from plugins.sim.particles import fill_positions, joint_addresses  # noqa: E402
from plugins.sim.task import load_task  # noqa: E402
from registry import se3  # noqa: E402
from registry.artifacts import RGBD, Camera, Mesh, StereoPair  # noqa: E402


class SimWorld:
    """The task's scene as a compiled MuJoCo model with a lazy renderer.

    Object names: "grasp" / "target", or the task's object names ("purple mug", ...). ``task`` may be
    raw (a ``conf/task`` mapping); ``self.task`` is it loaded (plugins.sim.task.load_task).
    """

    def __init__(self, task: dict, robot=None, T_world_base: np.ndarray = np.eye(4), height: int = 480,
                 width: int = 640, particles: bool = False, free_target: bool = False):
        self.task = task = load_task(task, require_success=False)
        # the pour task's water (plugins/sim/particles.py): built for evaluation only
        self.n_particles = int(task["particles"]["count"]) if particles else 0
        self.height, self.width = int(height), int(width)
        self._names = {"grasp": "grasp", "target": "target",
                       task["grasp"]["name"]: "grasp", task["target"]["name"]: "target"}
        cam = task["camera"]
        self.fovy = float(cam["fovy"])
        self.T_world_cam = look_at(cam["pos"], cam["lookat"])
        self.spec = build_spec(task, self.T_world_cam, self.fovy, self.width, self.height, self.n_particles,
                               free_target=free_target)
        scene_bodies = {b.name for b in self.spec.bodies}
        if robot is not None:
            robot.attach(self.spec, np.asarray(T_world_base, dtype=float))
        self.model = self.spec.compile()
        self._robot_bodies = np.array([i for i in range(self.model.nbody) if self.model.body(i).name not in scene_bodies],
                                      dtype=np.int64)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._bid = {r: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, r) for r in ("grasp", "target")}
        self._cam_right_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "zed_right")
        self._cam_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "zed")
        self._free = {}  # role -> (qpos address, dof address) of its free joint
        for role in ("grasp", "target"):
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{role}_free")
            if jid >= 0:
                self._free[role] = (int(m.jnt_qposadr[jid]), int(m.jnt_dofadr[jid]))
        self._qadr, self._vadr = self._free["grasp"]
        self._mocap = int(m.body_mocapid[self._bid["target"]])  # -1 when the target is free
        self._particle_qadr, self._particle_dofs = joint_addresses(m, self.n_particles)
        self._renderer: mujoco.Renderer | None = None
        mujoco.mj_forward(m, self.data)

    # ------------------------------------------------------------------------------------ state
    def role(self, name: str) -> str:
        if name not in self._names:
            raise KeyError(f"unknown object '{name}'; known: {', '.join(self._names)}")
        return self._names[name]

    def body_id(self, name: str) -> int:
        """MuJoCo body id of an object ("grasp" / "target" or its task name)."""
        return int(self._bid[self.role(name)])

    def obj(self, name: str) -> dict:
        return self.task[self.role(name)]

    @property
    def camera(self) -> Camera:
        return Camera(K=intrinsics(self.fovy, self.width, self.height), width=self.width, height=self.height,
                      T_world_cam=self.T_world_cam.copy())

    def set_pose(self, name: str, T_world_obj: np.ndarray) -> None:
        """Teleport an object (the grasped one comes to rest: zero velocity) and update kinematics."""
        p, q = se3.T_to_mj(np.asarray(T_world_obj, dtype=float))
        role = self.role(name)
        if role in self._free:
            qa, va = self._free[role]
            self.data.qpos[qa:qa + 3] = p
            self.data.qpos[qa + 3:qa + 7] = q
            self.data.qvel[va:va + 6] = 0.0
        else:
            self.data.mocap_pos[self._mocap] = p
            self.data.mocap_quat[self._mocap] = q
        mujoco.mj_forward(self.model, self.data)

    def pose(self, name: str) -> np.ndarray:
        role = self.role(name)
        if role in self._free:
            qa, _ = self._free[role]
            q = self.data.qpos[qa:qa + 7]
            return se3.mj_to_T(q[:3], q[3:])
        return se3.mj_to_T(self.data.mocap_pos[self._mocap], self.data.mocap_quat[self._mocap])

    def velocity(self, name: str = "grasp") -> tuple[float, float]:
        """Linear (m/s) and angular (rad/s) speed of the grasped object."""
        role = self.role(name)
        if role not in self._free:
            return 0.0, 0.0  # a mocap target moves only when set
        va = self._free[role][1]
        v = self.data.qvel[va:va + 6]
        return float(np.linalg.norm(v[:3])), float(np.linalg.norm(v[3:]))

    def step(self, n: int = 1) -> None:
        for _ in range(int(n)):
            mujoco.mj_step(self.model, self.data)

    def settle(self, seconds: float) -> None:
        self.step(int(round(seconds / self.model.opt.timestep)))

    def contacts(self) -> list[tuple[str, str]]:
        """Names of the geom pairs in penetrating contact (distance < 0) now."""
        m, d = self.model, self.data
        return [(m.geom(c.geom1).name, m.geom(c.geom2).name) for c in d.contact[: d.ncon] if c.dist < 0]

    def mesh(self, name: str) -> Mesh:
        o = self.obj(name)
        m = objects.mesh(o)
        return Mesh(name=o["name"], vertices=np.asarray(m.vertices, float), faces=np.asarray(m.faces, np.int64))

    def object_height(self, name: str) -> float:
        return objects.height(self.obj(name))

    # ------------------------------------------------------------------------------------ particles
    def fill_particles(self) -> None:
        """Put the particles at rest in the grasped vessel's cavity, in layers from its bottom up."""
        if not self.n_particles:
            return
        pts = fill_positions(self.task["grasp"], self.task["particles"]["radius"], self.n_particles)
        T = self.pose("grasp")
        for qa, p in zip(self._particle_qadr, pts):
            self.data.qpos[qa:qa + 3] = T[:3, :3] @ np.asarray(p) + T[:3, 3]
            self.data.qpos[qa + 3:qa + 7] = [1.0, 0.0, 0.0, 0.0]
        self.data.qvel[self._particle_dofs] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def particle_positions(self) -> np.ndarray:
        """World positions (N x 3) of the particles."""
        return np.array([self.data.qpos[qa:qa + 3] for qa in self._particle_qadr]).reshape(-1, 3)

    # ------------------------------------------------------------------------------------ rendering
    def _render(self, camera: str = "zed", rgb: bool = True, depth: bool = False, seg: bool = False,
                decorate: Callable | None = None, effects: dict | None = None) -> dict:
        def alter(scn):
            render.apply_effects(self.model, self.data, scn, self._bid["grasp"], effects)
        moved = (effects or {}).get("camera")
        if moved is not None:  # a failed video's camera motion: this render only
            self._place_camera(self._cam_id, self.T_world_cam @ np.asarray(moved, dtype=float))
        try:
            return self._render_now(camera, rgb, depth, seg, decorate, alter if effects else None)
        finally:
            if moved is not None:
                self._place_camera(self._cam_id, self.T_world_cam)

    def _place_camera(self, cam_id: int, T_world_cv: np.ndarray) -> None:
        self.model.cam_pos[cam_id], self.model.cam_quat[cam_id] = se3.T_to_mj(mj_camera_pose(T_world_cv))
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)  # cameras' world poses (mj_kinematics leaves them)

    def _render_now(self, camera, rgb, depth, seg, decorate, alter) -> dict:
        with render.GL_LOCK:
            if self._renderer is None:
                try:
                    self._renderer = mujoco.Renderer(self.model, height=self.height, width=self.width)
                except Exception:
                    render.release_gl()
                    raise
            return render.render_views(self._renderer, self.data, camera, rgb=rgb, depth=depth, seg=seg,
                                       decorate=decorate, effects=alter)

    def render(self, decorate: Callable | None = None, effects: dict | None = None) -> RGBD:
        """RGB and metric z-depth (float32 metres, 0 where nothing / beyond ``MAX_DEPTH``) of ``zed``."""
        o = self._render(rgb=True, depth=True, decorate=decorate, effects=effects)
        return RGBD(rgb=o["rgb"], depth=o["depth"])

    def render_rgb(self, decorate: Callable | None = None, effects: dict | None = None) -> np.ndarray:
        return self._render(rgb=True, decorate=decorate, effects=effects)["rgb"]

    def render_depth(self, effects: dict | None = None) -> np.ndarray:
        return self._render(rgb=False, depth=True, effects=effects)["depth"]

    def render_stereo(self, baseline: float = 0.12) -> StereoPair:
        """Left = ``zed``; right = a camera displaced by +baseline along the camera's x."""
        self._place_camera(self._cam_right_id, self.T_world_cam @ se3.trans(float(baseline)))
        left = self._render("zed")["rgb"]
        right = self._render("zed_right")["rgb"]
        return StereoPair(left=left, right=right, baseline=float(baseline))

    def segmentation(self, effects: dict | None = None) -> dict[str, np.ndarray]:
        """Visible pixels of each object and of the robot: {"grasp", "target", "robot"}, H x W bool."""
        seg = self._render(rgb=False, seg=True, effects=effects)["seg"]
        objid, objtype = seg[..., 0], seg[..., 1]
        is_geom = objtype == int(mujoco.mjtObj.mjOBJ_GEOM)
        body = np.where(is_geom, self.model.geom_bodyid[np.clip(objid, 0, None)], -1)
        out = {role: body == bid for role, bid in self._bid.items()}
        out["robot"] = np.isin(body, self._robot_bodies)
        return out

    def close(self) -> None:
        r, self._renderer = self._renderer, None
        render.close_renderer(r)

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

