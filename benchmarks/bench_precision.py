"""What a reduced precision costs in motion: every scene of the quality table (`quality.load_scenes`, foot IK
as the scene asks) animated at float32 and at each reduced precision, joint positions compared frame by frame.

    python benchmarks/bench_precision.py [--json FILE] [--scenes a,b] [--mode constant|linear|cubic] [--weights DIR]

Prints per scene and precision the mean and max distance (world cm) over every joint and frame of every
character (`--mode`: every character in that phase mode instead of the scene's own, to compare the linear and
cubic models, which the scenes themselves use only in crowd_64), and the share of network time against float32
in the same run. JSON `{"rows": [{"scene", "precision", "mode", "mean_cm", "max_cm", "frames",
"network_seconds", "fp32_network_seconds"}], "summary": {precision: {"mean_cm", "max_cm"}}}`. Characters that
end at different frames are compared over their common frames.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from pfnn_locomotion.codec import Locomotion
from pfnn_locomotion.engine import network, onnx_export
from pfnn_locomotion.engine.engine import Engine
from pfnn_locomotion.scenes import MODE_ENUM
from quality import load_scenes  # also puts service/ on sys.path


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json")
    ap.add_argument("--scenes")
    ap.add_argument("--weights")
    ap.add_argument("--mode", choices=sorted(MODE_ENUM))
    args = ap.parse_args()
    locos = {
        p: Locomotion(engine=Engine(weights=args.weights, network=network.shared_network(args.weights, precision=p)))
        for p in onnx_export.PRECISIONS
    }
    scenes = load_scenes(locos["fp32"], args.scenes.split(",") if args.scenes else None, args.weights)
    rows = []
    for name, request in scenes.items():
        if args.mode:
            for ch in request.characters:
                ch.options.mode = MODE_ENUM[args.mode]
        results = {p: loco.animate(request) for p, loco in locos.items()}
        ref = results["fp32"]
        for p in onnx_export.PRECISIONS[1:]:
            dists = []
            for a, b in zip(ref.characters, results[p].characters):
                pa, pb_ = (
                    np.asarray(a.joint_positions_cm).reshape(-1, 3),
                    np.asarray(b.joint_positions_cm).reshape(-1, 3),
                )
                n = min(len(pa), len(pb_))
                dists.append(np.linalg.norm(pa[:n] - pb_[:n], axis=1))
            d = np.concatenate(dists)
            rows.append(
                {
                    "scene": name,
                    "precision": p,
                    "mode": args.mode or "scene",
                    "mean_cm": round(float(d.mean()), 3),
                    "max_cm": round(float(d.max()), 2),
                    "frames": int(len(d) // 31),
                    "network_seconds": round(results[p].stats.network_seconds, 3)
                    if results[p].HasField("stats")
                    else None,
                    "fp32_network_seconds": round(ref.stats.network_seconds, 3) if ref.HasField("stats") else None,
                }
            )
            print(f"{name:16} {p:5} mean {d.mean():7.3f} cm  max {d.max():7.2f} cm  ({len(d) // 31} joint-frames/31)")
    summary = {}
    for p in onnx_export.PRECISIONS[1:]:
        mine = [r for r in rows if r["precision"] == p]
        w = np.array([r["frames"] for r in mine], float)
        summary[p] = {
            "mean_cm": round(float(np.average([r["mean_cm"] for r in mine], weights=w)), 3),
            "max_cm": max(r["max_cm"] for r in mine),
        }
        print(f"all scenes {p}: mean {summary[p]['mean_cm']} cm, max {summary[p]['max_cm']} cm")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows, "summary": summary}, f, indent=1)


if __name__ == "__main__":
    main()
