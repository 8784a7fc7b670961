"""Offscreen rendering of a world: RGB, metric z-depth and segmentation of one camera.

Every piece of GL work runs under the module-level ``GL_LOCK`` and releases the context afterwards, so
worlds may render from several threads (one ``mujoco.Renderer`` per world)."""
from __future__ import annotations

import os
import threading
from typing import Callable

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

GL_LOCK = threading.RLock()
MAX_DEPTH = 3.0  # metres; depth beyond (or background) is invalid (0)


def release_gl() -> None:
    """Detach whatever EGL context is current on this thread (so another thread may take it)."""
    if os.environ.get("MUJOCO_GL", "").lower() != "egl":
        return
    try:
        from mujoco import egl

        if egl.EGL_DISPLAY is not None:
            egl.EGL.eglMakeCurrent(egl.EGL_DISPLAY, egl.EGL.EGL_NO_SURFACE, egl.EGL.EGL_NO_SURFACE,
                                   egl.EGL.EGL_NO_CONTEXT)
    except Exception:  # pragma: no cover - best effort
        pass


def apply_effects(model, data, scn, body_id: int, effects: dict | None) -> None:
    """Render-time changes of one body's look (``{"rgba": [...], "scale": s}``) in an ``MjvScene``."""
    if not effects:
        return
    origin = data.xpos[body_id]
    for i in range(scn.ngeom):
        g = scn.geoms[i]
        if g.objtype != mujoco.mjtObj.mjOBJ_GEOM or model.geom_bodyid[g.objid] != body_id:
            continue
        if effects.get("rgba") is not None:
            g.rgba[:] = np.asarray(effects["rgba"], dtype=np.float32)
        s = effects.get("scale")
        if s is not None and s != 1.0:
            g.size[:] = np.asarray(g.size) * s
            g.pos[:] = origin + s * (np.asarray(g.pos) - origin)


def render_views(renderer: mujoco.Renderer, data, camera: str, rgb: bool = True, depth: bool = False,
                 seg: bool = False, decorate: Callable | None = None,
                 effects: Callable | None = None) -> dict[str, np.ndarray]:
    """{"rgb", "depth", "seg"} (those asked for) of ``camera``. ``effects(scene)`` alters the scene for
    every view, ``decorate(scene)`` adds to it for the RGB view only (segmentation is rendered first)."""
    out = {}
    with GL_LOCK:
        try:
            renderer.update_scene(data, camera=camera)
            if effects is not None:
                effects(renderer.scene)
            if seg:
                renderer.enable_segmentation_rendering()
                out["seg"] = renderer.render().copy()
                renderer.disable_segmentation_rendering()
            if decorate is not None:
                decorate(renderer.scene)
            if rgb:
                out["rgb"] = renderer.render().copy()
            if depth:
                renderer.enable_depth_rendering()
                d = renderer.render().astype(np.float32)
                renderer.disable_depth_rendering()
                d[~np.isfinite(d) | (d <= 0) | (d > MAX_DEPTH)] = 0.0
                out["depth"] = d
        finally:
            release_gl()
    return out


def close_renderer(renderer: mujoco.Renderer | None) -> None:
    if renderer is None:
        return
    with GL_LOCK:
        try:
            renderer.close()
        finally:
            release_gl()
