"""Reading point clouds and meshes, writing PLY.

Public API
----------
read_cloud(path) -> PointCloud
    Any registered format, chosen by extension (:data:`READERS`).
write_ply(path, vertex, comments=(), edges=None)
    Binary little-endian PLY, written atomically.
sample_surface(cloud, n, seed=0) -> PointCloud
    Area-uniform samples on a mesh's triangles.
atomic_output(path)
    Context manager yielding a temporary path renamed onto ``path`` on success.
READERS, register_reader
    The extension -> reader registry and its decorator.
"""

from __future__ import annotations

# Importing the format modules registers their readers.
from . import e57, las, mesh, npy, pcd, ply, text  # noqa: F401
from ._registry import READERS, read_cloud, register_reader
from .sampling import sample_surface
from .writers import atomic_output, write_ply

__all__ = [
    "READERS",
    "atomic_output",
    "read_cloud",
    "register_reader",
    "sample_surface",
    "write_ply",
]
