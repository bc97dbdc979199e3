"""A 300-character crowd sharded over three real servers on loopback (PFNN_THREADS=1 each): the merged
characters are byte-identical to the whole request on one server; a server killed mid-job has its shard
retried elsewhere; the crowd Job's container command, run three times with JOB_COMPLETION_INDEX=0,1,2 as
plain processes, merges into the same result."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from google.protobuf import json_format

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks" / "scenes"))

import crowd_scenes
from pfnn_locomotion.client.crowd import CrowdClient, plan_shards
from pfnn_locomotion.proto import locomotion_pb2 as pb
from tests.server_fixtures import ROOT, ServerProcess, server_env

ONE_THREAD = {"PFNN_THREADS": "1"}  # byte-identity across batch compositions needs one onnxruntime thread
CHARACTERS = 300
PATH_CM = 150.0  # about 130 frames each at 60 fps (walk, 0.2 s settle): the suite stays fast


def characters_bytes(response: pb.AnimateResponse) -> list[bytes]:
    return [r.SerializeToString(deterministic=True) for r in response.characters]


@pytest.fixture(scope="module")
def crowd() -> pb.AnimateRequest:
    return crowd_scenes.crowd_groups(CHARACTERS, PATH_CM, group=5)


@pytest.fixture(scope="module")
def servers():
    procs = [ServerProcess("--max-characters", "400", env=ONE_THREAD, wait=False) for _ in range(3)]
    try:
        for p in procs:
            p.wait_until_serving()
        yield procs
    finally:
        for p in procs:
            p.stop()


@pytest.fixture(scope="module")
def single(servers, crowd) -> pb.AnimateResponse:
    """The whole request on one server (it allows 400 characters per request)."""
    with servers[0].client(timeout=600) as client:
        return client.animate(crowd)


def test_sharded_over_three_servers_is_byte_identical_to_one(servers, crowd, single):
    seen = []
    with CrowdClient([s.target for s in servers], timeout=600) as client:
        merged = client.animate(crowd, progress=seen.append)
        used = {target for _, target, status in client.log if status == "ok"}
    assert [r.id for r in merged.characters] == [c.id for c in crowd.characters]
    assert characters_bytes(merged) == characters_bytes(single)
    assert used == {s.target for s in servers}
    assert seen and seen[-1].characters_done == CHARACTERS == seen[-1].characters_total


def test_a_server_killed_mid_job_has_its_shard_retried(servers, crowd, single):
    victim = servers[2]
    shards = plan_shards(crowd, 6)
    started = threading.Event()

    def kill_when_busy():
        started.wait(60)
        time.sleep(0.3)
        victim.proc.kill()

    killer = threading.Thread(target=kill_when_busy, daemon=True)
    killer.start()
    with CrowdClient([s.target for s in servers], timeout=600) as client:
        merged = client.animate(crowd, progress=lambda p: started.set(), shards=shards)
        log = list(client.log)
    killer.join()
    assert victim.proc.poll() is not None
    assert characters_bytes(merged) == characters_bytes(single)
    failed = [shard for shard, target, status in log if target == victim.target and status != "ok"]
    assert failed, log  # the victim lost a shard...
    assert all(any(s == shard and st == "ok" for s, _, st in log) for shard in failed)  # ...done elsewhere


def job_container():
    """The crowd Job (deploy/k8s/crowd-job.yaml) and its container."""
    import yaml

    docs = [d for d in yaml.safe_load_all((ROOT / "deploy" / "k8s" / "crowd-job.yaml").read_text()) if d]
    (job,) = [d for d in docs if d["kind"] == "Job"]
    (container,) = job["spec"]["template"]["spec"]["containers"]
    return job, container


def test_the_crowd_job_command_per_index_merges_into_the_same_result(tmp_path, crowd, single):
    job, container = job_container()
    request = tmp_path / "crowd.json"
    request.write_text(json_format.MessageToJson(crowd))
    out = tmp_path / "out"
    mounts = {"/crowd/in/request.json": str(request), "/crowd/out": str(out)}  # the volumes, here
    cmd = [sys.executable, "-m", "pfnn_locomotion", *(mounts.get(a, a) for a in container["args"])]
    env_of_job = {e["name"]: e["value"] for e in container["env"] if e["name"] == "PFNN_THREADS"}
    for index in range(job["spec"]["completions"]):  # as the Indexed Job's pods would, one after another
        env = server_env({**env_of_job, "JOB_COMPLETION_INDEX": str(index)})
        subprocess.run(cmd, env=env, cwd=str(ROOT), check=True, timeout=600)
    merged_json = tmp_path / "merged.json"
    subprocess.run(
        [sys.executable, "-m", "pfnn_locomotion", "crowd", "merge", str(request), str(out), "--shards", "3",
         "--json", str(merged_json), "--out", str(tmp_path / "crowd.bvh")],
        env=server_env(ONE_THREAD), cwd=str(ROOT), check=True, timeout=600,
    )  # fmt: skip
    merged = json_format.Parse(merged_json.read_text(), pb.AnimateResponse())
    assert characters_bytes(merged) == characters_bytes(single)
    assert len(list(tmp_path.glob("crowd*.bvh"))) == CHARACTERS
    assert os.path.getsize(out / "shard-0000.pb") > 0


def test_the_crowd_job_manifest():
    job, container = job_container()
    spec = job["spec"]
    args = container["args"]
    assert spec["completionMode"] == "Indexed" and spec["completions"] == int(args[args.index("--shards") + 1])
    assert spec["backoffLimitPerIndex"] >= 1 and spec["template"]["spec"]["restartPolicy"] == "Never"
    assert {e["name"]: e["value"] for e in container["env"]}["PFNN_THREADS"] == "1"
    assert container["securityContext"]["readOnlyRootFilesystem"] is True
    from pfnn_locomotion.cli import build_parser

    parsed = build_parser().parse_args(args)  # the container's args are the real CLI's
    assert parsed.crowd_command == "run" and parsed.out_dir == "/crowd/out"
