"""filter=sim: the oracle: rejects exactly the demonstrations whose hidden record says the video failed."""
from __future__ import annotations

from registry.artifacts import Demo, FilterVerdict, Mesh, PoseTrack, Prompts
from registry.contracts import FilterPlugin
from registry.options import NoOptions
from registry.options import InputError


class SimFilter(FilterPlugin):
    version = "1"
    Options = NoOptions

    def judge(self, demos: list[Demo], tracks: list[PoseTrack], prompts: Prompts, task: dict,
              meshes: dict[str, Mesh] | None) -> FilterVerdict:
        reasons = []
        for d in demos:
            if d.truth is None:
                raise InputError("filter=sim needs the simulator's hidden record (video=sim); use filter=trajectory")
            failure = d.truth.get("failure", "")
            reasons.append(f"video failure: {failure}" if failure else "")
        return FilterVerdict(keep=[not r for r in reasons], reasons=reasons)
