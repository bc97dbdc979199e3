"""Issue 13's attacks on a real `pfnn-locomotion serve` process on loopback: what each is answered, how fast,
the server's peak RSS (from /proc, sampled every 20 ms) and whether it survived (still SERVING, a normal
call succeeds after).

    python benchmarks/bench_hostile.py [--json FILE] [--no-cgroup]

The server runs in a 2 GiB memory cgroup (a child of this process's own, v1 or v2) where the machine
allows it; either way with `--memory-budget-mb 1434`, what a 2 GiB cgroup gives by default (70%).
JSON: {"rows": [{"attack", "code", "seconds", "peak_rss_mb", "survived"}], "cgroup": bool, "idle_rss_mb": float}.
`tests/test_hostile.py` runs the same attacks and asserts on each row.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "service"), str(ROOT / "benchmarks"), str(ROOT / "deploy" / "smoke")]

import grpc  # noqa: E402
from hostile_client import code_of  # noqa: E402  (the smoke test's attack client: one status reading)

from bench_terrain import attack_mesh, duplicate_vertex_mesh, sine_mesh  # noqa: E402
from pfnn_locomotion.proto import locomotion_pb2 as pb  # noqa: E402
from pfnn_locomotion.proto import locomotion_pb2_grpc as pb_grpc  # noqa: E402
from tests.server_fixtures import ServerProcess, walk_request  # noqa: E402

TOKEN = "hostile-bench-token"
BUDGET_MB = 1434  # 70% of 2 GiB: the default budget in a 2 GiB container
CGROUP_BYTES = 2 << 30
WRITE_TIMEOUT_S = 3.0
BIG_BODY = 250 << 20
HOSTILE_ARGS = (
    "--max-concurrent",
    "2",
    "--max-message-mb",
    "16",
    "--memory-budget-mb",
    str(BUDGET_MB),
    "--stream-write-timeout-s",
    str(WRITE_TIMEOUT_S),
    "--terrain-cache-mb",
    "128",
    "--drain-seconds",
    "2",
)


@dataclasses.dataclass
class Row:
    attack: str
    code: str
    seconds: float
    peak_rss_mb: float
    survived: bool
    rss_before_mb: float = 0.0
    rss_after_mb: float = 0.0
    note: str = ""

    def public(self) -> dict:
        return {k: getattr(self, k) for k in ("attack", "code", "seconds", "peak_rss_mb", "survived")}


class RssSampler:
    """The peak VmRSS of a process while the `with` block runs (sampled every 20 ms)."""

    def __init__(self, server: ServerProcess):
        self.server, self.peak, self._stop = server, 0.0, threading.Event()

    def _run(self):
        while not self._stop.is_set():
            with contextlib.suppress(OSError):
                self.peak = max(self.peak, self.server.rss_mb())
            time.sleep(0.02)

    def __enter__(self):
        self.before = self.server.rss_mb()
        self.peak = self.before
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()


def start_server(*extra: str, cgroup: bool = True) -> tuple[ServerProcess, Path | None]:
    """A token-protected server with the hostile limits, in a fresh 2 GiB cgroup when one can be made."""
    import tempfile

    token_file = Path(tempfile.mkstemp(prefix="pfnn-token-")[1])
    token_file.write_text(TOKEN)
    server = ServerProcess("--token-file", str(token_file), *HOSTILE_ARGS, *extra, token=TOKEN, wait=False)
    group = make_cgroup(server.proc.pid) if cgroup else None
    server.wait_until_serving()
    return server, group


def make_cgroup(pid: int) -> Path | None:
    """Move `pid` into a new child of this process's memory cgroup limited to 2 GiB; None when not allowed."""
    try:
        for line in Path("/proc/self/cgroup").read_text().splitlines():
            _, controllers, group = line.split(":", 2)
            if controllers == "" and Path("/sys/fs/cgroup/cgroup.controllers").exists():
                base, limit_file = Path("/sys/fs/cgroup") / group.lstrip("/"), "memory.max"
            elif "memory" in controllers.split(","):
                base, limit_file = Path("/sys/fs/cgroup/memory") / group.lstrip("/"), "memory.limit_in_bytes"
            else:
                continue
            child = base / f"pfnn-hostile-{pid}"
            child.mkdir()
            (child / limit_file).write_text(str(CGROUP_BYTES))
            (child / "cgroup.procs").write_text(str(pid))
            return child
    except OSError:
        return None
    return None


def remove_cgroup(group: Path | None) -> None:
    if group is not None:
        for _ in range(50):  # the process must have left it
            try:
                group.rmdir()
                return
            except OSError:
                time.sleep(0.1)


def stub(server: ServerProcess, token: str | None = TOKEN):
    channel = grpc.insecure_channel(server.target, [("grpc.max_receive_message_length", 256 << 20)])
    return channel, pb_grpc.LocomotionStub(channel), ([("authorization", f"Bearer {token}")] if token else [])


def healthy(server: ServerProcess) -> bool:
    """SERVING, and a normal call succeeds within 20 s."""
    try:
        with server.client(retries=0) as client:
            if client.health() != "SERVING":
                return False
            reply = client.animate(walk_request(100.0), timeout=20)
            return len(reply.characters) == 1
    except Exception:  # noqa: BLE001  (any failure means it did not survive)
        return False


def measure(server: ServerProcess, name: str, attack) -> Row:
    """Run `attack() -> (code, note)`, timing it and sampling the server's RSS; then check it survived."""
    with RssSampler(server) as rss:
        started = time.monotonic()
        code, note = attack()
        seconds = time.monotonic() - started
    alive = server.proc.poll() is None and healthy(server)
    return Row(name, code, round(seconds, 2), round(rss.peak, 1), alive, rss.before, server.rss_mb(), note)


# --- the attacks ---------------------------------------------------------------------------------------------
def unauthenticated_bodies(server: ServerProcess, count: int = 6, size: int = BIG_BODY):
    """Finding 2: `count` concurrent `size`-byte Animate bodies without a token."""
    channel = grpc.insecure_channel(server.target)
    animate = channel.unary_unary("/pfnn.locomotion.v1.Locomotion/Animate")  # raw bytes, no serializer
    body = b"\x0a" * size
    codes: list[str] = []
    times: list[float] = []

    def one():
        started = time.monotonic()
        codes.append(code_of(lambda: animate(body, timeout=60)))
        times.append(time.monotonic() - started)

    def attack():
        threads = [threading.Thread(target=one) for _ in range(count)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(120)
        return ",".join(
            sorted(set(codes))
        ), f"{len(codes)} calls, slowest {max(times, default=0):.2f} s (client-side copying)"

    try:
        return measure(server, f"unauthenticated {count} x {size >> 20} MiB Animate", attack)
    finally:
        channel.close()


def oversized_request(server: ServerProcess, size: int = BIG_BODY):
    """An authenticated unary body past the receive limit: refused from its length prefix."""
    channel, _, md = stub(server)
    animate = channel.unary_unary("/pfnn.locomotion.v1.Locomotion/Animate")
    body = b"\x0a" * size
    try:
        return measure(
            server,
            f"authenticated {size >> 20} MiB Animate",
            lambda: (code_of(lambda: animate(body, timeout=60, metadata=md)), ""),
        )
    finally:
        channel.close()


def mesh_attack(server: ServerProcess, name: str, vertices, tris, deadline_s: float = 10.0):
    """Upload a hostile mesh with PutTerrain, then walk on it by reference within `deadline_s`."""

    def attack():
        terrain = pb.Terrain(
            mesh=pb.TriangleMesh(vertices_cm=vertices.reshape(-1).tolist(), indices=tris.reshape(-1).tolist())
        )
        with server.client(retries=0, timeout=deadline_s) as client:
            try:
                ref = client.terrain_reference(terrain)
                client.animate(walk_request(100.0, terrain=ref), timeout=deadline_s)
                return "OK", f"{len(tris)} triangles"
            except Exception as err:  # noqa: BLE001  (the code is the row's result)
                return getattr(err, "code", "ERROR"), str(err)[:120]

    return measure(server, name, attack)


def huge_triangles(server):
    v, t = attack_mesh()
    return mesh_attack(server, "42 KB mesh, 8 triangles +-1e6 cm", v, t)


def duplicate_vertices(server):
    v, t = duplicate_vertex_mesh()
    return mesh_attack(server, "12 MB mesh, 1M duplicate vertices", v, t)


def cache_bytes(server):
    """Finding 6: a terrain bigger than the whole terrain cache (128 MiB here) is refused."""
    v, t = sine_mesh(900_000)
    return mesh_attack(server, "900k-triangle mesh > 128 MiB cache", v, t, deadline_s=30.0)


def over_budget(server: ServerProcess, characters: int = 96, length_cm: float = 4800.0):
    """Finding 4: 96 characters x ~2,781 frames (> 2 GiB of work) is refused before any work."""
    _, s, md = stub(server)
    request = walk_request(length_cm, characters=characters)
    return measure(
        server,
        f"{characters} characters x ~2781 frames",
        lambda: (code_of(lambda: s.Animate(request, timeout=60, metadata=md)), ""),
    )


def response_over_limit(server: ServerProcess):
    """Finding 4: a unary response over the 16 MiB message limit is refused before the work."""
    _, s, md = stub(server)
    request = walk_request(4000.0, characters=8)  # ~18 MB of frames
    return measure(
        server,
        "unary response > 16 MiB message limit",
        lambda: (code_of(lambda: s.Animate(request, timeout=60, metadata=md)), ""),
    )


def never_read_streams(server: ServerProcess, streams: int = 2):
    """Finding 5: `streams` AnimateStreams (as many as job slots) never read; a normal call must still succeed
    (its time is the row's) and the streams are cancelled after the write timeout."""
    channel, s, md = stub(server)
    request = walk_request(4000.0, characters=8)  # ~18 MB of chunks: far past HTTP/2's flow-control window
    calls = [s.AnimateStream(request, timeout=120, metadata=md) for _ in range(streams)]

    def attack():
        time.sleep(0.5)  # the streams hold the slots first
        with server.client(retries=0) as client:
            try:
                client.animate(walk_request(100.0), timeout=20)
                code = "OK"
            except Exception as err:  # noqa: BLE001
                code = getattr(err, "code", "ERROR")
        return code, ""

    try:
        row = measure(server, f"{streams} never-read AnimateStreams + a normal call", attack)
        give_up = time.monotonic() + 4 * WRITE_TIMEOUT_S + 30
        while server.metric("pfnn_stream_write_timeouts_total") < streams and time.monotonic() < give_up:
            time.sleep(0.2)
        row.note = f"write timeouts: {server.metric('pfnn_stream_write_timeouts_total'):.0f}"
        return row
    finally:
        for c in calls:
            c.cancel()
        channel.close()


def sigterm_during_mesh(cgroup: bool = True) -> Row:
    """Finding 3: SIGTERM while a long mesh job runs: out within --drain-seconds (2) + 2 s, the call UNAVAILABLE."""
    server, group = start_server("--terrain-cache-mb", "512", cgroup=cgroup)
    try:
        v, t = sine_mesh(1_000_000)
        terrain = pb.Terrain(mesh=pb.TriangleMesh(vertices_cm=v.reshape(-1).tolist(), indices=t.reshape(-1).tolist()))
        with server.client(retries=0, timeout=120) as client:
            ref = client.terrain_reference(terrain)
        _, s, md = stub(server)
        request = walk_request(30000.0, characters=4, terrain=ref)  # rasterise 300 m of mesh, then walk it
        request.characters[0].path_xz_cm[:] = [-9000.0, -9000.0, 9000.0, 9000.0]
        out: dict = {}

        def call():  # the stream: the response is far over the unary message limit
            out["code"] = code_of(lambda: list(s.AnimateStream(request, timeout=120, metadata=md)))

        worker = threading.Thread(target=call)
        with RssSampler(server) as rss:
            worker.start()
            time.sleep(1.5)  # well into the job
            started = time.monotonic()
            rc = server.terminate(30)
            seconds = time.monotonic() - started
        worker.join(30)
        ok = rc == 0 and seconds <= 4.0
        return Row(
            "SIGTERM during a 1M-triangle mesh job",
            f"{out.get('code')} rc={rc}",
            round(seconds, 2),
            round(rss.peak, 1),
            ok,
        )
    finally:
        server.stop()
        remove_cgroup(group)


def run_all(cgroup: bool = True) -> tuple[list[Row], bool, float]:
    server, group = start_server(cgroup=cgroup)
    try:
        idle = server.rss_mb()
        rows = [
            unauthenticated_bodies(server),
            oversized_request(server),
            huge_triangles(server),
            duplicate_vertices(server),
            cache_bytes(server),
            over_budget(server),
            response_over_limit(server),
            never_read_streams(server),
        ]
    finally:
        server.stop()
        remove_cgroup(group)
    rows.append(sigterm_during_mesh(cgroup))
    return rows, group is not None, idle


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", help="write the rows here")
    ap.add_argument("--no-cgroup", action="store_true", help="do not put the server in a 2 GiB cgroup")
    args = ap.parse_args()
    rows, in_cgroup, idle = run_all(cgroup=not args.no_cgroup)
    print(
        f"server in a 2 GiB memory cgroup: {'yes' if in_cgroup else 'no'}; budget {BUDGET_MB} MiB; "
        f"idle RSS {idle:.0f} MB"
    )
    print(f"{'attack':48} {'status':26} {'seconds':>8} {'peak RSS MB':>12} {'survived':>9}")
    for r in rows:
        print(
            f"{r.attack:48} {r.code:26} {r.seconds:8.2f} {r.peak_rss_mb:12.0f} "
            f"{'yes' if r.survived else 'NO':>9}  {r.note}"
        )
    if args.json:
        Path(args.json).write_text(
            json.dumps({"rows": [r.public() for r in rows], "cgroup": in_cgroup, "idle_rss_mb": idle}, indent=2)
        )
    return 0 if all(r.survived for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
