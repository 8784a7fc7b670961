"""``python -m flows.bench_storage``: what storing depth packed (log-quantised) costs and saves, on generated videos.

Per video: the cache entry's size (zlib, as ``flows.store.ArtifactStore`` writes it) of the depth model's
output and of the calibrated depth, in float32 and as stored (``registry.codecs.PackedDepth``), and the calibrated depth's AbsRel
against the truth from the float32 and from the stored depth (the error the packing adds, next to the error
the depth has anyway). ``--state-dir DIR`` prints the cache table of a state directory as well.

    python -m flows.bench_storage --task hang --scenes 2
"""
from __future__ import annotations

import argparse
import os
import pickle
import tempfile
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")


def entry_size(obj, as_float32: bool) -> int:
    """Bytes of the compressed cache file of ``obj`` (a DepthVideo), float32 or as the store keeps it."""
    import joblib

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "entry.joblib"
        # a plain dict of the fields: pickled without DepthVideo's packing
        payload = dict(obj.__dict__) if as_float32 else obj
        joblib.dump(payload, path, compress=("zlib", 1))
        return path.stat().st_size


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="hang")
    ap.add_argument("--scenes", type=int, default=2)
    ap.add_argument("--state-dir", default=None, help="also print this state directory's cache by node")
    args = ap.parse_args(argv)

    import yaml

    from flows import steps
    from flows.preflight import CONF
    from plugins.capture.sim import SimCapture
    from plugins.depth.sim import SimDepth
    from plugins.interpolator.flow import FlowInterpolator
    from plugins.prompter.template import TemplatePrompter
    from plugins.sim.metrics import depth_quality
    from plugins.video.sim import SimVideo

    task = yaml.safe_load((CONF / "task" / f"{args.task}.yaml").read_text())
    cap = SimCapture(n_scenes=max(args.scenes, 2)).capture(task)
    prompts = TemplatePrompter().expand(task["prompt"], [s.rgb for s in cap.scenes])
    rows = ["| scene | depth f32 | depth stored | calibrated f32 | calibrated stored | AbsRel f32 | AbsRel stored |",
            "|---:|---:|---:|---:|---:|---:|---:|"]
    for scene in range(args.scenes):
        video = FlowInterpolator().interpolate(SimVideo(failure_rate=0.0).generate(cap, scene, prompts, task, seed=scene), 2)
        depth = SimDepth().estimate(video)
        stored = pickle.loads(pickle.dumps(depth))  # what the next node reads from the cache
        ref = cap.scenes[scene].depth
        calib32 = steps.calibrate(depth, ref)[0]
        calib16 = pickle.loads(pickle.dumps(steps.calibrate(stored, ref)[0]))
        a32, a16 = depth_quality(calib32, {}), depth_quality(calib16, {})
        mb = [entry_size(x, f) / 1e6 for x, f in ((depth, True), (depth, False), (calib32, True), (calib32, False))]
        rows.append(f"| {scene} | {mb[0]:.1f} MB | {mb[1]:.1f} MB | {mb[2]:.1f} MB | {mb[3]:.1f} MB "
                    f"| {a32['depth_absrel']:.4%} | {a16['depth_absrel']:.4%} |")
    print(f"{args.task}: {len(video.frames)} frames of {video.frames.shape[2]}x{video.frames.shape[1]} per video")
    print("\n".join(rows))
    if args.state_dir:
        import time

        from flows.cache import by_node, entries

        print()
        print(by_node(entries(Path(args.state_dir) / "artifacts"), None, time.time()))


if __name__ == "__main__":
    main()
