"""Built-in scenes: the demo the README runs, built from the release's rough heightmap when it is there."""

from __future__ import annotations

import numpy as np

from .engine import weights as weights_mod
from .engine.geometry.terrain import load_reference_heightmap
from .proto import locomotion_pb2 as pb

DEMO_HEIGHTMAP = "heightmaps/hmap_001_smooth.txt"


def heightfield_proto(terrain) -> pb.Terrain:
    hf = pb.Heightfield(
        origin_x_cm=float(terrain.origin[0]),
        origin_z_cm=float(terrain.origin[1]),
        cell_size_cm=terrain.cell,
        rows=terrain.rows,
        cols=terrain.cols,
        heights_cm=terrain.h.reshape(-1).astype(np.float32).tolist(),
    )
    return pb.Terrain(heightfield=hf)


def demo_curve(n: int = 200) -> np.ndarray:
    """An S-curve about 16 m long across the heightmap, `[n,2]` cm."""
    t = np.linspace(0.0, 1.0, n)
    x = -700.0 + 1400.0 * t
    z = 180.0 * np.sin(2.0 * np.pi * t) - 100.0 * t
    return np.stack([x, z], -1)


def demo_request(weights=None, mode: pb.PhaseMode = pb.PHASE_MODE_CONSTANT) -> tuple[pb.AnimateRequest, str]:
    """Walk, jog, stand, crouch, walk along an S-curve over the rough heightmap (flat ground when the
    heightmap is not next to the weights). Returns the request and a note on the terrain used."""
    path = demo_curve()
    length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=-1)))
    ch = pb.CharacterRequest(id="demo", path_xz_cm=path.reshape(-1).tolist())
    ch.options.mode = mode
    d = length
    ch.segments.add(gait=pb.GAIT_WALK, start_cm=0.0, end_cm=0.25 * d)
    ch.segments.add(gait=pb.GAIT_JOG, start_cm=0.25 * d, end_cm=0.55 * d)
    ch.segments.add(gait=pb.GAIT_STAND, start_cm=0.55 * d, end_cm=0.55 * d, stand_seconds=1.5)
    ch.segments.add(gait=pb.GAIT_CROUCH, start_cm=0.55 * d, end_cm=0.75 * d)
    ch.segments.add(gait=pb.GAIT_WALK, start_cm=0.75 * d, end_cm=d)
    req = pb.AnimateRequest(characters=[ch])
    try:
        hmap = weights_mod.resolve_data_file(DEMO_HEIGHTMAP, weights)
    except weights_mod.WeightsError:
        req.terrain.flat.height_cm = 0.0
        return req, f"flat ground ({DEMO_HEIGHTMAP} not found next to the weights)"
    req.terrain.CopyFrom(heightfield_proto(load_reference_heightmap(hmap)))
    return req, f"heightfield {DEMO_HEIGHTMAP}"


GAIT_ENUM = {
    "stand": pb.GAIT_STAND,
    "walk": pb.GAIT_WALK,
    "jog": pb.GAIT_JOG,
    "crouch": pb.GAIT_CROUCH,
    "jump": pb.GAIT_JUMP,
}
MODE_ENUM = {"constant": pb.PHASE_MODE_CONSTANT, "linear": pb.PHASE_MODE_LINEAR, "cubic": pb.PHASE_MODE_CUBIC}


def character(
    path_xz, segments=(), id: str = "c0", mode: str = "constant", foot_ik: bool = True, fps: int = 60, **options
) -> pb.CharacterRequest:
    """A character request from plain values. `segments`: (gait, start_cm, end_cm[, speed_scale]) tuples,
    or dicts of GaitSegment fields with `gait` as a name."""
    ch = pb.CharacterRequest(id=id, path_xz_cm=np.asarray(path_xz, np.float64).reshape(-1).tolist())
    for seg in segments:
        if isinstance(seg, dict):
            fields = dict(seg)
            fields["gait"] = GAIT_ENUM[fields["gait"]]
            ch.segments.add(**fields)
        else:
            ch.segments.add(
                gait=GAIT_ENUM[seg[0]], start_cm=seg[1], end_cm=seg[2], speed_scale=seg[3] if len(seg) > 3 else 0.0
            )
    ch.options.mode = MODE_ENUM[mode]
    ch.options.foot_ik = foot_ik
    ch.options.output_fps = fps
    for k, v in options.items():
        setattr(ch.options, k, v)
    return ch


def result_arrays(res: pb.CharacterResult) -> dict:
    """A CharacterResult as numpy arrays with their documented shapes."""
    F = res.frame_count
    return {
        "root": np.asarray(res.root_position_cm).reshape(F, 3),
        "yaw": np.asarray(res.root_yaw_rad),
        "joints": np.asarray(res.joint_positions_cm).reshape(F, 31, 3),
        "rot": np.asarray(res.joint_rotations).reshape(F, 31, 4),
        "contacts": np.asarray(res.contacts).reshape(F, 4),
        "phase": np.asarray(res.phase_rad),
        "progress": np.asarray(res.path_distance_cm),
        "offsets": np.asarray(res.bone_offsets_cm).reshape(31, 3),
    }


def cycle_request(gait: str, fps: int = 60, seconds: float = 8.0, scale: float = 1.0) -> pb.AnimateRequest:
    """One character going `gait` along a straight path toward +Z, long enough for about `seconds` at the
    gait's natural speed: the run `io.cycle.make_cycle` cuts a loop from."""
    from .client.contract import NATURAL_SPEED_CM_PER_FRAME

    length = NATURAL_SPEED_CM_PER_FRAME[gait] * 60.0 * seconds
    ch = character([[0.0, 0.0], [0.0, length]], [(gait, 0.0, length)], id=gait, fps=fps)
    ch.scale = scale
    return pb.AnimateRequest(characters=[ch], terrain=pb.Terrain(flat=pb.FlatTerrain(height_cm=0.0)))
