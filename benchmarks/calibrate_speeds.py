"""Measure each gait's natural speed: the trajectory speed at which the network's own root speed equals it.

Drives the real network (constant mode) along straight flat paths, one character per (gait, speed) in one
batch, with the plan's lag feedback switched off so the trajectory always shows exactly the asked speed.
For each gait prints the network's root speed and cadence against the asked speed and the fixed point
(where they cross, by linear interpolation). `--json FILE` writes the table.

    python benchmarks/calibrate_speeds.py [--frames 600] [--json speeds.json]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from pfnn_locomotion.engine import controller as C
from pfnn_locomotion.engine import gaits, record
from pfnn_locomotion.engine.engine import Engine
from pfnn_locomotion.engine.geometry import path as path_mod
from pfnn_locomotion.engine.geometry.terrain import FlatTerrain
from pfnn_locomotion.engine.units import ScaledGridTerrain


def measure(engine, gait_names, speeds, frames=600, steady_from=300, mode="constant"):
    combos = [(g, v) for g in gait_names for v in speeds]
    B = len(combos)
    L = 5000.0
    eased = path_mod.ease(np.array([[0.0, 0.0], [0.0, L]]), 40.0)
    M = len(eased.s)
    t = np.arange(frames + 60, dtype=np.float64)
    batch = C.Batch(
        path_xz=np.repeat((eased.xz @ np.array([1.0, 1j]))[None], B, 0),
        path_dir=np.repeat((eased.tangent @ np.array([1.0, 1j]))[None], B, 0),
        path_spacing=np.full(B, eased.spacing),
        path_n=np.full(B, M),
        plan_dist=np.stack([v * t for _, v in combos]),
        plan_gait=np.stack([np.repeat(gaits.WEIGHTS[g][None], len(t), 0) for g, _ in combos]),
        plan_gain=np.ones((B, len(t))),
        plan_len=np.full(B, len(t)),
        terrain=ScaledGridTerrain(FlatTerrain(0), np.ones(B)),
    )
    saved = C.LAG_HOLD_CM, C.CATCH_UP_FRAMES, C.CATCH_UP
    C.LAG_HOLD_CM, C.CATCH_UP_FRAMES = 1e9, 1e9
    C.CATCH_UP = np.minimum(C.FUTURE_OFFSETS / C.CATCH_UP_FRAMES, 1.0)  # the lag's share, made once per import
    try:
        ctrl = C.Controller(
            engine.network,
            mode,
            batch,
            np.zeros((B, 2)),
            np.zeros(B),
            np.repeat(engine.neutral_pos[None], B, 0),
            np.zeros((B, 31, 3)),
        )
        recs = [record.unpack(*ctrl.step()) for _ in range(frames)]
    finally:
        C.LAG_HOLD_CM, C.CATCH_UP_FRAMES, C.CATCH_UP = saved
    root = np.stack([r["root"] for r in recs])[steady_from:]
    speed = np.abs(np.diff(root, axis=0)).mean(0)
    phase = np.unwrap(np.stack([r["phase"] for r in recs])[steady_from:], axis=0)
    # One phase cycle is two steps.
    cadence = (phase[-1] - phase[0]) / (2 * np.pi) * 2 / ((len(phase) - 1) / 60.0)
    rows = []
    for k, (g, v) in enumerate(combos):
        rows.append(
            {
                "gait": g,
                "asked_cm_per_frame": float(v),
                "network_cm_per_frame": float(speed[k]),
                "steps_per_s": float(cadence[k]),
            }
        )
    return rows


def fixed_points(rows):
    out = {}
    for g in sorted({r["gait"] for r in rows}):
        rs = [r for r in rows if r["gait"] == g]
        asked = np.array([r["asked_cm_per_frame"] for r in rs])
        got = np.array([r["network_cm_per_frame"] for r in rs])
        diff = got - asked
        cross = [i for i in range(len(diff) - 1) if diff[i] > 0 >= diff[i + 1]]  # stable crossings
        pts = [float(asked[i] + (asked[i + 1] - asked[i]) * diff[i] / (diff[i] - diff[i + 1])) for i in cross]
        cad = [float(np.interp(p, asked, [r["steps_per_s"] for r in rs])) for p in pts]
        out[g] = {"natural_cm_per_frame": pts, "steps_per_s": cad}
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--json")
    ap.add_argument("--weights")
    args = ap.parse_args()
    engine = Engine(args.weights, modes=("constant",))
    speeds = np.round(np.arange(0.6, 4.01, 0.2), 2)
    rows = measure(engine, ["walk", "jog", "crouch", "jump"], speeds, args.frames)
    print(f"{'gait':8} {'asked':>7} {'network':>8} {'steps/s':>8}")
    for r in rows:
        print(f"{r['gait']:8} {r['asked_cm_per_frame']:7.2f} {r['network_cm_per_frame']:8.2f} {r['steps_per_s']:8.2f}")
    fp = fixed_points(rows)
    print("\nnatural speeds (stable fixed points, cm/frame at 60 fps):")
    for g, v in fp.items():
        points = zip(v["natural_cm_per_frame"], v["steps_per_s"])
        print(f"  {g:8} {', '.join(f'{p:.2f} ({c:.2f} steps/s)' for p, c in points)}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows, "natural": fp}, f, indent=1)


if __name__ == "__main__":
    main()
