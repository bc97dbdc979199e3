"""A real `pfnn-locomotion serve` process on a free loopback port, for integration tests and benchmarks.

    from tests.server_fixtures import running_server      # session fixture: one server for the whole run

    def test_something(running_server):
        client = running_server.client()                   # pfnn_locomotion.client.LocomotionClient
        ...

`ServerProcess(*serve_args)` starts another one with its own options (TLS, token, limits) for tests that
need them; use it as a context manager. The server logs one JSON object per line; `log_events()` reads
them and `metrics()` scrapes its Prometheus endpoint.
"""

from __future__ import annotations

import atexit
import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SERVICE_DIR = ROOT / "service"
SHARED_WEIGHTS = ROOT.parent / "shared" / "pfnn"
START_TIMEOUT_S = float(os.environ.get("PFNN_TEST_SERVER_START_S", "600"))  # first run exports ONNX


def server_env(extra: dict | None = None) -> dict:
    """The environment of a server process: the caller's, with the source tree importable and the shared
    weights used when no PFNN_WEIGHTS is set."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(SERVICE_DIR), env.get("PYTHONPATH")) if p)
    if not env.get("PFNN_WEIGHTS") and SHARED_WEIGHTS.is_dir():
        env["PFNN_WEIGHTS"] = str(SHARED_WEIGHTS)
    env.update(extra or {})
    return env


def serve_command() -> list[str]:
    """argv that starts `pfnn-locomotion serve` from this source tree (add the serve options)."""
    return [sys.executable, "-m", "pfnn_locomotion", "serve"]


class ServerProcess:
    """`python -m pfnn_locomotion serve --host 127.0.0.1 --port 0 --metrics-port 0 *serve_args`.

    token / tls_ca: what `client()` passes (the server gets them through serve_args or env)."""

    def __init__(
        self,
        *serve_args: str,
        token: str | None = None,
        tls_ca: str | None = None,
        env: dict | None = None,
        wait: bool = True,
    ):
        self.serve_args = list(serve_args)
        self.token, self.tls_ca = token, tls_ca
        # kept open for the server's life, closed (and deleted) in stop()
        self._log = tempfile.NamedTemporaryFile("w+", prefix="pfnn-serve-", suffix=".log", delete=False)  # noqa: SIM115
        self.log_path = Path(self._log.name)
        cmd = [*serve_command(), "--host", "127.0.0.1", "--port", "0", "--metrics-port", "0", *self.serve_args]
        self.proc = subprocess.Popen(
            cmd,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=server_env(env),
            cwd=str(ROOT),
        )
        self.port = self.metrics_port = self.health_port = None
        if wait:
            self.wait_until_serving()

    # --- lifecycle ----------------------------------------------------------------------------------------
    @property
    def host(self) -> str:
        """The address it listens on (the last --host given wins, as in argparse)."""
        hosts = [a for i, a in enumerate(self.serve_args) if i and self.serve_args[i - 1] == "--host"]
        return hosts[-1] if hosts else "127.0.0.1"

    @property
    def target(self) -> str:
        return f"{self.host}:{self.port}"

    def wait_listening(self, timeout: float = 60.0) -> None:
        give_up = time.monotonic() + timeout
        while self.port is None:
            for event in self.log_events("listening"):
                self.port, self.metrics_port = event["port"], event["metrics_port"]
                self.health_port = event.get("health_port")
            if self.port is None:
                self._check_alive()
                if time.monotonic() > give_up:
                    raise RuntimeError(f"server did not listen within {timeout} s:\n{self.log_text()}")
                time.sleep(0.05)

    def wait_until_serving(self, timeout: float = START_TIMEOUT_S) -> None:
        """Block until grpc.health.v1 answers SERVING (the engine is loaded and warm)."""
        self.wait_listening()
        give_up = time.monotonic() + timeout
        while not self.log_events("serving"):
            self._check_alive()
            if time.monotonic() > give_up:
                raise RuntimeError(f"server not SERVING within {timeout} s:\n{self.log_text()}")
            time.sleep(0.1)
        with self.client(retries=0) as client:
            client.wait_until_serving(timeout=30)

    def _check_alive(self) -> None:
        if self.proc.poll() is not None:
            raise RuntimeError(f"server exited with {self.proc.returncode}:\n{self.log_text()}")

    def terminate(self, timeout: float = 60.0) -> int:
        """SIGTERM, then the exit code (the server drains first)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise

    def stop(self) -> None:
        if self.proc.poll() is None:
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.terminate(30)
        self._log.close()
        self.log_path.unlink(missing_ok=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()

    # --- talking to it ------------------------------------------------------------------------------------
    def client(self, **kw):
        from pfnn_locomotion.client import LocomotionClient

        kw.setdefault("token", self.token)
        kw.setdefault("tls", self.tls_ca)
        if kw["tls"]:
            kw.setdefault("server_name", "localhost")
        return LocomotionClient(self.target, **kw)

    def log_text(self) -> str:
        return self.log_path.read_text(errors="replace")

    def log_events(self, event: str | None = None) -> list[dict]:
        out = []
        for line in self.log_text().splitlines():
            try:
                record = json.loads(line)
            except ValueError:
                continue
            if isinstance(record, dict) and (event is None or record.get("event") == event):
                out.append(record)
        return out

    def metrics_text(self) -> str:
        with urllib.request.urlopen(f"http://127.0.0.1:{self.metrics_port}/metrics", timeout=5) as reply:
            return reply.read().decode()

    def metrics(self) -> dict[str, float]:
        """Samples by their exposition name with labels, e.g. 'pfnn_errors_total{code="NOT_FOUND",method="Animate"}'."""
        out = {}
        for line in self.metrics_text().splitlines():
            if line and not line.startswith("#"):
                name, _, value = line.rpartition(" ")
                out[name] = float(value)
        return out

    def metric(self, name: str, **labels) -> float:
        """One sample's value (0 when absent); labels in any order."""
        want = {f'{k}="{v}"' for k, v in labels.items()}
        for key, value in self.metrics().items():
            base, _, rest = key.partition("{")
            if base == name and want == set(filter(None, rest.rstrip("}").split(","))):
                return value
        return 0.0

    def rss_mb(self) -> float:
        for line in Path(f"/proc/{self.proc.pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
        return 0.0


_SHARED: list[ServerProcess] = []


def shared_server() -> ServerProcess:
    """The one default-configured server of this test process (started on first use, stopped at exit)."""
    if not _SHARED or _SHARED[0].proc.poll() is not None:
        _SHARED[:] = [ServerProcess()]
        atexit.register(_SHARED[0].stop)
    return _SHARED[0]


@pytest.fixture(scope="session")
def running_server() -> ServerProcess:
    """A default `serve` on 127.0.0.1 (no TLS, no token), SERVING; shared by every test of the run."""
    return shared_server()


def walk_request(
    length_cm: float = 150.0, characters: int = 1, mode: int = 1, settle_seconds: float = 0.2, terrain=None
):
    """A valid AnimateRequest: `characters` side by side walking `length_cm` along +Z (mode: a PhaseMode)."""
    from pfnn_locomotion.proto import locomotion_pb2 as pb

    request = pb.AnimateRequest(
        characters=[
            pb.CharacterRequest(
                id=f"c{i}",
                path_xz_cm=[100.0 * i, 0.0, 100.0 * i, length_cm],
                # protoc's .pyi types enum fields as the enum class; protobuf takes its int values
                options=pb.CharacterOptions(mode=mode, settle_seconds=settle_seconds),  # type: ignore[arg-type]
            )
            for i in range(characters)
        ]
    )
    if terrain is not None:
        request.terrain.CopyFrom(terrain)
    return request


# A loopback address that the token-transport tests treat as another machine: the client's rule (no token
# in clear off loopback) is exercised end to end while no traffic leaves the loopback range.
STAND_IN_REMOTE_HOST = "127.0.0.2"


def treat_as_remote(monkeypatch, host: str = STAND_IN_REMOTE_HOST) -> None:
    """Make every loaded copy of `pfnn_locomotion.client.transport` (the DCCs vendor their own) see `host`
    as another machine."""
    for name, module in list(sys.modules.items()):
        if name.endswith("pfnn_locomotion.client.transport") and hasattr(module, "is_loopback"):
            real = module.is_loopback

            def stand_in(target: str, real=real, module=module) -> bool:
                return False if module.target_host(target) == host else real(target)

            monkeypatch.setattr(module, "is_loopback", stand_in)


def cli_treating_as_remote(*args: str, host: str = STAND_IN_REMOTE_HOST) -> list[str]:
    """A `pfnn-locomotion` command line (for subprocess) whose client sees `host` as another machine."""
    code = (
        "import sys; from pfnn_locomotion.client import transport as t; real = t.is_loopback; "
        f"t.is_loopback = lambda target: False if t.target_host(target) == {host!r} else real(target); "
        "from pfnn_locomotion.cli import main; sys.exit(main(sys.argv[1:]))"
    )
    return [sys.executable, "-c", code, *args]
