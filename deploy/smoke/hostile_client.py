"""Attack half of deploy/smoke-test.sh: one attack of each kind of issue 13 against the container (2 GiB
memory limit), each answered with the right status in time; the server must still answer a normal call.

  python hostile_client.py --target 127.0.0.1:PORT --ca tls.crt --token-file token --write-timeout 5
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path

import grpc

from pfnn_locomotion.proto import locomotion_pb2 as pb
from pfnn_locomotion.proto import locomotion_pb2_grpc as pb_grpc

ANIMATE = "/pfnn.locomotion.v1.Locomotion/Animate"


def walk(length_cm: float, characters: int = 1) -> pb.AnimateRequest:
    return pb.AnimateRequest(
        characters=[
            pb.CharacterRequest(id=f"c{i}", path_xz_cm=[100.0 * i, 0.0, 100.0 * i, length_cm])
            for i in range(characters)
        ]
    )


def attack_mesh() -> pb.Terrain:
    """1,001 triangles of 1 cm and 8 with corners at +-1e6 cm (issue 13's 42 KB upload)."""
    import random

    rnd = random.Random(0)
    v: list[float] = []
    for _ in range(1001):
        x, z = rnd.uniform(-500, 500), rnd.uniform(-500, 500)
        v += [x, 0.0, z, x + 1, 0.5, z, x, 0.2, z + 1]
    r = 1e6
    for k in range(8):
        v += [-r, -5.0 - k, -r * (1 if k % 2 else -1), r, -5.0 - k, -r, float(k), -5.0 - k, r]
    return pb.Terrain(mesh=pb.TriangleMesh(vertices_cm=v, indices=list(range(len(v) // 3))))


def code_of(fn) -> str:
    try:
        fn()
        return "OK"
    except grpc.RpcError as err:
        return err.code().name


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--target", required=True)
    ap.add_argument("--ca", required=True)
    ap.add_argument("--token-file", required=True)
    ap.add_argument("--write-timeout", type=float, default=5.0, help="the server's --stream-write-timeout-s")
    args = ap.parse_args()
    creds = grpc.ssl_channel_credentials(root_certificates=Path(args.ca).read_bytes())
    options = [("grpc.ssl_target_name_override", "localhost"), ("grpc.max_receive_message_length", 256 << 20)]
    channel = grpc.secure_channel(args.target, creds, options)
    stub = pb_grpc.LocomotionStub(channel)
    md = [("authorization", f"Bearer {Path(args.token_file).read_text().strip()}")]
    failures = []

    def check(name: str, want: str, fn, within_s: float) -> None:
        started = time.monotonic()
        got = code_of(fn)
        seconds = time.monotonic() - started
        ok = got == want and seconds <= within_s
        print(f"  {name:48} {got:20} {seconds:6.2f} s  {'ok' if ok else 'FAIL'}", flush=True)
        if not ok:
            failures.append(name)

    body = b"\x0a" * (250 << 20)
    raw = channel.unary_unary(ANIMATE)

    def unauthenticated():
        threads = [threading.Thread(target=lambda: code_of(lambda: raw(body, timeout=60))) for _ in range(3)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(120)
        raw(body, timeout=60)  # the fourth tells the code

    check("3+1 x 250 MiB without a token", "UNAUTHENTICATED", unauthenticated, 60)
    check("250 MiB with the token", "RESOURCE_EXHAUSTED", lambda: raw(body, timeout=60, metadata=md), 20)
    check(
        "96 characters x ~2781 frames",
        "RESOURCE_EXHAUSTED",
        lambda: stub.Animate(walk(4800, 96), timeout=60, metadata=md),
        2,
    )

    def huge_triangles():
        ref = stub.PutTerrain(iter([pb.TerrainChunk(data=attack_mesh().SerializeToString())]), timeout=30, metadata=md)
        request = walk(100)
        request.terrain.terrain_id = ref.terrain_id
        stub.Animate(request, timeout=30, metadata=md)

    check("42 KB mesh of huge triangles", "OK", huge_triangles, 15)
    stream = stub.AnimateStream(walk(4000, 8), timeout=120, metadata=md)  # never read
    time.sleep(args.write_timeout + 3)
    check("normal call beside a never-read stream", "OK", lambda: stub.Animate(walk(100), timeout=20, metadata=md), 20)
    stream.cancel()
    channel.close()
    if failures:
        print(f"hostile-client: FAIL: {', '.join(failures)}", file=sys.stderr)
        return 1
    print("hostile-client: every attack answered; the server still serves")
    return 0


if __name__ == "__main__":
    sys.exit(main())
