import os

os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402
import yaml  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def task():
    return yaml.safe_load((ROOT / "conf" / "task" / "place.yaml").read_text())


@pytest.fixture(scope="module")
def place():
    """The place task loaded, with its true meshes and prompts (for the evaluation-loop tests)."""
    from tests.sim.scripted import fixtures, place_task

    task = place_task()
    meshes, prompts = fixtures(task)
    return task, meshes, prompts


@pytest.fixture(scope="module")
def grasp():
    """Antipodal grasps across the whole mug: the gantry's soft fingers cannot pinch its 6 mm wall."""
    from tests.sim.scripted import antipodal

    return antipodal(min_width=0.03)
