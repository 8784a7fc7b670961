"""One evaluation episode (plugins/sim/episode.py) and its planning (plugins/sim/planning.py).

Planning: unit tests on a toy handle (a free-flying hand: q = position + rotation vector, IK exact
within a reach, an optional "wrist flip" that makes IK jump to another branch past a plane).
Episodes: every failure cause made to happen by construction, on the gantry robot (tests/robot/gantry.py,
the robot contract alone; its analytic IK keeps these fast)."""
from __future__ import annotations

import copy

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from plugins.sim.planning import PREGRASP, choose_grasp, plan_open_loop, reachable_along, still_predicted
from registry import se3
from registry.artifacts import Grasp
from tests.sim.scripted import CAUSES, ConstantPolicy, KeyframePolicy, NoGrasps, evaluator, place_task


# ------------------------------------------------------------------------------------------ toy handle
class ToyHandle:
    """Only what planning.py uses: ``fk``, ``ik`` and ``home_q``. Reaches every pose within ``reach`` of
    the origin; past ``flip_x`` (if given) IK answers on another branch (q[3] += ``flip``), so the
    joint vector jumps there."""

    def __init__(self, reach: float = 1.0, flip_x: float | None = None, flip: float = 3.0,
                 unreachable=lambda T: False):
        self.reach, self.flip_x, self.flip, self.unreachable = reach, flip_x, flip, unreachable
        self.home_q = np.zeros(6)
        self.ik_calls = 0

    def fk(self, q):
        q = np.asarray(q, float)
        return se3.make(Rotation.from_rotvec(q[3:]).as_matrix(), q[:3])

    def ik(self, T, q_init=None, local=False):
        self.ik_calls += 1
        p = T[:3, 3]
        if np.linalg.norm(p) > self.reach or self.unreachable(T):
            return None
        q = np.concatenate([p, Rotation.from_matrix(T[:3, :3]).as_rotvec()])
        if self.flip_x is not None and p[0] > self.flip_x:
            q[3] += self.flip  # q is no longer fk-consistent: only the jump matters here
        return q


def grasp_at(x: float, score: float = 1.0) -> Grasp:
    """A grasp whose frame sits ``x`` m along the object's x axis, aligned with the object (so the toy
    joint vector of a grasp is its position: the pre-grasp lies 10 cm along -z)."""
    return Grasp(T_obj_ee=se3.trans(x, 0.0, 0.0), width=0.03, score=score)


def never(q):
    return False


OBJ = se3.trans(0.3, 0.0, 0.0)
STILL_PATH = np.stack([OBJ])  # the object stays put: only the grasp pose itself must be reachable


def test_choose_grasp_takes_the_best_reachable_collision_free_one():
    h = ToyHandle()
    grasps = [grasp_at(0.0, 3.0), grasp_at(0.05, 2.0), grasp_at(0.10, 1.0)]
    g, q_pre, q_grasp = choose_grasp(h, grasps, OBJ, STILL_PATH, never)
    assert g is grasps[0]
    T_ee = OBJ @ g.T_obj_ee
    assert np.allclose(h.fk(q_grasp), T_ee) and np.allclose(h.fk(q_pre), T_ee @ se3.trans(z=-PREGRASP))

    # the arm would collide at the first grasp's configurations: the second is chosen
    first_q = h.ik(OBJ @ grasps[0].T_obj_ee)
    hits = []

    def avoid(q):
        hits.append(q)
        return bool(np.allclose(q, first_q))

    g, _, q_grasp = choose_grasp(h, grasps, OBJ, STILL_PATH, avoid)
    assert g is grasps[1] and not np.allclose(q_grasp, first_q)
    assert hits, "avoid() was never consulted"

    # the first is out of reach: the second
    h2 = ToyHandle(unreachable=lambda T: abs(T[0, 3] - 0.3) < 1e-9)
    g, _, _ = choose_grasp(h2, grasps, OBJ, STILL_PATH, never)
    assert g is grasps[1]


def test_choose_grasp_checks_the_path_and_pregrasp():
    grasps = [grasp_at(0.0, 2.0), grasp_at(0.05, 1.0)]
    # the planned path carries the object to x = -0.97: grasp 0's hand ends there, out of a 0.95 m
    # reach; grasp 1's hand, 5 cm along +x, ends at -0.92: inside
    path = np.stack([OBJ, se3.trans(-0.97, 0.0, 0.0)])
    g, _, _ = choose_grasp(ToyHandle(reach=0.95), grasps, OBJ, path, never)
    assert g is grasps[1]
    g, _, _ = choose_grasp(ToyHandle(reach=0.99), grasps, OBJ, path, never)
    assert g is grasps[0]
    # every grasp's pre-grasp (10 cm back along the approach: z = -0.1) out of reach: None
    h_pre = ToyHandle(unreachable=lambda T: T[2, 3] < -0.05)
    assert choose_grasp(h_pre, grasps, OBJ, STILL_PATH, never) is None
    # nothing reachable at all: None
    assert choose_grasp(ToyHandle(reach=0.1), grasps, OBJ, STILL_PATH, never) is None
    assert choose_grasp(ToyHandle(), [], OBJ, STILL_PATH, never) is None


def test_choose_grasp_falls_back_to_the_one_nearest_home():
    """No grasp in a configuration near home (``near_home`` m/rad of any joint): of the reachable grasps
    scored within ``score_tie`` of the best reachable one, the one whose pre-grasp is nearest home; a
    grasp scored lower is not taken for being nearer home."""
    h = ToyHandle(reach=10.0)
    obj = se3.trans(2.0, 0.0, 0.0)
    grasps = [grasp_at(1.5, 3.0), grasp_at(0.0, 2.95), grasp_at(0.8, 2.9)]  # hands at x = 3.5, 2.0, 2.8
    g, q_pre, _ = choose_grasp(h, grasps, obj, np.stack([obj]), never, near_home=1.6)
    assert g is grasps[1]
    assert np.abs(q_pre - h.home_q).max() >= 1.6
    # with a looser bound the best-scored one is near enough
    g, _, _ = choose_grasp(h, grasps, obj, np.stack([obj]), never, near_home=10.0)
    assert g is grasps[0]
    # a near-home grasp within the tie beats the fallback
    near = grasps + [grasp_at(-1.0, 2.92)]  # hand at x = 1.0
    g, _, _ = choose_grasp(h, near, obj, np.stack([obj]), never, near_home=1.6)
    assert g is near[3]
    # ... but not one scored far below the best: the best band's nearest-home grasp is kept
    far_below = grasps + [grasp_at(-1.0, 1.0)]
    g, _, _ = choose_grasp(h, far_below, obj, np.stack([obj]), never, near_home=1.6)
    assert g is grasps[1]
    # the band is measured from the best grasp the arm can carry, not the best proposed
    h_cut = ToyHandle(reach=10.0, unreachable=lambda T: T[0, 3] > 3.0)  # the first grasp's hand is out of reach
    g, _, _ = choose_grasp(h_cut, far_below, obj, np.stack([obj]), never, near_home=1.6, score_tie=0.01)
    assert g is grasps[1]


def test_reachable_along_subdivides_and_rejects_jumps():
    h = ToyHandle(reach=2.0)
    q0 = h.ik(se3.trans(0.0, 0.0, 0.5))
    path = [se3.trans(0.3, 0.0, 0.5), se3.trans(0.6, 0.0, 0.5) @ se3.rot("z", 1.0)]
    h.ik_calls = 0
    q, passed = reachable_along(h, q0, path)
    assert passed == 0 and np.allclose(h.fk(q), path[-1])
    assert h.ik_calls >= int(0.6 / 0.03)  # long steps subdivided (3 cm / 0.25 rad)
    # past x = 0.45 IK lands on another branch (a jump of 3 rad): rejected, unless the jump is allowed
    flip = ToyHandle(reach=2.0, flip_x=0.45, flip=3.0)
    assert reachable_along(flip, q0, path) is None
    assert reachable_along(flip, q0, path, max_jump=3.5) is not None
    assert reachable_along(ToyHandle(reach=2.0, flip_x=0.45, flip=0.9), q0, path) is not None
    # a pose out of reach along the way
    assert reachable_along(ToyHandle(reach=0.55), q0, path) is None
    # no poses: the start itself
    q, passed = reachable_along(h, q0, [])
    assert np.array_equal(q, q0) and passed == 0


# an arc that bulges out past x = 0.6 for two poses and comes back, as stack's plan does on the ur5
ARC = [se3.trans(x, 0.0, 0.5) for x in (0.3, 0.5, 0.65, 0.7, 0.5, 0.3)]


def bulge(T):
    return T[0, 3] > 0.6


def test_reachable_along_passes_over_poses_out_of_reach_but_never_the_last():
    h = ToyHandle(reach=2.0, unreachable=bulge)
    q0 = h.ik(se3.trans(0.1, 0.0, 0.5))
    assert reachable_along(h, q0, ARC) is None
    assert reachable_along(h, q0, ARC, pass_over=1) is None  # two in a row are out of reach
    q, passed = reachable_along(h, q0, ARC, pass_over=2)
    assert passed == 2 and np.allclose(h.fk(q), ARC[-1])
    # the straight line that passes over them must be reachable too
    wide = ToyHandle(reach=2.0, unreachable=lambda T: T[0, 3] > 0.45)
    assert reachable_along(wide, q0, ARC, pass_over=2) is None
    # the last pose is where the task ends: never passed over
    assert reachable_along(h, q0, ARC[:4], pass_over=3) is None


def test_choose_grasp_passes_over_poses_only_when_no_grasp_carries_the_whole_path():
    grasps = [grasp_at(0.0, 2.0), grasp_at(-0.2, 1.0)]
    path = np.stack([OBJ] + [T @ se3.inv(se3.trans(0.0, 0.0, 0.5)) @ OBJ for T in ARC])
    # the hand of grasp 0 rides the arc into the bulge; grasp 1's, 20 cm behind it, stays inside
    h = ToyHandle(reach=2.0, unreachable=lambda T: T[0, 3] > 0.9)
    assert choose_grasp(h, grasps, OBJ, path, never)[0] is grasps[1]
    assert choose_grasp(h, grasps, OBJ, path, never, pass_over=2)[0] is grasps[1]  # the whole path first
    # both bulge out (grasp 0 for four poses in a row, grasp 1 for one): without passing over, none; with
    # it, the one that passes over fewer, and a grasp that would pass over more than allowed is not taken
    h_all = ToyHandle(reach=2.0, unreachable=lambda T: T[0, 3] > 0.75)
    assert choose_grasp(h_all, grasps, OBJ, path, never) is None
    assert choose_grasp(h_all, grasps, OBJ, path, never, pass_over=4)[0] is grasps[1]
    assert choose_grasp(h_all, grasps, OBJ, path, never, pass_over=1)[0] is grasps[1]
    assert choose_grasp(h_all, grasps[:1], OBJ, path, never, pass_over=3) is None
    assert choose_grasp(h_all, grasps[:1], OBJ, path, never, pass_over=4)[0] is grasps[0]


@pytest.mark.parametrize("dx,deg,expected", [(0.0, 0.0, True), (0.009, 0.0, True), (0.011, 0.0, False),
                                             (0.0, 2.9, True), (0.0, 3.1, False), (0.009, 2.9, True)])
def test_still_predicted_thresholds(dx, deg, expected):
    rel = se3.trans(0.1, -0.2, 0.05) @ se3.rot("z", 0.4)
    pred = np.stack([rel @ se3.trans(dx, 0.0, 0.0) @ se3.rot("y", np.radians(deg)), se3.trans(5.0)])
    assert bool(still_predicted(rel, pred)) is expected  # only the first predicted pose counts
    assert still_predicted(rel, pred, tol_m=0.02, tol_deg=5.0)


def test_plan_open_loop_stops_when_done_and_still():
    G = se3.trans(0.0, 0.0, 0.015)
    pol = KeyframePolicy(place_task(), step=0.03)
    rel0 = se3.trans(0.1, 0.35, 0.0) @ se3.rot("z", 1.0)
    plan = plan_open_loop(pol, rel0, 0.95, 200)
    assert np.allclose(plan[0], rel0) and 10 < len(plan) < 200
    assert se3.distance(plan[-1], G)[0] < 1e-9
    steps = [se3.distance(a, b)[0] for a, b in zip(plan[:-1], plan[1:])]
    assert max(steps) <= 0.03 + 1e-9
    # never done: max_steps poses after the start
    pol.reset(0)
    assert len(plan_open_loop(pol, rel0, 1.0, 5)) == 6
    # done at once (progress 1, predicts where the object is): the start alone
    assert len(plan_open_loop(ConstantPolicy(lambda rel: rel, 1.0), rel0, 0.95, 40)) == 1
    # progress past the threshold but still moving: not done
    moving = ConstantPolicy(lambda rel: rel @ se3.trans(0.05), 1.0)
    assert len(plan_open_loop(moving, rel0, 0.95, 7)) == 8


# ------------------------------------------------------------------------------------ failure causes
def run(task, meshes, prompts, policy, grasp, robot=None, seed=0, **opts):
    from tests.robot.gantry import GantryRobot

    ev = evaluator(**opts)
    res = ev.evaluate(task, robot or GantryRobot(force=3.0), policy, grasp, meshes, prompts, episodes=1,
                      seed=seed, record_video=False)
    (ep,) = res.episodes
    assert ep.cause in CAUSES | {""} and ep.success == (ep.cause == "")
    return ep


def test_cause_grasp_failed_without_grasps(place):
    task, meshes, prompts = place
    pol = KeyframePolicy(task)
    ep = run(task, meshes, prompts, pol, NoGrasps())
    assert (ep.success, ep.cause, ep.steps) == (False, "grasp_failed", 0)
    moved = {k: ep.final_error.pop(k) for k in ("target_shift_m", "target_tilt_deg")}  # every episode says it
    assert ep.final_error == {"grasps": 0.0, "grasp_attempts": 1.0}
    assert moved["target_shift_m"] < 1e-3 and moved["target_tilt_deg"] < 0.5  # nothing touched the target


def test_cause_ik_unreachable_when_sent_out_of_reach(place, grasp):
    """The policy carries the object 3 m away: no grasp can be carried along the planned path."""
    task, meshes, prompts = place
    far = ConstantPolicy(lambda rel: se3.trans(3.0, 3.0, 0.5) @ rel, 0.0)
    ep = run(task, meshes, prompts, far, grasp)
    assert (ep.success, ep.cause, ep.steps) == (False, "ik_unreachable", 0)
    assert ep.final_error["grasps"] > 0  # there were grasps, none reachable along the way


def test_cause_timeout_when_never_done(place, grasp):
    task, meshes, prompts = place
    still = ConstantPolicy(lambda rel: rel, 0.5)  # holds the object where it is, never past 0.9
    ep = run(task, meshes, prompts, still, grasp, max_steps=3)
    assert (ep.success, ep.cause, ep.steps) == (False, "timeout", 3)
    assert ep.final_error["progress"] == pytest.approx(0.5)


def test_cause_predicate_missed_when_done_at_once(place, grasp):
    """Done right after the grasp (progress 1, the current pose predicted): the object is released
    where it stood, far from the goal."""
    task, meshes, prompts = place
    done = ConstantPolicy(lambda rel: rel, 1.0)
    ep = run(task, meshes, prompts, done, grasp)
    assert (ep.success, ep.cause, ep.steps) == (False, "predicate_missed", 1)
    assert ep.final_error["xy_err"] > 0.2  # still at its start, 0.28 m or more from the goal


def test_cause_slip_with_a_heavy_slippery_object(place, grasp):
    """A 20 kg mug with almost no friction: the first policy step (a lift to 8 cm) leaves it behind."""
    task, meshes, prompts = place
    heavy = copy.deepcopy(task)
    heavy["grasp"]["mass"], heavy["grasp"]["friction"] = 20.0, 0.05

    def lifted(rel):
        up = rel.copy()
        up[2, 3] = 0.08  # a fixed height: the open-loop plan stays there, within reach
        return up

    lift = ConstantPolicy(lifted, 0.0)
    ep = run(heavy, meshes, prompts, lift, grasp)
    assert (ep.success, ep.cause, ep.steps) == (False, "slip", 1)
    # the task's own mug is held through the same lift (and then the policy never finishes)
    ep = run(task, meshes, prompts, lift, grasp, max_steps=3)
    assert (ep.success, ep.cause, ep.steps) == (False, "timeout", 3)


class EventPolicy(KeyframePolicy):
    """The oracle, logging its resets and predictions (and, from the test, where the loop starts)."""

    def __init__(self, task):
        self.events: list[str] = []
        super().__init__(task)
        self.events.clear()

    def reset(self, seed):
        super().reset(seed)
        self.events.append("reset")

    def predict(self, rel):
        self.events.append("predict")
        return super().predict(rel)


def test_closed_loop_starts_from_a_reset_policy(place, grasp, monkeypatch):
    import plugins.sim.episode as episode

    task, meshes, prompts = place
    pol = EventPolicy(task)
    manipulate = episode.manipulate

    def marked(*args, **kwargs):
        pol.events.append("loop")
        return manipulate(*args, **kwargs)

    monkeypatch.setattr(episode, "manipulate", marked)
    run(task, meshes, prompts, pol, grasp, max_steps=2)
    assert pol.events[0] == "reset" and "loop" in pol.events
    before = pol.events[:pol.events.index("loop")]
    assert "predict" in before  # the plan asked the policy
    assert before[-1] == "reset", before  # ... and the loop starts as after a reset


def gantry_at_home(task):
    """The task's world with the gantry at home, settled: ``(world, handle)``."""
    from plugins.sim.world import SimWorld
    from tests.robot.gantry import GantryRobot

    robot = GantryRobot()
    world = SimWorld(task, robot=robot)
    handle = robot.bind(world.model, world.data)
    handle.reset()
    world.settle(0.2)
    return world, handle


def test_the_closed_loop_steps_to_a_later_predicted_pose_when_the_next_is_out_of_reach(place):
    """The first two predicted poses 30 m away (not even a quarter step reaches), the third 3 cm along x:
    with ``pass_over`` 2 the hand goes to the third (the object's change, carried on the hand); with less, it does not move at all."""
    from plugins.sim.episode import Limits, step_to_predicted
    from plugins.sim.recorder import Recorder

    world, handle = gantry_at_home(place[0])
    T_obj = handle.ee_pose() @ se3.trans(z=0.05)  # the object held 5 cm ahead of the fingers
    far = se3.trans(30.0, 30.0, 0.0) @ T_obj
    pred = np.stack([far, far, se3.trans(0.03) @ T_obj, se3.trans(0.06) @ T_obj])
    rec = Recorder(world, record=False)
    start = handle.ee_pose()
    for n in (0, 1):
        assert not step_to_predicted(rec, handle, np.eye(4), T_obj, pred, Limits(pass_over=n))
        assert np.linalg.norm(handle.ee_pose()[:3, 3] - start[:3, 3]) < 2e-3
    assert step_to_predicted(rec, handle, np.eye(4), T_obj, pred, Limits(pass_over=2))
    moved = handle.ee_pose()[:3, 3] - start[:3, 3]
    assert np.allclose(moved, [0.03, 0.0, 0.0], atol=5e-3)
    world.close()


class Resampled:
    """A policy whose next sample is ``pred`` (its only call: the resample)."""

    def __init__(self, pred):
        self.pred, self.calls = pred, 0

    def predict(self, rel):
        self.calls += 1
        return self.pred, 0.0


def test_out_of_reach_the_policy_is_asked_for_another_horizon(place):
    """Every pose of the first horizon 30 m away: without resampling the hand stays; with it, the policy's
    next sample (3 cm along x) is taken."""
    from plugins.sim.episode import Limits, step_or_resample
    from plugins.sim.recorder import Recorder

    world, handle = gantry_at_home(place[0])
    T_obj = handle.ee_pose() @ se3.trans(z=0.05)
    far = np.stack([se3.trans(30.0, 30.0, 0.0) @ T_obj] * 4)
    near = np.stack([se3.trans(0.03 * (k + 1)) @ T_obj for k in range(4)])
    rec = Recorder(world, record=False)
    start = handle.ee_pose()
    policy = Resampled(near)
    assert not step_or_resample(rec, handle, policy, T_obj, np.eye(4), T_obj, far, Limits(resample=0))
    assert policy.calls == 0 and np.linalg.norm(handle.ee_pose()[:3, 3] - start[:3, 3]) < 2e-3
    assert step_or_resample(rec, handle, policy, T_obj, np.eye(4), T_obj, far, Limits(resample=2))
    assert policy.calls == 1
    assert np.allclose(handle.ee_pose()[:3, 3] - start[:3, 3], [0.03, 0.0, 0.0], atol=5e-3)
    world.close()


class FarFirstPlan(KeyframePolicy):
    """The oracle, but every prediction of the first ``far_calls`` sends the object 3 m away (a first
    plan no grasp can carry along)."""

    def __init__(self, task, far_calls: int):
        super().__init__(task)
        self.far_calls, self.total = far_calls, 0

    def predict(self, rel):
        self.total += 1
        if self.total <= self.far_calls:
            return np.stack([se3.trans(3.0, 3.0, 0.5) @ rel] * 4), 0.0
        return super().predict(rel)


def test_a_plan_no_grasp_can_carry_is_sampled_again(place, grasp):
    """The first open-loop plan (3 m away) leaves no grasp carriable: without resampling the episode
    fails ik_unreachable; with it, the next plan (the oracle's) chooses a grasp and the episode succeeds."""
    task, meshes, prompts = place
    steps = 40  # the oracle needs ~30 steps; a plan that is never done asks the policy this many times
    ep = run(task, meshes, prompts, FarFirstPlan(task, far_calls=steps), grasp, max_steps=steps, resample=0)
    assert (ep.cause, ep.steps) == ("ik_unreachable", 0)
    ep = run(task, meshes, prompts, FarFirstPlan(task, far_calls=steps), grasp, max_steps=steps, resample=1)
    assert ep.success, ep.cause


def test_the_open_hand_backs_out_above_the_object_it_let_go_not_lowered_onto_it():
    """Under a machine's top (the arm meets it above z 0.20, and at the front above 0.13) the hand backs
    out up its approach as far as it can, then out along its way in: a pose of that way clear only at
    0.13 is passed over rather than taken below the mug it just set down (its top 0.12, +3 cm)."""
    from plugins.sim.episode import back_out

    down = se3.rot("x", np.pi)[:3, :3]  # the hand's approach (its z) pointing down

    class Hand(ToyHandle):
        def __init__(self, T):
            super().__init__(reach=2.0)
            self._q = self.ik(T)

        def q(self):
            return self._q

        def ee_pose(self):
            return self.fk(self._q)

    def collides(q):
        x, z = q[0], q[2]
        return (x > 0.55 and z > 0.20) or (0.50 <= x <= 0.55 and z > 0.13)

    way_in = [se3.make(down, p) for p in ([0.40, 0.0, 0.30], [0.45, 0.0, 0.20], [0.52, 0.0, 0.12],
                                           [0.58, 0.0, 0.12], [0.62, 0.0, 0.12])]
    hand = Hand(way_in[-1])
    floor = 0.12 + 0.03
    out = back_out(hand, way_in[:-1], collides, floor)
    beside = [q for q in out if q[0] < 0.60]  # off the line straight up from the mug
    assert beside and all(q[2] >= floor - 1e-9 for q in beside)
    assert not any(collides(q) for q in out)
    lowered = back_out(hand, way_in[:-1], collides)  # no floor: the pose at the front is taken at 0.13
    assert any(q[0] < 0.60 and q[2] < floor for q in lowered)
