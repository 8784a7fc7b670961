"""Hugging Face weights for the adapters of real models (depth=depth_anything, segmenter=grounded_sam).

An option names the weights as a local folder or a hub id. ``weights_dir`` turns either into the local
folder that ``from_pretrained`` then reads, without touching the network: a hub id must already be in
the local hub cache. So ``preflight`` and the load share one resolution, the load never downloads in the
middle of a run, and weights that are not on the machine are one ``InputError`` line at start.
``transformers`` is imported only where a model is loaded, so importing a plugin stays cheap.
"""
from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any, Callable

from registry.options import InputError, check

WEIGHT_FILES = ("model.safetensors", "model.safetensors.index.json", "pytorch_model.bin",
                "pytorch_model.bin.index.json")
PROCESSOR_FILES = ("preprocessor_config.json", "processor_config.json")


def check_device(device: str, key: str = "device") -> None:
    ok = device in ("auto", "cpu", "cuda", "mps") or (device.startswith("cuda:") and device[5:].isdigit())
    check(ok, key, f"must be auto, cpu, cuda, cuda:N or mps, got '{device}'")


def pick_device(device: str) -> str:
    """``auto``: the first CUDA GPU when there is one, else the CPU."""
    if device != "auto":
        return device
    import torch

    return "cuda" if torch.cuda.is_available() else "cpu"


def looks_like_path(name: str) -> bool:
    """A hub id is ``name`` or ``owner/name``; anything else was meant as a folder."""
    return name.startswith(("/", ".", "~")) or name.count("/") > 1 or "\\" in name


def _missing(where: str, key: str, name: str, looked: str) -> InputError:
    hint = f"download them with `hf download {name}` or set" if not looks_like_path(name) else "set"
    return InputError(f"{where}: weights '{name}' are not on this machine (looked in {looked}); "
                      f"{hint} {key}=/path/to/weights")


def cached_snapshot(name: str) -> Path | None:
    """The hub cache's folder of repo ``name`` (its default revision), or None; offline only."""
    from huggingface_hub import constants, snapshot_download
    from huggingface_hub.errors import HFValidationError

    try:
        return Path(snapshot_download(name, local_files_only=True, cache_dir=constants.HF_HUB_CACHE))
    except (HFValidationError, OSError):  # LocalEntryNotFoundError is an OSError
        return None


def weights_dir(name: str, where: str, key: str, model_types: tuple[str, ...]) -> Path:
    """The local folder holding ``name``'s config, weights and processor files.

    ``where`` is the node (``depth=depth_anything``), ``key`` the option (``depth.model``), both for the
    message; ``model_types`` the ``config.json`` model types the plugin can run."""
    from huggingface_hub import constants

    folder = Path(name).expanduser()
    if folder.is_dir():
        looked = str(folder)
    elif looks_like_path(name) or folder.exists():
        raise _missing(where, key, name, str(folder))
    else:
        folder = cached_snapshot(name)
        looked = f"the hub cache {constants.HF_HUB_CACHE}"
        if folder is None:
            raise _missing(where, key, name, looked)
    config = folder / "config.json"
    if not config.is_file() or not any((folder / f).is_file() for f in WEIGHT_FILES):
        raise _missing(where, key, name, f"{looked}: no config.json or no {WEIGHT_FILES[0]}")
    if not any((folder / f).is_file() for f in PROCESSOR_FILES):
        raise InputError(f"{where}: weights '{name}' have no {' or '.join(PROCESSOR_FILES)} in {folder}; "
                         f"save the processor beside the model ({key})")
    try:
        model_type = json.loads(config.read_text()).get("model_type")
    except (OSError, ValueError) as e:
        raise InputError(f"{where}: {config} is not readable JSON ({e}) ({key})") from None
    if model_type not in model_types:
        raise InputError(f"{where}: weights '{name}' are a '{model_type}' model, not "
                         f"{' or '.join(model_types)} ({key})")
    return folder


_LOADED: dict[tuple, Any] = {}
_LOCK = threading.Lock()


def load_once(key: tuple, load: Callable[[], Any]) -> Any:
    """``load()`` once per key per process: nodes run in threads and share one plugin instance, and a
    model of a few GB must be read once, not once per video (kept out of the plugin: it is not pickled)."""
    with _LOCK:
        if key not in _LOADED:
            _LOADED[key] = load()
        return _LOADED[key]
