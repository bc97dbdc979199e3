"""End-to-end engine throughput: whole requests through `Locomotion.animate` (codec + engine), next to the network
alone.

    python benchmarks/bench_engine.py [--json FILE] [--modes constant,cubic]

Rows: 1 character x 1000 frames per mode (frames per second), and 16/64/256 characters on different paths
(character-frames per second). JSON:
`{"rows": [{"mode", "characters", "frames", "char_frames_per_s", "network_only_char_frames_per_s", "threads",
"share_network_only", "share_runs", ["route"]}, ...]}` (share = char_frames_per_s / network_only of the same run;
`route`: constant mode's, as the request takes it, `engine/routes.py`: 4 or more characters the control points),
then the rows
{"case": "latency_600", "latency_600_ms", "network_600_ms"} (one 600-frame character, median of 10),
{"case": "loaded", "loaded_ratio"} (64 characters beside two busy-loop processes over quiet, interleaved) and
{"case": "memory", "rss_kb_per_char_frame"} (256 x 600 in a fresh process, peak RSS over the warm engine; see
`memory_child`).
`network_only` is the time spent inside `Network.evaluate` during the same run (same batch, same phases); each
mode row is timed `--repeats` times (default 3) and reports the run of the median share (`share_runs`: all of
them, sorted: one run swings by about 0.03 on these shared machines);
`loop` adds the rest of the frame loop; the remainder of `char_frames_per_s` is validation, planning and
post-processing (rotation fitting, foot IK, FK, message building). Each configuration runs once to warm
up (onnxruntime plans every new batch shape on its first call) before it is timed.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import multiprocessing
import os
import statistics
import subprocess
import sys
import time

import numpy as np

from pfnn_locomotion.codec import Locomotion, response
from pfnn_locomotion.engine import routes
from pfnn_locomotion.engine.threads import default_threads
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


def _busy() -> None:
    while True:
        pass


def throughput(engine: Locomotion, req: pb.AnimateRequest) -> float:
    t0 = time.perf_counter()
    resp = engine.animate(req)
    return resp.stats.character_frames / (time.perf_counter() - t0)


def latency_row(engine: Locomotion, repeats: int = 10) -> dict:
    """One 600-frame character, validation to encoded response, beside its network calls alone."""
    req = request(1, 600, "constant")
    engine.animate(req)
    total, net = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = engine.animate_result(req)
        response.animate_response(result)
        total.append(time.perf_counter() - t0)
        net.append(result.network_seconds)
    lat, nw = statistics.median(total), statistics.median(net)
    return {
        "case": "latency_600",
        "latency_600_ms": round(1000 * lat, 1),
        "network_600_ms": round(1000 * nw, 1),
        "ratio": round(lat / nw, 3),
    }


def loaded_row(engine: Locomotion, rounds: int = 3) -> dict:
    """64 characters with two busy-loop processes running over the quiet throughput, interleaved."""
    req = request(64, 400, "constant")
    engine.animate(req)
    quiet, loaded = [], []
    for _ in range(rounds):
        quiet.append(throughput(engine, req))
        busy = [multiprocessing.Process(target=_busy, daemon=True) for _ in range(2)]
        for b in busy:
            b.start()
        try:
            loaded.append(throughput(engine, req))
        finally:
            for b in busy:
                b.terminate()
                b.join()
    q, lo = statistics.median(quiet), statistics.median(loaded)
    return {
        "case": "loaded",
        "quiet_char_frames_per_s": round(q, 1),
        "loaded_char_frames_per_s": round(lo, 1),
        "loaded_ratio": round(lo / q, 3),
    }


def _peak_rss_kb() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    return 0


def _reset_peak() -> None:
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")  # reset the peak (VmHWM) to the current RSS


def memory_child(n: int, frames: int) -> None:
    """In a fresh process: peak RSS over the loaded, warm engine while animating n x frames (unary response).

    Warm: a 2-character request, then (`loaded`) one of n short characters, so onnxruntime's arenas and the
    I/O bindings already hold the batch shapes a crowd of n steps through (a one-time cost of the process,
    not of its character-frames), then `malloc_trim` so memory the allocator kept from those is not counted
    in the base. `peak` is read before anything else touches the response; `serialized` after
    `ByteSize()`, which (upb) serializes the whole message once, as the server's transport does."""
    engine = Locomotion()
    engine.animate(request(2, 200, "constant"))
    engine.animate(request(n, 250, "constant"))
    ctypes.CDLL("libc.so.6").malloc_trim(0)
    _reset_peak()
    base = _peak_rss_kb()
    resp = engine.animate(request(n, frames, "constant"))
    peak = _peak_rss_kb()
    cf = resp.stats.character_frames
    size = resp.ByteSize()
    serialized = _peak_rss_kb()
    print(
        json.dumps(
            {
                "case": "memory",
                "characters": n,
                "char_frames": cf,
                "base_rss_mb": round(base / 1024, 1),
                "peak_rss_mb": round(peak / 1024, 1),
                "response_mb": round(size / 2**20, 1),
                "rss_kb_per_char_frame": round((peak - base) / cf, 3),
                "rss_kb_per_char_frame_serialized": round((serialized - base) / cf, 3),
            }
        )
    )


def memory_row(n: int = 256, frames: int = 600) -> dict:
    out = subprocess.run(
        [sys.executable, __file__, "--memory-child", f"{n},{frames}"],
        capture_output=True,
        text=True,
        check=True,
        env=dict(os.environ),
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json")
    ap.add_argument("--weights")
    ap.add_argument("--modes", default="constant,linear,cubic")
    ap.add_argument("--batches", default="16,64,256")
    ap.add_argument("--cases", default="modes,latency,loaded,memory")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per mode row (the median share's is reported)")
    ap.add_argument("--memory-child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.memory_child:
        memory_child(*(int(v) for v in args.memory_child.split(",")))
        return
    cases = args.cases.split(",")
    engine = Locomotion(weights=args.weights)
    modes = args.modes.split(",")
    plans = [(m, 1, 1000) for m in modes] + [(m, int(b), 400) for m in modes for b in args.batches.split(",")]
    if "modes" not in cases:
        plans = []
    threads = default_threads()
    rows = []
    engine.animate(request(2, 200, modes[0]))  # warm up
    for mode, n, frames in plans:
        req = request(n, frames, mode)
        engine.animate(req)  # warm: onnxruntime plans each new batch shape on its first call
        runs = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            result = engine.animate_result(req)
            resp = response.animate_response(result)
            el = time.perf_counter() - t0
            runs.append((result.network_seconds / el, el, result, resp))
        runs.sort(key=lambda r: r[0])
        _, el, result, resp = runs[len(runs) // 2]  # the run of the median share: its fields agree
        cf = resp.stats.character_frames
        steps = max(c.frame_count for c in resp.characters)
        rows.append(
            {
                "mode": mode,
                "characters": n,
                "frames": steps,
                "char_frames_per_s": round(cf / el, 1),
                "loop_char_frames_per_s": round(cf / result.loop_seconds, 1),
                "network_only_char_frames_per_s": round(cf / result.network_seconds, 1),
                "threads": threads,
                "share_network_only": round(result.network_seconds / el, 3),
                "share_runs": [round(r[0], 3) for r in runs],
                **({"route": routes.route_for("auto", n)} if mode == "constant" else {}),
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
    extra = []
    if "latency" in cases:
        extra.append(latency_row(engine))
    if "loaded" in cases:
        extra.append(loaded_row(engine))
    if "memory" in cases:
        extra.append(memory_row())
    for r in extra:
        print(json.dumps(r))
    rows += extra
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
