"""Client half of deploy/smoke-test.sh: one Animate call through the published port, checked.

The first call uses the generated stubs directly (and checks that a call without the token is refused),
the batch goes through the package's LocomotionClient and the streaming RPC. Runs in a throw-away container of
the image under test (so the host needs no Python packages) with the host network, i.e. it reaches the server only
through the port published on 127.0.0.1.

  python smoke_client.py --target 127.0.0.1:PORT --ca tls.crt --token-file token --request request.json
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import grpc
from google.protobuf import json_format

from pfnn_locomotion.proto import locomotion_pb2 as pb
from pfnn_locomotion.proto import locomotion_pb2_grpc as pb_grpc


def fail(msg: str) -> int:
    print(f"smoke-client: FAIL: {msg}", file=sys.stderr)
    return 1


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--target", required=True)
    ap.add_argument("--ca", required=True, help="PEM roots to trust (the self-signed server certificate)")
    ap.add_argument("--server-name", default="localhost")
    ap.add_argument("--token-file", required=True)
    ap.add_argument("--request", required=True)
    ap.add_argument("--timeout", type=float, default=120.0)
    ap.add_argument(
        "--batch",
        type=int,
        default=0,
        help="then animate N copies in one request and report character-frames per second",
    )
    args = ap.parse_args()

    token = Path(args.token_file).read_text().strip()
    creds = grpc.ssl_channel_credentials(root_certificates=Path(args.ca).read_bytes())
    channel = grpc.secure_channel(
        args.target,
        creds,
        [("grpc.ssl_target_name_override", args.server_name), ("grpc.max_receive_message_length", 256 << 20)],
    )
    stub = pb_grpc.LocomotionStub(channel)
    auth = [("authorization", f"Bearer {token}")]

    # Without the token the server must refuse (UNAUTHENTICATED) before doing any work.
    try:
        stub.GetServerInfo(pb.GetServerInfoRequest(), timeout=10)
        return fail("GetServerInfo without a token was accepted")
    except grpc.RpcError as exc:
        if exc.code() != grpc.StatusCode.UNAUTHENTICATED:
            return fail(
                f"GetServerInfo without a token: expected UNAUTHENTICATED, got {exc.code().name}: {exc.details()}"
            )
    print("smoke-client: no token -> UNAUTHENTICATED (ok)")

    info = stub.GetServerInfo(pb.GetServerInfoRequest(), timeout=10, metadata=auth)
    print(f"smoke-client: server {info.version}, weights sha256 {info.weights_sha256[:12]}...")

    request = json_format.Parse(Path(args.request).read_text(), pb.AnimateRequest())
    start = time.perf_counter()
    reply = stub.Animate(request, timeout=args.timeout, metadata=auth)
    seconds = time.perf_counter() - start
    if len(reply.characters) != 1:
        return fail(f"expected 1 character, got {len(reply.characters)}")
    ch = reply.characters[0]
    f = ch.frame_count
    if ch.id != "smoke-walker" or f <= 0:
        return fail(f"bad result header: id={ch.id!r} frame_count={f}")
    if len(ch.joint_positions_cm) != f * 31 * 3 or len(ch.joint_rotations) != f * 31 * 4:
        return fail(f"array lengths do not match {f} frames")
    if not all(math.isfinite(v) for v in ch.joint_positions_cm):
        return fail("non-finite joint positions")
    end = ch.root_position_cm[-3:]
    path = request.characters[0].path_xz_cm
    miss = math.hypot(end[0] - path[-2], end[2] - path[-1])
    if miss > 60.0:
        return fail(f"the character ended {miss:.0f} cm from the path end (root at {end[0]:.0f}, {end[2]:.0f})")
    print(
        f"smoke-client: animated {ch.id}: {f} frames at {ch.fps} fps in {seconds:.2f} s, "
        f"ended {miss:.1f} cm from the path end, {reply.stats.character_frames} character-frames"
    )
    summary = {"frames": f, "fps": ch.fps, "seconds": round(seconds, 3), "end_miss_cm": round(miss, 1)}
    if args.batch > 0:
        batch = pb.AnimateRequest()
        batch.CopyFrom(request)
        del batch.characters[:]
        for i in range(args.batch):
            c = batch.characters.add()
            c.CopyFrom(request.characters[0])
            c.id = f"walker-{i}"
            c.path_xz_cm[:] = [v + (200.0 * i if k % 2 == 0 else 0.0) for k, v in enumerate(c.path_xz_cm)]
        # through the package's own client and the streaming RPC (progress events, then frame chunks)
        from pfnn_locomotion.client import LocomotionClient

        client = LocomotionClient(args.target, token=token, tls=args.ca, server_name=args.server_name)
        events: list = []
        start = time.perf_counter()
        reply = client.animate(batch, progress=events.append, timeout=args.timeout)
        wall = time.perf_counter() - start
        if not events:
            return fail("batch: the stream sent no progress event")
        if len(reply.characters) != args.batch:
            return fail(f"batch: expected {args.batch} characters, got {len(reply.characters)}")
        cf = reply.stats.character_frames
        print(
            f"smoke-client: batch of {args.batch} via LocomotionClient + AnimateStream ({len(events)} progress "
            f"events): {cf} character-frames (60 fps) in {wall:.2f} s wall "
            f"= {cf / wall:.0f} character-frames/s (server: {reply.stats.seconds:.2f} s, network "
            f"{reply.stats.network_seconds:.2f} s)"
        )
        summary.update(
            batch=args.batch,
            batch_character_frames=cf,
            batch_seconds=round(wall, 3),
            character_frames_per_second=round(cf / wall),
        )
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
