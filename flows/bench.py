"""``python -m flows.bench``: the per-node wall-time table of a run, beside the seed's Table 4.3.

With ``--cold`` it first runs the main job in a fresh directory (a cold start) and then an identical
rerun (which must be all cache hits), and prints both tables, their wall times, the policy's training
time, the cache by node and the time of one closed-loop policy step (``policy_step``: the run's checkpoint, batch 1, one
torch thread, DDIM with its configured steps; traced as the rollout runs it, and eager as before).

With ``--training`` it trains the policy again on the kept demos of the latest run in ``--dir`` (its
``mlflow.db`` and cache), once with the default config's policy options and once per
``key=value[,key=value]`` variant of them, one after the other in one process, and prints each one's
wall time and final loss: a training option's cost and effect side by side, without a cold run.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# the seed's Table 4.3 (RTX 4090 + RTX 3090), per step: runs, total minutes
SEED = {"capture": (1, 1), "mesh": (2, 4), "video": (15, 12), "interpolator": (15, 1), "depth": (15, 5),
        "segmenter": (30, 9), "tracker": (30, 13), "policy": (1, 25)}
def stage_order() -> list[str]:
    """The stages in the order of the DAG (one table, read by the run, the report and this)."""
    from flows.dag import order
    from flows.train import DAG

    return order(DAG)


def latest_run(tracking_uri: str, experiment: str):
    import mlflow

    mlflow.set_tracking_uri(tracking_uri)
    exp = mlflow.get_experiment_by_name(experiment)
    if exp is None:
        raise SystemExit(f"error: no experiment '{experiment}' at {tracking_uri}; run python -m flows.train first")
    runs = mlflow.search_runs([exp.experiment_id], max_results=1, order_by=["attributes.start_time DESC"],
                              filter_string="metrics.success_rate >= 0")
    if runs.empty:
        raise SystemExit("error: no finished run yet")
    return runs.iloc[0]


def node_table(run) -> str:
    lines = ["| step | this run: time (s) | cache hit | seed (Table 4.3): runs, total |",
             "|---|---:|---:|---:|"]
    total = 0.0
    for node in stage_order():
        t = run.get(f"metrics.time.{node}")
        if t is None or t != t:
            continue
        total += t
        hit = run.get(f"metrics.cache_hit.{node}")
        seed = SEED.get(node)
        lines.append(f"| {node} | {t:.1f} | {hit:.0%} | " + (f"{seed[0]}, {seed[1]} min |" if seed else "- |"))
    lines.append(f"| total (compute) | {total:.1f} | | 1 h 10 min |")
    lines.append(f"\nwall time of the job: {run.get('metrics.wall_seconds', float('nan')):.1f} s, "
                 f"success rate {run.get('metrics.success_rate'):.2f}")
    return "\n".join(lines)


def run_job(cwd: Path, overrides: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "flows.train", *overrides], cwd=cwd, check=True,
                   env={**os.environ, "MARIONETTE_HOME": str(cwd / ".marionette")})
    return time.perf_counter() - t0


def policy_step(checkpoint: Path, calls: int = 300) -> dict[str, float]:
    """Median milliseconds of one prediction from ``checkpoint``: the runner's traced graph, and the same
    module run eagerly (the runner before it was traced)."""
    import numpy as np
    import torch

    from plugins.policy.runner import SpotRunner

    torch.set_num_threads(1)
    runner = SpotRunner.from_checkpoint(str(checkpoint))
    obs = torch.zeros(1, runner.n_obs_steps, 7)
    noise = torch.randn(1, runner.horizon, 7)
    out = {}
    pose = np.eye(4)
    for name, call in (("traced", lambda: runner.predict_pose7(pose)),
                       ("eager", lambda: runner.sampler(obs, noise))):
        with torch.inference_mode():
            for _ in range(20):
                call()
            times = []
            for _ in range(calls):
                t0 = time.perf_counter()
                call()
                times.append(time.perf_counter() - t0)
        out[name] = 1000 * float(np.median(times))
    return out


def memory_floor(checkpoint: Path) -> str:
    """What a policy step costs at least where its weights do not stay in cache: every denoising step
    reads the trunk's weights once."""
    from plugins.policy import checkpoint as ck

    from plugins.policy.net import POSE_DIM
    from plugins.policy.inference_form import for_inference

    loaded = ck.load(str(checkpoint))
    steps, unet = loaded.opts.num_inference_steps, loaded.net.unet
    cond_dim = unet.blocks[0].cond_encoder[1].in_features - unet.step_encoder[-1].out_features
    fast = for_inference(unet, loaded.opts.horizon, POSE_DIM, cond_dim)  # what the runner runs
    mb, gbps = trunk_bytes(fast) / 1e6, streaming_gbps()
    return (f"the U-Net reads {mb:.1f} MB of weights a denoising step: at the {gbps:.1f} GB/s one core streams "
            f"from memory here, {steps} steps take at least {steps * mb / gbps:.1f} ms")


def trunk_bytes(unet) -> int:
    """Bytes of weights one denoising step reads: the U-Net but its step and FiLM encoders (those run once
    a prediction, batched over the DDIM steps)."""
    once = [unet.step_encoder, *(b.cond_encoder for b in unet.blocks)]
    skip = {id(t) for m in once for t in [*m.parameters(), *m.buffers()]}
    return sum(t.numel() * t.element_size() for t in [*unet.parameters(), *unet.buffers()] if id(t) not in skip)


def streaming_gbps(total_bytes: float = 256e6, calls: int = 3) -> float:
    """GB/s one core reads weights at when they do not stay in cache: one-row products with 64 matrices
    that hold ``total_bytes`` together (several times a server's last-level cache), the best of ``calls``."""
    import torch

    torch.set_num_threads(1)
    side = int((total_bytes / 64 / 4) ** 0.5)
    mats = [torch.randn(side, side) for _ in range(64)]
    x = torch.randn(1, side)
    best = float("inf")
    for _ in range(calls + 1):  # the first pass pages them in
        t0 = time.perf_counter()
        for m in mats:
            x @ m
        best = min(best, time.perf_counter() - t0)
    return 64 * side * side * 4 / best / 1e9


def training_times(state: Path, variants: list[str]) -> list[tuple[str, float, float]]:
    """``(variant, seconds, final loss)``: the default config's policy, then each variant (its options as
    ``policy.`` overrides of the config), trained on the kept demos of the latest run in ``state``."""
    import json

    import mlflow

    from flows import steps
    from flows.env import configure
    from flows.export import compose
    from flows.jobs import Settings
    from flows.report import NODE_KEYS
    from flows.store import ArtifactStore

    configure()  # the threads as a run sets them (one BLAS thread, torch's short spin), before torch loads
    run = latest_run(f"sqlite:///{state}/mlflow.db", "marionette")
    with open(mlflow.artifacts.download_artifacts(run_id=run.run_id, artifact_path=NODE_KEYS)) as f:
        keys = json.load(f)
    store = ArtifactStore(state / ".marionette" / "artifacts")
    key = {n: k[0] if isinstance(k, list) else k for n, k in keys.items() if n in ("demos", "filter")}
    demos = steps.kept(store.get("demos", key["demos"]), store.get("filter", key["filter"]))
    out = []
    for variant in ["configured", *variants]:
        change = [] if variant == "configured" else [f"policy.{kv}" for kv in variant.split(",")]
        policy = Settings(compose([*change, "policy.progress_bar=false"])).plugin("policy")
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            record = policy.train(demos, str(Path(tmp) / "policy.pt"))
            out.append((variant, time.perf_counter() - t0, float(record["final_loss"])))
    return out


def cache_table(home: Path) -> str:
    """``flows.cache``'s table of the entries under ``home`` (one run's, in a fresh directory)."""
    from flows.cache import by_node, entries

    return by_node(entries(home / "artifacts"), None, time.time())


def latest_checkpoint(home: Path) -> Path:
    return max((home / "artifacts" / "trained").glob("*.pt"), key=lambda p: p.stat().st_mtime)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cold", action="store_true", help="run the job cold in a fresh directory, then rerun it")
    ap.add_argument("--dir", default=None, help="directory for --cold (default: a new temporary one)")
    ap.add_argument("--training", action="store_true",
                    help="train again on the latest run's demos in --dir: configured, then each variant")
    ap.add_argument("overrides", nargs="*", default=["task=place", "robot=panda"],
                    help="the job's overrides; with --training, policy option variants (batch_size=128,train_steps=500)")
    a = ap.parse_args(argv)
    if a.training:
        state = Path(a.dir or ".").absolute()
        variants = [] if a.overrides == ap.get_default("overrides") else a.overrides
        print("| policy options | training s | final loss |\n|---|---:|---:|")
        for variant, seconds, loss in training_times(state, variants):
            print(f"| {variant} | {seconds:.1f} | {loss:.4f} |", flush=True)
    elif a.cold:
        cwd = Path(a.dir or tempfile.mkdtemp(prefix="marionette-bench-")).absolute()
        cwd.mkdir(parents=True, exist_ok=True)
        cold = run_job(cwd, a.overrides)
        cold_run = latest_run(f"sqlite:///{cwd}/mlflow.db", "marionette")
        cold_table = node_table(cold_run)
        warm = run_job(cwd, a.overrides)
        print("\n## cold run\n" + cold_table)
        print("\n## identical rerun\n" + node_table(latest_run(f"sqlite:///{cwd}/mlflow.db", "marionette")))
        checkpoint = latest_checkpoint(cwd / ".marionette")
        step = policy_step(checkpoint)
        print(f"\nprocess wall time: cold {cold:.1f} s, rerun {warm:.1f} s (in {cwd})")
        print(f"policy training (cold run): {cold_run.get('metrics.time.policy', float('nan')):.1f} s; one policy step: "
              f"{step['traced']:.1f} ms traced ({step['eager']:.1f} ms eager)")
        print(memory_floor(checkpoint))
        print("\n## the cache of the cold run\n" + cache_table(cwd / ".marionette"))
    else:
        print(node_table(latest_run("sqlite:///mlflow.db", "marionette")))


if __name__ == "__main__":
    main()
