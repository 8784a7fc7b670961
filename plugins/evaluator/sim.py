"""evaluator=sim: the policy closed loop in the embedded MuJoCo world, on any robot plugin, judged by the
task's physical success predicate (``plugins/sim/episode.py`` has the three stages of an episode).

Episode ``i`` of a run with ``seed`` starts from held-out scene ``i`` of that seed, and the policy is reset
with a seed of its own, so its outcome does not depend on which episodes ran before it; hence they can run
in ``workers`` processes at once with the same results (``tests/sim/test_evaluator.py``)."""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from plugins.sim.episode import Limits, run_episode
from plugins.sim.observe import CameraObserver
from plugins.sim.recorder import Recorder
from plugins.sim.scenes import sample_scenes
from plugins.sim.world import SimWorld
from registry.artifacts import EvalResult, Mesh, Prompts
from registry.contracts import EvaluatorPlugin, GraspPlugin, PolicyRunner, RobotPlugin, SegmenterPlugin, TrackerPlugin
from registry.options import ConfigError, check

log = logging.getLogger("marionette.eval")


def episode_seed(seed: int, episode: int) -> int:
    """The policy's sampler seed for one episode: a function of the run's seed and the episode alone."""
    return int(np.random.SeedSequence([int(seed), int(episode)]).generate_state(1)[0])


@dataclass(frozen=True)
class Options(Limits):
    """How each episode runs (``Limits``: steps, the progress threshold, settling, hand speed, observer),
    and how many run at once."""

    workers: int = 2  # processes running episodes at once (this machine's 2 cores): an episode depends on (seed, i) alone, so the results do not change

    def __post_init__(self):
        super().__post_init__()
        check(self.workers >= 1, "workers", f"must be >= 1, got {self.workers}")


RECORDED_COST = 3.0  # the recorded episode renders ~600 frames more: about three episodes' time (hang on the ur5: 14 s against 5)


def balanced_shards(indices: list[int], n: int, record_video: bool) -> list[list[int]]:
    """``indices`` cut into ``n`` consecutive runs of about equal time, the first episode (recorded, if
    ``record_video``) counted as ``RECORDED_COST`` episodes."""
    weights = np.ones(len(indices))
    if record_video:
        weights[0] = RECORDED_COST
    ends = np.cumsum(weights)
    cuts = [0] + [int(np.searchsorted(ends, ends[-1] * k / n, side="left")) + 1 for k in range(1, n)] + [len(indices)]
    cuts = np.maximum.accumulate(np.minimum(cuts, len(indices)))
    return [list(map(int, indices[a:b])) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]


def _daemonic() -> bool:
    """In a daemonic process (a Dask worker's), which may not start processes of its own: the episodes
    then run in it, one after the other."""
    import multiprocessing

    return multiprocessing.current_process().daemon


class SimEvaluator(EvaluatorPlugin):
    version = "1"

    Options = Options

    def check_uses(self, plugins: dict) -> None:
        seg, trk = plugins.get("segmenter"), plugins.get("tracker")
        if self.opts.observe == "camera" and (seg is None or trk is None or not trk.tracks_online()):
            raise ConfigError(f"evaluator.observe=camera: the rollout sees through the segmenter and an online "
                              f"tracker, and {type(trk).__name__ if trk is not None else 'no tracker'} cannot "
                              "track online (use tracker=icp, or evaluator.observe=sim for the simulator's poses)")

    def evaluate(self, task: dict, robot: RobotPlugin, policy: PolicyRunner, grasp: GraspPlugin,
                 meshes: dict[str, Mesh], prompts: Prompts, episodes: int, seed: int,
                 record_video: bool, only: list[int] | None = None, segmenter: SegmenterPlugin | None = None,
                 tracker: TrackerPlugin | None = None) -> EvalResult:
        """``only`` runs just those episode indices (the others are skipped, not run): episode 7 alone
        is the same episode as episode 7 of the whole run. With ``observe: camera`` the objects are seen
        through ``segmenter`` and ``tracker`` (which must track online)."""
        indices = list(range(episodes)) if only is None else list(only)
        check(all(0 <= i < episodes for i in indices), "only", f"episode indices must be in [0, {episodes}), got {indices}")
        if self.opts.workers > 1 and len(indices) > 1 and not _daemonic():
            return self._in_workers(task, robot, policy, grasp, meshes, prompts, episodes, seed, record_video,
                                    indices, segmenter, tracker)
        lim = self.opts
        observer = None
        if lim.observe == "camera":
            self.check_uses({"segmenter": segmenter, "tracker": tracker})

            def observer(world):
                return CameraObserver(world, meshes, prompts, segmenter, tracker)
        world = SimWorld(task, robot=robot, particles=True, free_target=True)
        handle = robot.bind(world.model, world.data)
        starts = sample_scenes(task, episodes, held_out=True, seed=seed)
        results, video = [], None
        fps = Recorder(world, record=False).fps
        bar = tqdm(indices, desc=f"evaluate {task['name']} on {robot.label}", unit="episode")
        try:
            for i in bar:
                rec = Recorder(world, record=record_video and i == indices[0])
                ep = run_episode(world, handle, policy, grasp, meshes, prompts, starts[i], task, rec, lim,
                                 policy_seed=episode_seed(seed, i), observer=observer)
                results.append(ep)
                if rec.frames:
                    video = np.stack(rec.frames)
                bar.set_postfix(success=f"{sum(e.success for e in results)}/{len(results)}")
                log.info("episode %d: %s%s", i, "success" if ep.success else "failure: ", ep.cause)
        finally:
            world.close()
        return EvalResult(robot=robot.label, episodes=results, video=video, video_fps=fps)

    def _in_workers(self, task, robot, policy, grasp, meshes, prompts, episodes, seed, record_video, indices,
                    segmenter, tracker) -> EvalResult:
        """The episodes split into ``workers`` consecutive runs of indices, each run in a process of its own
        (joblib's loky) with a world of its own; their episodes joined in order. The video is the first
        episode's, as in one process."""
        from joblib import Parallel, delayed

        shards = balanced_shards(indices, min(self.opts.workers, len(indices)), record_video)
        one = type(self)(**{**self.options, "workers": 1})
        log.info("evaluate: %d episodes in %d processes", len(indices), len(shards))
        parts = Parallel(n_jobs=len(shards), backend="loky")(
            delayed(one.evaluate)(task, robot, policy, grasp, meshes, prompts, episodes, seed,
                                  record_video and k == 0, shard, segmenter, tracker)
            for k, shard in enumerate(shards))
        return EvalResult(robot=parts[0].robot, episodes=[e for p in parts for e in p.episodes],
                          video=parts[0].video, video_fps=parts[0].video_fps)
