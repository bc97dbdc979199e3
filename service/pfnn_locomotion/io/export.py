"""Animation files by extension: `.bvh` (one file per character), `.glb` / `.gltf`, `.usd` / `.usda` / `.usdc`
(all characters in one file); previews: `.png` (still), `.gif` / `.mp4` (moving)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..engine.errors import RequestError
from ..engine.skeleton import default_skeleton
from .motion import Motion
from .optional import require

ANIMATION_SUFFIXES = (".bvh", ".glb", ".gltf", ".usd", ".usda", ".usdc")
PREVIEW_SUFFIXES = (".png", ".gif", ".mp4")


def check_suffix(path, allowed: tuple[str, ...], field: str) -> str:
    """The lower-case suffix of `path`, or RequestError(field) naming the formats that are written."""
    suffix = Path(path).suffix.lower()
    if suffix not in allowed:
        raise RequestError(
            field, f"{path}: cannot tell the format from {suffix or 'no suffix'!r}; use {'/'.join(allowed)}"
        )
    return suffix


def write_animation(path, motions: list[Motion], mesh_dir=None) -> list[str]:
    """Write `motions` to `path` in the format its suffix names; `mesh_dir` (glTF only) skins the demo mesh.
    Returns the files written (BVH: `<stem>_<id>.bvh` per character when there are several)."""
    suffix = check_suffix(path, ANIMATION_SUFFIXES, "OUT")
    if suffix == ".bvh":
        from .bvh import write_bvh

        sk = default_skeleton()
        written = []
        for m in motions:
            p = Path(path)
            if len(motions) > 1:
                p = p.with_name(f"{p.stem}_{m.id}{p.suffix}")
            write_bvh(p, sk.names, sk.parents, m.offsets_cm, m.world_hips_cm(), m.local_rot, m.fps)
            written.append(str(p))
        return written
    if suffix in (".glb", ".gltf"):
        require(".gltf", "OUT", "a glTF file").write_gltf(path, motions, mesh_dir=mesh_dir)
    else:
        require(".usd", "OUT", "a USD file").write_usd(path, motions)
    return [str(path)]


def result_of_motion(m: Motion, contacts: np.ndarray | None = None):
    """A `pb.CharacterResult` of a motion (joints by FK, root = the hips on the ground), for the previews."""
    from ..proto import locomotion_pb2 as pb

    joints = m.joint_positions_cm()
    F = m.frame_count
    root = joints[:, 0] * np.array([1.0, 0.0, 1.0])
    c = np.zeros((F, 4)) if contacts is None else contacts
    return pb.CharacterResult(
        id=m.id,
        fps=m.fps,
        frame_count=F,
        root_position_cm=root.reshape(-1).tolist(),
        root_yaw_rad=np.zeros(F).tolist(),
        joint_positions_cm=joints.reshape(-1).tolist(),
        contacts=np.asarray(c, np.float32).reshape(-1).tolist(),
    )
