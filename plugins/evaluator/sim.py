"""evaluator=sim: the policy closed loop in the embedded MuJoCo world, on any robot plugin, judged by the
task's physical success predicate (``plugins/sim/episode.py`` has the three stages of an episode).

Episode ``i`` of a run with ``seed`` starts from held-out scene ``i`` of that seed, and the policy is reset
with a seed of its own, so its outcome does not depend on which episodes ran before it."""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from plugins.sim.episode import Limits, run_episode
from plugins.sim.recorder import Recorder
from plugins.sim.scenes import sample_scenes
from plugins.sim.world import SimWorld
from registry.artifacts import EvalResult, Mesh, Prompts
from registry.contracts import EvaluatorPlugin, GraspPlugin, PolicyRunner, RobotPlugin
from registry.options import check

log = logging.getLogger("marionette.eval")


def episode_seed(seed: int, episode: int) -> int:
    """The policy's sampler seed for one episode: a function of the run's seed and the episode alone."""
    return int(np.random.SeedSequence([int(seed), int(episode)]).generate_state(1)[0])


class SimEvaluator(EvaluatorPlugin):
    version = "1"

    @dataclass(frozen=True)
    class Options:
        max_steps: int = 40  # policy steps before an episode times out
        progress_done: float = 0.95  # the move phase ends once the predicted progress exceeds this
        settle_seconds: float = 1.0  # after the retract, before the success predicate
        speed: float = 0.12  # m/s of the end effector while following the policy

        def __post_init__(self):
            check(self.max_steps >= 1, "max_steps", f"must be >= 1, got {self.max_steps}")
            check(0.0 < self.progress_done <= 1.0, "progress_done", f"must be in (0, 1], got {self.progress_done}")
            check(self.settle_seconds >= 0.0, "settle_seconds", f"must be >= 0, got {self.settle_seconds}")
            check(self.speed > 0.0, "speed", f"must be > 0, got {self.speed}")

    def evaluate(self, task: dict, robot: RobotPlugin, policy: PolicyRunner, grasp: GraspPlugin,
                 meshes: dict[str, Mesh], prompts: Prompts, episodes: int, seed: int,
                 record_video: bool, only: list[int] | None = None) -> EvalResult:
        """``only`` runs just those episode indices (the others are skipped, not run): episode 7 alone
        is the same episode as episode 7 of the whole run."""
        o = self.opts
        lim = Limits(o.max_steps, o.progress_done, o.settle_seconds, o.speed)
        world = SimWorld(task, robot=robot, particles=True)
        handle = robot.bind(world.model, world.data)
        starts = sample_scenes(task, episodes, held_out=True, seed=seed)
        indices = list(range(episodes)) if only is None else list(only)
        results, video = [], None
        bar = tqdm(indices, desc=f"evaluate {task['name']} on {robot.label}", unit="episode")
        try:
            for i in bar:
                rec = Recorder(world, record=record_video and i == indices[0])
                policy.reset(episode_seed(seed, i))
                ep = run_episode(world, handle, policy, grasp, meshes, prompts, starts[i], task, rec, lim)
                results.append(ep)
                if rec.frames:
                    video = np.stack(rec.frames)
                bar.set_postfix(success=f"{sum(e.success for e in results)}/{len(results)}")
                log.info("episode %d: %s%s", i, "success" if ep.success else "failure: ", ep.cause)
        finally:
            world.close()
        return EvalResult(robot=robot.label, episodes=results, video=video)
