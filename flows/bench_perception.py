"""``python -m flows.bench_perception``: the quality and speed of each real perception stage against
the simulator's truth, on one demonstration video per task (scene 1 of a 3-scene capture), printed as a
table (figures measured in this one run; the machine's load changes the timings, not the qualities).

    python -m flows.bench_perception                      # all six tasks
    python -m flows.bench_perception --tasks place,hang
    python -m flows.bench_perception --resting 20 --tasks place,align   # first registrations at rest

Per task: depth AbsRel (the seed's eq. 3.1 alone, and the robust calibration), mask IoU (colour
segmenter), interpolation PSNR on the moving pixels (cross-fade vs flow), each object's Chamfer with
mesh=stereo and mesh=rgbd (``--meshes``: these alone, in seconds), and the ICP tracker's error (ADD-S,
translation) with the library mesh and with the rgbd mesh, and its speed
(object-frames per second on one core at 640 x 480).
"""
from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")


def measure(task_name: str) -> dict:
    import numpy as np
    import torch
    import yaml

    from flows import steps
    from flows.preflight import CONF
    from plugins.capture.sim import SimCapture
    from plugins.depth.sim import SimDepth
    from plugins.interpolator.flow import FlowInterpolator
    from plugins.interpolator.linear import LinearInterpolator
    from plugins.mesh.sim import SimMesh
    from plugins.mesh.rgbd import RgbdMesh
    from plugins.mesh.stereo import MeshError
    from plugins.prompter.template import TemplatePrompter
    from plugins.segmenter.color import ColorSegmenter
    from plugins.sim import metrics
    from plugins.tracker.icp import IcpTracker
    from plugins.video.sim import SimVideo

    import cv2

    torch.set_num_threads(1)
    cv2.setNumThreads(1)  # one core: open3d is single-threaded already (plugins/common/o3d.py)
    task = yaml.safe_load((CONF / "task" / f"{task_name}.yaml").read_text())
    cap = SimCapture(n_scenes=3).capture(task)
    prompts = TemplatePrompter().expand(task["prompt"], [s.rgb for s in cap.scenes])
    video = SimVideo(failure_rate=0.0).generate(cap, 1, prompts, task, seed=1)
    row: dict = {}
    fade = metrics.interpolation_quality(LinearInterpolator().interpolate(video, 2), {"factor": 2})
    video = FlowInterpolator().interpolate(video, 2)
    flow = metrics.interpolation_quality(video, {"factor": 2})
    row["psnr_moving_fade"], row["psnr_moving_flow"] = fade["interp_psnr_moving_db"], flow["interp_psnr_moving_db"]
    rel = SimDepth().estimate(video)
    ref = cap.scenes[1].depth
    row["absrel_eq31"] = metrics.depth_quality(steps.calibrate(rel, ref, grid=0, trim=0.0)[0], {})["depth_absrel"]
    depth = steps.calibrate(rel, ref)[0]
    row["absrel_robust"] = metrics.depth_quality(depth, {})["depth_absrel"]
    masks = ColorSegmenter().segment(video, prompts.objects)
    row["mask_iou"] = metrics.mask_quality(masks, {"interpolator": video})["mask_iou"]
    truth = {**cap.truth, "stereo_scene": cap.stereo_scene}
    stereo_masks = ColorSegmenter().segment(cap.stereo_video(), prompts.objects)
    row.update(mesh_chamfers(cap, stereo_masks, prompts))
    for kind, plugin in (("sim", SimMesh()), ("rgbd", RgbdMesh())):
        try:
            meshes = {n: plugin.reconstruct(cap, stereo_masks, n) for n in prompts.objects}
        except MeshError as e:
            row[f"mesh_{kind}"] = str(e)
            continue
        for m in meshes.values():
            m.truth = truth
        t0 = time.perf_counter()
        track = IcpTracker().track(video, depth, masks, meshes, cap.camera)
        seconds = time.perf_counter() - t0
        track.truth = video.truth
        q = metrics.track_quality(track, {"mesh": meshes})
        row[f"adds_mm_{kind}"] = 1000 * q["track_adds_m"]
        row[f"trans_mm_{kind}"] = 1000 * q["track_err_m"]
        row[f"valid_{kind}"] = float(np.mean([v.mean() for v in track.valid.values()]))
        row[f"fps_{kind}"] = len(video.frames) * len(prompts.objects) / seconds
    return row


def mesh_chamfers(cap, stereo_masks, prompts) -> dict:
    """Chamfer (mm) of each object's mesh=stereo and mesh=rgbd mesh against the library mesh."""
    from plugins.mesh.rgbd import RgbdMesh
    from plugins.mesh.stereo import MeshError, StereoMesh
    from plugins.sim import metrics

    out = {}
    for kind, plugin in (("stereo", StereoMesh()), ("rgbd", RgbdMesh())):
        cells = []
        for n in prompts.objects:
            try:
                m = plugin.reconstruct(cap, stereo_masks, n)
            except MeshError as e:
                cells.append(f"{n}: {e}")
                continue
            m.truth = {**cap.truth, "stereo_scene": cap.stereo_scene}
            cells.append(f"{n.split()[-1]} {1000 * metrics.mesh_quality({n: m}, {})['mesh_chamfer_m']:.1f}")
        out[f"chamfer_{kind}"] = ", ".join(cells)
    return out


def resting_registration(task_name: str, n_scenes: int) -> dict:
    """The grasped object's first registration where it rests (the start of every video and episode) on
    its mesh=rgbd mesh, in each of ``n_scenes`` captured scenes at random turns: the rotation error
    against the truth with the tracker's resting prior (``upright_deg``) and without it."""
    import numpy as np
    import yaml

    from flows.preflight import CONF
    from plugins.capture.sim import SimCapture
    from plugins.mesh.rgbd import RgbdMesh
    from plugins.prompter.template import TemplatePrompter
    from plugins.segmenter.color import ColorSegmenter
    from plugins.sim.metrics import mesh_offset
    from plugins.tracker.icp import IcpTracker
    from registry import se3
    from registry.artifacts import Video

    task = yaml.safe_load((CONF / "task" / f"{task_name}.yaml").read_text())
    cap = SimCapture(n_scenes=n_scenes).capture(task)
    prompts = TemplatePrompter().expand(task["prompt"], [s.rgb for s in cap.scenes])
    mesh = RgbdMesh().reconstruct(cap, ColorSegmenter().segment(cap.stereo_video(), prompts.objects), prompts.grasp)
    mesh.truth = {**cap.truth, "stereo_scene": cap.stereo_scene}
    offset = mesh_offset(mesh)
    out = {}
    for label, tracker in (("prior", IcpTracker()), ("no prior", IcpTracker(upright_deg=0.0))):
        errs = []
        for s in range(n_scenes):
            still = Video(frames=cap.scenes[s].rgb[None], fps=1.0, scene=s, truth=cap.truth)
            mask = ColorSegmenter().segment(still, prompts.objects).of(prompts.grasp)[0]
            T, _, ok = tracker.follow(mesh, cap.camera).first(cap.scenes[s].depth, mask)
            gt = se3.inv(cap.camera.T_world_cam) @ np.asarray(cap.truth["T_world_grasp"][s]) @ offset
            errs.append(np.degrees(se3.distance(T, gt)[1]) if ok else 180.0)
        out[label] = np.array(errs)
    return out


def meshes_only(task_name: str) -> dict:
    import yaml

    from flows.preflight import CONF
    from plugins.capture.sim import SimCapture
    from plugins.prompter.template import TemplatePrompter
    from plugins.segmenter.color import ColorSegmenter

    task = yaml.safe_load((CONF / "task" / f"{task_name}.yaml").read_text())
    cap = SimCapture(n_scenes=3).capture(task)
    prompts = TemplatePrompter().expand(task["prompt"], [s.rgb for s in cap.scenes])
    return mesh_chamfers(cap, ColorSegmenter().segment(cap.stereo_video(), prompts.objects), prompts)


COLUMNS = [("absrel_eq31", "AbsRel eq.3.1", "{:.3f}"), ("absrel_robust", "AbsRel robust", "{:.3f}"),
           ("mask_iou", "mask IoU", "{:.3f}"), ("psnr_moving_fade", "PSNR fade", "{:.1f}"),
           ("psnr_moving_flow", "PSNR flow", "{:.1f}"), ("chamfer_stereo", "Chamfer mm (stereo)", "{}"),
           ("chamfer_rgbd", "Chamfer mm (rgbd)", "{}"),
           ("adds_mm_sim", "ADD-S mm (lib mesh)", "{:.1f}"), ("trans_mm_sim", "trans mm (lib)", "{:.1f}"),
           ("valid_sim", "valid (lib)", "{:.2f}"), ("fps_sim", "obj-frames/s (lib)", "{:.0f}"),
           ("adds_mm_rgbd", "ADD-S mm (rgbd)", "{:.1f}"), ("valid_rgbd", "valid (rgbd)", "{:.2f}"),
           ("fps_rgbd", "obj-frames/s (rgbd)", "{:.0f}")]


def main() -> None:
    from tqdm import tqdm

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default="insert,stack,align,pour,place,hang")
    ap.add_argument("--meshes", action="store_true", help="only the meshes' Chamfer distances (seconds per task)")
    ap.add_argument("--resting", type=int, default=0, metavar="N",
                    help="only the grasped object's first registration at rest, in N scenes, with and without the resting prior")
    args = ap.parse_args()
    tasks = args.tasks.split(",")
    if args.resting:
        import numpy as np

        print("| task | tracker | median deg | within 20 deg | beyond 90 deg |\n|---|---|---:|---:|---:|")
        for t in tasks:
            for label, e in resting_registration(t, args.resting).items():
                print(f"| {t} | {label} | {np.median(e):.1f} | {np.mean(e < 20):.0%} | {np.mean(e > 90):.0%} |", flush=True)
        return
    if args.meshes:
        for t in tasks:
            r = meshes_only(t)
            print(f"{t}: stereo {r['chamfer_stereo']} | rgbd {r['chamfer_rgbd']} (mm)", flush=True)
        return
    rows = {t: measure(t) for t in tqdm(tasks, desc="perception benchmark", unit="task")}
    print("| task | " + " | ".join(c[1] for c in COLUMNS) + " |")
    print("|---|" + "---:|" * len(COLUMNS))
    for t, r in rows.items():
        cells = [fmt.format(r[k]) if isinstance(r.get(k), float) else str(r.get(k, "-")) for k, _, fmt in COLUMNS]
        print(f"| {t} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
