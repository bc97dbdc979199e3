"""Concurrent artists against one real server: continuous batching (issue 14).

    python benchmarks/bench_concurrency.py [--json FILE] [--clients 8] [--repeats 25] [--rounds 3]
                                           [--mode constant|linear|cubic]

Two servers run side by side: the default (continuous batching) and `--no-batching` (each job steps its own
frame loop in its thread, the old way). Cases, each measured in this run:
- `sequential`: the `--clients` single-character 600-frame requests one at a time (batching server);
- `concurrent`: the same requests all at once from one thread each (batching server; each thread's channel
  connected by a Health call first, as `sequential`'s one client is: a fresh channel's connection let the first
  request in 36 ms before the others, to run alone in its own phase bin); both `--rounds` times,
  interleaved, the median round of each reported (the 2-core machines are shared: one round is noise);
- `lone` / `lone_no_batching`: one such request alone, `--repeats` times on each server, interleaved (the host's
  speed swings within seconds: 15 repeats once gave a p50 ratio of 1.28 where their means differed by 5%);
- `large_128`: a 128-character request alone; `small_during_large`: a 1-character request sent while the
  128-character one runs.
JSON `{"mode", "rows": [{"case", "seconds", "char_frames_per_s", "p50_ms", "p99_ms", "network_seconds"}], "speedup",
"lone_p50_ratio", "small_during_large_ratio", "network_bound_speedup"}`: `speedup` is concurrent over sequential
throughput (target >= 3), `lone_p50_ratio` the lone p50 with batching over without (<= 1.15),
`small_during_large_ratio` the small request's latency during the large one over its lone p50 (<= 3).
`network_seconds`: the server's own count (`AnimateStats`, summed over the case's requests; a shared batch's calls
shared out by rows); `network_bound_speedup`: the sequential seconds over the concurrent round's network seconds,
the speedup the round would reach if nothing but its network calls took time (an upper bound on `speedup`).
`mode`: the requests' phase mode (default constant, the product's default). Batching pays per bin: constant mode's
rows share a product only when their phases fall in one of its 50 bins (8 walkers: about 8 bins), linear and cubic
rows always share theirs.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "service")]

from tests.server_fixtures import ServerProcess, walk_request  # noqa: E402

WALK_600_CM = 800.0  # a walk of about 600 frames at 60 fps (start, stop and 0.2 s settle included)
SERVE_ARGS = ("--max-concurrent", "16", "--max-queue", "64")
MODES = {"constant": 1, "linear": 2, "cubic": 3}  # pb.PhaseMode values


def percentile(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(round(q * (len(s) - 1))))]


Run = tuple[float, int, float]  # `timed`: seconds, character-frames, network seconds


def timed(client, request) -> Run:
    """Seconds, character-frames, and the server's network seconds of one request (`AnimateStats`: in a shared
    batch, the request's share of its calls by rows)."""
    t0 = time.perf_counter()
    resp = client.animate(request)
    return time.perf_counter() - t0, sum(c.frame_count for c in resp.characters), resp.stats.network_seconds


def row(case: str, runs: list[Run], seconds: float | None = None) -> dict:
    """A case's row from its requests' `timed` runs; `seconds` the case's wall time (default: the runs' sum)."""
    latencies = [r[0] for r in runs]
    seconds = sum(latencies) if seconds is None else seconds
    return {
        "case": case,
        "seconds": round(seconds, 3),
        "char_frames_per_s": round(sum(r[1] for r in runs) / seconds, 1),
        "p50_ms": round(1000 * statistics.median(latencies), 1),
        "p99_ms": round(1000 * percentile(latencies, 0.99), 1),
        "network_seconds": round(sum(r[2] for r in runs), 3),
    }


def concurrent(server, requests) -> tuple[float, list[Run]]:
    """The requests all at once, one thread each: the round's wall time and each request's run."""
    out: list[Run] = [(0.0, 0, 0.0)] * len(requests)
    clients = [server.client(timeout=600) for _ in requests]
    for c in clients:  # connected before the round, as an artist's open session is (`sequential`'s client is too)
        c.health()
    barrier = threading.Barrier(len(requests))

    def work(i: int) -> None:
        barrier.wait()
        out[i] = timed(clients[i], requests[i])

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(requests))]
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.perf_counter() - t0
    for c in clients:
        c.close()
    return wall, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json")
    ap.add_argument("--clients", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=25)
    ap.add_argument("--large", type=int, default=128)
    ap.add_argument("--rounds", type=int, default=3, help="sequential / concurrent rounds (the median is reported)")
    ap.add_argument("--mode", choices=sorted(MODES), default="constant", help="the requests' phase mode")
    args = ap.parse_args()
    mode = MODES[args.mode]
    requests = [walk_request(WALK_600_CM + 7.0 * i, mode=mode) for i in range(args.clients)]
    lone_req = walk_request(WALK_600_CM, mode=mode)
    rows = []
    with ServerProcess(*SERVE_ARGS) as batched, ServerProcess(*SERVE_ARGS, "--no-batching") as plain:  # noqa: SIM117
        with batched.client(timeout=600) as bc, plain.client(timeout=600) as pc:
            for c in (bc, pc):  # warm: onnxruntime plans each batch shape on its first call
                timed(c, lone_req)
                concurrent(batched if c is bc else plain, requests[:2])
            lone, lone_plain = [], []
            for _ in range(args.repeats):  # interleaved
                lone.append(timed(bc, lone_req))
                lone_plain.append(timed(pc, lone_req))
            rows += [row("lone", lone), row("lone_no_batching", lone_plain)]
            seqs, concs = [], []
            for _ in range(args.rounds):  # interleaved; the median round of each is reported (noise)
                seqs.append([timed(bc, r) for r in requests])
                concs.append(concurrent(batched, requests))
            rows.append(row("sequential", sorted(seqs, key=lambda q: sum(r[0] for r in q))[len(seqs) // 2]))
            wall, runs = sorted(concs, key=lambda c: c[0])[len(concs) // 2]
            rows.append(row("concurrent", runs, wall))
            wall_p, runs_p = concurrent(plain, requests)
            rows.append(row("concurrent_no_batching", runs_p, wall_p))
            large_req = walk_request(WALK_600_CM, characters=args.large, mode=mode)
            timed(bc, large_req)  # warm the large batch shapes
            large_out: dict[str, Run] = {}
            t = threading.Thread(
                target=lambda: large_out.setdefault("large", timed(batched.client(timeout=600), large_req))
            )
            t.start()
            time.sleep(0.5)  # the large request is stepping
            small = timed(bc, lone_req)
            t.join()
            rows.append(row(f"large_{args.large}", [large_out["large"]]))
            rows.append(row("small_during_large", [small]))
    by = {r["case"]: r for r in rows}
    result = {
        "mode": args.mode,
        "rows": rows,
        "speedup": round(by["concurrent"]["char_frames_per_s"] / by["sequential"]["char_frames_per_s"], 3),
        "lone_p50_ratio": round(by["lone"]["p50_ms"] / by["lone_no_batching"]["p50_ms"], 3),
        "small_during_large_ratio": round(by["small_during_large"]["p50_ms"] / by["lone"]["p50_ms"], 3),
        # the speedup if the concurrent round were nothing but its network calls: the most batching gives here
        "network_bound_speedup": round(by["sequential"]["seconds"] / by["concurrent"]["network_seconds"], 3),
    }
    print(f"{'case':24} {'seconds':>8} {'char-frames/s':>14} {'p50 ms':>8} {'p99 ms':>8}")
    for r in rows:
        print(
            f"{r['case']:24} {r['seconds']:8.2f} {r['char_frames_per_s']:14.0f} {r['p50_ms']:8.1f} {r['p99_ms']:8.1f}"
        )
    print({k: v for k, v in result.items() if k != "rows"})
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
