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
                 finger_bodies: Iterable[int], ignore_bodies: Iterable[int], obstacles: Sequence = (),
                 shapes: "ArmShapes | None" = None) -> bool:
    """Whether the arm set kinematically at ``q`` (qpos addresses ``qadr``) penetrates anything outside
    the robot (fingers excepted, bodies in ``ignore_bodies`` too), or intersects one of ``obstacles``
    (``(Mesh, T_world_mesh)``: triangle meshes the robot perceives, such as a reconstructed target at its
    tracked pose; checked with coal on ``shapes``, the arm's geoms); the state is restored after."""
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
    if not hit and len(obstacles):
        shapes = shapes or ArmShapes(model, robot_bodies, fingers)
        hit = shapes.hit(data, obstacles)
    data.qpos[:] = saved
    mujoco.mj_forward(model, data)
    return hit


class ArmShapes:
    """The arm's collision geoms (fingers excepted) as coal shapes, built once per model, and the
    obstacles' triangle meshes as coal BVHs, built once per mesh. A mesh is a surface to coal: an arm
    geom wholly inside an obstacle and touching none of its triangles is not a hit."""

    def __init__(self, model, robot_bodies: set[int], finger_bodies: Iterable[int]):
        fingers = {int(b) for b in finger_bodies}
        self.geoms = [(g, shape) for g in range(model.ngeom)
                      if int(model.geom_bodyid[g]) in robot_bodies and int(model.geom_bodyid[g]) not in fingers
                      and (model.geom_contype[g] or model.geom_conaffinity[g])
                      and (shape := _coal_shape(model, g)) is not None]
        self._meshes: dict[int, tuple[object, object]] = {}

    def hit(self, data, obstacles: Sequence) -> bool:
        import coal

        req, res = coal.CollisionRequest(), coal.CollisionResult()
        for mesh, T in obstacles:
            bvh = self._bvh(mesh)
            tf_obs = coal.Transform3s(np.asarray(T[:3, :3], float), np.asarray(T[:3, 3], float))
            for g, shape in self.geoms:
                res.clear()
                tf = coal.Transform3s(data.geom_xmat[g].reshape(3, 3).copy(), data.geom_xpos[g].copy())
                if coal.collide(shape, tf, bvh, tf_obs, req, res):
                    return True
        return False

    def _bvh(self, mesh):
        key = id(mesh)
        if key not in self._meshes:  # the mesh kept beside its BVH, so its id is not reused
            self._meshes[key] = (mesh, _triangles(np.asarray(mesh.vertices, float), np.asarray(mesh.faces)))
        return self._meshes[key][1]


def _triangles(vertices: np.ndarray, faces: np.ndarray):
    import coal

    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(faces), len(vertices))
    bvh.addVertices(vertices)
    bvh.addTriangles(faces.astype(np.int64))
    bvh.endModel()
    return bvh


def _coal_shape(model, g: int):
    """geom ``g`` of a MuJoCo model as a coal shape in the geom's frame (None: a type coal is not given)."""
    import coal
    import mujoco

    t, size = int(model.geom_type[g]), model.geom_size[g]
    T = mujoco.mjtGeom
    if t == T.mjGEOM_SPHERE:
        return coal.Sphere(float(size[0]))
    if t == T.mjGEOM_CAPSULE:
        return coal.Capsule(float(size[0]), 2.0 * float(size[1]))
    if t == T.mjGEOM_CYLINDER:
        return coal.Cylinder(float(size[0]), 2.0 * float(size[1]))
    if t == T.mjGEOM_BOX:
        return coal.Box(*(2.0 * np.asarray(size[:3], float)))
    if t == T.mjGEOM_MESH:
        m = int(model.geom_dataid[g])
        v0, nv = int(model.mesh_vertadr[m]), int(model.mesh_vertnum[m])
        f0, nf = int(model.mesh_faceadr[m]), int(model.mesh_facenum[m])
        return _triangles(model.mesh_vert[v0:v0 + nv].astype(float), model.mesh_face[f0:f0 + nf])
    return None
