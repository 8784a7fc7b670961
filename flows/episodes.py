"""``python -m flows.episodes task=pour robot=panda --only 1,2,7 [--videos DIR] [overrides...]``: replay
chosen evaluation episodes of a run, one video each, to look at why they failed.

The run's config is composed as ``flows.train`` composes it (the same overrides), and its DAG is run up to
the trained policy (from the cache when it is stored: an earlier ``flows.train`` with the same config
computed it). Episode ``i`` here is episode ``i`` of that run's evaluation: the same held-out scene and
policy seed. Evaluator options may be overridden (``evaluator.pass_over=0``) to see what an option does
to an episode; nothing is written to the cache or to MLflow. Each episode's own log (the grasp taken, a
grasp that closed on nothing, a plan or step sampled again, a lost track) is printed on stderr as it runs
(``--quiet``: the outcomes alone).
"""
from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path

from flows.checks import RUN_ERRORS
from flows.export import compose
from registry.options import InputError


class EpisodesError(InputError):
    """A bad command line: one line, exit code 2."""


def parse(argv: list[str]) -> tuple[list[int], Path, list[str], bool]:
    ap = argparse.ArgumentParser(prog="python -m flows.episodes", description=__doc__.splitlines()[0])
    ap.add_argument("--only", required=True, help="episode indices, comma-separated (as the run numbers them)")
    ap.add_argument("--videos", default="episodes", help="folder for one mp4 per episode (default: episodes)")
    ap.add_argument("--quiet", action="store_true", help="only the outcomes, not each episode's log")
    a, overrides = ap.parse_known_args(argv)
    try:
        only = sorted({int(s) for s in a.only.split(",") if s.strip()})
    except ValueError:
        raise EpisodesError(f"episodes: --only: comma-separated episode indices, got '{a.only}'") from None
    if not only:
        raise EpisodesError("episodes: --only: no episode index given")
    return only, Path(a.videos), overrides, not a.quiet


def episode_log():
    """The evaluation's own lines (the grasp taken, fingers that closed on nothing, a resampled plan or
    step, a lost track) on stderr while the context lasts, each above the progress bar (tqdm's redirect):
    what an episode did on its way to its outcome. Nothing sets their level otherwise (Python's default
    shows warnings alone), and in a run the episodes run in worker processes whose logging is not set up."""
    import logging

    from tqdm.contrib.logging import logging_redirect_tqdm

    log = logging.getLogger("marionette.eval")
    out = logging.StreamHandler(sys.stderr)
    out.setFormatter(logging.Formatter("  %(message)s"))
    log.setLevel(logging.INFO)
    log.addHandler(out)
    log.propagate = False
    return logging_redirect_tqdm(loggers=[log])


def replay(argv: list[str]) -> list[tuple[int, object, Path | None]]:
    from flows.report import write_video
    from flows.train import DAG, evaluate_policy, run

    only, videos, overrides, verbose = parse(argv)
    cfg = compose(overrides)
    episodes = int(cfg.eval.episodes)
    if only[-1] >= episodes:
        raise EpisodesError(f"episodes: --only: the run has eval.episodes={episodes}, got episode {only[-1]}")
    out = run(cfg, dag=[n for n in DAG if n.name != "evaluate"])
    refs, settings, params = out["refs"], out["settings"], out["params"](0)
    evaluate = next(n for n in DAG if n.name == "evaluate")
    plugins = [settings.plugin(k) for k in (evaluate.kind, *evaluate.uses)]
    videos.mkdir(parents=True, exist_ok=True)
    results = []
    with episode_log() if verbose else contextlib.nullcontext():
        for i in only:  # the evaluate node's own call, on one episode
            res = evaluate_policy(*plugins, refs["trained"].load(), refs["mesh"].load(), refs["prompter"].load(),
                                  params["eval_task"], {**params["eval"], "record_video": True, "only": [i]})
            path = None
            if res.video is not None:
                path = write_video(res.video, videos / f"{cfg.task.name}_{res.robot}_episode{i:03d}.mp4",
                                   res.video_fps)
            results.append((i, res.episodes[0], path))
    return results


def describe(i: int, ep, path: Path | None) -> str:
    errors = ", ".join(f"{k} {v:.3g}" for k, v in sorted(ep.final_error.items()))
    outcome = "success" if ep.success else f"failure: {ep.cause}"
    return f"episode {i}: {outcome} after {ep.steps} steps ({errors}){f'; video {path}' if path else ''}"


def main(argv: list[str] | None = None) -> None:
    try:
        results = replay(sys.argv[1:] if argv is None else argv)
    except RUN_ERRORS as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    for r in results:
        print(describe(*r))


if __name__ == "__main__":
    main()
