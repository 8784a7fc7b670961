"""The README's out-of-tree tracker, built from the README's own code blocks: it installs, passes the
contract checks of ``registry.testing`` and tracks a synthetic object."""
import re
import subprocess
import sys
from pathlib import Path

README = Path(__file__).resolve().parents[2] / "README.md"


def _readme_files() -> dict[str, str]:
    blocks = re.findall(r"```\w*\n# file: (\S+)\n(.*?)```", README.read_text(), re.S)
    return {name: body for name, body in blocks}


def test_readme_tracker_plugin_installs_checks_and_tracks(tmp_path):
    files = _readme_files()
    assert {"pyproject.toml", "my_tracker/centroid.py", "my_tracker/conf/tracker/centroid.yaml"} <= set(files)
    pkg = tmp_path / "src"
    for name, body in files.items():
        (pkg / name).parent.mkdir(parents=True, exist_ok=True)
        (pkg / name).write_text(body)
    (pkg / "my_tracker" / "__init__.py").write_text("")
    (pkg / "my_tracker" / "conf" / "__init__.py").write_text("")
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                    "--target", str(site), str(pkg)], check=True)
    code = f"""
import numpy as np
from registry.testing import check_plugin
import registry
from registry.artifacts import Camera, DepthVideo, Masks, Video
check_plugin("tracker", "centroid", yaml={str(pkg / "my_tracker/conf/tracker/centroid.yaml")!r})
K = np.array([[500.0, 0, 32], [0, 500.0, 24], [0, 0, 1]])
depth = np.full((3, 48, 64), 0.8, np.float32)
index = np.zeros((3, 48, 64), np.uint8)
for t in range(3):
    index[t, 20:28, 10 + 10 * t:18 + 10 * t] = 1
tracker = registry.load("tracker", "centroid", min_pixels=20)
track = tracker.track(Video(np.zeros((3, 48, 64, 3), np.uint8), 16.0, 0), DepthVideo(depth, "metric"),
                      Masks(["red mug"], index), {{}}, Camera(K, 64, 48))
x = track.poses["red mug"][:, 0, 3]
assert track.valid["red mug"].all() and np.all(np.diff(x) > 0.01), x
try:
    registry.load("tracker", "centroid", min_pixel=3)
except ValueError as e:
    print("rejected:", e)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin"})
    assert out.returncode == 0, out.stderr[-3000:]
    assert "rejected: tracker.min_pixel: not an option; did you mean 'min_pixels'?" in out.stdout
