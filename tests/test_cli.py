"""The command line as a user runs it (a real subprocess), the generated stubs, and weights fetching."""

from __future__ import annotations

import functools
import http.server
import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from server_fixtures import running_server  # noqa: F401  (the session's real server)

ROOT = Path(__file__).resolve().parent.parent


def cli(*args, env=None, cwd=None):
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join([str(ROOT / "service"), e.get("PYTHONPATH", "")])
    e.update(env or {})
    return subprocess.run(
        [sys.executable, "-m", "pfnn_locomotion", *args], capture_output=True, text=True, env=e, cwd=cwd, timeout=600
    )


def test_demo_writes_files_a_person_can_open(tmp_path, weights_dir):
    out = tmp_path / "demo"
    r = cli("demo", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "heightfield" in r.stdout  # the rough heightmap was found and used
    for name in ("demo.bvh", "demo.json", "demo.png", "demo.gif", "demo.glb", "demo.usda", "demo_request.json"):
        assert (out / name).stat().st_size > 1000
    from PIL import Image

    assert Image.open(out / "demo.png").size == (1200, 900)
    assert "demo.gif (" in r.stdout and "every 2 of 60 fps, plays at 30 fps" in r.stdout
    from pfnn_locomotion.io.bvh import read_bvh

    names, parents, offsets, fps, root, rot = read_bvh(out / "demo.bvh")
    assert len(names) == 31 and fps == 60 and len(root) > 600
    resp = json.loads((out / "demo.json").read_text())
    assert resp["characters"][0]["frame_count"] == len(root)


def test_animate_a_json_request_and_round_trip_bvh(tmp_path, weights_dir):
    req = {
        "characters": [
            {
                "id": "hero",
                "path_xz_cm": [0, 0, 0, 300, 200, 300],
                "segments": [{"gait": "GAIT_WALK", "start_cm": 0, "end_cm": 500}],
                "options": {"output_fps": 30},
            }
        ]
    }
    (tmp_path / "req.json").write_text(json.dumps(req))
    r = cli("animate", str(tmp_path / "req.json"), "--out", str(tmp_path / "a.bvh"), "--json", str(tmp_path / "a.json"))
    assert r.returncode == 0, r.stderr
    from pfnn_locomotion.engine import skeleton as S
    from pfnn_locomotion.io.bvh import read_bvh

    names, parents, offsets, fps, root, rot = read_bvh(tmp_path / "a.bvh")
    assert fps == 30
    resp = json.loads((tmp_path / "a.json").read_text())["characters"][0]
    joints = np.array(resp["joint_positions_cm"]).reshape(-1, 31, 3)
    _, pos = S.forward_kinematics(S.default_skeleton(), root, rot, offsets)
    assert np.abs(pos - joints).max() < 0.05


def test_cycle_writes_a_loop_and_reports_its_seam(tmp_path, weights_dir):
    outs = ["--out", str(tmp_path / "jog.glb"), "--out", str(tmp_path / "jog.bvh")]
    r = cli("cycle", "--gait", "jog", "--fps", "30", *outs)
    assert r.returncode == 0, r.stderr
    ratio = float(r.stdout.split("(ratio ")[1].split(")")[0])
    assert ratio <= 1.5 and "in place" in r.stdout
    assert (tmp_path / "jog.glb").stat().st_size > 1000 and (tmp_path / "jog.bvh").stat().st_size > 1000


def test_an_unknown_output_suffix_is_refused_before_animating(tmp_path, weights_dir):
    r = cli("cycle", "--out", str(tmp_path / "walk.fbx"))
    assert r.returncode == 2 and "OUT" in r.stderr and ".glb" in r.stderr and "Traceback" not in r.stderr


def test_bad_request_is_one_clear_line_not_a_traceback(tmp_path, weights_dir):
    (tmp_path / "bad.json").write_text(json.dumps({"characters": [{"path_xz_cm": [0, 0]}]}))
    r = cli("animate", str(tmp_path / "bad.json"), "--out", str(tmp_path / "x.bvh"))
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert "characters[0].path_xz_cm: needs at least 2 distinct points, got 1" in r.stderr
    (tmp_path / "garbage.json").write_text("{not json")
    r = cli("animate", str(tmp_path / "garbage.json"))
    assert r.returncode == 2 and "Traceback" not in r.stderr and "AnimateRequest" in r.stderr


def test_missing_weights_say_where_and_how(tmp_path):
    (tmp_path / "x.json").write_text(json.dumps({"characters": [{"path_xz_cm": [0, 0, 0, 100]}]}))
    r = cli(
        "animate",
        "x.json",
        env={"PFNN_WEIGHTS": str(tmp_path / "none"), "PFNN_CACHE": str(tmp_path / "c")},
        cwd=tmp_path,
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "weights link" in r.stderr and "PFNN_WEIGHTS" in r.stderr


def test_export_onnx_writes_every_model(tmp_path, weights_dir):
    r = cli("export-onnx", "--out", str(tmp_path / "onnx"))
    assert r.returncode == 0, r.stderr
    assert len(list((tmp_path / "onnx").glob("*.onnx"))) == 61
    meta = json.loads((tmp_path / "onnx" / "export.json").read_text())
    assert meta["opset"] == 17 and meta["control_point_reconstruction_error"] < 1e-5


def test_weights_fetch_from_a_mirror_and_link(tmp_path, data_root):
    """`fetch` against a loopback HTTP mirror laid out like the upstream repository, then verify."""
    mirror = tmp_path / "mirror"
    for sub, src in (
        ("demo/network", data_root / "network"),
        ("data/heightmaps", data_root / "heightmaps"),
        ("data/animations", data_root / "animations"),
    ):
        (mirror / sub).parent.mkdir(parents=True, exist_ok=True)
        (mirror / sub).symlink_to(src)
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(mirror))
    handler.log_message = lambda *a, **k: None
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    try:
        cache = tmp_path / "cache"
        r = cli(
            "weights",
            "fetch",
            "--base-url",
            f"http://127.0.0.1:{httpd.server_port}",
            env={"PFNN_CACHE": str(cache), "PFNN_WEIGHTS": ""},
        )
        assert r.returncode == 0, r.stderr
        assert (cache / "data" / "network" / "pfnn" / "W2_049.bin").is_file()
        r = cli("weights", "verify", env={"PFNN_CACHE": str(cache), "PFNN_WEIGHTS": ""})
        assert r.returncode == 0 and "0 missing, 0 mismatched" in r.stdout
    finally:
        httpd.shutdown()
    r = cli("weights", "link", str(data_root), env={"PFNN_CACHE": str(tmp_path / "c2"), "PFNN_WEIGHTS": ""})
    assert r.returncode == 0 and (tmp_path / "c2" / "data").is_symlink()


def test_generated_stubs_are_fresh():
    pytest.importorskip("grpc_tools")
    r = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "gen_proto.py"), "--check"], capture_output=True, text=True
    )
    assert r.returncode == 0, r.stdout + r.stderr


def test_animate_through_a_running_server_matches_in_process(tmp_path, running_server):
    req = {
        "characters": [
            {
                "id": "remote",
                "path_xz_cm": [0, 0, 0, 250],
                "segments": [{"gait": "GAIT_WALK", "start_cm": 0, "end_cm": 250}],
            }
        ]
    }
    (tmp_path / "req.json").write_text(json.dumps(req))
    r = cli(
        "animate",
        str(tmp_path / "req.json"),
        "--json",
        str(tmp_path / "remote.json"),
        "--server",
        running_server.target,
    )
    assert r.returncode == 0, r.stderr
    r = cli("animate", str(tmp_path / "req.json"), "--json", str(tmp_path / "local.json"))
    assert r.returncode == 0, r.stderr
    remote = json.loads((tmp_path / "remote.json").read_text())["characters"]
    local = json.loads((tmp_path / "local.json").read_text())["characters"]
    assert remote == local


def test_unreachable_server_is_one_clear_line(tmp_path):
    (tmp_path / "req.json").write_text(json.dumps({"characters": [{"path_xz_cm": [0, 0, 0, 100]}]}))
    r = cli("animate", str(tmp_path / "req.json"), "--server", "127.0.0.1:9")
    assert r.returncode == 1 and "Traceback" not in r.stderr and "127.0.0.1:9" in r.stderr
