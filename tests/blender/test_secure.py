"""The add-on's security defaults against real servers: a token never goes in clear to another machine
unless the preferences allow it (and the report says why it refused), and a server rejection names the
field from the rich status details (google.rpc, a bundled wheel)."""

from __future__ import annotations

import bpy
import pytest

from .conftest import server_fixtures
from .test_live import scene_state, set_up

TOKEN = "blender-secure-token"


def test_a_token_in_clear_to_another_machine_is_refused_and_the_report_says_why(scene, prefs):
    prefs.server, prefs.token, prefs.use_tls, prefs.allow_insecure_token = "192.0.2.1:50051", TOKEN, False, False
    set_up(scene)  # the bundled skeleton: the refused server is not needed to build the rig
    before = scene_state()
    refusal = "Refused to send the token in clear to 192.0.2.1:50051: turn on TLS .* 'Allow token without TLS'"
    with pytest.raises(RuntimeError, match=refusal):
        bpy.ops.pfnn.animate_along_path()
    with pytest.raises(RuntimeError, match=refusal):
        bpy.ops.pfnn.check_server()
    assert scene_state() == before


def test_the_allow_option_defaults_off():
    from .conftest import ADDON

    prefs = bpy.context.preferences.addons[ADDON].preferences
    assert type(prefs).bl_rna.properties["allow_insecure_token"].default is False


def test_allow_token_without_tls_reaches_a_server_on_another_address(scene, prefs, tmp_path, monkeypatch):
    token_file = tmp_path / "token"
    token_file.write_text(TOKEN + "\n")
    args = ("--host", server_fixtures.STAND_IN_REMOTE_HOST, "--token-file", str(token_file))
    with server_fixtures.ServerProcess(*args, token=TOKEN) as lan:
        server_fixtures.treat_as_remote(monkeypatch)  # the add-on's copy too: a loopback address as another machine
        prefs.server, prefs.token, prefs.use_tls = lan.target, TOKEN, False
        set_up(scene)
        prefs.allow_insecure_token = False
        with pytest.raises(RuntimeError, match="Refused to send the token in clear"):
            bpy.ops.pfnn.animate_along_path()
        prefs.allow_insecure_token = True
        assert bpy.ops.pfnn.animate_along_path() == {"FINISHED"}


def test_a_server_rejection_names_the_field_from_the_status_details(scene, prefs):
    """The message's own text starts with the field too; only the BadRequest detail (decoded with the
    google.rpc protos) makes the report say 'rejected path curve' rather than 'rejected the scene'."""
    with server_fixtures.ServerProcess("--max-frames", "120") as small:
        prefs.server, prefs.token = small.target, ""
        set_up(scene, points=((0, 0, 0), (4.0, 0, 0), (8.0, 3.0, 0)))
        before = scene_state()
        with pytest.raises(RuntimeError, match="The server rejected path curve: is .* cm long"):
            bpy.ops.pfnn.animate_along_path()
        assert scene_state() == before
