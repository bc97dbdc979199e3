"""The extension zip: what it holds, and that Blender's installer takes it with its bundled wheels."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import tomllib
import zipfile

import pytest

from .conftest import ROOT


def test_zip_holds_the_addon_and_the_light_package_and_no_pfnn_data(extension_zip):
    names = set(zipfile.ZipFile(extension_zip).namelist())
    manifest = tomllib.loads(zipfile.ZipFile(extension_zip).read("blender_manifest.toml").decode())
    assert manifest["id"] == "pfnn_locomotion" and manifest["type"] == "add-on"
    assert {
        "__init__.py",
        "settings.py",
        "operators.py",
        "workflow.py",
        "scene_read.py",
        "key_plan.py",
        "keys.py",
        "live.py",
        "ui.py",
        "session.py",
        "character.py",
        "demo_mesh.py",
    } <= names
    assert {
        "pfnn_locomotion/client/contract.py",
        "pfnn_locomotion/client/request_build.py",
        "pfnn_locomotion/client/remote.py",
        "pfnn_locomotion/proto/locomotion_pb2.py",
        "pfnn_locomotion/data/skeleton.json",
    } <= names
    assert not [n for n in names if n.endswith((".bin", ".onnx")) or "animate.py" in n or "network.py" in n]


@pytest.mark.slow
def test_the_release_zip_installs_its_grpc_protobuf_and_google_rpc_wheels(tmp_path):
    dist = tmp_path / "dist"
    subprocess.run(
        [sys.executable, str(ROOT / "clients" / "blender" / "build.py"), "--out", str(dist)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    (zip_path,) = dist.glob("pfnn_locomotion-*-*.zip")
    script = textwrap.dedent(f"""
        import os, sys
        os.environ["BLENDER_USER_RESOURCES"] = {str(tmp_path / "user")!r}
        import bpy
        assert bpy.ops.extensions.package_install_files(filepath={str(zip_path)!r}, repo="user_default",
                                                        enable_on_install=True) == {{"FINISHED"}}
        assert "bl_ext.user_default.pfnn_locomotion" in bpy.context.preferences.addons
        site = [r for r, d, f in os.walk({str(tmp_path / "user")!r}) if r.endswith("site-packages")]
        assert any(os.path.isdir(os.path.join(s, "grpc")) for s in site), site
        assert any(os.path.isdir(os.path.join(s, "google", "rpc")) for s in site), site  # rich errors
        print("INSTALLED")
    """)
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert "INSTALLED" in run.stdout, run.stdout + run.stderr
