"""Reading the files of an input folder (``docs/capture-folder.md``): one-line errors naming the file and
the stage, YAML/JSON metadata, 8-bit RGB images, and the digest of a folder's contents that enters the
cache key. Shared by ``capture=folder``, ``video=folder`` and ``flows.export``."""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import yaml

from registry.options import InputError


def digest_files(folder: Path, skip: tuple[str, ...] = ()) -> str:
    """SHA-256 over every file under ``folder`` but the subfolders ``skip`` (relative names and contents):
    the cache key's view of the inputs, the same wherever the folder is moved."""
    h = hashlib.sha256()
    files = sorted(p for p in folder.rglob("*") if p.is_file()) if folder.is_dir() else []
    for f in (f for f in files if f.relative_to(folder).parts[0] not in skip):
        h.update(str(f.relative_to(folder)).encode() + b"\0")
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()


def scene_name(i: int) -> str:
    """The file stem of scene ``i`` (rgb/000.png, depth/000.npy, videos/000.mp4)."""
    return f"{i:03d}"


def input_error(stage: str, path: Path | str, problem: str) -> InputError:
    return InputError(f"{stage}: {path}: {problem}")


def first_line(e: BaseException) -> str:
    mark = getattr(e, "problem_mark", None)  # a YAML error: its problem and where, not its context lines
    if getattr(e, "problem", None) and mark is not None:
        return f"{e.problem} (line {mark.line + 1}, column {mark.column + 1})"
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


# -- metadata files (YAML or JSON) -------------------------------------------------------------------------
def find_one(folder: Path, names: tuple[str, ...], stage: str) -> Path:
    found = [folder / n for n in names if (folder / n).is_file()]
    if not found:
        raise input_error(stage, folder / names[0], f"missing (expected one of {', '.join(names)})")
    if len(found) > 1:
        raise input_error(stage, found[0], f"both {found[0].name} and {found[1].name} exist; keep one")
    return found[0]


def read_mapping(path: Path, stage: str) -> dict:
    """A YAML or JSON file holding one mapping."""
    try:
        text = path.read_text()
        data = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
    except (OSError, UnicodeDecodeError, ValueError, yaml.YAMLError) as e:
        raise input_error(stage, path, f"malformed {path.suffix[1:].upper()}: {first_line(e)}") from None
    if not isinstance(data, dict):
        raise input_error(stage, path, f"expected a mapping of keys, got {type(data).__name__}")
    return data


def number(data: dict, key: str, path: Path, stage: str, positive: bool = True) -> float:
    v = data.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
        raise input_error(stage, path, f"'{key}' must be a number, got {v!r}")
    if positive and v <= 0:
        raise input_error(stage, path, f"'{key}' must be > 0, got {v!r}")
    return float(v)


def integer(data: dict, key: str, path: Path, stage: str) -> int:
    v = data.get(key)
    if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
        raise input_error(stage, path, f"'{key}' must be a positive integer, got {v!r}")
    return v


def read_rgb(path: Path, stage: str) -> np.ndarray:
    """An 8-bit RGB PNG (an alpha channel is dropped) as H x W x 3 uint8."""
    import imageio.v3 as iio

    if not path.is_file():
        raise input_error(stage, path, "missing")
    try:
        img = iio.imread(path, plugin="pillow")
    except (OSError, ValueError, SyntaxError) as e:  # Pillow: truncated data, not an image
        raise input_error(stage, path, f"cannot read the image (truncated or not a PNG: {first_line(e)})") from None
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] not in (3, 4):
        raise input_error(stage, path, f"expected an 8-bit RGB image, got {img.dtype} of shape {img.shape}")
    return np.ascontiguousarray(img[..., :3])
