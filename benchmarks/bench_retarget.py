"""Retargeting quality per rig: foot skate and ground penetration of an artist's rig animated through the
shared client core (`pfnn_locomotion.client.retarget`), next to the network's own skeleton.

    python benchmarks/bench_retarget.py [--json FILE] [--weights DIR]

Rigs (tests/rig_layouts.py, built as plain rest poses, no DCC): Mixamo-named T-pose at 0.9x, Rigify-named
A-pose with twist segments at 1.05x, Unreal-named A-pose at 0.95x. Each scene runs through
`Locomotion.animate` (codec + engine) with the rig's leg-length `scale`, then `Retarget.solve`; the metrics
are `pfnn_locomotion.engine.metrics`' (`foot_skate`, `penetration`) on the rig's ankle and toe heads at
60 fps, with the network's contacts.
`ankle_error_cm` is the largest distance of the rig's ankles from the network's (what the client IK
closes). Rows carry `"rig": "<preset>"` (`pfnn` for the network's own skeleton).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "service"))
sys.path.insert(0, str(HERE.parent / "tests"))

from pfnn_locomotion.client import axes, retarget  # noqa: E402
from pfnn_locomotion.client.request_build import GaitMark, build_animate_request  # noqa: E402
from pfnn_locomotion.client.rotations import quat_between  # noqa: E402
from pfnn_locomotion.client.skeleton import SkeletonDef  # noqa: E402
from pfnn_locomotion.codec import Locomotion  # noqa: E402
from pfnn_locomotion.engine import metrics  # noqa: E402
from pfnn_locomotion.engine.geometry.terrain import FlatTerrain  # noqa: E402
from pfnn_locomotion.engine.skeleton import FOOT_JOINTS  # noqa: E402
from pfnn_locomotion.proto import locomotion_pb2 as pb  # noqa: E402
from rig_layouts import MIXAMO, RIGIFY, UNREAL, humanoid  # noqa: E402

SCENES = {  # name: (path x,z cm, gait marks)
    "straight_walk": ([0, 0, 0, 400], ()),
    "turn_walk": ([0, 0, 0, 200, 150, 350, 300, 350], ()),
    "jog": ([0, 0, 0, 600], (GaitMark("jog"),)),
}


def rig_rest(bones) -> retarget.RigRest:
    """A rig layout (Z-up metre heads and tails) as a RigRest in service space; bone frames point their
    Y axis down the bone, as Blender's do."""
    index = {b[0]: i for i, b in enumerate(bones)}
    heads = tuple(axes.service_from_z_up(b[2], axes.CM_PER_M) for b in bones)
    tails = tuple(axes.service_from_z_up(b[3], axes.CM_PER_M) for b in bones)
    frames = tuple(quat_between((0.0, 1.0, 0.0), tuple(t[k] - h[k] for k in range(3))) for h, t in zip(heads, tails))
    return retarget.RigRest(
        tuple(b[0] for b in bones), tuple(index[b[1]] if b[1] else -1 for b in bones), frames, heads, tails
    )


def rigs():
    sk = SkeletonDef.bundled()
    g0, p0 = sk.rest_global()
    yield "pfnn", retarget.RigRest(sk.names, sk.parents, tuple(g0), tuple(p0), (None,) * len(sk.names))
    yield "mixamo", rig_rest(humanoid(MIXAMO, 0.9, 0.0, thigh=0.36, shin=0.40))
    yield "rigify", rig_rest(humanoid(RIGIFY, 1.05, 45.0, thigh=0.45, shin=0.41, elbow_deg=12.0, twist_segments=True))
    yield "unreal", rig_rest(humanoid(UNREAL, 0.95, 30.0, thigh=0.40, shin=0.42))


def row(engine, sk, preset, rest, scene, path, marks):
    detection = retarget.detect_preset(sk.names, rest.names)
    solver = retarget.Retarget(sk, rest, detection.joint_map)
    request = build_animate_request(pb, path, marks, output_fps=60, scale=solver.scale)
    t0 = time.perf_counter()
    result = engine.animate(request).characters[0]
    t1 = time.perf_counter()
    frames = solver.solve(result)
    t2 = time.perf_counter()
    F = result.frame_count
    net = np.array(result.joint_positions_cm, float).reshape(F, 31, 3)
    joints = net.copy()
    for j in FOOT_JOINTS:
        b = rest.index(detection.joint_map[sk.names[j]])
        joints[:, j] = [frames.heads_cm[f][b] for f in range(F)]
    contacts = np.array(result.contacts, float).reshape(F, 4)
    skate = metrics.foot_skate(joints, contacts)
    pen = metrics.penetration(joints, FlatTerrain(0.0).heights)
    ankle_err = max(float(np.linalg.norm(joints[:, j] - net[:, j], axis=-1).max()) for j in FOOT_JOINTS[::2])
    return {
        "rig": preset,
        "detected": detection.preset,
        "scene": scene,
        "scale": round(solver.scale, 4),
        "frames": F,
        "foot_skate_cm": round(skate["heel"], 3),
        "foot_skate_toe_cm": round(skate["toe"], 3),
        "penetration_max_cm": round(pen["max_cm"], 2),
        "penetration_frames_share": round(pen["frames_share"], 3),
        "ankle_error_cm": round(ankle_err, 3),
        "engine_s": round(t1 - t0, 2),
        "retarget_s": round(t2 - t1, 2),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the rows here")
    ap.add_argument("--weights", help="weights directory (default: PFNN_WEIGHTS / the cache)")
    args = ap.parse_args(argv)
    engine = Locomotion(weights=args.weights)
    sk = SkeletonDef.bundled()
    rows = [
        row(engine, sk, preset, rest, scene, path, marks)
        for preset, rest in rigs()
        for scene, (path, marks) in SCENES.items()
    ]
    cols = (
        "rig",
        "detected",
        "scene",
        "scale",
        "frames",
        "foot_skate_cm",
        "foot_skate_toe_cm",
        "penetration_max_cm",
        "penetration_frames_share",
        "ankle_error_cm",
        "retarget_s",
    )
    widths = [max(len(c), *(len(str(r[c])) for r in rows)) for c in cols]
    print("  ".join(c.ljust(w) for c, w in zip(cols, widths)))
    for r in rows:
        print("  ".join(str(r[c]).ljust(w) for c, w in zip(cols, widths)))
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows}, indent=1) + "\n")
        print(f"\nwrote {args.json}")
    return 0 if all(r["detected"] == r["rig"] and math.isfinite(r["ankle_error_cm"]) for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
