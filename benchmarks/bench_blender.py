"""Blender client speed, in real Blender (`bpy`; run it with the environment of
clients/blender/setup_test_env.sh):

    .venv-blender/bin/python benchmarks/bench_blender.py --json bench_blender.json [--server HOST:PORT]

1. keying: 1000 frames x 31 bones of a synthetic result onto the PFNN armature (pose maths of
   tests/blender/direct_keys + the add-on's layered-action fcurves filled with foreach_set), target under 2 s;
2. the whole "Animate Along Path" operator (read scene, stream from the server, key) on a path long enough
   for about 1000 frames at 60 fps, against a local server: `--server`, or one started here from the main
   environment's Python (PFNN_SERVER_PYTHON, default `.venv/bin/python`);
3. `live_update_ms`: a curve edit to keys applied through the live path, 600 frames at 60 fps, warm server,
   median of 10 edits (target <= 400 ms); `estimate_error_frames`: the largest |result - PlanAnimate| frame
   count over the benchmark scenes (target <= 2; each scene's stated tolerance is checked too).
Prints a table and writes `{"frames": 1000, "bones": 31, "key_seconds": ..., "total_seconds": ...}` plus
the operator's own frame count and timing breakdown.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="pfnn-bench-blender-"))
sys.path[:0] = [str(ROOT), str(ROOT / "service"), str(ROOT / "clients" / "blender")]

import bpy  # noqa: E402

import build as extension_build  # noqa: E402  (clients/blender/build.py)
from pfnn_locomotion.client import request_build  # noqa: E402
from pfnn_locomotion.client.skeleton import SkeletonDef  # noqa: E402
from tests.blender.direct_keys import pose_keys_from_result, rig_bones  # noqa: E402
from tests.blender.synthetic import character_result  # noqa: E402

ADDON = "bl_ext.user_default.pfnn_locomotion"
FRAMES = 1000


def install_addon():
    zip_path = extension_build.build(Path(tempfile.mkdtemp(prefix="pfnn-bench-dist-")), wheels=False)
    bpy.ops.extensions.package_install_files(filepath=str(zip_path), repo="user_default", enable_on_install=True)
    return sys.modules[ADDON]


def fresh_scene(target):
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.context.preferences.addons[ADDON].preferences.server = target
    bpy.ops.pfnn.create_character(with_mesh=False)
    return bpy.context.scene.pfnn.armature


def time_keying(repeats):
    """Seconds to key FRAMES frames (median of `repeats`), with the pose maths and the fcurve writes."""
    scene_read = sys.modules[ADDON + ".scene_read"]
    keys = sys.modules[ADDON + ".keys"]
    sk = SkeletonDef.bundled()
    result = character_result(FRAMES, seed=11, max_angle_rad=0.4)
    arm = bpy.context.scene.pfnn.armature
    math_s, key_s = [], []
    for _ in range(repeats):
        start = time.perf_counter()
        rest_rot, root_head = rig_bones(arm, sk.names)
        o_rot, o_loc, o_scale = scene_read.object_transform(arm)
        plan = pose_keys_from_result(sk, result, rest_rot, root_head, o_rot, o_loc, o_scale, 1)
        mid = time.perf_counter()
        keys.apply_keys(arm, sk.names, plan)
        end = time.perf_counter()
        math_s.append(mid - start)
        key_s.append(end - start)
    return statistics.median(key_s), statistics.median(math_s)


def long_path(length_m):
    """A gentle S-curve of about `length_m` metres starting at the origin."""
    cu = bpy.data.curves.new("bench path", "CURVE")
    cu.dimensions = "3D"
    sp = cu.splines.new("BEZIER")
    n = 6
    sp.bezier_points.add(n - 1)
    for i, bp in enumerate(sp.bezier_points):
        bp.co = (length_m * i / (n - 1), 0.6 * (-1) ** i if 0 < i < n - 1 else 0.0, 0.0)
        bp.handle_left_type = bp.handle_right_type = "AUTO"
    obj = bpy.data.objects.new("bench path", cu)
    bpy.context.collection.objects.link(obj)
    return obj


def time_operator(target, repeats):
    """Seconds for the whole operator (median), the frames it keyed, and the server's part of it."""
    fresh_scene(target)
    bpy.context.scene.render.fps, bpy.context.scene.render.fps_base = 60, 1.0
    settings = bpy.context.scene.pfnn
    conn = sys.modules[ADDON + ".settings"].current_connection(bpy.context)
    speed = request_build.natural_speeds(conn.server_info())["walk"]
    settings.path = long_path(FRAMES * speed / 100.0 * 0.93)  # minus the settle second
    totals, frames = [], 0
    for _ in range(repeats):
        start = time.perf_counter()
        assert bpy.ops.pfnn.animate_along_path() == {"FINISHED"}
        totals.append(time.perf_counter() - start)
        frames = settings.result_frames
    return statistics.median(totals), frames


def time_live(target, edits: int = 10):
    """Milliseconds from a curve edit to keys applied through the live path (debounce left out: it is a wait
    by design), for a 10 s walk (600 frames at 60 fps) on a warm server: the median of `edits` edits."""
    live = sys.modules[ADDON + ".live"]
    fresh_scene(target)
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = 60, 1.0
    conn = sys.modules[ADDON + ".settings"].current_connection(bpy.context)
    speed = request_build.natural_speeds(conn.server_info())["walk"]
    scene.pfnn.path = long_path(0.81 * 540 * speed / 100.0)  # the S-curve is longer than its chord: ~600 frames
    scene.pfnn.live = True
    times, frames = [], 0
    point = scene.pfnn.path.data.splines[0].bezier_points[-1]
    for i in range(edits + 1):  # the first one warms the connection and the server
        point.co.y += 0.01 if i % 2 else -0.01
        bpy.context.view_layer.update()
        start = time.perf_counter()
        assert live.flush(bpy.context)
        live.STATE["job"].wait(120)
        assert live.apply_done(bpy.context) is True, live.STATE["message"]
        if i:
            times.append(1000 * (time.perf_counter() - start))
        frames = scene.pfnn.result_frames
    scene.pfnn.live = False
    return statistics.median(times), frames


def estimate_errors(target):
    """Per benchmark scene (crowds left out): |result frames - PlanAnimate's estimate| and its tolerance."""
    from google.protobuf import json_format

    from pfnn_locomotion.client import LocomotionClient
    from pfnn_locomotion.proto import locomotion_pb2 as pb

    out = {}
    with LocomotionClient(target) as client:
        for path in sorted((ROOT / "benchmarks" / "scenes").glob("*.json")):
            if path.stem.startswith("crowd"):
                continue
            request = json_format.Parse(path.read_text(), pb.AnimateRequest())
            plan = client.plan(request).characters[0]
            got = client.animate(request).characters[0].frame_count
            out[path.stem] = (abs(got - plan.frame_count), plan.frame_tolerance)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Blender client speed (keying and the whole operator)")
    ap.add_argument("--json", type=Path, help="write the results here")
    ap.add_argument("--server", help="host:port of a running server (default: start one on loopback)")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)

    install_addon()
    started = None
    target = args.server
    if target is None:
        from tests import server_fixtures

        server_python = os.environ.get("PFNN_SERVER_PYTHON", str(ROOT / ".venv" / "bin" / "python"))
        base = server_fixtures.serve_command
        server_fixtures.serve_command = lambda: [server_python, *base()[1:]]
        started = server_fixtures.ServerProcess()
        target = started.target
    try:
        fresh_scene(target)
        key_seconds, math_seconds = time_keying(args.repeats)
        total_seconds, op_frames = time_operator(target, args.repeats)
        live_ms, live_frames = time_live(target)
        errors = estimate_errors(target)
    finally:
        if started is not None:
            started.stop()

    rows = [
        ("keying 1000 frames x 31 bones", f"{key_seconds:.3f} s", "target < 2 s"),
        ("  of which pose maths (direct_keys)", f"{math_seconds:.3f} s", ""),
        (f"whole operator ({op_frames} frames, local server)", f"{total_seconds:.3f} s", ""),
        ("  per frame", f"{1000 * total_seconds / max(op_frames, 1):.2f} ms", ""),
        (f"live update, edit to keys ({live_frames} frames)", f"{live_ms:.0f} ms", "target <= 400 ms"),
        *[(f"  estimate error {name}", f"{e} fr", f"stated +-{tol}") for name, (e, tol) in errors.items()],
    ]
    width = max(len(r[0]) for r in rows)
    print(f"{'measure':<{width}}  {'time':>10}  note")
    for name, value, note in rows:
        print(f"{name:<{width}}  {value:>10}  {note}")
    out = {
        "frames": FRAMES,
        "bones": len(SkeletonDef.bundled().names),
        "key_seconds": round(key_seconds, 4),
        "total_seconds": round(total_seconds, 4),
        "key_math_seconds": round(math_seconds, 4),
        "operator_frames": op_frames,
        "live_update_ms": round(live_ms, 1),
        "live_update_frames": live_frames,
        "estimate_error_frames": max(e for e, _ in errors.values()),
        "estimate_error_frames_by_scene": {name: e for name, (e, _) in errors.items()},
        "estimate_within_stated_tolerance": all(e <= tol for e, tol in errors.values()),
        "blender": bpy.app.version_string,
    }
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0 if key_seconds < 2.0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
