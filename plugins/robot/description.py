"""A robot's URDF made usable by MuJoCo, checked once at construction.

* ``locate``: the description file (absolute, or under example-robot-data's ``share`` folder).
* ``check_urdf``: the arm joints and the end-effector link exist (one ``ConfigError`` line naming the
  robot YAML key otherwise).
* ``mujoco_urdf``: the URDF text MuJoCo loads: ``package://``, ``file://`` and relative mesh paths made
  absolute, meshes MuJoCo cannot read (anything but STL and OBJ, e.g. the ``.dae`` of most descriptions)
  converted once with trimesh to STL in a cache folder (``<cache>/meshes/<content hash>.stl``, written
  atomically), the visuals dropped unless asked for (the collision meshes are drawn instead), and the
  root link MuJoCo keeps (a URDF root named ``world`` is MuJoCo's world body: its child is the root).

The cache folder is ``$MARIONETTE_CACHE``, else ``$XDG_CACHE_HOME/marionette``, else
``~/.cache/marionette``.
"""
from __future__ import annotations

import hashlib
import importlib.metadata
import os
import xml.etree.ElementTree as ET
from pathlib import Path

from registry.files import atomic_path
from registry.options import ConfigError

MUJOCO_MESHES = (".stl", ".obj")  # what MuJoCo reads; everything else is converted
CONVERSION = "1"  # part of the cache name: bump when the conversion changes


class DescriptionNotFound(ConfigError, FileNotFoundError):
    """A description (or one of its meshes) that is not there: a ConfigError and a FileNotFoundError."""


def share_dir() -> str:
    """The ``share`` folder of example-robot-data (where ``package://`` paths point)."""
    return str(importlib.metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share"))


def cache_dir() -> Path:
    if os.environ.get("MARIONETTE_CACHE"):
        return Path(os.environ["MARIONETTE_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "marionette"


def locate(description: str, key: str = "robot.description") -> str:
    """The description's absolute path (relative ones are under example-robot-data's share folder)."""
    path = description if os.path.isabs(description) else os.path.join(share_dir(), description)
    if not os.path.isfile(path):
        raise DescriptionNotFound(f"{key}: file not found: {path}")
    return path


def parse_urdf(path: str, key: str = "robot.description") -> ET.Element:
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise ConfigError(f"{key}: not a readable URDF: {path} ({e})") from None
    if root.tag != "robot":
        raise ConfigError(f"{key}: not a URDF (root element <{root.tag}>): {path}")
    return root


def check_urdf(root: ET.Element, path: str, arm_joints, ee_frame: str, finger_joints=(),
               where: str = "robot") -> None:
    """Every named joint is a moving joint of the URDF and ``ee_frame`` is one of its links."""
    joints = {j.get("name"): j.get("type") for j in root.findall("joint")}
    for key, names in (("arm_joints", arm_joints), ("gripper.joints", finger_joints)):
        for name in names:
            if name not in joints:
                raise ConfigError(f"{where}.{key}: '{name}' is not a joint of {os.path.basename(path)}")
            if joints[name] in ("fixed", "floating", "planar"):
                raise ConfigError(f"{where}.{key}: '{name}' is a {joints[name]} joint, not a 1-dof one")
    if ee_frame not in {l.get("name") for l in root.findall("link")}:
        raise ConfigError(f"{where}.ee_frame: '{ee_frame}' is not a link of {os.path.basename(path)}")


def root_link(root: ET.Element) -> str:
    """The URDF root link, or its child when it is named ``world`` (MuJoCo's world body)."""
    links = [l.get("name") for l in root.findall("link")]
    children = {j.find("child").get("link") for j in root.findall("joint") if j.find("child") is not None}
    link = [l for l in links if l not in children][0]
    if link == "world":
        for j in root.findall("joint"):
            if j.find("parent").get("link") == "world":
                return j.find("child").get("link")
    return link


def _resolve(fn: str, base: str) -> str:
    if fn.startswith("package://"):
        return os.path.join(share_dir(), fn[len("package://"):])
    if fn.startswith("file://"):
        return fn[len("file://"):]
    return fn if os.path.isabs(fn) else os.path.join(base, fn)


def convert_mesh(path: str, key: str = "robot.description") -> str:
    """``path`` as a mesh file MuJoCo reads: itself if STL/OBJ, else its STL conversion (cached)."""
    if not os.path.isfile(path):
        raise DescriptionNotFound(f"{key}: mesh not found: {path}")
    if os.path.splitext(path)[1].lower() in MUJOCO_MESHES:
        return path
    digest = hashlib.sha256(Path(path).read_bytes() + f"|{CONVERSION}".encode()).hexdigest()[:24]
    out = cache_dir() / "meshes" / f"{digest}.stl"
    if out.is_file():
        return str(out)
    try:
        import trimesh

        mesh = trimesh.load(path, force="mesh")
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            raise ValueError("no triangles")
        with atomic_path(out) as tmp:
            mesh.export(tmp, file_type="stl")
    except Exception as e:  # noqa: BLE001 -- any reader failure is one line naming the file
        msg = " ".join(str(e).split()) or type(e).__name__
        raise ConfigError(f"{key}: cannot read mesh {path}: {msg}") from None
    return str(out)


def mujoco_urdf(path: str, root: ET.Element | None = None, visuals: bool = False,
                key: str = "robot.description") -> tuple[str, str]:
    """URDF text MuJoCo can load and the root link MuJoCo keeps (see the module doc)."""
    root = parse_urdf(path, key) if root is None else root
    root = ET.fromstring(ET.tostring(root))  # a copy: the caller's tree stays as read
    base = os.path.dirname(path)
    for link in root.findall("link"):
        if not visuals:
            for vis in link.findall("visual"):  # the collision meshes are drawn instead
                link.remove(vis)
        for part in link.findall("visual") + link.findall("collision"):
            for mesh in part.iter("mesh"):
                mesh.set("filename", convert_mesh(_resolve(mesh.get("filename", ""), base), key))
    for old in root.findall("mujoco"):
        root.remove(old)
    mj = ET.Element("mujoco")
    ET.SubElement(mj, "compiler", {"discardvisual": "false", "fusestatic": "false", "strippath": "false"})
    root.insert(0, mj)
    return ET.tostring(root, encoding="unicode"), root_link(root)
