"""Marionette's Hydra config, shipped as package data: one group per plugin kind, plus task and robot."""
from __future__ import annotations

from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent


def load(group: str, name: str) -> dict:
    """The YAML of ``conf/<group>/<name>.yaml`` as a plain dict."""
    return yaml.safe_load((ROOT / group / f"{name}.yaml").read_text())


def options(group: str, name: str) -> dict:
    """A plugin's options: every key of its YAML but ``name``."""
    return {k: v for k, v in load(group, name).items() if k != "name"}
