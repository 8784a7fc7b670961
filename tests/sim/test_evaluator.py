"""evaluator=sim end to end on the gantry (tests/robot/gantry.py: a robot written against the contract
alone), with scripted policies (tests/sim/scripted.py) and the real antipodal grasp planner: a whole
episode of the place task succeeds; episodes are independent of each other and of the order they run in.

The gantry closes its fingers fast (20 N per finger by default): on a 6 mm mug wall they tunnel through,
so these tests close at 3 N and ask the planner for grasps across the whole mug (min_width 3 cm)."""
from __future__ import annotations

import numpy as np

from plugins.evaluator.sim import balanced_shards, episode_seed
from plugins.segmenter.color import ColorSegmenter
from plugins.sim.scenes import sample_scenes
from plugins.sim.task import goal_pose, target_pose
from registry import se3
from registry.artifacts import EvalResult
from tests.robot.gantry import GantryRobot
from tests.sim.scripted import CAUSES, KeyframePolicy, evaluator, place_task

N = 2  # the last episode index of the independence run (N + 1 episodes)




def gantry():
    return GantryRobot(force=3.0)


def episodes_of(seeds):
    """The reset seeds, one per episode (a repeated reset within an episode counts once)."""
    return [s for k, s in enumerate(seeds) if k == 0 or seeds[k - 1] != s]


def outcome(ep):
    return ep.success, ep.cause, ep.steps, ep.final_error


def test_gantry_places_the_mug_with_an_oracle_policy(place, grasp):
    task, meshes, prompts = place
    pol = KeyframePolicy(task)
    res = evaluator().evaluate(task, gantry(), pol, grasp, meshes, prompts, episodes=1, seed=0,
                               record_video=False)
    assert isinstance(res, EvalResult) and res.robot == "gantry" and res.video is None
    (ep,) = res.episodes
    assert ep.cause in CAUSES | {""}
    assert ep.success and ep.cause == "" and res.success_rate == 1.0, ep
    # the path is ~0.6 m at <= 3 cm a step: it took the policy's steps, not a shortcut, nor the limit
    assert 15 <= ep.steps < evaluator().opts.max_steps
    tol = task["success"]
    assert ep.final_error["xy_err"] < tol["xy_tol"] and ep.final_error["z_err"] < tol["z_tol"]
    assert ep.final_error["tilt_deg"] < tol["tilt_tol_deg"]
    # the coffee machine is a free body: the hand backed out from under its top without moving it
    # (backing straight up and going home pushed it 32 cm)
    assert ep.final_error["target_shift_m"] < 0.003 and ep.final_error["target_tilt_deg"] < 0.5, ep
    assert episodes_of(pol.seeds) == [episode_seed(0, 0)]


def test_episodes_are_independent_of_the_others_and_their_order(place, grasp):
    """A noisy oracle whose noise is seeded only by ``reset``: episode N of a run of N + 1 episodes,
    episode N alone on a fresh evaluator and episode N run before episode 1 all give one outcome."""
    task, meshes, prompts = place
    pol = KeyframePolicy(task, noise=0.003)
    robot = gantry()
    full = evaluator().evaluate(task, robot, pol, grasp, meshes, prompts, episodes=N + 1, seed=7,
                                record_video=False).episodes
    assert len(full) == N + 1
    assert all(ep.cause in CAUSES | {""} for ep in full)
    assert sum(ep.success for ep in full) >= N  # the oracle, even noisy, places the mug
    assert episodes_of(pol.seeds) == [episode_seed(7, i) for i in range(N + 1)]
    assert len(set(pol.seeds)) == N + 1  # one seed per episode

    pol.seeds.clear()
    alone = evaluator().evaluate(task, robot, pol, grasp, meshes, prompts, episodes=N + 1, seed=7,
                                 record_video=False, only=[N, 1]).episodes
    assert episodes_of(pol.seeds) == [episode_seed(7, N), episode_seed(7, 1)]
    assert outcome(alone[0]) == outcome(full[N])
    assert outcome(alone[1]) == outcome(full[1])
    # the outcomes differ between episodes (other scenes, other noise): the comparison is not vacuous
    assert len({repr(ep.final_error) for ep in full}) == N + 1

    # in two worker processes (two worlds, the policy pickled to each): the same episodes, in order
    parallel = evaluator(workers=2).evaluate(task, robot, pol, grasp, meshes, prompts, episodes=N + 1, seed=7,
                                             record_video=True)
    assert [outcome(ep) for ep in parallel.episodes] == [outcome(ep) for ep in full]
    assert parallel.video is not None and len(parallel.video) > 10  # the first episode's, from the first worker


def test_shards_cover_every_episode_once_in_order_the_recorded_one_lighter():
    for n, workers in ((20, 2), (7, 3), (2, 2), (1, 2)):
        for record in (False, True):
            shards = balanced_shards(list(range(n)), workers, record)
            assert [i for s in shards for i in s] == list(range(n)) and all(shards)
            assert len(shards) == min(n, workers)
    plain, recorded = balanced_shards(list(range(20)), 2, False), balanced_shards(list(range(20)), 2, True)
    assert [len(s) for s in plain] == [10, 10] and len(recorded[0]) < len(recorded[1])


def test_episode_seed():
    assert episode_seed(0, 3) == episode_seed(0, 3)
    seeds = {episode_seed(s, i) for s in range(4) for i in range(50)}
    assert len(seeds) == 200  # neither (seed, i) -> seed + i nor any other collision here
    assert episode_seed(1, 0) != episode_seed(0, 1)
    assert all(isinstance(s, int) and 0 <= s < 2 ** 32 for s in seeds)


def test_noise_follows_the_reset_seed_alone():
    task = place_task()
    rel0 = se3.inv(target_pose(task)) @ sample_scenes(task, 1, held_out=True, seed=0)[0]
    pol = KeyframePolicy(task, noise=0.003)

    def first(seed, warmup=0):
        pol.reset(seed)
        for _ in range(warmup):
            pol.predict(rel0)
        pol.reset(seed)
        return pol.predict(rel0)[0]

    assert np.array_equal(first(5), first(5, warmup=3))
    assert not np.allclose(first(5), first(6))
    assert np.allclose(KeyframePolicy(task).predict(goal_pose(task))[0], goal_pose(task))


def camera_episode(place, grasp, segmenter=None, tracker=None):
    """One place episode on the gantry with the oracle policy, seen through the camera (default: the
    colour segmenter and the ICP tracker). The oracle's path is in the true target frame and ends 1 cm
    above the goal: the tracker holds the mug's height in the fingers to 0.7-0.8 cm, and a path to the
    exact goal pressed the mug that far into the machine's base, where it slid 3 cm in the fingers and
    the re-anchoring (3 views) came too late. A learned policy can press the same way: that bias is the
    rollout's, under the fingers, and not in the demos (docs/design-notes.md)."""
    from plugins.tracker.icp import IcpTracker

    task, meshes, prompts = place
    res = evaluator(observe="camera").evaluate(task, gantry(), KeyframePolicy(task, above_goal=0.01), grasp,
                                               meshes, prompts,
                                               episodes=1, seed=0, record_video=False,
                                               segmenter=segmenter or ColorSegmenter(),
                                               tracker=tracker or IcpTracker())
    (ep,) = res.episodes
    return ep


def test_gantry_places_the_mug_seeing_it_through_the_camera(place, grasp):
    """The same episode observed as a robot would: the camera rendered each step, the colour segmenter
    and the ICP tracker (the gripper occludes the mug for real); it still succeeds, and the tracked
    position stays within a centimetre of the truth."""
    ep = camera_episode(place, grasp)
    assert ep.success, ep
    assert ep.final_error["track_err_m"] < 0.01, ep.final_error


class Blind(ColorSegmenter):
    """Sees the target but never the mug."""

    def segment(self, video, prompts):
        masks = super().segment(video, prompts)
        masks.index[masks.index == 1] = 0
        return masks


def test_an_unseen_object_is_a_lost_track(place, grasp):
    assert camera_episode(place, grasp, segmenter=Blind()).cause == "track_lost"


def test_a_held_object_the_camera_loses_is_carried_by_the_hand(place, grasp):
    """The tracker loses the mug for good once the fingers close on it: the hand still knows where it is
    (the arm's kinematics and the grasp), so the episode goes on and succeeds rather than ending in a
    lost track; the steps it went unseen are counted."""
    from plugins.tracker.icp import IcpTracker

    class LosesItWhenHeld(IcpTracker):
        def follow(self, mesh, camera):
            inner = super().follow(mesh, camera)
            calls = {"n": 0}
            update = inner.update

            def lossy(depth, mask, guess=None):
                calls["n"] += 1
                T, conf, ok = update(depth, mask, guess=guess)
                return (T, 0.0, False) if calls["n"] >= 2 else (T, conf, ok)  # 1: before the grasp

            inner.update = lossy
            return inner

    ep = camera_episode(place, grasp, tracker=LosesItWhenHeld())
    assert ep.success, ep
    assert ep.final_error["unseen_steps"] >= 5, ep.final_error


class MissesFirst:
    """The real planner's grasps, led by one 8 cm above the mug: the fingers close on air."""

    def __init__(self, inner):
        self.inner = inner

    def propose(self, mesh, T_world_obj, *args):
        from registry.artifacts import Grasp

        grasps = self.inner.propose(mesh, T_world_obj, *args)
        if not grasps:
            return grasps
        best = grasps[0]
        air = Grasp(T_obj_ee=se3.trans(z=0.08) @ best.T_obj_ee, width=best.width, score=best.score + 1.0)
        return [air] + grasps


def test_fingers_that_close_on_nothing_back_off_and_grasp_another_way(place, grasp):
    """The first grasp closes on air: with one attempt the episode ends there (grasp_failed); with more,
    the hand backs off and takes the next grasp (never the missed one again) and the episode succeeds,
    recording the attempts."""
    task, meshes, prompts = place
    missing = MissesFirst(grasp)

    def run(attempts):
        res = evaluator(grasp_attempts=attempts).evaluate(task, gantry(), KeyframePolicy(task), missing, meshes,
                                                          prompts, episodes=1, seed=0, record_video=False)
        return res.episodes[0]

    once = run(1)
    assert not once.success and once.cause == "grasp_failed", once
    again = run(3)
    assert again.success, again
    assert again.final_error["grasp_attempts"] == 2.0, again.final_error
