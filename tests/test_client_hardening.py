"""The client's retry policy and token transport against real servers: NOT_FOUND on the last retry
(an evicted terrain) uploads once more instead of failing with an assertion; a bearer token never goes in
clear to another machine unless the caller says so (library, CLI)."""

from __future__ import annotations

import json
import os
import subprocess
import warnings
from pathlib import Path

import grpc
import pytest

from pfnn_locomotion.client import LocomotionClient, RemoteError
from pfnn_locomotion.client.transport import InsecureTokenError, InsecureTokenWarning, is_loopback, target_host
from pfnn_locomotion.proto import locomotion_pb2 as pb
from server_fixtures import STAND_IN_REMOTE_HOST, ServerProcess, cli_treating_as_remote, treat_as_remote, walk_request

ROOT = Path(__file__).resolve().parent.parent
TOKEN = "hardening-token"


def _ground(height: float) -> pb.Terrain:
    return pb.Terrain(flat=pb.FlatTerrain(height_cm=height))


# --- NOT_FOUND on the last retry ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def one_terrain_server():
    with ServerProcess("--cached-terrains", "1") as server:
        yield server


@pytest.mark.parametrize("retries", [0, 4])
def test_an_evicted_terrain_on_the_last_retry_is_uploaded_again(one_terrain_server, retries):
    with one_terrain_server.client(retries=retries) as client:
        ground = client.terrain_reference(_ground(3.0 + retries))
        client.put_terrain(_ground(-7.0))  # the cache holds one: the first is evicted
        response = client.animate(walk_request(terrain=ground))
    assert response.characters[0].frame_count > 0


def test_a_terrain_this_client_never_uploaded_is_a_clear_remote_error(one_terrain_server):
    with one_terrain_server.client(retries=0) as client, pytest.raises(RemoteError) as err:
        client.animate(walk_request(terrain=pb.Terrain(terrain_id="0" * 64)))
    assert err.value.code == "NOT_FOUND"
    assert "did not upload it" in err.value.details and "send the terrain itself" in err.value.details


class _NotFound(grpc.RpcError):
    def code(self):
        return grpc.StatusCode.NOT_FOUND

    def details(self):
        return "terrain.terrain_id: not in the cache"

    def trailing_metadata(self):
        return ()


def test_not_found_after_the_upload_again_is_final_and_says_why(one_terrain_server):
    """A server that keeps answering NOT_FOUND (cache too small, wrong server): one upload again, then a
    RemoteError naming it, never an AssertionError."""
    with one_terrain_server.client(retries=0) as client:
        ref = client.terrain_reference(_ground(1.0))
        calls = []

        def attempt():
            calls.append(1)
            raise _NotFound()

        with pytest.raises(RemoteError) as err:
            client._call(attempt, walk_request(terrain=ref))
    assert len(calls) == 2
    assert err.value.code == "NOT_FOUND" and "uploaded again" in err.value.details


def test_a_restarted_server_gets_the_terrain_again_with_the_default_retries():
    with ServerProcess() as first:
        client = LocomotionClient(first.target)  # default retries
        ground = client.terrain_reference(_ground(2.0))
        port = first.port
    with ServerProcess("--port", str(port)) as second:  # same address, empty cache
        assert second.port == port
        response = client.animate(walk_request(terrain=ground))
        client.close()
    assert response.characters[0].frame_count > 0


# --- the token transport -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "target, host, loopback",
    [
        ("127.0.0.1:50051", "127.0.0.1", True),
        ("127.3.0.9:1", "127.3.0.9", True),
        ("localhost:50051", "localhost", True),
        ("[::1]:50051", "::1", True),
        ("ipv6:[::1]:50051", "::1", True),
        ("dns:///localhost:50051", "localhost", True),
        ("unix:/tmp/pfnn.sock", "", True),
        ("10.0.0.5:50051", "10.0.0.5", False),
        ("render-farm:50051", "render-farm", False),
        ("dns://8.8.8.8/render-farm:50051", "render-farm", False),
        ("[2001:db8::1]:50051", "2001:db8::1", False),
        ("localhost.evil.example:50051", "localhost.evil.example", False),
    ],
)
def test_loopback_is_read_from_the_target(target, host, loopback):
    assert target_host(target) == host
    assert is_loopback(target) is loopback


def test_a_token_in_clear_to_another_machine_is_refused_with_the_fix():
    with pytest.raises(InsecureTokenError) as err:
        LocomotionClient("192.0.2.1:50051", token=TOKEN)
    message = str(err.value)
    assert "192.0.2.1:50051" in message and "TLS" in message and "allow_insecure_token=True" in message
    assert isinstance(err.value, ValueError)


def test_the_environment_token_is_refused_too(monkeypatch):
    monkeypatch.setenv("PFNN_TOKEN", TOKEN)
    with pytest.raises(InsecureTokenError):
        LocomotionClient("render-farm:50051")


def test_a_token_in_clear_to_this_machine_warns():
    with pytest.warns(InsecureTokenWarning, match="in clear"):
        LocomotionClient("127.0.0.1:50051", token=TOKEN).close()


def test_no_token_or_tls_means_no_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        LocomotionClient("192.0.2.1:50051").close()
        LocomotionClient("192.0.2.1:50051", token=TOKEN, tls=True).close()


@pytest.fixture(scope="module")
def lan_server(tmp_path_factory):
    """A server on the stand-in "other machine" (a loopback address the client is told to treat as remote)."""
    token_file = tmp_path_factory.mktemp("token") / "token"
    token_file.write_text(TOKEN + "\n")
    with ServerProcess("--host", STAND_IN_REMOTE_HOST, "--token-file", str(token_file), token=TOKEN) as server:
        server.lan_target = server.target
        server.token_file = token_file
        yield server


def test_allow_insecure_token_reaches_a_server_on_another_address(lan_server, monkeypatch):
    treat_as_remote(monkeypatch)
    with pytest.warns(InsecureTokenWarning, match=lan_server.lan_target):
        client = LocomotionClient(lan_server.lan_target, token=TOKEN, allow_insecure_token=True, retries=0)
    with client:
        assert client.server_info(timeout=10).version
    with pytest.raises(InsecureTokenError):
        LocomotionClient(lan_server.lan_target, token=TOKEN)


def _cli(*args):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "service"), env.get("PYTHONPATH", "")])
    return subprocess.run(cli_treating_as_remote(*args), capture_output=True, text=True, env=env, timeout=300)


def test_cli_refuses_a_token_in_clear_without_insecure(lan_server, tmp_path):
    from google.protobuf import json_format

    (tmp_path / "req.json").write_text(json_format.MessageToJson(walk_request()))
    remote = ["--server", lan_server.lan_target, "--token-file", str(lan_server.token_file)]
    refused = _cli("animate", str(tmp_path / "req.json"), *remote)
    assert refused.returncode == 2, refused.stderr
    assert "--tls-ca" in refused.stderr and "--insecure" in refused.stderr
    assert "Traceback" not in refused.stderr
    allowed = _cli("animate", str(tmp_path / "req.json"), *remote, "--insecure", "--json", str(tmp_path / "r.json"))
    assert allowed.returncode == 0, allowed.stderr
    assert "in clear" in allowed.stderr  # the warning
    assert json.loads((tmp_path / "r.json").read_text())["characters"][0]["frame_count"] > 0
