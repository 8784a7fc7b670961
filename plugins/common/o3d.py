"""open3d, imported once and set to one thread: its parallel reductions (ICP, normals) sum in a varying
order, so two runs would differ in the last bits and then in their choices; one thread is deterministic
and fast enough for clouds of a few thousand points."""
from __future__ import annotations


def open3d():
    import open3d as o3d

    if o3d.utility.get_max_threads() != 1:
        o3d.utility.set_max_threads(1)
    return o3d
