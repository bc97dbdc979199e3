"""The deployment files: Kubernetes manifests, compose, the Dockerfile and the container's health probe.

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


def load_all(path: Path) -> list[dict]:
    return [d for d in yaml.safe_load_all(path.read_text()) if d]


def k8s_objects() -> dict[tuple[str, str], dict]:
    objs = {}
    for path in sorted(K8S.rglob("*.yaml")):
        for doc in load_all(path):
            if doc.get("kind") == "Kustomization":
                continue
            objs[(doc["kind"], doc["metadata"]["name"])] = doc
    return objs


@pytest.fixture(scope="module")
def objs():
    return k8s_objects()


@pytest.fixture(scope="module")
def deployment(objs):
    return objs[("Deployment", "pfnn-locomotion")]


@pytest.fixture(scope="module")
def server(deployment):
    (container,) = [c for c in deployment["spec"]["template"]["spec"]["containers"] if c["name"] == "server"]
    return container


def cpu(q) -> float:
    q = str(q)
    return float(q[:-1]) / 1000 if q.endswith("m") else float(q)


def mem(q) -> float:
    units = {"Ki": 2**10, "Mi": 2**20, "Gi": 2**30, "K": 1e3, "M": 1e6, "G": 1e9}
    m = re.fullmatch(r"([0-9.]+)([A-Za-z]*)", str(q))
    return float(m.group(1)) * units.get(m.group(2), 1)


def flag_values(args: list[str]) -> dict[str, str | bool]:
    out: dict[str, str | bool] = {}
    it = iter(args)
    for a in it:
        if a.startswith("--"):
            if "=" in a:
                k, v = a.split("=", 1)
                out[k] = v
            else:
                out[a] = True
    return out


# --- Kubernetes --------------------------------------------------------------------------------------------


def test_kustomization_lists_every_manifest():
    kust = yaml.safe_load((K8S / "kustomization.yaml").read_text())
    listed = set(kust["resources"])
    # the crowd Job is applied on its own, per crowd (deploy/README.md "Offline crowd jobs")
    on_disk = {p.name for p in K8S.glob("*.yaml")} - {"kustomization.yaml", "secrets.example.yaml", "crowd-job.yaml"}
    assert listed == on_disk
    assert kust["namespace"] == "pfnn"


def test_deployment_security_context(deployment, server):
    pod = deployment["spec"]["template"]["spec"]
    psc = pod["securityContext"]
    assert psc["runAsNonRoot"] is True
    assert psc["runAsUser"] == IMAGE_UID and psc["runAsGroup"] == IMAGE_UID and psc["fsGroup"] == IMAGE_UID
    assert psc["seccompProfile"]["type"] == "RuntimeDefault"
    assert pod["automountServiceAccountToken"] is False
    for c in pod["containers"] + pod.get("initContainers", []):
        sc = c["securityContext"]
        assert sc["allowPrivilegeEscalation"] is False
        assert sc["readOnlyRootFilesystem"] is True
        assert sc["capabilities"]["drop"] == ["ALL"]
        assert "add" not in sc["capabilities"]
        assert not sc.get("privileged", False)


def test_deployment_resources(server):
    res = server["resources"]
    for kind in ("cpu", "memory"):
        assert kind in res["requests"] and kind in res["limits"], kind
    assert cpu(res["limits"]["cpu"]) >= cpu(res["requests"]["cpu"]) >= 1
    assert mem(res["limits"]["memory"]) >= mem(res["requests"]["memory"]) >= 512 * 2**20
    # --max-concurrent jobs each need a core's worth of onnxruntime at most twice over
    assert int(flag_values(server["args"])["--max-concurrent"]) <= 2 * cpu(res["limits"]["cpu"])
    # onnxruntime sizes its thread pool from PFNN_THREADS, else the node's cores: pin it to the limit
    env = {e["name"]: e["value"] for e in server["env"]}
    assert int(env["PFNN_THREADS"]) == int(cpu(res["limits"]["cpu"]))


def test_probes_are_native_grpc_on_the_health_port(server):
    ports = {p["name"]: p["containerPort"] for p in server["ports"]}
    flags = flag_values(server["args"])
    assert int(flags["--health-port"]) == ports["health"]
    assert int(flags["--port"]) == ports["grpc"]
    for probe in ("startupProbe", "readinessProbe", "livenessProbe"):
        p = server[probe]
        assert set(p) & {"grpc", "exec", "httpGet", "tcpSocket"} == {"grpc"}, probe
        assert p["grpc"]["port"] == ports["health"], probe
        assert p["timeoutSeconds"] < p["periodSeconds"], probe
    # the first start exports the ONNX models: the startup probe allows minutes, liveness does not kill it
    startup = server["startupProbe"]
    assert startup["periodSeconds"] * startup["failureThreshold"] >= 180


def test_serving_port_is_tls_and_token_from_the_mounted_secret(deployment, server):
    flags = flag_values(server["args"])
    assert server["args"][0] == "serve"
    assert flags["--host"] == "0.0.0.0"
    # --insecure is there for the metrics listener alone: the serving port has TLS and the token
    assert "--insecure" not in flags or (flags["--metrics-host"] == "0.0.0.0" and "--tls-cert" in flags)
    mounts = {m["name"]: m for m in server["volumeMounts"]}
    secret_dir = mounts["secrets"]["mountPath"]
    assert mounts["secrets"]["readOnly"] is True
    for flag, key in (("--tls-cert", "tls.crt"), ("--tls-key", "tls.key"), ("--token-file", "token")):
        assert flags[flag] == f"{secret_dir}/{key}"
    vols = {v["name"]: v for v in deployment["spec"]["template"]["spec"]["volumes"]}
    paths = {i["path"] for s in vols["secrets"]["projected"]["sources"] for i in s["secret"]["items"]}
    assert paths == {"tls.crt", "tls.key", "token"}


def test_volumes_weights_read_only_cache_and_tmp_writable(deployment, server):
    mounts = {m["mountPath"]: m for m in server["volumeMounts"]}
    env = {e["name"]: e["value"] for e in server["env"]}
    assert mounts[env["PFNN_WEIGHTS"]]["readOnly"] is True
    vols = {v["name"]: v for v in deployment["spec"]["template"]["spec"]["volumes"]}
    assert vols[mounts[env["PFNN_WEIGHTS"]]["name"]]["persistentVolumeClaim"]["readOnly"] is True
    for writable in (env["PFNN_CACHE"], "/tmp"):
        m = mounts[writable]
        assert not m.get("readOnly", False)
        assert "emptyDir" in vols[m["name"]] and vols[m["name"]]["emptyDir"].get("sizeLimit")


def test_rollout_and_graceful_termination(deployment, server):
    spec = deployment["spec"]
    assert spec["strategy"]["rollingUpdate"]["maxUnavailable"] == 0
    pod = spec["template"]["spec"]
    drain = float(flag_values(server["args"]).get("--drain-seconds", 30))
    pre_stop = int(server["lifecycle"]["preStop"]["exec"]["command"][-1])
    assert pod["terminationGracePeriodSeconds"] > drain + pre_stop


def test_services_hpa_pdb_select_the_deployment(objs, deployment, server):
    labels = deployment["spec"]["template"]["metadata"]["labels"]
    assert deployment["spec"]["selector"]["matchLabels"].items() <= labels.items()
    port_names = {p["name"] for p in server["ports"]}
    svc = objs[("Service", "pfnn-locomotion")]
    headless = objs[("Service", "pfnn-locomotion-headless")]
    assert headless["spec"]["clusterIP"] == "None"
    for s in (svc, headless):
        assert s["spec"]["selector"].items() <= labels.items()
        for p in s["spec"]["ports"]:
            assert p["targetPort"] in port_names and p["appProtocol"] == "grpc"
    hpa = objs[("HorizontalPodAutoscaler", "pfnn-locomotion")]
    assert hpa["spec"]["scaleTargetRef"] == {"apiVersion": "apps/v1", "kind": "Deployment", "name": "pfnn-locomotion"}
    assert 2 <= hpa["spec"]["minReplicas"] < hpa["spec"]["maxReplicas"]
    pdb = objs[("PodDisruptionBudget", "pfnn-locomotion")]
    assert pdb["spec"]["selector"]["matchLabels"].items() <= labels.items()
    assert pdb["spec"]["maxUnavailable"] < hpa["spec"]["minReplicas"]


def test_deployment_args_are_accepted_by_the_real_serve_command(server):
    import argparse

    if importlib.util.find_spec("pfnn_locomotion") is None:
        pytest.skip("the pfnn_locomotion package is not installed")
    from pfnn_locomotion.server import main as server_mod

    parser = argparse.ArgumentParser(exit_on_error=False)
    server_mod.add_arguments(parser)
    try:
        args = parser.parse_args(server["args"][1:])
    except (argparse.ArgumentError, SystemExit) as exc:
        pytest.fail(
            f"deploy/k8s/deployment.yaml passes serve options it does not accept: {exc}. Fix the "
            "manifest, or (for --health-port) add the plaintext health-only listener to serve"
        )
    assert args.host == "0.0.0.0" and args.tls_cert and args.token_file


def test_manifests_validate_against_the_kubernetes_schemas():
    kv = pytest.importorskip("kubernetes_validate")
    version = kv.latest_version() if hasattr(kv, "latest_version") else "1.30.0"
    for path in sorted(K8S.rglob("*.yaml")):
        for doc in load_all(path):
            if doc.get("kind") == "Kustomization":
                continue
            try:
                kv.validate(doc, version, strict=True)
            except kv.ValidationError as exc:
                pytest.fail(f"{path.relative_to(ROOT)}: {doc['kind']}/{doc['metadata']['name']}: {exc}")


# --- compose -----------------------------------------------------------------------------------------------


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
