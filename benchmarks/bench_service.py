"""Service benchmark: a real `pfnn-locomotion serve` process on loopback against the in-process engine.

    python benchmarks/bench_service.py [--seconds 8] [--rounds 2] [--json out.json]

Measures (1) one 1-character ~1000-frame Animate over loopback vs the same request in-process (target: at
most 15% overhead); (2) 8 and 32 concurrent clients for a bounded time each: requests, errors, rejections,
p50/p99 latency, and the health-check latency under that load (target: under 50 ms); (3) the server's RSS
after each round (target: no growth across rounds). Prints a table and writes JSON shaped
`{"overhead_ratio": 1.08, "concurrency": [{"clients": 8, "requests": 400, "errors": 0, "rejected": 0,
"p50_ms": 0.0, "p99_ms": 0.0, "health_p99_ms": 0.0}], "rss_growth_mb": 0.0}`.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "service")]

from pfnn_locomotion.client import RemoteError  # noqa: E402
from tests.server_fixtures import ServerProcess, server_env, walk_request  # noqa: E402

THOUSAND_FRAMES_CM = 1660.0  # a walk of about 1000 frames at 60 fps
LOAD_WALK_CM = 300.0  # the load rounds' request: one character, about 200 frames


def percentile(values, q):
    if not values:
        return 0.0
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q / 100 * (len(ordered) - 1))))]


def time_calls(fn, repeats: int) -> float:
    fn()  # warm
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def time_in_process(request, repeats: int) -> tuple[int, float]:
    """Frames and median seconds of `request` through an in-process Locomotion, released on return (before the
    server starts)."""
    from pfnn_locomotion.codec import Locomotion

    engine = Locomotion()
    frames = engine.animate(request).characters[0].frame_count
    return frames, time_calls(lambda: engine.animate(request), repeats)


def load_round(server: ServerProcess, clients: int, seconds: float) -> dict:
    request = walk_request(LOAD_WALK_CM)
    latencies, health_latencies = [], []
    counts = {"requests": 0, "errors": 0, "rejected": 0}
    lock = threading.Lock()
    stop_at = time.monotonic() + seconds

    def client_loop():
        with server.client(retries=0, timeout=60) as client:
            while time.monotonic() < stop_at:
                t0 = time.perf_counter()
                try:
                    client.animate(request)
                    outcome = None
                except RemoteError as err:
                    outcome = "rejected" if err.code == "RESOURCE_EXHAUSTED" else "errors"
                with lock:
                    counts["requests"] += 1
                    if outcome:
                        counts[outcome] += 1
                    else:
                        latencies.append(1000 * (time.perf_counter() - t0))

    def health_loop():
        with server.client(retries=0) as probe:
            while time.monotonic() < stop_at:
                t0 = time.perf_counter()
                probe.health(timeout=5)
                health_latencies.append(1000 * (time.perf_counter() - t0))
                time.sleep(0.05)

    threads = [threading.Thread(target=client_loop) for _ in range(clients)] + [threading.Thread(target=health_loop)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return {
        "clients": clients,
        **counts,
        "p50_ms": round(percentile(latencies, 50), 1),
        "p99_ms": round(percentile(latencies, 99), 1),
        "health_p99_ms": round(percentile(health_latencies, 99), 1),
        "throughput_per_s": round((counts["requests"] - counts["errors"] - counts["rejected"]) / seconds, 1),
        "rss_mb": round(server.rss_mb(), 1),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=8.0, help="length of each load round")
    ap.add_argument("--rounds", type=int, default=2, help="how often the 8- and 32-client rounds run")
    ap.add_argument("--repeats", type=int, default=5, help="timed repeats of the 1000-frame request")
    ap.add_argument("--max-concurrent", type=int, default=2)
    ap.add_argument("--max-queue", type=int, default=64)
    ap.add_argument("--json", help="write the results here")
    args = ap.parse_args(argv)

    if server_env().get("PFNN_WEIGHTS"):  # the in-process engine uses the same weights as the server
        os.environ.setdefault("PFNN_WEIGHTS", server_env()["PFNN_WEIGHTS"])
    request = walk_request(THOUSAND_FRAMES_CM)
    frames, in_process_s = time_in_process(request, args.repeats)

    with ServerProcess("--max-concurrent", str(args.max_concurrent), "--max-queue", str(args.max_queue)) as server:
        with server.client(timeout=120) as client:
            remote_s = time_calls(lambda: client.animate(request), args.repeats)
        rss_start = server.rss_mb()
        rounds = [load_round(server, clients, args.seconds) for _ in range(args.rounds) for clients in (8, 32)]
        rss_end = server.rss_mb()
        cancelled = server.metric("pfnn_cancelled_total")

    result = {
        "overhead_ratio": round(remote_s / in_process_s, 3),
        "frames": frames,
        "in_process_ms": round(1000 * in_process_s, 1),
        "remote_ms": round(1000 * remote_s, 1),
        "concurrency": rounds,
        "rss_start_mb": round(rss_start, 1),
        "rss_growth_mb": round(rounds[-1]["rss_mb"] - rounds[1]["rss_mb"], 1) if len(rounds) > 2 else 0.0,
        "rss_end_mb": round(rss_end, 1),
        "cancelled": cancelled,
        "max_concurrent": args.max_concurrent,
        "max_queue": args.max_queue,
        "seconds_per_round": args.seconds,
    }

    print(
        f"1 character x {frames} frames: in-process {result['in_process_ms']} ms, over loopback "
        f"{result['remote_ms']} ms, overhead x{result['overhead_ratio']} (target <= 1.15)"
    )
    print(
        f"{'clients':>7} {'requests':>8} {'errors':>6} {'rejected':>8} {'req/s':>7} {'p50 ms':>8} {'p99 ms':>8} "
        f"{'health p99':>10} {'RSS MB':>7}"
    )
    for r in rounds:
        print(
            f"{r['clients']:>7} {r['requests']:>8} {r['errors']:>6} {r['rejected']:>8} {r['throughput_per_s']:>7} "
            f"{r['p50_ms']:>8} {r['p99_ms']:>8} {r['health_p99_ms']:>10} {r['rss_mb']:>7}"
        )
    print(f"RSS: {result['rss_start_mb']} MB after warm-up, growth between equal rounds {result['rss_growth_mb']} MB")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
