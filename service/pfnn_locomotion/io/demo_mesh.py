"""The release's demo character mesh (`character_vertices.bin`, `character_triangles.bin`) as arrays: numpy
only, so the service (GetDemoMesh) and the glTF exporter read it the same way."""

from __future__ import annotations

from pathlib import Path

import numpy as np

VERTEX_FLOATS = 15  # position 3, normal 3, ambient occlusion 1, joint weights 4, joint indices (as floats) 4


def load_mesh(directory) -> dict:
    """The demo character's mesh from `directory` (`character_vertices.bin`: V x 15 float32, see
    VERTEX_FLOATS; `character_triangles.bin`: uint32): positions `[V,3]` cm in the rest pose, normals
    `[V,3]`, weights `[V,4]` (summing to 1), joints `[V,4]` uint16, triangles `[T*3]` uint32."""
    d = Path(directory)
    raw = np.fromfile(d / "character_vertices.bin", "<f4")
    tris = np.fromfile(d / "character_triangles.bin", "<u4")
    if raw.size % VERTEX_FLOATS or tris.size % 3:
        raise ValueError(f"{d}: character files are not {VERTEX_FLOATS} floats a vertex / 3 indices a triangle")
    v = raw.reshape(-1, VERTEX_FLOATS)
    w = v[:, 7:11].astype(np.float32)
    w /= np.maximum(w.sum(1, keepdims=True), 1e-8)
    return {
        "positions_cm": v[:, 0:3].astype(np.float32),
        "normals": v[:, 3:6].astype(np.float32),
        "weights": w,
        "joints": v[:, 11:15].astype(np.uint16),
        "triangles": tris.astype(np.uint32),
    }
