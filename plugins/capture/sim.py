"""capture=sim: the user's input rendered in the embedded world: RGBD images of the demo scenes (the
grasped object at poses from ``sample_scenes``) and one stereo pair of scene 0."""
from __future__ import annotations

from plugins.sim.replay import plain
from plugins.sim.world import SimWorld, sample_scenes, target_pose
from registry.artifacts import Capture
from registry.contracts import CapturePlugin


class SimCapture(CapturePlugin):
    version = "1"

    def __init__(self, n_scenes: int = 15, baseline: float = 0.12, height: int = 480, width: int = 640, **kw):
        super().__init__(n_scenes=n_scenes, baseline=baseline, height=height, width=width, **kw)
        self.n_scenes, self.baseline = int(n_scenes), float(baseline)
        self.height, self.width = int(height), int(width)

    def capture(self, task: dict) -> Capture:
        task = plain(task)
        world = SimWorld(task, height=self.height, width=self.width)
        try:
            poses = sample_scenes(task, self.n_scenes, held_out=False)
            world.set_pose("target", target_pose(task))
            scenes = []
            for T in poses:
                world.set_pose("grasp", T)
                scenes.append(world.render())
            world.set_pose("grasp", poses[0])
            stereo = world.render_stereo(self.baseline)
            cam = world.camera
        finally:
            world.close()
        truth = {"T_world_cam": cam.T_world_cam.copy(), "T_world_grasp": [T.copy() for T in poses],
                 "T_world_target": target_pose(task), "task": task}
        return Capture(task=task.get("name", ""), camera=cam, scenes=scenes, stereo=stereo, stereo_scene=0,
                       truth=truth)
