"""Prometheus metrics and the one structured JSON log line per call.

Metrics live in their own registry and are served over HTTP on `--metrics-port` (loopback by default):
requests and errors by method and status code, latency, character-frames generated, jobs running and
queued, cancelled calls.
"""

from __future__ import annotations

import json
import sys
import threading
import time

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, start_http_server

LATENCY_BUCKETS = (0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60, 120, 300)


class Metrics:
    def __init__(self, jobs):
        self.registry = CollectorRegistry()
        r = self.registry
        self.requests = Counter("pfnn_requests", "RPCs finished, by method", ["method"], registry=r)
        self.errors = Counter(
            "pfnn_errors", "RPCs finished with a non-OK status, by method and code", ["method", "code"], registry=r
        )
        self.latency = Histogram(
            "pfnn_request_seconds", "RPC wall time, by method", ["method"], buckets=LATENCY_BUCKETS, registry=r
        )
        self.character_frames = Counter("pfnn_character_frames", "character-frames generated (60 fps)", registry=r)
        self.cancelled = Counter(
            "pfnn_cancelled",
            "calls whose generation stopped because the client cancelled or the deadline passed",
            registry=r,
        )
        self.rejected = Counter("pfnn_rejected", "calls refused because the job queue was full", registry=r)
        self.terrain_uploads = Counter("pfnn_terrain_uploads", "PutTerrain calls that stored a new terrain", registry=r)
        self.write_timeouts = Counter(
            "pfnn_stream_write_timeouts", "streams cancelled because their client stopped reading", registry=r
        )
        self.memory_reserved = Gauge("pfnn_memory_reserved_bytes", "memory budget held by running jobs", registry=r)
        queue = Gauge("pfnn_queue_depth", "calls waiting for a job slot", registry=r)
        queue.set_function(lambda: jobs.queued)
        running = Gauge("pfnn_jobs_running", "jobs generating now", registry=r)
        running.set_function(lambda: jobs.running)
        self._http = None

    def serve(self, port: int, host: str = "127.0.0.1") -> int:
        """Serve /metrics on host:port (0 picks a free port); returns the bound port."""
        self._http, _thread = start_http_server(port, addr=host, registry=self.registry)
        return self._http.server_address[1]

    def observe(self, method: str, code: str, seconds: float, character_frames: int = 0) -> None:
        self.requests.labels(method).inc()
        if code != "OK":
            self.errors.labels(method, code).inc()
        self.latency.labels(method).observe(seconds)
        if character_frames:
            self.character_frames.inc(character_frames)


_LOG_LOCK = threading.Lock()


def log_event(event: str, **fields) -> None:
    """One JSON object per line on stderr: `{"ts":..., "event":..., ...}`."""
    line = json.dumps({"ts": round(time.time(), 3), "event": event, **fields}, separators=(",", ":"), default=str)
    with _LOG_LOCK:
        sys.stderr.write(line + "\n")
        sys.stderr.flush()
