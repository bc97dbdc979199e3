"""The container: compose files, the Dockerfile, the entrypoint and the health probe (the Kubernetes
manifests are tests/test_deploy.py's).

The image itself is built and exercised end to end by `deploy/smoke-test.sh` (run by .ci/run); the one
test here that calls it is skipped unless PFNN_SMOKE=1.
"""

from __future__ import annotations

import importlib.util
import os
import re
import shlex
import socket
import stat
import subprocess
from concurrent import futures
from pathlib import Path

import pytest

yaml = pytest.importorskip("yaml")

ROOT = Path(__file__).resolve().parent.parent
DEPLOY = ROOT / "deploy"
K8S = DEPLOY / "k8s"
IMAGE_UID = 10001


def expand_defaults(text: str) -> str:
    """Compose's ${VAR:-default} with every variable unset."""
    return re.sub(r"\$\{[A-Za-z_][A-Za-z0-9_]*:-([^}]*)\}", r"\1", text)


def test_compose_binds_loopback_with_health_restart_and_volumes():
    doc = yaml.safe_load(expand_defaults((DEPLOY / "compose.yaml").read_text()))
    svc = doc["services"]["pfnn-locomotion"]
    assert svc["ports"], "no published port"
    for p in svc["ports"]:
        assert str(p).startswith("127.0.0.1:"), f"compose publishes {p} beyond loopback"
    assert svc["healthcheck"]["test"] == ["CMD", "pfnn-healthcheck"]
    assert svc["restart"] in ("unless-stopped", "always", "on-failure")
    assert svc["read_only"] is True and svc["cap_drop"] == ["ALL"]
    assert svc["user"] == f"{IMAGE_UID}:{IMAGE_UID}"
    weights = [v for v in svc["volumes"] if isinstance(v, dict) and v["target"] == "/weights"]
    assert weights and weights[0]["read_only"] is True
    assert any(isinstance(v, str) and v.endswith(":/cache") for v in svc["volumes"])
    assert svc["command"][0] == "serve" and "0.0.0.0" in svc["command"]
    assert svc["stop_grace_period"] and svc["stop_signal"] == "SIGTERM"


def test_compose_tls_override_needs_no_insecure():
    doc = yaml.safe_load((DEPLOY / "compose.tls.yaml").read_text())
    cmd = doc["services"]["pfnn-locomotion"]["command"]
    assert "--insecure" not in cmd
    assert {"--tls-cert", "--tls-key", "--token-file"} <= set(cmd)


# --- Dockerfile and its helpers ----------------------------------------------------------------------------


def dockerfile_stages() -> list[list[str]]:
    text = (DEPLOY / "Dockerfile").read_text().replace("\\\n", " ")
    stages: list[list[str]] = []
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if line.upper().startswith("FROM "):
            stages.append([])
        if stages:
            stages[-1].append(line)
    return stages


def test_dockerfile_runtime_stage():
    text = (DEPLOY / "Dockerfile").read_text()
    assert re.search(r"^ARG PYTHON_IMAGE=python:3\.11-slim$", text, re.M)
    final = dockerfile_stages()[-1]
    instr = {}
    for line in final:
        key, _, rest = line.partition(" ")
        instr.setdefault(key.upper(), []).append(rest.strip())
    assert instr["USER"] == [f"{IMAGE_UID}:{IMAGE_UID}"]
    assert any("pfnn-healthcheck" in h for h in instr["HEALTHCHECK"])
    assert instr["ENTRYPOINT"][0].startswith('["tini", "--"')
    assert '["/cache"]' in instr["VOLUME"]
    assert {"50051", "50052"} <= set(" ".join(instr["EXPOSE"]).split())
    assert not any("/weights" in c and ("COPY" in c or "ADD" in c) for c in final)
    cmd = instr["CMD"][0]
    assert '"--insecure"' not in cmd and '"--tls-cert"' in cmd and '"--token-file"' in cmd
    assert '"--health-port", "50052"' in cmd


def test_dockerignore_keeps_weights_and_git_out():
    lines = {
        line.strip()
        for line in (DEPLOY / "Dockerfile.dockerignore").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    }
    assert {".git", "**/*.bin", "**/*.onnx", "deploy/secrets"} <= lines


def test_shell_scripts_parse():
    for script in ("base-image.sh", "build-image.sh", "smoke-test.sh", "podman-env.sh", "entrypoint.sh"):
        path = DEPLOY / script
        shell = "sh" if script == "entrypoint.sh" else "bash"
        subprocess.run([shell, "-n", str(path)], check=True)
        if script != "podman-env.sh":
            assert path.stat().st_mode & stat.S_IXUSR, f"{script} is not executable"


def test_entrypoint_refuses_an_unwritable_cache_and_execs_the_cli(tmp_path):
    bindir = tmp_path / "bin"
    bindir.mkdir()
    fake = bindir / "pfnn-locomotion"
    fake.write_text('#!/bin/sh\necho "cli:$*"\n')
    fake.chmod(0o755)
    env = {
        "PATH": f"{bindir}:/usr/bin:/bin",
        "PFNN_WEIGHTS": str(tmp_path / "none"),
        "PFNN_CACHE": str(tmp_path / "cache"),
    }
    ok = subprocess.run(
        ["sh", str(DEPLOY / "entrypoint.sh"), "serve", "--port", "1"], env=env, capture_output=True, text=True
    )
    assert ok.returncode == 0 and ok.stdout.strip() == "cli:serve --port 1"
    assert "no weights" in ok.stderr
    fetch = subprocess.run(
        ["sh", str(DEPLOY / "entrypoint.sh"), "serve"],
        env={**env, "PFNN_FETCH_WEIGHTS": "1", "PFNN_WEIGHTS_BASE_URL": "http://mirror/x"},
        capture_output=True,
        text=True,
    )
    assert fetch.returncode == 0
    assert fetch.stdout.split("\n")[:2] == ["cli:weights fetch --base-url http://mirror/x", "cli:serve"]
    if os.geteuid() != 0:  # root writes anywhere
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o555)
        bad = subprocess.run(
            ["sh", str(DEPLOY / "entrypoint.sh"), "serve"],
            env={**env, "PFNN_CACHE": str(ro / "cache")},
            capture_output=True,
            text=True,
        )
        assert bad.returncode == 78 and "not writable" in bad.stderr


# --- the health probe --------------------------------------------------------------------------------------


def load_healthcheck():
    spec = importlib.util.spec_from_file_location("pfnn_healthcheck", DEPLOY / "healthcheck.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_healthcheck_reads_the_serve_command_line():
    hc = load_healthcheck()
    s = hc.parse_serve(
        shlex.split(
            "--host 0.0.0.0 --port=6000 --tls-cert /s/tls.crt --tls-key /s/tls.key "
            "--token-file /s/token --max-concurrent 4"
        )
    )
    assert (s["port"], s["tls_cert"], s["token_file"], s["insecure"], s["health_port"]) == (
        6000,
        "/s/tls.crt",
        "/s/token",
        False,
        None,
    )
    assert hc.parse_serve(["--health-port", "6001"])["health_port"] == 6001
    assert hc.parse_serve([])["port"] == 50051


@pytest.fixture
def health_server():
    grpc = pytest.importorskip("grpc")
    health_mod = pytest.importorskip("grpc_health.v1.health")
    from grpc_health.v1 import health_pb2, health_pb2_grpc

    servicer = health_mod.HealthServicer()
    server = grpc.server(futures.ThreadPoolExecutor(2))
    health_pb2_grpc.add_HealthServicer_to_server(servicer, server)
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    yield port, servicer, health_pb2
    server.stop(0)


def test_healthcheck_exit_code_follows_the_serving_status(health_server, capsys):
    port, servicer, health_pb2 = health_server
    hc = load_healthcheck()
    target = ["--target", f"127.0.0.1:{port}", "--no-tls", "--timeout", "3"]
    servicer.set("", health_pb2.HealthCheckResponse.NOT_SERVING)
    assert hc.main(target) == 1
    servicer.set("", health_pb2.HealthCheckResponse.SERVING)
    assert hc.main(target) == 0
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        free = s.getsockname()[1]
    assert hc.main(["--target", f"127.0.0.1:{free}", "--no-tls", "--timeout", "1"]) == 1
    assert "UNAVAILABLE" in capsys.readouterr().err


# --- the end-to-end container test -------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.skipif(
    os.environ.get("PFNN_SMOKE") != "1",
    reason="set PFNN_SMOKE=1 (root, podman); .ci/run runs deploy/smoke-test.sh directly",
)
def test_container_smoke():
    subprocess.run(["bash", str(DEPLOY / "smoke-test.sh")], check=True, timeout=1800)
