"""Crowd rows of the quality table (issue 18): how close characters get, and what giving way cost.

    python benchmarks/crowd_metrics.py [--json FILE] [--scenes crossing_8,plaza_64,corridor_2]

`crowd_fields(request, response)` adds to a scene row: `min_separation_cm` (the closest two roots ever get,
over the scene; a character that has finished stands at its end), `collisions` (pairs of characters whose
roots come closer than the sum of their body radii, on any frame), `collisions_at_ends` (those of them whose
paths start or end closer than the sum of radii, or whose ends each lie on the other's path: whoever stands
there first is in the other's way for good, so no yield along their paths can part them; the target judges
the others), `collision_frames` (pair-frames), and
`yield_delay_s_max` (the most any character arrives later than its plan without avoidance, seconds: the
network's own lag of a frame or two included), `avoid_warnings` (what avoidance could not do, said in the
characters' warnings). `main` runs the crowd scenes with avoidance on and off (IK on): with it off the
scenes must collide (they test something), with it on not.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "service"))

from pfnn_locomotion.codec import response as codec_response  # noqa: E402
from pfnn_locomotion.codec.request import decode_avoidance, validate_request  # noqa: E402
from pfnn_locomotion.engine import avoid as avoid_mod  # noqa: E402
from pfnn_locomotion.engine import metrics  # noqa: E402
from pfnn_locomotion.engine.geometry.terrain import FlatTerrain  # noqa: E402
from pfnn_locomotion.engine.prepare import prepare_character  # noqa: E402
from pfnn_locomotion.engine.specs import Limits  # noqa: E402
from pfnn_locomotion.proto import locomotion_pb2 as pb  # noqa: E402

ARRIVED_CM = 3.0  # a character has arrived within this of its path's final progress (the engine's test)
CROWD_SCENES = ("crossing_8", "plaza_64", "corridor_2")

# (column, what it asks, check): appended to quality_metrics.TARGETS; None where a row has no crowd fields.
CROWD_TARGETS = [
    (
        "collide",
        "no two roots closer than their radii with avoidance on",
        lambda r: (
            None
            if r.get("collisions") is None or not r.get("avoidance", True)
            else r["collisions"] - r["collisions_at_ends"] == 0
        ),
    ),
]


def _stand_in_the_way(a, b, apart: float) -> bool:
    """Whether two characters' paths make them meet whatever either waits: their ends (or starts) closer than
    `apart`, or each one's end on the other's path (closer than `apart` to it): whoever arrives first stands
    in the other's way for good."""
    pa, pb = a.path_xz_cm, b.path_xz_cm
    if min(float(np.linalg.norm(x - y)) for x in (pa[0], pa[-1]) for y in (pb[0], pb[-1])) < apart:
        return True
    return (
        metrics.path_deviation(pa[-1:], pb)["max_cm"] < apart and metrics.path_deviation(pb[-1:], pa)["max_cm"] < apart
    )


YIELD_SPEED_CM = 0.1  # a plan frame whose speed differs from the unavoided plan's by this (cm/frame) yields


def planned_paths(request: pb.AnimateRequest, avoided: list | None = None) -> tuple[list, list]:
    """Per character, what avoidance planned: the path it was planned along when that is not its drawn path
    (world cm `[N,2]`, the eased path given sideways within `avoid_corridor_cm` at a head-on meeting) else
    None, and the stretches `[(from_cm, to_cm)]` along its path where it yields (moves slower or stops: its
    planned speed is not the speed it would have without avoidance). `avoided`: the engine's own
    `AnimateResult.avoided` (`(drawn, animated)` plans, the animated check's replans included); without it
    the plans are made again here (prepare and `avoid.apply`; flat ground places nothing but a start height)."""
    n = len(request.characters)
    avoid = decode_avoidance(request)
    if n < 2 or not avoid.enabled:
        return [None] * n, [[] for _ in range(n)]
    if avoided is not None:
        given: list = []
        stretches: list = []
        for pair in avoided:
            if pair is None:  # its plan unchanged
                given.append(None)
                stretches.append([])
                continue
            drawn, animated = pair
            given.append(None if animated.path is drawn.path else animated.path.xz * animated.spec.scale)
            stretches.append(_yield_stretches(drawn, animated))
        return given, stretches
    specs = validate_request(request, Limits(max_characters=n))
    prepared = [prepare_character(s, FlatTerrain(0.0), Limits(), np.zeros((31, 3))) for s in specs]
    out, _ = avoid_mod.apply(prepared, avoid)
    paths = [None if o.path is p.path else o.path.xz * o.spec.scale for o, p in zip(out, prepared)]
    return paths, [_yield_stretches(p, o) for p, o in zip(prepared, out)]


def _yield_stretches(before, after) -> list:
    if after.plan is before.plan or after.path is not before.path:
        return []
    d0, d1 = before.plan.distance_cm, after.plan.distance_cm
    v0 = np.interp(d1, d0, np.gradient(d0))  # the unavoided speed where the yielder is
    busy = np.abs(np.gradient(d1) - v0) > YIELD_SPEED_CM
    edges = np.flatnonzero(np.diff(np.r_[0, busy.astype(np.int8), 0]))
    sc = after.spec.scale
    return [(float(d1[a]) * sc, float(d1[b - 1]) * sc) for a, b in zip(edges[::2], edges[1::2])]


def _roots(response: pb.AnimateResponse, frames: int) -> np.ndarray:
    """Ground-plane roots `[C, frames, 2]` (world cm), each padded with its last frame."""
    out = []
    for r in response.characters:
        xz = np.asarray(r.root_position_cm, np.float64).reshape(-1, 3)[:, [0, 2]]
        out.append(np.vstack([xz, np.repeat(xz[-1:], frames - len(xz), 0)]))
    return np.stack(out)


def crowd_fields(request: pb.AnimateRequest, response: pb.AnimateResponse) -> dict:
    """The crowd fields of a row (all None for a single character)."""
    none = dict.fromkeys(
        ("min_separation_cm", "collisions", "collisions_at_ends", "collision_frames", "yield_delay_s_max")
    )
    if len(request.characters) < 2:
        return {**none, "avoid_warnings": 0}
    specs = validate_request(request, Limits(max_characters=len(request.characters)))
    avoid = decode_avoidance(request)
    radius = np.array([s.avoid_radius_cm or avoid.radius_cm * s.scale for s in specs])
    fps = {r.fps for r in response.characters}
    frames = max(r.frame_count for r in response.characters)
    xz = _roots(response, frames)
    best, pairs, pair_frames, fixed_pairs = np.inf, 0, 0, 0
    for i in range(len(xz) - 1):
        d = np.linalg.norm(xz[i + 1 :] - xz[i][None], axis=-1)  # [C-i-1, F]
        best = min(best, float(d.min()))
        close = d < (radius[i] + radius[i + 1 :])[:, None]
        pairs += int(close.any(1).sum())
        for k in np.flatnonzero(close.any(1)):
            fixed_pairs += int(_stand_in_the_way(specs[i], specs[i + 1 + k], float(radius[i] + radius[i + 1 + k])))
        pair_frames += int(close.sum())
    delays = []
    for s, r in zip(specs, response.characters):
        plan = prepare_character(s, FlatTerrain(0.0), Limits(), np.zeros((31, 3))).plan
        planned = float(np.searchsorted(plan.distance_cm, plan.distance_cm[-1] - 1e-6)) / 60.0  # plan reaches its end
        progress = np.asarray(r.path_distance_cm)
        arrived = int(np.searchsorted(progress, progress[-1] - ARRIVED_CM)) / r.fps
        delays.append(arrived - planned)
    return {
        "avoidance": avoid.enabled,
        "min_separation_cm": round(best, 1),
        "collisions": pairs,
        "collisions_at_ends": fixed_pairs,
        "collision_frames": pair_frames if len(fps) == 1 else None,
        "yield_delay_s_max": round(max(0.0, max(delays)), 2),
        "avoid_warnings": sum(1 for r in response.characters for w in r.warnings if w.startswith("avoidance")),
    }


def main(argv=None) -> int:
    from google.protobuf import json_format

    from pfnn_locomotion.codec import Locomotion

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json")
    ap.add_argument("--scenes", default=",".join(CROWD_SCENES))
    args = ap.parse_args(argv)
    engine = Locomotion()
    rows = []
    for name in args.scenes.split(","):
        request = json_format.Parse((HERE / "scenes" / f"{name}.json").read_text(), pb.AnimateRequest())
        for on in (True, False):
            req = pb.AnimateRequest()
            req.CopyFrom(request)
            req.avoidance.enabled = on
            result = engine.animate_result(req)
            response = codec_response.animate_response(result)
            row = {"name": name, **crowd_fields(req, response), "seconds": round(response.stats.seconds, 1)}
            row["avoid_seconds"] = round(result.avoidance.seconds, 3) if result.avoidance else 0.0
            # the check of the animated roots after the first frame loop (`avoid_animated`): its own seconds
            row["animated_check_seconds"] = round(result.avoidance.animated_seconds, 3) if result.avoidance else 0.0
            row["animated_replanned"] = result.avoidance.replanned if result.avoidance else 0
            row["checks"] = {key: check(row) for key, _, check in CROWD_TARGETS}
            rows.append(row)
            print(json.dumps(row), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
