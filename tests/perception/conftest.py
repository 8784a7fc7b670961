import os

os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402
import yaml  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def load_task(name: str) -> dict:
    return yaml.safe_load((ROOT / "conf" / "task" / f"{name}.yaml").read_text())


@pytest.fixture(scope="session")
def scene_of():
    """A task's capture (3 scenes), its prompts and its true meshes, built once per task."""
    from plugins.capture.sim import SimCapture
    from plugins.mesh.sim import SimMesh
    from plugins.prompter.template import TemplatePrompter

    made = {}

    def make(name: str):
        if name not in made:
            task = load_task(name)
            cap = SimCapture(n_scenes=3).capture(task)
            prompts = TemplatePrompter().expand(task["prompt"], [s.rgb for s in cap.scenes])
            meshes = {n: SimMesh().reconstruct(cap, None, n) for n in prompts.objects}
            made[name] = (task, cap, prompts, meshes)
        return made[name]

    return make
