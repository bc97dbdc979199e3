"""End-to-end engine throughput: whole requests through `Locomotion.animate` (codec + engine), next to the network
alone.

    python benchmarks/bench_engine.py [--json FILE] [--modes constant,cubic]

Rows: 1 character x 1000 frames per mode (frames per second), and 16/64/256 characters on different paths
(character-frames per second). JSON:
`{"rows": [{"mode", "characters", "frames", "char_frames_per_s", "network_only_char_frames_per_s"}]}`.
`network_only` is the time spent inside `Network.evaluate` during the same run (same batch, same phases);
`loop` adds the rest of the frame loop; the remainder of `char_frames_per_s` is validation, planning and
post-processing (rotation fitting, foot IK, FK, message building). Each configuration runs once to warm
up (onnxruntime plans every new batch shape on its first call), then is timed.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from pfnn_locomotion.codec import Locomotion
from pfnn_locomotion.proto import locomotion_pb2 as pb
from pfnn_locomotion.scenes import character

WALK_SPEED = 1.76


def request(n_chars: int, frames: int, mode: str) -> pb.AnimateRequest:
    """A crowd: n characters side by side on gently curving paths, each long enough for about `frames`
    frames, at speeds spread over 0.85-1.15 x walk so their phases drift apart as a real crowd's do
    (identical characters would step in lockstep and share every network call)."""
    chars = []
    for i in range(n_chars):
        scale = 0.85 + 0.3 * ((i * 0.618) % 1.0)
        length = WALK_SPEED * scale * (frames - 150)  # start and stop take about 150 frames
        z = np.linspace(0.0, length, 40)
        x = 150.0 * i + 60.0 * np.sin(z / 300.0 + i)
        chars.append(
            character(
                np.stack([x, z], -1),
                [("walk", 0, float(np.sum(np.hypot(np.diff(x), np.diff(z)))), scale)],
                id=f"c{i}",
                mode=mode,
            )
        )
    return pb.AnimateRequest(characters=chars)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json")
    ap.add_argument("--weights")
    ap.add_argument("--modes", default="constant,linear,cubic")
    ap.add_argument("--batches", default="16,64,256")
    args = ap.parse_args()
    engine = Locomotion(weights=args.weights)
    modes = args.modes.split(",")
    plans = [(m, 1, 1000) for m in modes] + [(m, int(b), 400) for m in modes for b in args.batches.split(",")]
    rows = []
    engine.animate(request(2, 200, modes[0]))  # warm up
    for mode, n, frames in plans:
        req = request(n, frames, mode)
        engine.animate(req)  # warm: onnxruntime plans each new batch shape on its first call
        t0 = time.perf_counter()
        resp = engine.animate(req)
        el = time.perf_counter() - t0
        cf = resp.stats.character_frames
        steps = max(c.frame_count for c in resp.characters)
        rows.append(
            {
                "mode": mode,
                "characters": n,
                "frames": steps,
                "char_frames_per_s": round(cf / el, 1),
                "loop_char_frames_per_s": round(cf / engine.engine.last_timing["loop_seconds"], 1),
                "network_only_char_frames_per_s": round(cf / engine.engine.last_timing["network_seconds"], 1),
            }
        )
    print(
        f"{'mode':9} {'chars':>5} {'frames':>6} {'char-frames/s':>14} {'loop only':>10} "
        f"{'network only':>13} {'share':>6}"
    )
    for r in rows:
        print(
            f"{r['mode']:9} {r['characters']:5d} {r['frames']:6d} {r['char_frames_per_s']:14.0f} "
            f"{r['loop_char_frames_per_s']:10.0f} {r['network_only_char_frames_per_s']:13.0f} "
            f"{r['char_frames_per_s'] / r['network_only_char_frames_per_s']:6.2f}"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
