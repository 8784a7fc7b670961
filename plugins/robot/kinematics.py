"""Pinocchio FK and IK of an arm's joints (every other joint locked), with the grasp frame added.

Arm joint values are angles (or slide lengths), one per arm joint, in the YAML's order. A continuous
joint is two entries of Pinocchio's q (cos, sin) and one of its velocity: ``to_pin`` maps angles to q
with each joint's ``idx_q``/``nq``, and the IK steps the angles directly (one velocity column per joint,
``idx_v``), which for a revolute joint is what ``pin.integrate`` does. Continuous joints have no limits.
"""
from __future__ import annotations

import math

import numpy as np

from registry import se3


class ArmKinematics:
    """Pinocchio model of the arm joints (all other joints locked at ``q_lock``) with a grasp frame."""

    def __init__(self, urdf_path: str, arm_joints: list[str], ee_frame: str, T_ee_grasp: np.ndarray,
                 q_lock: dict[str, float], seed: int = 0):
        import pinocchio as pin

        self.pin = pin
        full = pin.buildModelFromUrdf(urdf_path)
        q_ref = pin.neutral(full)
        lock = []
        for jid in range(1, full.njoints):
            name = full.names[jid]
            if name in arm_joints:
                continue
            lock.append(jid)
            if name in q_lock and full.joints[jid].nq == 1:
                q_ref[full.joints[jid].idx_q] = q_lock[name]
        missing = [j for j in arm_joints if not full.existJointName(j)]
        if missing:
            raise ValueError(f"arm joints not in {urdf_path}: {missing}")
        model = pin.buildReducedModel(full, lock, q_ref) if lock else full
        if not model.existFrame(ee_frame):
            raise ValueError(f"ee_frame '{ee_frame}' not in {urdf_path}")
        fid = model.getFrameId(ee_frame)
        parent = model.frames[fid]
        placement = parent.placement * pin.SE3(T_ee_grasp[:3, :3].copy(), T_ee_grasp[:3, 3].copy())
        self.fid = model.addFrame(
            pin.Frame("marionette_grasp", parent.parentJoint, fid, placement, pin.FrameType.OP_FRAME)
        )
        self.model = model
        self.data = model.createData()
        joints = [model.joints[model.getJointId(j)] for j in arm_joints]
        for name, j in zip(arm_joints, joints):
            if j.nv != 1:
                raise ValueError(f"arm joint '{name}' has {j.nv} degrees of freedom, not 1")
        self.idx = np.array([j.idx_q for j in joints])  # first entry of each joint in Pinocchio's q
        self.vidx = np.array([j.idx_v for j in joints])  # its column of the Jacobian
        self.continuous = np.array([j.nq == 2 for j in joints])
        self.lower = np.where(self.continuous, -np.inf, model.lowerPositionLimit[self.idx])
        self.upper = np.where(self.continuous, np.inf, model.upperPositionLimit[self.idx])
        self.seed = int(seed)
        self._neutral = pin.neutral(model)

    def to_pin(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio's q of arm joint values ``q`` (locked joints at their reference)."""
        out = self._neutral.copy()
        q = np.asarray(q, float)
        if not self.continuous.any():
            out[self.idx] = q
            return out
        plain = ~self.continuous
        out[self.idx[plain]] = q[plain]
        out[self.idx[self.continuous]] = np.cos(q[self.continuous])
        out[self.idx[self.continuous] + 1] = np.sin(q[self.continuous])
        return out

    def from_pin(self, q_pin: np.ndarray) -> np.ndarray:
        """Arm joint values of a Pinocchio q (continuous joints as atan2(sin, cos))."""
        q = np.asarray(q_pin, float)[self.idx].copy()
        c = self.continuous
        if c.any():
            q[c] = np.arctan2(q_pin[self.idx[c] + 1], q_pin[self.idx[c]])
        return q

    def fk(self, q: np.ndarray) -> np.ndarray:
        """``T_base_grasp`` for arm joints ``q``."""
        pin = self.pin
        pin.framesForwardKinematics(self.model, self.data, self.to_pin(np.asarray(q, float)))
        return self.data.oMf[self.fid].homogeneous.copy()

    def frame_pose(self, name: str, q: np.ndarray | None = None) -> np.ndarray:
        """Pose of any URDF frame in the base (universe) frame at arm joints ``q`` (default zeros)."""
        pin = self.pin
        q = np.zeros(len(self.idx)) if q is None else np.asarray(q, float)
        pin.framesForwardKinematics(self.model, self.data, self.to_pin(q))
        return self.data.oMf[self.model.getFrameId(name)].homogeneous.copy()

    # A CLIK run stops when its error stops shrinking: by less than STALL_GAIN over the last STALL_ITERS
    # iterations (an unreachable goal, or one pinned at a joint limit). Unreachable goals are most of the
    # IK's time (place/panda's TINY episode: 1424 of 5482 runs, 86% of the iterations, ran all 150);
    # with this rule none of its 4058 converging runs would have stopped early (40, 0.9; at 20 iterations,
    # 4 would have).
    STALL_ITERS, STALL_GAIN = 40, 0.9

    def _clik(self, T_goal, q0, iters, damping, pos_tol, rot_tol):
        pin = self.pin
        from scipy.linalg.lapack import dposv  # a 6x6 positive-definite solve, 7x faster than numpy's

        goal = pin.SE3(T_goal[:3, :3].copy(), T_goal[:3, 3].copy())
        q = np.minimum(np.maximum(q0, self.lower), self.upper)
        eye = np.eye(6)
        history = []
        for k in range(iters):
            qf = self.to_pin(q)
            pin.framesForwardKinematics(self.model, self.data, qf)
            err = pin.log6(self.data.oMf[self.fid].actInv(goal)).vector
            e = err.tolist()
            e_pos, e_rot = math.hypot(e[0], e[1], e[2]), math.hypot(e[3], e[4], e[5])
            if e_pos < pos_tol and e_rot < rot_tol:
                return q, True
            history.append(e_pos + 0.1 * e_rot)
            if k >= self.STALL_ITERS and history[-1] > self.STALL_GAIN * history[-1 - self.STALL_ITERS]:
                break
            J = pin.computeFrameJacobian(self.model, self.data, qf, self.fid, pin.LOCAL)[:, self.vidx]
            lam = damping + 0.1 * (e_pos * e_pos + e_rot * e_rot)
            dq = J.T @ dposv(J @ J.T + lam * eye, err)[1]
            n = float(np.sqrt(dq @ dq))
            if n > 0.5:
                dq *= 0.5 / n
            q = np.minimum(np.maximum(q + dq, self.lower), self.upper)  # = pin.integrate on each 1-dof arm joint
        return q, False

    def seeds(self, q_init: np.ndarray, restarts: int) -> list[np.ndarray]:
        """``q_init``, then ``restarts`` random seeds in the limits (within +-pi), the same every call."""
        rng = np.random.default_rng(self.seed)
        lo = np.maximum(self.lower, -np.pi)
        hi = np.minimum(self.upper, np.pi)
        return [np.asarray(q_init, float)] + [rng.uniform(lo, hi) for _ in range(restarts)]

    def ik(self, T_base_goal: np.ndarray, q_init: np.ndarray, restarts: int = 8, iters: int = 150,
           damping: float = 1e-4, pos_tol: float = 0.005, rot_tol: float = np.deg2rad(3.0)) -> np.ndarray | None:
        """Damped least-squares CLIK from ``q_init``, then from random seeds; None above tolerance.
        Deterministic given its arguments (the restarts are drawn afresh from ``seed`` on every call)."""
        for s in self.seeds(q_init, restarts):
            # converge well below the acceptance tolerance, then accept within it
            q, ok = self._clik(T_base_goal, s, iters, damping, 1e-4, 1e-3)
            dt, dr = se3.distance(self.fk(q), T_base_goal)
            if ok or (dt <= pos_tol and dr <= rot_tol):
                return q
        return None
