"""filter=none: keep every demonstration (the ablation without rejection)."""
from __future__ import annotations

from registry.artifacts import Demo, FilterVerdict, Mesh, PoseTrack, Prompts
from registry.contracts import FilterPlugin
from registry.options import NoOptions


class KeepAll(FilterPlugin):
    version = "1"
    Options = NoOptions

    def judge(self, demos: list[Demo], tracks: list[PoseTrack], prompts: Prompts, task: dict,
              meshes: dict[str, Mesh] | None) -> FilterVerdict:
        return FilterVerdict(keep=[True] * len(demos), reasons=[""] * len(demos))
