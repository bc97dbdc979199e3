"""The PFNN demo character mesh: finding and reading the release's `character_*.bin` files, in plain
Python (no bpy; `character` builds the Blender mesh from it). Positions in service space (cm, Y up)."""

from __future__ import annotations

import dataclasses
import struct
from array import array
from pathlib import Path

from ._deps import axes

VERTEX_FLOATS = 15  # position 3, normal 3, ambient occlusion 1, bone weights 4, bone indices 4


@dataclasses.dataclass
class CharacterMesh:
    """The demo character mesh in the rest pose, service space (cm): flat lists."""

    positions_cm: array  # [V*3]
    normals: array  # [V*3]
    triangles: array  # [T*3] uint32
    weights: array  # [V*4]
    joints: list  # [V*4] int joint indices

    @property
    def vertex_count(self) -> int:
        return len(self.positions_cm) // 3


def find_character_mesh_dir(*candidates) -> Path | None:
    """The first directory among `candidates` (and their `network/` subfolders and parents) that holds
    `character_vertices.bin` and `character_triangles.bin`, or None."""
    for c in candidates:
        if not c:
            continue
        for d in (Path(c), Path(c) / "network", Path(c).parent):
            if (d / "character_vertices.bin").is_file() and (d / "character_triangles.bin").is_file():
                return d
    return None


def load_character_mesh(directory) -> CharacterMesh:
    """Read `character_vertices.bin` (V x 15 float32 little-endian: position, normal, AO, 4 weights,
    4 joint indices stored as floats -- the layout of the reference runtime's vertex attributes) and
    `character_triangles.bin` (uint32 indices) from `directory`. ValueError on files of another layout."""
    d = Path(directory)
    raw = array("f")
    raw.frombytes((d / "character_vertices.bin").read_bytes())
    tris = array("I")
    tris.frombytes((d / "character_triangles.bin").read_bytes())
    if struct.pack("=I", 1) != struct.pack("<I", 1):
        raw.byteswap()
        tris.byteswap()
    if len(raw) % VERTEX_FLOATS or len(tris) % 3:
        raise ValueError(
            f"{d}: character files are not {VERTEX_FLOATS} floats per vertex / 3 indices per "
            "triangle; point the add-on at the PFNN release's network folder"
        )
    v = len(raw) // VERTEX_FLOATS
    pos, nrm = array("f", bytes(12 * v)), array("f", bytes(12 * v))
    wts, jnt = array("f", bytes(16 * v)), [0] * (4 * v)
    for k in range(3):
        pos[k::3] = raw[k::VERTEX_FLOATS]
        nrm[k::3] = raw[3 + k :: VERTEX_FLOATS]
    for k in range(4):
        wts[k::4] = raw[7 + k :: VERTEX_FLOATS]
        jnt[k::4] = [int(x) for x in raw[11 + k :: VERTEX_FLOATS]]
    if max(tris) >= v:
        raise ValueError(f"{d}: triangle index {max(tris)} is past the {v} vertices")
    return CharacterMesh(pos, nrm, tris, wts, jnt)


def mesh_positions_blender(mesh: CharacterMesh, origin_cm=(0.0, 0.0, 0.0)) -> list:
    """The mesh's rest positions as flat `[V*3]` Blender metres, relative to the service point `origin_cm`
    (the origin of `character.rest_bones`, so mesh and armature line up)."""
    p = list(mesh.positions_cm)
    for k in range(3):
        if origin_cm[k]:
            p[k::3] = [x - origin_cm[k] for x in p[k::3]]
    return axes.z_up_from_service_flat(p, axes.CM_PER_M)


def skin_groups(mesh: CharacterMesh, min_weight: float = 1e-4) -> dict:
    """Per joint, the `(vertex index, weight)` pairs of the skin: {joint: [(v, w), ...]}."""
    groups: dict[int, list[tuple[int, float]]] = {}
    for i in range(mesh.vertex_count):
        for k in range(4):
            w = mesh.weights[4 * i + k]
            if w > min_weight:
                groups.setdefault(mesh.joints[4 * i + k], []).append((i, w))
    return groups


def from_message(msg) -> CharacterMesh:
    """The server's `DemoMesh` (GetDemoMesh) as a CharacterMesh (the same service-space layout)."""
    return CharacterMesh(
        array("f", msg.vertices_cm),
        array("f", msg.normals),
        array("I", msg.triangles),
        array("f", msg.joint_weights),
        [int(j) for j in msg.joint_indices],
    )
