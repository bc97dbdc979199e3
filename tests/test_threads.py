"""The default thread count follows the CPUs the process may use (affinity, cgroup v1/v2 quota), at least 1;
PFNN_THREADS overrides it; sessions never spin. Never timing."""

from __future__ import annotations

import os

import pytest

from pfnn_locomotion.engine import network, threads


def _cgroup(tmp_path, monkeypatch, files: dict[str, str], proc: str = "0::/\n"):
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    real_read = threads.Path.read_text

    def read_text(self, *a, **k):
        return proc if str(self) == "/proc/self/cgroup" else real_read(self, *a, **k)

    monkeypatch.setattr(threads.Path, "read_text", read_text)
    return tmp_path


def test_cgroup_v2_quota_in_the_process_cgroup(tmp_path, monkeypatch):
    root = _cgroup(tmp_path, monkeypatch, {"pod/a/cpu.max": "150000 100000\n"}, "0::/pod/a\n")
    assert threads.quota_cpus(root) == 1.5


def test_cgroup_v2_unlimited_and_missing(tmp_path, monkeypatch):
    assert threads.quota_cpus(_cgroup(tmp_path, monkeypatch, {"cpu.max": "max 100000\n"})) is None
    assert threads.quota_cpus(tmp_path / "nothing") is None


def test_cgroup_v1_quota(tmp_path, monkeypatch):
    files = {"cpu/cpu.cfs_quota_us": "50000\n", "cpu/cpu.cfs_period_us": "100000\n"}
    root = _cgroup(tmp_path, monkeypatch, files, "4:memory:/x\n1:cpu,cpuacct:/\n")
    assert threads.quota_cpus(root) == 0.5
    files = {"cpu/cpu.cfs_quota_us": "-1\n", "cpu/cpu.cfs_period_us": "100000\n"}
    assert threads.quota_cpus(_cgroup(tmp_path, monkeypatch, files, "1:cpu:/\n")) is None


@pytest.mark.parametrize(("affinity", "quota", "expected"), [(4, None, 4), (4, 1.5, 2), (4, 0.2, 1), (1, 8.0, 1)])
def test_usable_cpus_is_affinity_capped_by_quota(monkeypatch, affinity, quota, expected):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(affinity)))
    monkeypatch.setattr(threads, "quota_cpus", lambda root=None: quota)
    assert threads.usable_cpus() == expected


def test_default_threads(monkeypatch):
    monkeypatch.delenv("PFNN_THREADS", raising=False)
    monkeypatch.setattr(threads, "usable_cpus", lambda: 16)
    assert threads.default_threads() == threads.MAX_DEFAULT_THREADS
    monkeypatch.setattr(threads, "usable_cpus", lambda: 1)
    assert threads.default_threads() == 1
    monkeypatch.setenv("PFNN_THREADS", "3")
    assert threads.default_threads() == 3
    monkeypatch.setenv("PFNN_THREADS", "0")
    assert threads.default_threads() == 1


def test_sessions_do_not_spin():
    so = threads.session_options(2)
    assert so.intra_op_num_threads == 2 and so.inter_op_num_threads == 1
    assert so.get_session_config_entry("session.intra_op.allow_spinning") == "0"
    assert so.get_session_config_entry("session.inter_op.allow_spinning") == "0"
    assert threads.session_options(0).intra_op_num_threads == 1


def test_network_takes_the_thread_count(weights_dir):
    net = network.Network(weights_dir, modes=("cubic",), threads=1, precision="fp32")
    assert net.threads == 1
