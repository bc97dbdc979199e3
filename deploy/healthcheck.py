#!/usr/bin/env python3
"""Ask a pfnn-locomotion server's standard grpc.health.v1 service whether it is SERVING.

Exit 0 when SERVING, 1 otherwise (not serving, unreachable, timeout): the contract of a Docker/podman
HEALTHCHECK and of a Kubernetes exec probe.

Inside the container it needs no arguments: it reads the port, TLS and token settings from the server's own
command line (`serve --port ... --tls-cert ... --token-file ...`, found among /proc/*/cmdline) and connects
to 127.0.0.1: to the plaintext health-only port when the server has one (`--health-port`), else to the
serving port (TLS when the server serves TLS). Flags or environment variables override what it finds:

  --target HOST:PORT        PFNN_HEALTH_TARGET
  --tls / --no-tls          PFNN_HEALTH_TLS=1|0
  --tls-ca FILE             PFNN_HEALTH_CA      roots to trust (default: ca.crt beside the server certificate,
                                               else the certificate itself when self-signed, else the
                                               system roots)
  --server-name NAME        PFNN_HEALTH_SERVER_NAME  name to verify in the certificate (default: its first DNS
                                               name, else localhost)
  --token-file FILE         PFNN_HEALTH_TOKEN_FILE   bearer token to send (health normally needs none)
  --service NAME            health of one service instead of the whole server ("")
  --timeout SECONDS         default 4
"""

from __future__ import annotations

import argparse
import os
import ssl
import sys
from pathlib import Path

SERVE_DEFAULT_PORT = 50051


def server_args() -> list[str]:
    """The argv of the `pfnn-locomotion serve` process in this PID namespace, or [] if none is found."""
    candidates: list[list[str]] = []
    for proc in sorted(Path("/proc").glob("[0-9]*"), key=lambda p: int(p.name)):
        try:
            raw = proc.joinpath("cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        argv = [a.decode(errors="replace") for a in raw if a]
        if "serve" in argv and any("pfnn" in a for a in argv[: argv.index("serve")]):
            candidates.append(argv[argv.index("serve") + 1 :])
    return candidates[-1] if candidates else []


def parse_serve(argv: list[str]) -> dict:
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=SERVE_DEFAULT_PORT)
    p.add_argument("--tls-cert")
    p.add_argument("--tls-key")
    p.add_argument("--token-file")
    p.add_argument("--insecure", action="store_true")
    p.add_argument("--health-port", type=int)
    known, _ = p.parse_known_args(argv)
    return vars(known)


def decode_cert(cert_path: str) -> dict:
    try:  # CPython's own certificate decoder (no third-party package needed in the image)
        return ssl._ssl._test_decode_cert(cert_path)  # type: ignore[attr-defined]
    except Exception:  # noqa: BLE001  (a private decoder: any failure means "no certificate details")
        return {}


def first_dns_name(cert_path: str) -> str | None:
    decoded = decode_cert(cert_path)
    for kind, value in decoded.get("subjectAltName", ()):
        if kind == "DNS" and "*" not in value:
            return value
    return None


def main(argv: list[str] | None = None) -> int:
    env = os.environ.get
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target", default=env("PFNN_HEALTH_TARGET"))
    tls = ap.add_mutually_exclusive_group()
    tls.add_argument("--tls", dest="tls", action="store_true", default=None)
    tls.add_argument("--no-tls", dest="tls", action="store_false")
    ap.add_argument("--tls-ca", default=env("PFNN_HEALTH_CA"))
    ap.add_argument("--server-name", default=env("PFNN_HEALTH_SERVER_NAME"))
    ap.add_argument("--token-file", default=env("PFNN_HEALTH_TOKEN_FILE"))
    ap.add_argument("--service", default="")
    ap.add_argument("--timeout", type=float, default=4.0)
    ap.add_argument("-v", "--verbose", action="store_true")
    args = ap.parse_args(argv)

    serve = parse_serve(server_args())
    health_port = serve["health_port"]
    target = args.target or f"127.0.0.1:{health_port or serve['port']}"
    use_tls = args.tls
    if use_tls is None and health_port and not args.target:
        use_tls = False
    if use_tls is None and env("PFNN_HEALTH_TLS") in ("0", "1"):
        use_tls = env("PFNN_HEALTH_TLS") == "1"
    if use_tls is None:
        use_tls = bool(serve["tls_cert"]) and not serve["insecure"]
    token_file = args.token_file or serve["token_file"]

    import grpc
    from grpc_health.v1 import health_pb2, health_pb2_grpc

    options = []
    if use_tls:
        ca = args.tls_ca
        cert = serve["tls_cert"]
        if not ca and cert:
            beside = Path(cert).with_name("ca.crt")
            decoded = decode_cert(cert)
            if beside.is_file():
                ca = str(beside)
            elif decoded and decoded.get("issuer") == decoded.get("subject"):
                ca = cert  # self-signed: it is its own root
        roots = Path(ca).read_bytes() if ca else None
        name = args.server_name or (first_dns_name(cert) if cert else None) or "localhost"
        options.append(("grpc.ssl_target_name_override", name))
        channel = grpc.secure_channel(target, grpc.ssl_channel_credentials(root_certificates=roots), options)
    else:
        channel = grpc.insecure_channel(target, options)
    metadata = []
    if token_file and Path(token_file).is_file():
        metadata.append(("authorization", "Bearer " + Path(token_file).read_text().strip()))
    try:
        with channel:
            reply = health_pb2_grpc.HealthStub(channel).Check(
                health_pb2.HealthCheckRequest(service=args.service), timeout=args.timeout, metadata=metadata
            )
    except grpc.RpcError as exc:
        print(f"pfnn-healthcheck: {target}: {exc.code().name}: {exc.details()}", file=sys.stderr)
        return 1
    status = health_pb2.HealthCheckResponse.ServingStatus.Name(reply.status)
    if args.verbose or reply.status != health_pb2.HealthCheckResponse.SERVING:
        print(
            f"pfnn-healthcheck: {target}: {status}",
            file=sys.stdout if reply.status == health_pb2.HealthCheckResponse.SERVING else sys.stderr,
        )
    return 0 if reply.status == health_pb2.HealthCheckResponse.SERVING else 1


if __name__ == "__main__":
    sys.exit(main())
