"""Fixtures for the Blender client tests, run in real Blender (`bpy` from PyPI) in the environment made by
`clients/blender/setup_test_env.sh`; skipped where `bpy` is not importable (the main environment).

The add-on is tested as an artist gets it: `clients/blender/build.py` builds the extension zip and Blender's
own extension installer installs and enables it, in a throw-away user folder. The server is a real
`pfnn-locomotion serve` process (tests/server_fixtures.py), started with the main environment's Python,
named by PFNN_SERVER_PYTHON (the bpy environment has no onnxruntime).
"""

from __future__ import annotations

import importlib
import os
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# Blender reads its user folder once, on import: keep the test run's extensions and preferences out of $HOME.
os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="pfnn-blender-user-"))

bpy = pytest.importorskip("bpy")

if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
if str(ROOT / "service") not in sys.path:
    sys.path.insert(0, str(ROOT / "service"))

from tests import server_fixtures  # noqa: E402

ADDON = "bl_ext.user_default.pfnn_locomotion"
WEIGHTS = Path(os.environ.get("PFNN_WEIGHTS") or ROOT.parent / "shared" / "pfnn")


def _serve_with_main_python():
    """serve_command() with the main environment's interpreter (PFNN_SERVER_PYTHON), not this one."""
    server_python = os.environ.get("PFNN_SERVER_PYTHON")
    base = server_fixtures.serve_command
    if not server_python or getattr(base, "pfnn_blender", False):
        return

    def serve_command():
        return [server_python, *base()[1:]]

    # a marker on the wrapper (mypy does not model attributes set on functions)
    serve_command.pfnn_blender = True  # type: ignore[attr-defined]
    server_fixtures.serve_command = serve_command


_serve_with_main_python()


def installed_module(name: str = ""):
    """A module of the installed extension (`installed_module("keys")`)."""
    return importlib.import_module(ADDON + ("." + name if name else ""))


@pytest.fixture(scope="session")
def extension_zip(tmp_path_factory):
    sys.path.insert(0, str(ROOT / "clients" / "blender"))
    try:
        import build as extension_build
    finally:
        sys.path.pop(0)
    return extension_build.build(tmp_path_factory.mktemp("dist"), wheels=False)


@pytest.fixture(scope="session")
def addon(extension_zip):
    """The extension, installed from its zip by Blender and enabled; the undo system initialised."""
    result = bpy.ops.extensions.package_install_files(
        filepath=str(extension_zip), repo="user_default", enable_on_install=True
    )
    assert result == {"FINISHED"}
    assert ADDON in bpy.context.preferences.addons, "the extension did not enable"
    yield installed_module()


@pytest.fixture
def scene(addon):
    """An empty scene with the add-on enabled (a fresh file per test) and an undo stack to step back in."""
    bpy.ops.wm.read_homefile(use_empty=True)
    assert ADDON in bpy.context.preferences.addons
    bpy.ops.ed.undo_push(message="initialise undo")
    bpy.ops.ed.undo_push(message="empty scene")
    return bpy.context.scene


@pytest.fixture
def prefs(addon):
    p = bpy.context.preferences.addons[ADDON].preferences
    saved = (p.server, p.token, p.mesh_dir, p.use_tls, p.allow_insecure_token)
    p.mesh_dir = str(WEIGHTS / "network") if (WEIGHTS / "network").is_dir() else ""
    yield p
    p.server, p.token, p.mesh_dir, p.use_tls, p.allow_insecure_token = saved


@pytest.fixture(scope="session")
def server():
    """A real pfnn-locomotion server on loopback, SERVING."""
    return server_fixtures.shared_server()


@pytest.fixture
def live(scene, prefs, server):
    """An empty scene whose add-on talks to the test server."""
    prefs.server = server.target
    prefs.token = ""
    return scene
