"""The motion-quality table of `docs/quality.md` (shared/docs): every scene of `benchmarks/scenes/` through
`Locomotion.animate` (codec + engine) with foot IK off and on, and the release's mocap clips as the human reference.

    python benchmarks/quality.py [--json FILE] [--out-dir DIR] [--scenes a,b] [--quick] [--no-mocap] [--weights DIR]

Scenes: the `*.json` requests of `benchmarks/scenes/` (written by `make_scenes.py`), plus two built at run
time: `rough` (a region of the release's `hmap_001_smooth.txt`, derived data that is never committed) and
`start_away` (the network's neutral pose 1 m from the path start, turned away from it). Metrics come from
`pfnn_locomotion.engine.metrics`, per character, then the worst character of a scene (mean for float, cadence and
speed). `foot_skate_cm` and `float_cm` are the heels' (joints 4, 9); the toes' are in `*_toe_cm`.

Mocap rows (`LocomotionFlat04/09`, `NewCaptures10`, 120 fps): every second frame (60 fps), LocomotionFlat04 cut
before its frozen pose (frame 2333 on), single-frame joint glitches removed by a 3-frame median, contacts from
`metrics.mocap_contacts`, gaits from the `*_gait.txt` keyframes (a change in the middle of each blend). The floor
is y = 0; a foot in contact more than 20 cm up (NewCaptures10's climbing, the leg LocomotionFlat04 raises before its
end), +-1 s, is left out of float, penetration, cadence and speed. Cadence counts touchdowns of debounced contacts
(`metrics.debounce_contacts`); the clips' `*_footsteps.txt` give a second count (`cadence_footsteps_steps_per_s`).
Mocap rows are the reference: the targets judge engine rows only.

Output: one table (values, then one PASS/FAIL column per target), a list of what fails, `--json FILE`
(`{"scenes": [{"name", "source", "ik", "foot_skate_cm", ..., "checks": {target: true/false/null}}]}`) and a PNG
per scene and IK setting in `--out-dir` (default `bench_quality/` in the current directory, which git ignores; an
empty value writes none): top view root track vs path, side view feet vs terrain. The metrics and targets themselves
are in `quality_metrics.py`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from google.protobuf import json_format

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "service"))
sys.path.insert(0, str(HERE / "scenes"))
sys.path.insert(0, str(HERE))

from make_scenes import ROUGH, rough_request  # noqa: E402
from pfnn_locomotion.codec import Locomotion  # noqa: E402
from pfnn_locomotion.codec import response as codec_response  # noqa: E402
from pfnn_locomotion.codec.request import decode_terrain  # noqa: E402
from pfnn_locomotion.engine import weights as weights_mod  # noqa: E402
from pfnn_locomotion.io.preview import render_preview  # noqa: E402
from pfnn_locomotion.proto import locomotion_pb2 as pb  # noqa: E402
from pfnn_locomotion.scenes import character  # noqa: E402
from quality_directing import directing_detail  # noqa: E402
from quality_metrics import MOCAP_CLIPS, TARGETS, evaluate, mocap_row  # noqa: E402
from quality_metrics import MOCAP_FLOAT as MOCAP_FLOAT  # noqa: E402  (re-exported for tests/test_quality.py)

SCENES_DIR = HERE / "scenes"
QUICK = ("straight_walk", "square", "gait_sequence", "slope_10", "arrival", "start_away")
DEFAULT_OUT_DIR = "bench_quality"  # in .gitignore


# ---- scenes


def place_pose(local_pose, x_cm: float, z_cm: float, yaw_rad: float, ground_cm: float = 0.0) -> np.ndarray:
    """A root-local pose `[31,3]` (+Z forward, y above the ground) placed in the world at (x, z) facing
    `yaw_rad` (atan2(dir.x, dir.z))."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    lx, ly, lz = local_pose[:, 0], local_pose[:, 1], local_pose[:, 2]
    return np.stack([x_cm + lx * c + lz * s, ground_cm + ly, z_cm - lx * s + lz * c], -1)


def start_away_request(engine) -> pb.AnimateRequest:
    """The neutral pose 1 m from the start of a straight walk, facing 60 degrees off the path."""
    ch = character([[0, 0], [0, 1000]], [("walk", 0, 1000)])
    ch.joint_positions_cm.extend(
        place_pose(engine.engine.neutral_pos, 60.0, -80.0, np.radians(60)).reshape(-1).tolist()
    )
    return pb.AnimateRequest(characters=[ch])


def load_scenes(engine, names=None, weights=None) -> dict:
    """Scene name -> request: the JSON files, `rough` and `start_away`; `names` selects (in that order)."""
    scenes = {p.stem: json_format.Parse(p.read_text(), pb.AnimateRequest()) for p in sorted(SCENES_DIR.glob("*.json"))}
    scenes["start_away"] = start_away_request(engine)
    want = list(names) if names else list(scenes) + ["rough"]
    if "rough" in want:
        try:
            scenes["rough"] = rough_request(weights_mod.resolve_data_file(ROUGH["heightmap"], weights))
        except weights_mod.WeightsError as exc:
            print(f"rough: skipped ({exc})", file=sys.stderr)
            want.remove("rough")
    unknown = [n for n in want if n not in scenes]
    if unknown:
        raise SystemExit(f"unknown scene(s) {', '.join(unknown)}; known: {', '.join(sorted(scenes) + ['rough'])}")
    return {n: scenes[n] for n in want}


def with_ik(request: pb.AnimateRequest, on: bool) -> pb.AnimateRequest:
    req = pb.AnimateRequest()
    req.CopyFrom(request)
    for ch in req.characters:
        ch.options.foot_ik = on
    return req


def run_scene(engine, name, request, out_dir, ik):
    req = with_ik(request, ik)
    t0 = time.perf_counter()
    res = engine.animate_result(req)
    resp = codec_response.animate_response(res)
    row = evaluate(name, req, resp, ik, res.avoided)
    row["seconds"] = time.perf_counter() - t0
    if out_dir is not None:
        terrain = decode_terrain(req.terrain if req.HasField("terrain") else None)
        paths = [np.asarray(ch.path_xz_cm, np.float64).reshape(-1, 2) for ch in req.characters]
        tag = f"ik_{'on' if ik else 'off'}"
        render_preview(
            list(resp.characters), paths, terrain.heights, out_dir / f"{name}_{tag}.png", title=f"{name} {tag}"
        )
    return row


# ---- the table


def _f(v, digits=2):
    return "-" if v is None else f"{v:.{digits}f}"


def _pair(a, b, digits=2):
    return f"{_f(a, digits)}/{_f(b, digits)}"


def print_table(rows: list[dict]) -> None:
    gait_cols = [g for g in ("walk", "jog", "run", "crouch", "jump") if any(g in r["speed_mps"] for r in rows)]
    cols: list[tuple[str, Callable[[dict], str]]] = [
        ("scene", lambda r: r["name"]),
        ("src", lambda r: r["source"]),
        ("ik", lambda r: {True: "on", False: "off", None: "-"}[r["ik"]]),
        ("skate h/t", lambda r: _pair(r["foot_skate_cm"], r["foot_skate_toe_cm"])),
        ("pen cm/%", lambda r: f"{_f(r['penetration_cm'])}/{_f(100 * r['penetration_share'], 0)}"),
        ("float h/t", lambda r: _pair(r["float_cm"], r["float_toe_cm"], 1)),
        ("dev mean/max", lambda r: _pair(r["path_dev_mean_cm"], r["path_dev_max_cm"], 1)),
        ("yaw°", lambda r: _f(r["max_yaw_step_deg"], 1)),
        ("trans", lambda r: _f(r["transition_ratio"])),
        *[
            (f"{g} st/s|m/s", lambda r, g=g: _pair(r["cadence_steps_per_s"].get(g), r["speed_mps"].get(g)))
            for g in gait_cols
        ],
        ("arr", lambda r: _f(r["arrival_error_frames"], 1)),
        ("bone%", lambda r: _f(None if r["bone_length_change"] is None else 100 * r["bone_length_change"], 3)),
        ("start", lambda r: _f(r["start_offset_cm"], 1)),
        ("scale", lambda r: _f(r.get("scale"), 1)),
        ("face° m/x", lambda r: _pair(r.get("facing_error_deg_mean"), r.get("facing_error_deg_max"), 1)),
        ("stand r/f", lambda r: _pair(r.get("stand_root_drift_cm"), r.get("stand_foot_motion_cm"), 1)),
        ("over", lambda r: _f(r.get("overshoot_cm"), 1)),
        ("tip cm/°", lambda r: _pair(r.get("turn_in_place_path_cm"), r.get("turn_in_place_facing_error_deg"), 1)),
        ("pose", lambda r: _f(r.get("start_pose_error_cm"), 2)),
        ("shin", lambda r: _f(r.get("shin_gap_cm_min"), 1)),
        ("jump cm/fr", lambda r: _pair(r.get("jump_rise_cm"), r.get("airborne_frames"), 0)),
    ]
    cols += [(key, _check_cell(key)) for key, _, _ in TARGETS]
    cells = [[fn(r) for _, fn in cols] for r in rows]
    widths = [max(len(h), *(len(c[i]) for c in cells)) for i, (h, _) in enumerate(cols)]
    print("  ".join(h.ljust(w) for (h, _), w in zip(cols, widths)))
    print("  ".join("-" * w for w in widths))
    for c in cells:
        print("  ".join(v.ljust(w) for v, w in zip(c, widths)))
    print("\ntargets: " + "; ".join(f"{key} = {text}" for key, text, _ in TARGETS))
    fails = [(r, key) for r in rows if r["source"] == "engine" for key, _, _ in TARGETS if r["checks"][key] is False]
    print(f"\n{len(fails)} failing target(s)" + (":" if fails else ""))
    for r, key in fails:
        print(f"  {r['name']} (ik {'on' if r['ik'] else 'off'}): {key}: {_failure_detail(r, key)}")


def _check_cell(key: str) -> Callable[[dict], str]:
    """The table cell of target `key`: PASS, FAIL, - (does not apply) or ref (a mocap row)."""
    mark = {True: "PASS", False: "FAIL", None: "-"}
    return lambda r: "ref" if r["source"] == "mocap" else mark[r["checks"][key]]


def _failure_detail(r, key) -> str:
    detail: dict[str, Callable[[], str]] = {
        "skate_heel": lambda: f"heel {r['foot_skate_cm']:.3f} cm/frame (goal 0.25)",
        "skate_toe": lambda: f"toe {r['foot_skate_toe_cm']:.3f} cm/frame (goal 0.15)",
        "penetr": lambda: f"{r['penetration_cm']:.2f} cm deep, {100 * r['penetration_share']:.1f}% of frames",
        "float": lambda: f"heel {r['float_cm']:.1f}, toe {r['float_toe_cm']:.1f} cm",
        "path_dev": lambda: (
            f"mean {r['path_dev_mean_cm']:.1f} ({'-' if r['path_corners'] else 3}), "
            f"max {r['path_dev_max_cm']:.1f} "
            f"({r['path_dev_max_target_cm']:.0f}) cm"
        ),
        "yaw": lambda: f"{r['max_yaw_step_deg']:.1f} deg/frame (6)",
        "trans": lambda: f"{_f(r['transition_ratio'])} (1.5) at frames {r['gait_change_frames']}",
        "cadence": lambda: ", ".join(f"{g} {v:.2f}" for g, v in r["cadence_steps_per_s"].items()) + " steps/s",
        "bones": lambda: f"{100 * r['bone_length_change']:.3f}% (0.1%)",
        "start": lambda: f"{r['start_offset_cm']:.1f} cm (5)",
        "arrival": lambda: f"{r['arrival_error_frames']:.2f} frames (1)",
        "collide": lambda: (
            f"{r['collisions']} pairs ({r['collisions_at_ends']} at their ends), "
            f"closest {_f(r.get('min_separation_cm'))} cm (0 pairs)"
        ),
    }
    return detail[key]() if key in detail else directing_detail(r, key)


def rig_rows(engine) -> list[dict]:
    """One row per artist rig and scene (Mixamo, Rigify, Unreal, and the network's own skeleton), animated
    through the shared client core's retargeting: skate and penetration on the rig's own foot bones."""
    import bench_retarget
    from pfnn_locomotion.client.skeleton import SkeletonDef

    sk = SkeletonDef.bundled()
    out = []
    print(f"\n{'rig':8} {'scene':14} {'scale':>6} {'skate heel/toe':>15} {'penetration':>11} {'ankle err':>9}")
    for preset, rest in bench_retarget.rigs():
        for scene, (path, marks) in bench_retarget.SCENES.items():
            r = bench_retarget.row(engine, sk, preset, rest, scene, path, marks)
            print(
                f"{preset:8} {scene:14} {r['scale']:6.3f} {r['foot_skate_cm']:7.3f}/{r['foot_skate_toe_cm']:<7.3f} "
                f"{r['penetration_max_cm']:11.2f} {r['ankle_error_cm']:9.2f}"
            )
            out.append(
                {
                    "name": scene,
                    "source": "engine",
                    "ik": True,
                    "rig": preset,
                    "foot_skate_cm": r["foot_skate_cm"],
                    "foot_skate_toe_cm": r["foot_skate_toe_cm"],
                    "penetration_cm": r["penetration_max_cm"],
                    "float_cm": None,
                    "path_dev_mean_cm": None,
                    "path_dev_max_cm": None,
                    "max_yaw_step_deg": None,
                    "transition_ratio": None,
                    "speed_mps": {},
                    "arrival_error_frames": None,
                    "bone_length_change": None,
                    "start_offset_cm": None,
                    "ankle_error_cm": r["ankle_error_cm"],
                    "scale": r["scale"],
                }
            )
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", help="write the rows here")
    ap.add_argument(
        "--out-dir",
        "--out",
        default=DEFAULT_OUT_DIR,
        help=f"PNG directory (default {DEFAULT_OUT_DIR}/, ignored by git; empty: no PNGs)",
    )
    ap.add_argument("--scenes", help="comma-separated scene names (default: all)")
    ap.add_argument("--quick", action="store_true", help=f"a short CI-sized subset: {', '.join(QUICK)}")
    ap.add_argument("--no-mocap", action="store_true", help="leave out the mocap reference rows")
    ap.add_argument("--no-rigs", action="store_true", help="leave out the retargeted-rig rows (bench_retarget.py)")
    ap.add_argument("--weights")
    args = ap.parse_args(argv)
    engine = Locomotion(weights=args.weights)
    names = args.scenes.split(",") if args.scenes else (QUICK if args.quick else None)
    scenes = load_scenes(engine, names, args.weights)
    out_dir = Path(args.out_dir) if args.out_dir else None
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
    rows = []
    for name, req in scenes.items():
        for ik in (False, True):
            rows.append(run_scene(engine, name, req, out_dir, ik))
            print(f"{name} ik {'on' if ik else 'off'}: {rows[-1]['seconds']:.1f} s", file=sys.stderr)
    if not args.no_mocap:
        data_root = weights_mod.data_root_of(weights_mod.resolve_weights_dir(args.weights))
        if data_root is None:
            print("mocap: skipped (the weights are not inside a release's data root)", file=sys.stderr)
        else:
            for clip, cut in MOCAP_CLIPS.items():
                rows.append(mocap_row(data_root, clip, cut, out_dir))
    print_table(rows)
    if not args.no_rigs:
        rows += rig_rows(engine)
    if args.json:
        keep = [{k: v for k, v in r.items() if k != "seconds"} for r in rows]
        Path(args.json).write_text(json.dumps({"scenes": keep}, indent=1) + "\n")
        print(f"\nwrote {args.json}")
    if out_dir is not None:
        print(f"PNGs in {out_dir}/")


if __name__ == "__main__":
    main()
