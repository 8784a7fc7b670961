"""``python -m flows.bench_filter``: precision and recall of the default filter on generated videos with the
seed's failure kinds, from the real perception (colour masks, calibrated depth, ``mesh=rgbd``,
``tracker=icp``): the recall per failure kind and the share of good videos rejected, judged on one set,
and from them the precision at 20% and 40% failed videos (the filter judges each video on its own, but
for the consensus of the final poses, so the rates change the precision only through the mixture).

    python -m flows.bench_filter --tasks place --good 12
"""
from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")


def perceive(task_name: str, n_good: int, kinds: list[str]):
    """(demos, tracks, prompts, task, meshes, labels) for ``n_good`` good videos and one of each kind."""
    import yaml

    from flows import steps
    from flows.preflight import CONF
    from plugins.capture.sim import SimCapture
    from plugins.depth.sim import SimDepth
    from plugins.interpolator.flow import FlowInterpolator
    from plugins.mesh.rgbd import RgbdMesh
    from plugins.prompter.template import TemplatePrompter
    from plugins.segmenter.color import ColorSegmenter
    from plugins.tracker.icp import IcpTracker
    from plugins.video.sim import SimVideo

    task = yaml.safe_load((CONF / "task" / f"{task_name}.yaml").read_text())
    labels = [""] * n_good + list(kinds)
    cap = SimCapture(n_scenes=len(labels)).capture(task)
    prompts = TemplatePrompter().expand(task["prompt"], [s.rgb for s in cap.scenes])
    seg = ColorSegmenter()
    stereo_masks = seg.segment(cap.stereo_video(), prompts.objects)
    meshes = {n: RgbdMesh().reconstruct(cap, stereo_masks, n) for n in prompts.objects}
    demos, tracks = [], []
    from tqdm import tqdm

    for scene, kind in enumerate(tqdm(labels, desc=f"{task_name}: videos", unit="video")):
        video = SimVideo().generate(cap, scene, prompts, task, seed=scene, failure=kind)
        video = FlowInterpolator().interpolate(video, 2)
        depth = steps.calibrate(SimDepth().estimate(video), cap.scenes[scene].depth)[0]
        track = IcpTracker().track(video, depth, seg.segment(video, prompts.objects), meshes, cap.camera)
        tracks.append(track)
        demos.append(steps.make_demo(scene, track, prompts.grasp, prompts.target, {}))
    return demos, tracks, prompts, task, meshes, labels


def scores(verdict_keep: list[bool], labels: list[str]) -> dict:
    rejected = [not k for k in verdict_keep]
    failed = [bool(k) for k in labels]
    tp = sum(f and r for f, r in zip(failed, rejected))
    out = {"precision": tp / max(sum(rejected), 1), "recall": tp / max(sum(failed), 1),
           "good kept": sum(not f and not r for f, r in zip(failed, rejected)) / max(failed.count(False), 1)}
    for kind in sorted(set(labels) - {""}):
        out[kind] = sum(r for r, k in zip(rejected, labels) if k == kind) / labels.count(kind)
    return out


def main() -> None:
    from plugins.filter.trajectory import TrajectoryFilter
    from plugins.sim.puppet import FAILURES

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default="place,hang")
    ap.add_argument("--good", type=int, default=12, help="good videos per task (plus one of each failure kind)")
    args = ap.parse_args()
    kinds = list(FAILURES)
    for t in args.tasks.split(","):
        demos, tracks, prompts, task, meshes, labels = perceive(t, args.good, kinds)
        v = TrajectoryFilter().judge(demos, tracks, prompts, task, meshes)
        s = scores(v.keep, labels)
        recall, fpr = s["recall"], 1.0 - s["good kept"]
        print(f"{t}: {args.good} good videos and one of each failure kind, judged together")
        print("  recall by kind: " + ", ".join(f"{k} {s[k]:.0%}" for k in kinds)
              + f"; good videos rejected {fpr:.0%}")
        for rate in (0.2, 0.4):  # the filter judges each video on its own but for the consensus end
            p = rate * recall / max(rate * recall + (1 - rate) * fpr, 1e-9)
            print(f"  at {rate:.0%} failed videos: precision {p:.2f}, recall {recall:.2f}")
        for i, r in enumerate(v.reasons):
            if r or labels[i]:
                print(f"    scene {i} [{labels[i] or 'good'}]: {r or 'kept'}")


if __name__ == "__main__":
    main()
