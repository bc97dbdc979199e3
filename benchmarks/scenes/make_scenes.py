"""Writes the quality scenes of `docs/quality.md` (shared/docs) as AnimateRequest JSON (protobuf JSON mapping).

    python benchmarks/scenes/make_scenes.py          # rewrites benchmarks/scenes/*.json

Every scene is one request on flat ground or on a small synthetic heightfield; `foot_ik` is left unset
(`benchmarks/quality.py` runs each scene with IK off and on). The rough-terrain scene is cut from the
release's `hmap_001_smooth.txt` and is derived data, so it is not written here: `ROUGH` holds its
definition and `rough_request()` builds it at run time from the data root.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
from google.protobuf import json_format

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent.parent / "service"))

from pfnn_locomotion.engine.geometry.path import polyline_length  # noqa: E402
from pfnn_locomotion.engine.geometry.terrain import HeightfieldTerrain, load_reference_heightmap  # noqa: E402
from pfnn_locomotion.proto import locomotion_pb2 as pb  # noqa: E402
from pfnn_locomotion.scenes import character, heightfield_proto  # noqa: E402


def _length(path) -> float:
    return float(polyline_length(np.asarray(path, np.float64))[-1])


def _request(chars, terrain=None) -> pb.AnimateRequest:
    req = pb.AnimateRequest(characters=list(chars))
    if terrain is not None:
        req.terrain.CopyFrom(terrain)
    return req


def _walk(path, gait: str = "walk", **kw) -> pb.CharacterRequest:
    path = np.round(np.asarray(path, np.float64), 1)
    return character(path, [(gait, 0.0, _length(path))], **kw)


def straight_walk():
    return _request([_walk([[0, 0], [0, 1200]])])


def circle():
    t = np.linspace(0.0, 2 * np.pi, 121)
    return _request([_walk(np.stack([300 - 300 * np.cos(t), 300 * np.sin(t)], -1))])


def s_curve():
    t = np.linspace(0.0, 1.0, 141)
    return _request([_walk(np.stack([200 * np.sin(2 * np.pi * t), 1400 * t], -1))])


def square():
    return _request([_walk([[0, 0], [0, 400], [400, 400], [400, 0], [0, 0]])])


def zigzag():
    return _request([_walk([[150 * (k % 2), 150 * k] for k in range(7)])])  # 90-degree turns every 212 cm


def gait_sequence():
    """Stand, walk, jog, crouch, walk, stand on one straight path."""
    segs = [
        dict(gait="stand", start_cm=0, end_cm=0, stand_seconds=1.5),
        ("walk", 0, 500),
        ("jog", 500, 1100),
        ("crouch", 1100, 1600),
        ("walk", 1600, 2200),
        dict(gait="stand", start_cm=2200, end_cm=2200, stand_seconds=1.5),
    ]
    return _request([character([[0, 0], [0, 2200]], segs)])


def _slope(degrees: float, rise_cm: float):
    """A ramp of `degrees` from z = 300 up to a plateau `rise_cm` high, walked straight up to the plateau."""
    z = np.arange(-100.0, 1601.0, 10.0)
    run = rise_cm / np.tan(np.radians(degrees))
    h = np.tan(np.radians(degrees)) * np.clip(z - 300.0, 0.0, run)
    terrain = HeightfieldTerrain(-200.0, -100.0, 10.0, np.tile(h[:, None], (1, 41)))
    return _request([_walk([[0, 0], [0, 300 + run + 300]])], heightfield_proto(terrain))


def slope_10():
    return _slope(10.0, 100.0)


def slope_30():
    return _slope(30.0, 230.0)


def crowd_64():
    """64 characters on an 8 x 8 grid (5 m apart), each on its own smooth curve, gait and phase mode."""
    rng = np.random.default_rng(64)
    gaits_cycle, modes = ("walk", "jog", "walk", "crouch"), ("constant", "linear", "cubic")
    chars = []
    for i in range(64):
        origin = np.array([500.0 * (i % 8), 500.0 * (i // 8)])
        heading = rng.uniform(0, 2 * np.pi)
        bend = rng.uniform(-0.004, 0.004)  # curvature, 1/cm (radius 250 cm or more)
        length = rng.uniform(500, 900)
        s = np.linspace(0, length, 41)
        ang = heading + bend * s
        steps = np.stack([np.sin(ang), np.cos(ang)], -1) * (s[1] - s[0])
        path = origin + np.vstack([[0, 0], np.cumsum(steps[:-1], 0)])
        chars.append(_walk(path, gaits_cycle[i % 4], id=f"c{i:02d}", mode=modes[i % 3]))
    return _request(chars)


def arrival():
    """Walk, jog, walk; the ends of the first two segments have arrival frames the plan can meet (the walk a
    little slower than natural, the jog a little faster)."""
    segs = [
        dict(gait="walk", start_cm=0, end_cm=600, arrival_frame=390),
        dict(gait="jog", start_cm=600, end_cm=1300, arrival_frame=620),
        ("walk", 1300, 1600),
    ]
    return _request([character([[0, 0], [0, 1600]], segs)])


def jump():
    return _request([character([[0, 0], [0, 1100]], [("jog", 0, 500), ("jump", 500, 650), ("jog", 650, 1100)])])


# ---- directing (issue 15): facings, turns in place, stands, stops, a jump on flat ground, other sizes


def strafe():
    """6 m straight ahead (+Z) facing +X all along: 90 degrees off the path."""
    seg = dict(gait="walk", start_cm=0, end_cm=600, facing=pb.FACING_FIXED, facing_yaw_rad=float(np.pi / 2))
    return _request([character([[0, 0], [0, 600]], [seg])])


def backward():
    """Walk backwards 4 m."""
    return _request(
        [character([[0, 0], [0, 400]], [dict(gait="walk", start_cm=0, end_cm=400, facing=pb.FACING_BACKWARD)])]
    )


def face_target():
    """A circle of radius 3 m around the origin, facing the origin all the way round."""
    th = np.linspace(0.0, 2 * np.pi, 73)
    path = np.round(np.stack([300 * np.cos(th), 300 * np.sin(th)], -1), 1)
    seg = dict(
        gait="walk",
        start_cm=0,
        end_cm=float(np.floor(_length(path))),
        facing=pb.FACING_TARGET,
        facing_target=pb.GroundPoint(x_cm=0.0, z_cm=0.0),
    )
    return _request([character(path, [seg])])


def face_target_pass():
    """Walk 8 m straight past a target 3 m to the side of the path's middle, facing it (the facing turns fast as
    it passes: about 180 deg over 4 m), then turn on the spot to face back along the path (180 deg)."""
    seg = dict(
        gait="walk", start_cm=0, end_cm=800, facing=pb.FACING_TARGET, facing_target=pb.GroundPoint(x_cm=300, z_cm=400)
    )
    ch = character([[0, 0], [0, 800]], [seg])
    ch.end_facing.yaw_rad = float(np.pi)
    return _request([ch])


def standing_pose(yaw_rad: float) -> np.ndarray:
    """A standing pose `[31,3]` with the skeleton's bone lengths (frame 0 the service returns for a walk: the
    network's neutral pose, rotations fitted and positions rebuilt), at the origin facing `yaw_rad`. Runs the
    engine: needs the weights."""
    from pfnn_locomotion.codec import Locomotion
    from pfnn_locomotion.scenes import result_arrays

    res = Locomotion().animate(_request([character([[0, 0], [0, 100]], [("walk", 0, 100)])])).characters[0]
    p = result_arrays(res)["joints"][0].astype(np.float64)
    p -= [p[0, 0], 0.0, p[0, 2]]  # the path starts at the origin facing +Z (yaw 0)
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.round(np.stack([p[:, 0] * c + p[:, 2] * s, p[:, 1], -p[:, 0] * s + p[:, 2] * c], -1), 3)


def turn_in_place():
    """Standing at the path start facing away from it (180 degrees): it turns on the spot, then walks 4 m."""
    ch = character([[0, 0], [0, 400]], [("walk", 0, 400)])
    ch.joint_positions_cm.extend(standing_pose(np.pi).reshape(-1).tolist())
    return _request([ch])


def end_facing():
    """Walk 4 m, arrive, and turn 180 degrees on the spot."""
    ch = character([[0, 0], [0, 400]], [("walk", 0, 400)])
    ch.end_facing.yaw_rad = float(np.pi)
    return _request([ch])


def stand_still():
    """Walk 3 m, stand 3 s, walk 3 m."""
    segs = [("walk", 0, 300), dict(gait="stand", start_cm=300, end_cm=300, stand_seconds=3.0), ("walk", 300, 600)]
    return _request([character([[0, 0], [0, 600]], segs)])


def stop_crouch():
    """Crouch 5 m to a stop at the path end."""
    return _request([_walk([[0, 0], [0, 500]], "crouch")])


def jump_flat():
    """A jog with a jump segment (the default 40 cm virtual obstacle) on flat ground."""
    segs = [("jog", 0, 400), ("jump", 400, 550), ("jog", 550, 900)]
    return _request([character([[0, 0], [0, 900]], segs)], pb.Terrain(flat=pb.FlatTerrain(height_cm=0.0)))


def straight_walk_scale(scale: float):
    """The straight walk for a character `scale` times the network's size (the path scaled with it)."""
    ch = _walk([[0, 0], [0, 1200 * scale]])
    ch.scale = scale
    return _request([ch])


SCENES = {
    f.__name__: f
    for f in (
        straight_walk,
        circle,
        s_curve,
        square,
        zigzag,
        gait_sequence,
        slope_10,
        slope_30,
        crowd_64,
        arrival,
        jump,
        strafe,
        backward,
        face_target,
        face_target_pass,
        turn_in_place,
        end_facing,
        stand_still,
        stop_crouch,
        jump_flat,
    )
}
SCENES["straight_walk_scale_0.5"] = lambda: straight_walk_scale(0.5)
SCENES["straight_walk_scale_2"] = lambda: straight_walk_scale(2.0)

from crowd_scenes import CROWD_SCENES  # noqa: E402  (issue 18: crossing_8, plaza_64, corridor_2)

SCENES.update(CROWD_SCENES)

# Rough terrain: a region of the release's heightmap (x, z ranges in its centred frame, cm), an S-curve across it.
ROUGH: dict[str, Any] = {
    "heightmap": "heightmaps/hmap_001_smooth.txt",
    "x_cm": (-700.0, 700.0),
    "z_cm": (-450.0, 450.0),
    "path": lambda t: np.stack([-600.0 + 1200.0 * t, 250.0 * np.sin(2.0 * np.pi * t)], -1),
    "segments": lambda d: [("walk", 0.0, 0.6 * d), ("jog", 0.6 * d, d)],
}


def rough_request(heightmap_file) -> pb.AnimateRequest:
    """The rough-terrain scene from the release's heightmap file (its path on this machine)."""
    full = load_reference_heightmap(heightmap_file)
    c0, c1 = ((np.array(ROUGH["x_cm"]) - full.origin[0]) / full.cell).astype(int)
    r0, r1 = ((np.array(ROUGH["z_cm"]) - full.origin[1]) / full.cell).astype(int)
    cut = HeightfieldTerrain(
        full.origin[0] + c0 * full.cell, full.origin[1] + r0 * full.cell, full.cell, full.h[r0 : r1 + 1, c0 : c1 + 1]
    )
    path = np.round(ROUGH["path"](np.linspace(0.0, 1.0, 121)), 1)
    return _request([character(path, ROUGH["segments"](_length(path)))], heightfield_proto(cut))


# A scene whose numbers all lie within this (cm) of the file's is left as it is: `turn_in_place`'s start pose is
# the network's own, and its last bits move with the platform and the compiled kernels (0.05 cm since it was
# drawn), not the scene: within 1 mm it is the same start pose.
KEEP_WITHIN = 0.1


def _same(a, b) -> bool:
    """Whether two parsed scenes are the same but for numbers within KEEP_WITHIN."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return abs(a - b) <= KEEP_WITHIN
    return a == b


def main():
    for name, build in SCENES.items():
        text = json_format.MessageToJson(build(), indent=1)
        out = HERE / f"{name}.json"
        n = len(json.loads(text)["characters"])
        if out.exists() and _same(json.loads(out.read_text()), json.loads(text)):
            print(f"kept {name}.json ({n} characters; the same within {KEEP_WITHIN})")
            continue
        out.write_text(text + "\n")
        print(f"wrote {name}.json ({n} characters)")


if __name__ == "__main__":
    main()
