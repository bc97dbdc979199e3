"""A crowd through 1, 2 and 3 local servers (issue 18): throughput of the sharded job, and what avoidance
planning costs.

    python benchmarks/bench_crowd.py [--json FILE] [--characters 1000] [--path-cm 900] [--servers 1,2,3]

The crowd: `crowd_scenes.crowd_groups` (groups of 10 crossing a circle, so every group has avoidance work;
the groups far apart), 900 cm paths = about 600 frames each at 60 fps. Each server is a real `serve` process
on loopback pinned to one onnxruntime thread (`PFNN_THREADS=1`); the crowd is cut into the same 12 shards
for every server count (balanced over 1, 2 and 3), one shard in flight per server. Rows: `{"servers",
"characters", "seconds", "char_frames_per_s", "peak_rss_mb_per_server"}`; then the planning row: the
engine's prepare (paths, plans) and avoidance (interaction graph + yields) over the whole crowd in this
process, and avoidance's share of the one-server job.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "service"))
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE / "scenes"))

from crowd_scenes import crowd_groups  # noqa: E402
from pfnn_locomotion.client.crowd import CrowdClient, plan_shards  # noqa: E402
from pfnn_locomotion.codec.request import decode_avoidance, validate_request  # noqa: E402
from pfnn_locomotion.engine import avoid  # noqa: E402
from pfnn_locomotion.engine.geometry.terrain import FlatTerrain  # noqa: E402
from pfnn_locomotion.engine.prepare import prepare_character  # noqa: E402
from pfnn_locomotion.engine.specs import Limits  # noqa: E402
from tests.server_fixtures import ServerProcess  # noqa: E402

SHARDS = 12  # divisible by 1, 2 and 3 servers: every count gets the same shards, evenly


def peak_rss_mb(server: ServerProcess) -> float:
    for line in Path(f"/proc/{server.proc.pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return 0.0


def planning(request) -> dict:
    """Prepare and avoidance over the whole crowd, in this process (seconds)."""
    limits = Limits(max_characters=len(request.characters), max_character_frames=1 << 62)
    specs = validate_request(request, limits)
    t0 = time.perf_counter()
    prepared = [prepare_character(s, FlatTerrain(0.0), limits, np.zeros((31, 3))) for s in specs]
    t1 = time.perf_counter()
    _, report = avoid.apply(prepared, decode_avoidance(request))
    t2 = time.perf_counter()
    shards = plan_shards(request, SHARDS)
    t3 = time.perf_counter()
    return {
        "prepare_seconds": t1 - t0,
        "avoidance_seconds": t2 - t1,
        "avoidance_parts": report.parts,
        "avoidance_yielded": report.yielded,
        "yield_delay_s_max": max(report.delay_frames.values(), default=0.0) / 60.0,
        "sharding_seconds": t3 - t2,
        "shards": [len(s.indices) for s in shards],
    }


def run(n: int, request, shards) -> dict:
    servers = [ServerProcess(env={"PFNN_THREADS": "1"}, wait=False) for _ in range(n)]
    try:
        for s in servers:
            s.wait_until_serving()
        with CrowdClient([s.target for s in servers], timeout=3600) as client:
            t0 = time.perf_counter()
            response = client.animate(request, shards=shards)
            seconds = time.perf_counter() - t0
        frames = int(response.stats.character_frames)
        return {
            "servers": n,
            "characters": len(request.characters),
            "seconds": round(seconds, 2),
            "char_frames_per_s": round(frames / seconds),
            "peak_rss_mb_per_server": round(max(peak_rss_mb(s) for s in servers)),
        }
    finally:
        for s in servers:
            s.stop()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", help="write the rows here")
    ap.add_argument("--characters", type=int, default=1000)
    ap.add_argument("--path-cm", type=float, default=900.0, help="each path's length (900: about 600 frames)")
    ap.add_argument("--servers", default="1,2,3")
    args = ap.parse_args(argv)
    request = crowd_groups(args.characters, args.path_cm, group=10, settle_seconds=1.0)
    plan = planning(request)
    print(json.dumps(plan))
    shards = plan_shards(request, SHARDS)
    rows = []
    for n in (int(v) for v in args.servers.split(",")):
        rows.append(run(n, request, shards))
        print(json.dumps(rows[-1]), flush=True)
    one = next((r for r in rows if r["servers"] == 1), None)
    if one:
        for r in rows:
            r["speedup"] = round(r["char_frames_per_s"] / one["char_frames_per_s"], 2)
        plan["avoidance_share_of_job"] = round(plan["avoidance_seconds"] / one["seconds"], 4)
    print(json.dumps({"rows": rows, "planning": plan}, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "planning": plan}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
