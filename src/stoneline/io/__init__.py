"""Reading point clouds and meshes, writing PLY and feature lines.

Public API
----------
read_cloud(path) -> PointCloud
    Any registered format, chosen by extension (:data:`READERS`).
write_ply(path, vertex, comments=(), edges=None)
    Binary little-endian PLY, written atomically.
write_ply_chunks(path, count, chunks, comments=())
    The same, one chunk of columns at a time (clouds too large to pack at once).
sample_surface(cloud, n, seed=0) -> PointCloud
    Area-uniform samples on a mesh's triangles.
write_lines_ply(path, polylines, offset=(0, 0, 0), comments=()), read_lines_ply(path)
    Feature lines as PLY vertices + edges (binary, global coordinates), and back.
write_lines_obj(path, polylines, offset=(0, 0, 0), comments=())
    Feature lines as Wavefront OBJ ``l`` records, one object per kind.
write_lines_dxf3d(path, polylines, offset=(0, 0, 0), comments=(), *, units=None)
    Feature lines as DXF R2010 3D POLYLINEs on RIDGE/VALLEY/BOUNDARY layers.
atomic_output(path)
    Context manager yielding a temporary path renamed onto ``path`` on success.
READERS, register_reader
    The extension -> reader registry and its decorator.
open_source(path, allow_memory=True) -> PointSource
    A point file opened for chunked reading (LAS/LAZ, binary PLY, NPY
    streamed; other formats read whole).
count_points(path) -> (count, exact)
    The point count from the header alone (an estimate from the size for
    formats without one), to check a run fits before reading.
iter_chunks(source, chunk_size=1_000_000, start=0, stop=None), read_rows(source, start, stop)
    Global float64 coordinates (and uint8 colours) chunk by chunk, or one range.
"""

from __future__ import annotations

# Importing the format modules registers their readers.
from stoneline.io import e57, las, mesh, npy, pcd, ply, text  # noqa: F401
from stoneline.io._registry import READERS, read_cloud, register_reader
from stoneline.io.lines import read_lines_ply, write_lines_dxf3d, write_lines_obj, write_lines_ply
from stoneline.io.sampling import sample_surface
from stoneline.io.stream import PointSource, count_points, iter_chunks, open_source, read_rows
from stoneline.io.writers import atomic_output, staged_outputs, write_ply, write_ply_chunks

__all__ = [
    "READERS",
    "PointSource",
    "atomic_output",
    "count_points",
    "iter_chunks",
    "open_source",
    "staged_outputs",
    "read_cloud",
    "read_lines_ply",
    "read_rows",
    "register_reader",
    "sample_surface",
    "write_lines_dxf3d",
    "write_lines_obj",
    "write_lines_ply",
    "write_ply",
    "write_ply_chunks",
]
