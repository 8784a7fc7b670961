"""The embedded MuJoCo world: a table, the task's two objects, lights and a fixed ZED-like camera.

World frame: table top at z = 0, robot base at the origin, x away from the robot, z up. The target is
fixed (a mocap body, so a drifting target can still be shown); the grasped object is on a free joint.

The camera is handed out in the OpenCV convention (x right, y down, z forward). MuJoCo cameras look along
-z with y up; the conversion happens here, once (``_R_MJ_CV``), and nowhere else.

Rendering is lazy (one ``mujoco.Renderer`` per world) and every piece of GL work runs under the
module-level ``GL_LOCK``, releasing the context afterwards, so worlds may render from several threads.
"""
from __future__ import annotations

import os
import threading
from typing import Callable

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from plugins.sim import objects  # noqa: E402
from registry import se3  # noqa: E402
from registry.artifacts import RGBD, Camera, Mesh, StereoPair  # noqa: E402

GL_LOCK = threading.RLock()
MAX_DEPTH = 3.0  # metres; depth beyond (or background) is invalid (0)
_R_MJ_CV = np.diag([1.0, -1.0, -1.0])  # R_cv_mj: MuJoCo camera axes in the OpenCV camera frame

DEFAULT_CAMERA = {"pos": [0.5, -0.8, 0.5], "lookat": [0.5, 0.02, 0.12], "fovy": 60.0}
TABLE_RGBA = (0.09, 0.09, 0.09, 1.0)


def _release_gl() -> None:
    """Detach whatever EGL context is current on this thread (so another thread may take it)."""
    if os.environ.get("MUJOCO_GL", "").lower() != "egl":
        return
    try:
        from mujoco import egl

        if egl.EGL_DISPLAY is not None:
            egl.EGL.eglMakeCurrent(egl.EGL_DISPLAY, egl.EGL.EGL_NO_SURFACE, egl.EGL.EGL_NO_SURFACE,
                                   egl.EGL.EGL_NO_CONTEXT)
    except Exception:  # pragma: no cover - best effort
        pass


def pose_from_xyz_yaw(xyz, yaw: float = 0.0) -> np.ndarray:
    return se3.make(Rotation.from_euler("z", float(yaw)), np.asarray(xyz, dtype=float))


def pose_from_xyz_rpy(xyz, rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    return se3.make(Rotation.from_euler("xyz", np.asarray(rpy, dtype=float)), np.asarray(xyz, dtype=float))


def goal_pose(task: dict) -> np.ndarray:
    """``T_target_grasp`` at the goal (``task.goal``)."""
    g = task["goal"]
    return pose_from_xyz_rpy(g["xyz"], g.get("rpy", (0.0, 0.0, 0.0)))


def target_pose(task: dict) -> np.ndarray:
    """``T_world_target`` from ``task.target.pose``."""
    p = task["target"]["pose"]
    return pose_from_xyz_yaw(p["xyz"], p.get("yaw", 0.0))


def look_at(pos, lookat) -> np.ndarray:
    """``T_world_cam`` (OpenCV) of a camera at ``pos`` looking at ``lookat`` with world z up."""
    pos, lookat = np.asarray(pos, float), np.asarray(lookat, float)
    z = lookat - pos
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return se3.make(np.stack([x, y, z], axis=1), pos)


def intrinsics(fovy_deg: float, width: int, height: int) -> np.ndarray:
    """K of a MuJoCo camera (square pixels, pixel centres at integer coordinates)."""
    f = 0.5 * height / np.tan(np.deg2rad(fovy_deg) / 2)
    return np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])


class SimWorld:
    """The task's scene as a compiled MuJoCo model with a lazy renderer.

    Object names: "grasp" / "target", or the task's object names ("purple mug", ...).
    """

    def __init__(self, task: dict, robot=None, T_world_base: np.ndarray = np.eye(4), height: int = 480,
                 width: int = 640, particles: bool = False):
        self.task = task
        # the pour task's water: free spheres, built for evaluation only (the generated videos show the
        # vessel's motion; what it carries decides success, not what the policy learns)
        self.n_particles = int((task.get("particles") or {}).get("count", 0)) if particles else 0
        self.height, self.width = int(height), int(width)
        self._names = {"grasp": "grasp", "target": "target",
                       task["grasp"]["name"]: "grasp", task["target"]["name"]: "target"}
        cam = dict(DEFAULT_CAMERA, **(task.get("camera") or {}))
        self.fovy = float(cam["fovy"])
        self.T_world_cam = look_at(cam["pos"], cam["lookat"])
        self.spec = self._build_spec()
        if robot is not None:
            robot.attach(self.spec, np.asarray(T_world_base, dtype=float))
        self.model = self.spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._bid = {r: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, r) for r in ("grasp", "target")}
        self._cam_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "zed")
        self._cam_right_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "zed_right")
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "grasp_free")
        self._qadr = int(m.jnt_qposadr[jid])
        self._vadr = int(m.jnt_dofadr[jid])
        self._mocap = int(m.body_mocapid[self._bid["target"]])
        pj = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"particle{i}") for i in range(self.n_particles)]
        self._particle_qadr = [int(m.jnt_qposadr[j]) for j in pj]
        self._particle_dofs = [int(m.jnt_dofadr[j]) + k for j in pj for k in range(6)]
        self._renderer: mujoco.Renderer | None = None
        mujoco.mj_forward(m, self.data)

    # ------------------------------------------------------------------------------------ building
    def _add_object(self, body, obj: dict, prefix: str, mass: float | None = None, condim: int = 3,
                    friction: float = 1.0):
        mat = f"{prefix}_mat"
        self.spec.add_material(name=mat, rgba=objects.rgba(obj.get("color", "gray")), specular=0.15,
                               shininess=0.2, reflectance=0.0)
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

    def _build_spec(self) -> mujoco.MjSpec:
        task = self.task
        spec = mujoco.MjSpec()
        self.spec = spec
        spec.modelname = f"marionette_{task.get('name', 'task')}"
        spec.option.timestep = 0.002
        # an elliptic friction cone holds a parallel-jaw grasp without creeping (pyramidal lets the mug turn)
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        spec.option.impratio = 10.0
        vis = spec.visual
        vis.global_.offwidth = max(self.width, 1280)
        vis.global_.offheight = max(self.height, 960)
        vis.quality.offsamples = 0
        vis.quality.shadowsize = 0
        vis.headlight.ambient = [0.25, 0.25, 0.25]
        vis.headlight.diffuse = [0.35, 0.35, 0.35]
        vis.headlight.specular = [0.0, 0.0, 0.0]
        vis.rgba.haze = [0.0, 0.0, 0.0, 1.0]
        spec.stat.extent = 2.0
        spec.stat.center = [0.5, 0.0, 0.1]
        vis.map.znear = 0.01  # x extent: 2 cm
        vis.map.zfar = 5.0  # x extent: 10 m

        wb = spec.worldbody
        for d, pos in (([0.3, 0.6, -1.0], [-0.3, -0.6, 2.0]), ([-0.4, 0.3, -1.0], [1.0, -0.6, 2.0])):
            wb.add_light(name=f"light{len(spec.lights)}", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                         dir=d, pos=pos, diffuse=[0.45, 0.45, 0.45], specular=[0.05, 0.05, 0.05],
                         castshadow=False)
        # table: an infinite collision plane at z = 0 (native multi-contact with boxes and cylinders)
        # drawn as a dark slab of finite size; beyond it the void renders black, depth invalid
        wb.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.6, 0.75, 0.01],
                    pos=[0.5, 0.0, 0.0], rgba=TABLE_RGBA, friction=[1.0, 0.01, 0.0001], condim=4)
        wb.add_geom(name="table_slab", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.6, 0.75, 0.02],
                    pos=[0.5, 0.0, -0.0205], rgba=TABLE_RGBA, contype=0, conaffinity=0)

        tgt = task["target"]
        T_wt = target_pose(task)
        p, q = se3.T_to_mj(T_wt)
        tb = wb.add_body(name="target", pos=p, quat=q, mocap=True)
        self._add_object(tb, tgt, "target", friction=float(tgt.get("friction", 1.0)), condim=4)

        g = task["grasp"]
        gb = wb.add_body(name="grasp", pos=[0.5, -0.15, 0.0])
        gb.add_freejoint(name="grasp_free")
        self._add_object(gb, g, "grasp", mass=float(g.get("mass", 0.15)), condim=int(g.get("condim", 4)),
                         friction=float(g.get("friction", 1.0)))

        self._add_particles(wb)
        for name, T in (("zed", self.T_world_cam), ("zed_right", self.T_world_cam @ se3.trans(0.12))):
            p, q = se3.T_to_mj(self._mj_cam(T))
            wb.add_camera(name=name, pos=p, quat=q, fovy=self.fovy)
        return spec

    def _add_particles(self, wb) -> None:
        cfg = self.task.get("particles") or {}
        r = float(cfg.get("radius", 0.007))
        for i in range(self.n_particles):
            b = wb.add_body(name=f"particle{i}", pos=[0.0, 0.0, -1.0 - 0.1 * i])
            j = b.add_freejoint(name=f"particle{i}")
            # viscous drag: a crude stand-in for water's viscosity, so the stream leaves the lip slowly
            # instead of the spheres rolling out down the tilted pitcher like balls down a chute
            j.damping[0] = float(cfg.get("damping", 0.0))  # the linear term (mujoco 4 allows a polynomial)
            b.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[r, 0, 0], mass=float(cfg.get("mass", 0.002)),
                       rgba=objects.rgba(cfg.get("color", "white")), friction=[float(cfg.get("friction", 0.3)),
                                                                                0.005, 0.0001], condim=3,
                       priority=1)  # the particles' friction wins over the vessel's (MuJoCo takes the max)

    def fill_particles(self) -> None:
        """Put the particles at rest in the grasped vessel's cavity, in layers from its bottom up."""
        if not self.n_particles:
            return
        cfg = self.task.get("particles") or {}
        r = float(cfg.get("radius", 0.007))
        v = objects.vessel_dims(self.task["grasp"])
        r_in = v["bottom"] - v["wall"]
        rr = max(r_in - 1.1 * r, 0.0)
        ring = max(1, min(6, int(2 * np.pi * rr / (2.2 * r))))  # particles per layer, touching the wall
        pts = []
        for i in range(self.n_particles):
            layer, k = divmod(i, ring)
            a = 2 * np.pi * k / ring + 0.5 * layer
            pts.append([rr * np.cos(a), rr * np.sin(a), v["wall"] + r * (1.2 + 2.2 * layer)])
        T = self.pose("grasp")
        for qa, p in zip(self._particle_qadr, pts):
            self.data.qpos[qa:qa + 3] = T[:3, :3] @ np.asarray(p) + T[:3, 3]
            self.data.qpos[qa + 3:qa + 7] = [1.0, 0.0, 0.0, 0.0]
        self.data.qvel[self._particle_dofs] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def particle_positions(self) -> np.ndarray:
        """World positions (N x 3) of the particles."""
        return np.array([self.data.qpos[qa:qa + 3] for qa in self._particle_qadr]).reshape(-1, 3)

    @staticmethod
    def _mj_cam(T_world_cv: np.ndarray) -> np.ndarray:
        T = T_world_cv.copy()
        T[:3, :3] = T_world_cv[:3, :3] @ _R_MJ_CV
        return T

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
        if self.role(name) == "grasp":
            self.data.qpos[self._qadr:self._qadr + 3] = p
            self.data.qpos[self._qadr + 3:self._qadr + 7] = q
            self.data.qvel[self._vadr:self._vadr + 6] = 0.0
        else:
            self.data.mocap_pos[self._mocap] = p
            self.data.mocap_quat[self._mocap] = q
        mujoco.mj_forward(self.model, self.data)

    def pose(self, name: str) -> np.ndarray:
        role = self.role(name)
        if role == "grasp":
            q = self.data.qpos[self._qadr:self._qadr + 7]
            return se3.mj_to_T(q[:3], q[3:])
        return se3.mj_to_T(self.data.mocap_pos[self._mocap], self.data.mocap_quat[self._mocap])

    def velocity(self, name: str = "grasp") -> tuple[float, float]:
        """Linear (m/s) and angular (rad/s) speed of the grasped object."""
        self.role(name)
        v = self.data.qvel[self._vadr:self._vadr + 6]
        return float(np.linalg.norm(v[:3])), float(np.linalg.norm(v[3:]))

    def step(self, n: int = 1) -> None:
        for _ in range(int(n)):
            mujoco.mj_step(self.model, self.data)

    def settle(self, seconds: float) -> None:
        self.step(int(round(seconds / self.model.opt.timestep)))

    def mesh(self, name: str) -> Mesh:
        o = self.obj(name)
        m = objects.mesh(o)
        return Mesh(name=o["name"], vertices=np.asarray(m.vertices, float), faces=np.asarray(m.faces, np.int64))

    def object_height(self, name: str) -> float:
        return objects.height(self.obj(name))

    # ------------------------------------------------------------------------------------ rendering
    def _ensure_renderer(self) -> mujoco.Renderer:
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, height=self.height, width=self.width)
        return self._renderer

    def _apply_effects(self, scn, effects: dict | None) -> None:
        """Render-time changes of the grasped object's look (``{"rgba": [...], "scale": s}``)."""
        if not effects:
            return
        m = self.model
        bid = self._bid["grasp"]
        origin = self.data.xpos[bid]
        for i in range(scn.ngeom):
            g = scn.geoms[i]
            if g.objtype != mujoco.mjtObj.mjOBJ_GEOM or m.geom_bodyid[g.objid] != bid:
                continue
            if effects.get("rgba") is not None:
                g.rgba[:] = np.asarray(effects["rgba"], dtype=np.float32)
            s = effects.get("scale")
            if s is not None and s != 1.0:
                g.size[:] = np.asarray(g.size) * s
                g.pos[:] = origin + s * (np.asarray(g.pos) - origin)

    def _render(self, camera: str = "zed", rgb: bool = True, depth: bool = False, seg: bool = False,
                decorate: Callable | None = None, effects: dict | None = None) -> dict:
        out = {}
        with GL_LOCK:
            try:
                r = self._ensure_renderer()
                r.update_scene(self.data, camera=camera)
                self._apply_effects(r.scene, effects)
                if seg:
                    r.enable_segmentation_rendering()
                    out["seg"] = r.render().copy()
                    r.disable_segmentation_rendering()
                if decorate is not None:
                    decorate(r.scene)
                if rgb:
                    out["rgb"] = r.render().copy()
                if depth:
                    r.enable_depth_rendering()
                    d = r.render().astype(np.float32)
                    r.disable_depth_rendering()
                    d[~np.isfinite(d) | (d <= 0) | (d > MAX_DEPTH)] = 0.0
                    out["depth"] = d
            finally:
                _release_gl()
        return out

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
        T_right = self._mj_cam(self.T_world_cam @ se3.trans(float(baseline)))
        self.model.cam_pos[self._cam_right_id] = T_right[:3, 3]
        mujoco.mj_kinematics(self.model, self.data)
        left = self._render("zed")["rgb"]
        right = self._render("zed_right")["rgb"]
        return StereoPair(left=left, right=right, baseline=float(baseline))

    def segmentation(self, effects: dict | None = None) -> dict[str, np.ndarray]:
        """Visible pixels of each object: {"grasp": H x W bool, "target": H x W bool}."""
        seg = self._render(rgb=False, seg=True, effects=effects)["seg"]
        objid, objtype = seg[..., 0], seg[..., 1]
        is_geom = objtype == int(mujoco.mjtObj.mjOBJ_GEOM)
        body = np.where(is_geom, self.model.geom_bodyid[np.clip(objid, 0, None)], -1)
        return {role: body == bid for role, bid in self._bid.items()}

    def close(self) -> None:
        if self._renderer is not None:
            with GL_LOCK:
                try:
                    self._renderer.close()
                finally:
                    self._renderer = None
                    _release_gl()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass


# ---------------------------------------------------------------------------------------- scenes
def _footprint_clearance(task: dict, T_world_grasp: np.ndarray) -> float:
    """Gap between the grasped object's footprint disc and the target's footprint rectangle."""
    T_tg = se3.inv(target_pose(task)) @ T_world_grasp
    lo, hi = objects.mesh(task["target"]).bounds
    p = T_tg[:2, 3]
    d = np.maximum(np.maximum(lo[:2] - p, p - hi[:2]), 0.0)
    return float(np.linalg.norm(d) - objects.footprint_radius(task["grasp"]))


def sample_scenes(task: dict, n: int, held_out: bool = False) -> list[np.ndarray]:
    """``n`` initial ``T_world_grasp`` poses, resting upright on the table, uniform in
    ``task.scenes.region`` (x, y, yaw), with footprint clearance >= ``min_clearance`` from the target.
    Demo scenes come from ``demo_seed``, held-out ones from ``eval_seed``."""
    sc = task["scenes"]
    rng = np.random.default_rng(int(sc["eval_seed"] if held_out else sc["demo_seed"]))
    reg = sc["region"]
    clear = float(sc.get("min_clearance", 0.0))
    out: list[np.ndarray] = []
    tries = 0
    while len(out) < n:
        tries += 1
        if tries > 10000 * max(n, 1):
            raise RuntimeError("cannot sample scenes: region too close to the target")
        x, y, yaw = (rng.uniform(*reg[k]) for k in ("x", "y", "yaw"))
        T = pose_from_xyz_yaw([x, y, 0.0], yaw)
        if _footprint_clearance(task, T) >= clear:
            out.append(T)
    return out


# ---------------------------------------------------------------------------------------- success
def success(task: dict, world: SimWorld, settle: float = 0.0) -> tuple[bool, dict[str, float]]:
    """Physical predicate on the simulator state (settle first, or pass ``settle`` seconds).

    Pose checks (when ``success`` gives any of xy_tol, z_tol, tilt_tol_deg, yaw_tol_deg): the grasped
    object's pose in the target frame against ``task.goal``: xy within ``xy_tol``, z within ``z_tol`` (for
    place: the bottom rests on the base), upright within ``tilt_tol_deg`` (angle between the object's and
    the goal's z axes), yaw within ``yaw_tol_deg``; and the object nearly still (resting, not falling).
    Particle check (``particles_inside``): at least that fraction of the particles lies in the target's
    cavity (pour)."""
    if settle > 0:
        world.settle(settle)
    tol = task.get("success") or {}
    T_tg = se3.inv(world.pose("target")) @ world.pose("grasp")
    G = goal_pose(task)
    d = T_tg[:3, 3] - G[:3, 3]
    cos_tilt = float(np.clip(T_tg[:3, 2] @ G[:3, 2], -1.0, 1.0))
    tilt = float(np.degrees(np.arccos(cos_tilt)))
    dR = G[:3, :3].T @ T_tg[:3, :3]
    yaw = float(np.degrees(abs(np.arctan2(dR[1, 0], dR[0, 0]))))
    v, w = world.velocity("grasp")
    err = {"xy_err": float(np.linalg.norm(d[:2])), "z_err": float(abs(d[2])), "tilt_deg": tilt,
           "yaw_err_deg": yaw, "speed": v, "ang_speed": w}
    ok = True
    if any(k in tol for k in ("xy_tol", "z_tol", "tilt_tol_deg", "yaw_tol_deg")):
        ok = (err["xy_err"] <= float(tol.get("xy_tol", np.inf))
              and err["z_err"] <= float(tol.get("z_tol", np.inf))
              and tilt <= float(tol.get("tilt_tol_deg", np.inf))
              and yaw <= float(tol.get("yaw_tol_deg", np.inf))
              and v <= float(tol.get("max_speed", 0.05))
              and w <= float(tol.get("max_ang_speed", 1.0)))
    if "particles_inside" in tol:
        if not world.n_particles:
            raise ValueError(f"task '{task.get('name')}': success.particles_inside needs a world built with "
                             "particles (SimWorld(..., particles=True)) and task.particles.count > 0")
        p = world.particle_positions()
        T_wt = world.pose("target")
        p_t = (p - T_wt[:3, 3]) @ T_wt[:3, :3]
        err["particles_inside"] = float(objects.inside(task["target"], p_t).mean())
        ok = ok and err["particles_inside"] >= float(tol["particles_inside"])
    return bool(ok), err
