"""The Kubernetes manifests: security, resources, probes, TLS and token, volumes, rollout, schema
validation, and the serve options they pass (the container itself: tests/test_container.py)."""

from __future__ import annotations

import importlib.util
import re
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
