"""capture=sim: the user's input rendered in the embedded world: RGBD images of the demo scenes (the
grasped object at poses from ``sample_scenes``) and one stereo pair of scene 0."""
from __future__ import annotations

from dataclasses import dataclass

from plugins.sim.scenes import sample_scenes
from plugins.sim.task import load_task, target_pose
from plugins.sim.world import SimWorld
from registry.artifacts import Capture
from registry.contracts import CapturePlugin
from registry.options import check


class SimCapture(CapturePlugin):
    version = "1"

    @dataclass(frozen=True)
    class Options:
        n_scenes: int = 15  # demo scenes (the prompter needs at least 2 to see what moves)
        baseline: float = 0.12  # metres between the stereo cameras (right one along +x of the left)
        height: int = 480
        width: int = 640

        def __post_init__(self):
            check(self.n_scenes >= 2, "n_scenes", f"must be >= 2 (the prompter compares scenes), got {self.n_scenes}")
            check(self.baseline > 0, "baseline", f"must be > 0, got {self.baseline}")
            check(self.height > 0, "height", f"must be > 0, got {self.height}")
            check(self.width > 0, "width", f"must be > 0, got {self.width}")

    def capture(self, task: dict) -> Capture:
        o = self.opts
        task = load_task(task, require_success=False)
        world = SimWorld(task, height=o.height, width=o.width)
        try:
            poses = sample_scenes(task, o.n_scenes, held_out=False)
            world.set_pose("target", target_pose(task))
            scenes = []
            for T in poses:
                world.set_pose("grasp", T)
                scenes.append(world.render())
            world.set_pose("grasp", poses[0])
            stereo = world.render_stereo(o.baseline)
            cam = world.camera
        finally:
            world.close()
        truth = {"T_world_cam": cam.T_world_cam.copy(), "T_world_grasp": [T.copy() for T in poses],
                 "T_world_target": target_pose(task), "task": task}
        return Capture(task=task["name"], camera=cam, scenes=scenes, stereo=stereo, stereo_scene=0, truth=truth)
