"""The Maya client's security defaults (recorder of the Maya API, real servers): a token never goes in clear
to another machine unless the window's 'Allow token without TLS' is ticked (off by default), and the
installer asks for the google.rpc protos that carry the field of a rejection."""

from __future__ import annotations

import copy
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
for p in (ROOT / "clients" / "maya", ROOT / "tests" / "maya_fake", ROOT / "tests", ROOT / "service"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from maya import cmds  # noqa: E402  (the recorder)

from maya_fake.scene import SCENE  # noqa: E402
from pfnn_maya import ui, workflow  # noqa: E402
from pfnn_maya.errors import UserError  # noqa: E402
from pfnn_maya.settings import Settings  # noqa: E402
from server_fixtures import STAND_IN_REMOTE_HOST, ServerProcess, treat_as_remote  # noqa: E402

TOKEN = "maya-secure-token"
PATH_CM = [(0.0, 0.0, 0.0), (0.0, 0.0, 150.0), (100.0, 0.0, 250.0)]
REFUSED = r"Refused to send the token in clear to {}: turn on TLS .* 'Allow token without TLS'"


@pytest.fixture
def scene():
    SCENE.reset()
    yield SCENE
    SCENE.reset()


def _settings(server: str, **kw) -> Settings:
    settings = Settings(server=server, token=TOKEN, gait_rows=["walk 0"], start_frame=1, **kw)
    workflow.create_skeleton(settings)  # refused or not, the bundled skeleton is the same
    settings.path_curve = SCENE.make_curve("path", PATH_CM)
    return settings


def test_a_token_in_clear_to_another_machine_is_refused_before_anything_is_sent(scene):
    settings = _settings("192.0.2.1:50051")
    before = copy.deepcopy((SCENE.nodes, SCENE.connections))
    with pytest.raises(UserError, match=REFUSED.format("192.0.2.1:50051")) as err:
        workflow.generate(settings)
    assert workflow.SETTINGS_HINT in str(err.value)
    assert copy.deepcopy((SCENE.nodes, SCENE.connections)) == before
    assert scene.anim_curves() == {} and scene.progress["active"] is False


def test_the_window_has_tls_and_the_allow_option_off_by_default(scene):
    ui.show(Settings())
    s = ui.read_settings()
    assert (s.use_tls, s.tls_ca, s.allow_insecure_token) == (False, "", False)
    cmds.checkBoxGrp(ui.C["insecure"], edit=True, value1=True)
    cmds.checkBoxGrp(ui.C["tls"], edit=True, value1=True)
    cmds.textFieldGrp(ui.C["tls_ca"], edit=True, text="/certs/ca.pem")
    s = ui.read_settings()
    assert (s.use_tls, s.tls_ca, s.allow_insecure_token) == (True, "/certs/ca.pem", True)


def test_the_window_shows_the_refusal(scene):
    settings = _settings("192.0.2.1:50051")
    ui.show(settings)
    generate = next(v["command"] for v in scene.ui.values() if v.get("label") == "Generate")
    generate()
    assert "Refused to send the token in clear" in scene.dialogs[-1]["message"]
    assert scene.anim_curves() == {}


def test_a_ca_certificate_without_tls_is_a_user_error(scene):
    settings = _settings("127.0.0.1:50051", tls_ca="/certs/ca.pem")
    with pytest.raises(UserError, match="TLS is off"):
        workflow.generate(settings)


def test_allow_token_without_tls_reaches_a_server_on_another_address(scene, tmp_path, monkeypatch):
    (tmp_path / "token").write_text(TOKEN + "\n")
    args = ("--host", STAND_IN_REMOTE_HOST, "--token-file", str(tmp_path / "token"))
    with ServerProcess(*args, token=TOKEN) as lan:
        treat_as_remote(monkeypatch)  # a loopback address stands in for another machine
        target = lan.target
        settings = _settings(target)
        with pytest.raises(UserError, match=REFUSED.format(target)):
            workflow.generate(settings)
        settings.allow_insecure_token = True
        outcome = workflow.generate(settings)
    assert outcome.frames > 0 and outcome.keys > 0


def test_install_asks_pip_for_the_rich_error_protos(tmp_path):
    log = tmp_path / "pip.log"
    mayapy = tmp_path / "mayapy"
    mayapy.write_text(f'#!/bin/sh\necho "$@" >> {log}\n')
    mayapy.chmod(0o755)
    install = [sys.executable, str(ROOT / "clients" / "maya" / "install.py"), "--mayapy", str(mayapy)]
    subprocess.run([*install, "--scripts-dir", str(tmp_path / "scripts")], check=True, capture_output=True)
    assert "googleapis-common-protos" in log.read_text()
