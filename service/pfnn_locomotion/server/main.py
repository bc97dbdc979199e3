"""The service process: `pfnn-locomotion serve`.

Binds 127.0.0.1 by default and refuses any other address without TLS and a bearer token unless
`--insecure`. Health (grpc.health.v1) reports NOT_SERVING until the engine is loaded and has run one tiny
request, then SERVING; SIGTERM (or SIGINT) flips it back, drains the calls in flight and exits 0 within
`--drain-seconds` + 2 s whatever it is doing: work still running past the grace is cancelled and answered
UNAVAILABLE, and a handler that still has not returned a second later is abandoned (logged, `os._exit`).

Requests are received up to `--max-request-mb` (8 MiB: unary calls and each PutTerrain chunk; bigger
terrains go through the chunked PutTerrain): grpc refuses a longer message from its length prefix,
before buffering it. Responses may be up to `--max-message-mb`.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time
import traceback
from concurrent import futures
from pathlib import Path

import grpc
from grpc_health.v1 import health, health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection

from ..client.transport import is_loopback_host
from ..engine.specs import Limits
from ..proto import locomotion_pb2_grpc as pb_grpc
from .auth import TokenInterceptor, load_token
from .memory import default_budget_bytes
from .metrics import log_event
from .service import DEFAULT_MAX_QUEUE, DEFAULT_STREAM_WRITE_TIMEOUT_S, SERVICE_NAME, LocomotionService

DEFAULT_MAX_REQUEST_MB = 8.0
# After the drain grace: how long cancelled work has to answer UNAVAILABLE, then handlers to return.
CANCEL_SECONDS = 1.0
ABANDON_SECONDS = 0.8


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The `serve` subcommand's options."""
    d = Limits()
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to listen on (default 127.0.0.1; any other needs --tls-cert/--tls-key and a "
        "token, or --insecure)",
    )
    p.add_argument("--port", type=int, default=50051, help="gRPC port (0 picks a free one; default 50051)")
    p.add_argument("--tls-cert", help="PEM certificate chain; with --tls-key serves TLS")
    p.add_argument("--tls-key", help="PEM private key of --tls-cert")
    p.add_argument("--token-file", help="file holding the bearer token clients must send (else env PFNN_TOKEN)")
    p.add_argument(
        "--insecure",
        action="store_true",
        help="allow a non-loopback address without TLS and a token (trusted networks only)",
    )
    p.add_argument(
        "--max-concurrent",
        type=int,
        default=d.max_concurrent_jobs,
        help=f"jobs generating at once (default {d.max_concurrent_jobs})",
    )
    p.add_argument(
        "--no-batching",
        action="store_true",
        help="step each job's frame loop in its own thread instead of the shared continuous batch",
    )
    p.add_argument(
        "--max-queue",
        type=int,
        default=DEFAULT_MAX_QUEUE,
        help=f"calls that may wait for a job slot; past it RESOURCE_EXHAUSTED (default {DEFAULT_MAX_QUEUE})",
    )
    p.add_argument("--max-characters", type=int, default=d.max_characters, help="characters per request")
    p.add_argument("--max-frames", type=int, default=d.max_frames, help="frames per character at 60 fps")
    p.add_argument("--max-path-points", type=int, default=d.max_path_points, help="path points per character")
    p.add_argument("--max-mesh-triangles", type=int, default=d.max_mesh_triangles, help="terrain triangles")
    p.add_argument("--max-mesh-vertices", type=int, default=d.max_mesh_vertices, help="terrain vertices")
    p.add_argument(
        "--max-message-mb",
        type=float,
        default=d.max_message_bytes / 2**20,
        help="largest request or response message, MiB",
    )
    p.add_argument(
        "--max-request-mb",
        type=float,
        default=DEFAULT_MAX_REQUEST_MB,
        help=f"largest request message received, MiB: a unary call or one PutTerrain chunk (default "
        f"{DEFAULT_MAX_REQUEST_MB:g}; upload bigger terrains with PutTerrain)",
    )
    p.add_argument(
        "--memory-budget-mb",
        type=float,
        help="memory the running jobs may hold together, MiB, estimated per request before any work "
        "(default: 70%% of the container's cgroup limit, else of the machine's memory)",
    )
    p.add_argument(
        "--stream-write-timeout-s",
        type=float,
        default=DEFAULT_STREAM_WRITE_TIMEOUT_S,
        help=f"cancel an AnimateStream whose client has not taken a message for this long (default "
        f"{DEFAULT_STREAM_WRITE_TIMEOUT_S:g})",
    )
    p.add_argument("--cached-terrains", type=int, default=d.max_cached_terrains, help="uploaded terrains kept (LRU)")
    p.add_argument(
        "--terrain-cache-mb",
        type=float,
        default=d.max_terrain_cache_bytes / 2**20,
        help="memory for uploaded terrains, MiB: messages plus built samplers (LRU past it)",
    )
    p.add_argument("--metrics-port", type=int, help="serve Prometheus /metrics on this port (0: a free one)")
    p.add_argument(
        "--metrics-host",
        default="127.0.0.1",
        help="address of the metrics endpoint (plain HTTP, no token: any non-loopback address needs --insecure)",
    )
    p.add_argument(
        "--health-port",
        type=int,
        help="also serve grpc.health.v1 alone, plaintext and without a token, on this port of --host "
        "(for probes that cannot speak TLS, e.g. the kubelet's gRPC probe)",
    )
    p.add_argument(
        "--drain-seconds",
        type=float,
        default=30.0,
        help="on SIGTERM, how long calls in flight may take to finish (default 30)",
    )
    p.add_argument(
        "--precision",
        choices=["fp32", "int8"],
        help="network weights: int8 (default, see docs/engine.md) or fp32; sets PFNN_PRECISION",
    )


def limits_from_args(args) -> Limits:
    return Limits(
        max_characters=args.max_characters,
        max_frames=args.max_frames,
        max_path_points=args.max_path_points,
        max_mesh_triangles=args.max_mesh_triangles,
        max_mesh_vertices=args.max_mesh_vertices,
        max_terrain_cache_bytes=int(args.terrain_cache_mb * 2**20),
        max_message_bytes=int(args.max_message_mb * 2**20),
        max_concurrent_jobs=args.max_concurrent,
        max_cached_terrains=args.cached_terrains,
    )


def _fail(message: str) -> int:
    log_event("refused_to_start", error=message)
    return 2


def run(args) -> int:
    """Serve until SIGTERM/SIGINT; 0 after a clean drain, 1 when the engine fails to load, 2 on bad options."""
    if getattr(args, "precision", None):
        os.environ["PFNN_PRECISION"] = args.precision  # read by network.shared_network when the engine loads
    if bool(args.tls_cert) != bool(args.tls_key):
        return _fail("--tls-cert and --tls-key go together; give both or neither")
    try:
        token = load_token(args.token_file)
    except (OSError, ValueError) as exc:
        return _fail(f"--token-file: {exc}")
    tls = bool(args.tls_cert)
    if not is_loopback_host(args.host) and not (tls and token) and not args.insecure:
        return _fail(
            f"--host {args.host}: refusing to listen beyond loopback without TLS (--tls-cert/--tls-key) "
            f"and a bearer token (--token-file or PFNN_TOKEN); add both, or --insecure on a trusted "
            f"network"
        )
    if args.metrics_port is not None and not is_loopback_host(args.metrics_host) and not args.insecure:
        return _fail(
            f"--metrics-host {args.metrics_host}: the metrics endpoint is plain HTTP without a token; "
            f"refusing to serve it beyond loopback without --insecure"
        )
    if min(args.max_concurrent, args.max_characters, args.max_frames, args.cached_terrains) < 1 or args.max_queue < 0:
        return _fail(
            "--max-concurrent, --max-characters, --max-frames and --cached-terrains must be >= 1, --max-queue >= 0"
        )
    if args.max_request_mb <= 0 or (args.memory_budget_mb is not None and args.memory_budget_mb <= 0):
        return _fail("--max-request-mb and --memory-budget-mb must be > 0")
    if args.stream_write_timeout_s <= 0:
        return _fail("--stream-write-timeout-s must be > 0")
    limits = limits_from_args(args)
    budget = default_budget_bytes() if args.memory_budget_mb is None else int(args.memory_budget_mb * 2**20)
    service = LocomotionService(
        limits, args.max_queue, budget, args.stream_write_timeout_s, continuous_batching=not args.no_batching
    )
    max_request = min(int(args.max_request_mb * 2**20), limits.max_message_bytes)

    def refused(method, why, peer):
        service.metrics.observe(method.rsplit("/", 1)[-1], "UNAUTHENTICATED", 0.0)
        log_event("call", method=method.rsplit("/", 1)[-1], code="UNAUTHENTICATED", token=why, peer=peer)

    server = grpc.server(
        futures.ThreadPoolExecutor(
            max_workers=limits.max_concurrent_jobs + args.max_queue + 16, thread_name_prefix="rpc"
        ),
        interceptors=[TokenInterceptor(token, refused)] if token else [],
        options=[
            ("grpc.max_receive_message_length", max_request),
            ("grpc.max_send_message_length", limits.max_message_bytes),
            ("grpc.so_reuseport", 0),
        ],
    )
    pb_grpc.add_LocomotionServicer_to_server(service, server)
    health_servicer = health.HealthServicer()
    health_pb2_grpc.add_HealthServicer_to_server(health_servicer, server)
    for name in ("", SERVICE_NAME):
        health_servicer.set(name, health_pb2.HealthCheckResponse.NOT_SERVING)
    reflection.enable_server_reflection((SERVICE_NAME, health.SERVICE_NAME, reflection.SERVICE_NAME), server)

    address = f"[{args.host}]:{args.port}" if ":" in args.host else f"{args.host}:{args.port}"
    try:
        if tls:
            creds = grpc.ssl_server_credentials([(Path(args.tls_key).read_bytes(), Path(args.tls_cert).read_bytes())])
            port = server.add_secure_port(address, creds)
        else:
            port = server.add_insecure_port(address)
    except (OSError, RuntimeError, ValueError) as exc:
        return _fail(f"cannot listen on {address}: {exc}")
    health_server, health_port = None, None
    if args.health_port is not None:
        health_server = grpc.server(futures.ThreadPoolExecutor(max_workers=4, thread_name_prefix="health"))
        health_pb2_grpc.add_HealthServicer_to_server(health_servicer, health_server)
        health_address = f"[{args.host}]:{args.health_port}" if ":" in args.host else f"{args.host}:{args.health_port}"
        try:
            health_port = health_server.add_insecure_port(health_address)
        except (OSError, RuntimeError) as exc:
            return _fail(f"--health-port: cannot listen on {health_address}: {exc}")
    metrics_port = None
    if args.metrics_port is not None:
        try:
            metrics_port = service.metrics.serve(args.metrics_port, args.metrics_host)
        except OSError as exc:
            return _fail(f"--metrics-port {args.metrics_port}: {exc}")

    stop = threading.Event()
    outcome = {"rc": 0}

    def on_signal(signum, _frame):
        log_event("signal", signal=signal.Signals(signum).name)
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    server.start()
    if health_server is not None:
        health_server.start()
    log_event(
        "listening",
        host=args.host,
        port=port,
        tls=tls,
        auth=bool(token),
        metrics_port=metrics_port,
        health_port=health_port,
        max_queue=args.max_queue,
        max_request_bytes=max_request,
        memory_budget_mb=round(budget / 2**20),
        stream_write_timeout_s=args.stream_write_timeout_s,
        limits=limits.__dict__,
    )

    def load():
        try:
            service.load_engine(getattr(args, "weights", None))
        except Exception as exc:  # noqa: BLE001  (the weights are missing or broken: say so and stop)
            log_event("engine_failed", error=str(exc), traceback=traceback.format_exc())
            outcome["rc"] = 1
            stop.set()
            return
        for name in ("", SERVICE_NAME):
            health_servicer.set(name, health_pb2.HealthCheckResponse.SERVING)
        log_event("serving", port=port)

    threading.Thread(target=load, name="engine-loader", daemon=True).start()
    stop.wait()
    return _shut_down(server, health_server, health_servicer, service, args.drain_seconds, outcome["rc"])


def _shut_down(server, health_server, health_servicer, service: LocomotionService, grace: float, rc: int) -> int:
    """Drain for `grace` seconds; then cancel what still runs (answered UNAVAILABLE) and give it
    CANCEL_SECONDS to answer; a handler still busy ABANDON_SECONDS later is abandoned: the process exits
    with `os._exit` (it cannot be interrupted from outside, and would keep the process alive)."""
    started = time.monotonic()
    health_servicer.enter_graceful_shutdown()
    log_event("draining", running=service.jobs.running, queued=service.jobs.queued, grace_seconds=grace)
    drained = server.stop(grace + CANCEL_SECONDS)  # grpc itself cancels whatever remains after that
    if not drained.wait(grace) or service.in_flight:
        log_event(
            "drain_grace_over",
            running=service.jobs.running,
            queued=service.jobs.queued,
            in_flight=service.in_flight,
            action="cancelling; answered UNAVAILABLE",
        )
        service.stopping.set()
        drained.wait(CANCEL_SECONDS)
    give_up = started + grace + CANCEL_SECONDS + ABANDON_SECONDS
    while service.in_flight and time.monotonic() < give_up:
        time.sleep(0.02)
    if health_server is not None:
        health_server.stop(0)
    abandoned = service.in_flight
    log_event("stopped", rc=rc, seconds=round(time.monotonic() - started, 2), abandoned=abandoned)
    if abandoned:
        sys.stderr.flush()
        os._exit(rc)
    return rc
