"""Install the PFNN locomotion client into Maya (2022 or later, Python 3).

Two ways to run it:
  * drag this file from a file browser onto Maya's viewport (Maya calls `onMayaDroppedPythonFile`);
  * from a shell: `mayapy clients/maya/install.py` or
    `python clients/maya/install.py --mayapy /usr/autodesk/maya2024/bin/mayapy --scripts-dir ~/maya/scripts`.

It (1) pip-installs grpcio, grpcio-health-checking, protobuf and googleapis-common-protos (the rich error
details) into Maya's Python (`mayapy -m pip install`),
(2) copies (or with --link, symlinks) `pfnn_maya`, the `pfnnAddKeys` plug-in (`pfnn_maya_keys_cmd.py`, the
undoable key command) and the light part of `pfnn_locomotion` (proto stubs, client, bundled skeleton; no
engine, no numpy) into the user's scripts directory, and (3) adds lines to `userSetup.py` there so the PFNN
menu appears and the plug-in is loaded (and marked for autoload) at every start.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent
PACKAGE = REPO / "service" / "pfnn_locomotion"
# googleapis-common-protos: the `google.rpc` messages of the server's rich errors (the field at fault)
REQUIREMENTS = [
    "grpcio>=1.86",
    "grpcio-health-checking>=1.66",
    "protobuf>=7.35",
    "googleapis-common-protos>=1.63",
]
# What of pfnn_locomotion the client needs (import-light by design): relative paths.
VENDORED = ["__init__.py", "proto", "client", "data/skeleton.json"]
USER_SETUP_MARK = "# pfnn-locomotion menu"
USER_SETUP_LINES = (
    f"{USER_SETUP_MARK}\n"
    "import maya.utils\n"
    "maya.utils.executeDeferred('import pfnn_maya.ui as _pfnn; _pfnn.install_menu()')\n"
)
PLUGIN_FILE = "pfnn_maya_keys_cmd.py"
PLUGIN_SETUP_MARK = "# pfnn-locomotion key command"
PLUGIN_SETUP_LINES = (
    f"{PLUGIN_SETUP_MARK}\n"
    "import maya.utils\n"
    "maya.utils.executeDeferred('import pfnn_maya.keys as _pfnn_keys; _pfnn_keys.load_plugin()')\n"
)


def find_mayapy() -> str | None:
    """Maya's Python next to the running executable (inside Maya, sys.executable is maya/maya.exe)."""
    exe = Path(sys.executable)
    names = ["mayapy.exe"] if os.name == "nt" else ["mayapy"]
    for name in names:
        candidate = exe.with_name(name)
        if candidate.exists():
            return str(candidate)
    if exe.name.startswith("mayapy"):
        return str(exe)
    return None


def default_scripts_dir() -> Path:
    try:
        from maya import cmds

        return Path(cmds.internalVar(userScriptDir=True))
    except ImportError:
        base = os.environ.get("MAYA_APP_DIR") or (Path.home() / ("Documents/maya" if os.name == "nt" else "maya"))
        return Path(base) / "scripts"


def pip_install(mayapy: str) -> None:
    cmd = [mayapy, "-m", "pip", "install", "--upgrade", *REQUIREMENTS]
    print("running:", " ".join(cmd))
    subprocess.run(
        [mayapy, "-m", "ensurepip", "--default-pip"], check=False, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    subprocess.run(cmd, check=True)


def _place(src: Path, dst: Path, link: bool) -> None:
    if dst.is_symlink() or dst.is_file():
        dst.unlink()
    elif dst.is_dir():
        shutil.rmtree(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    if link:
        dst.symlink_to(src, target_is_directory=src.is_dir())
    elif src.is_dir():
        shutil.copytree(src, dst, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    else:
        shutil.copy2(src, dst)


def copy_modules(scripts_dir: Path, link: bool = False) -> list[Path]:
    """Put pfnn_maya and the vendored pfnn_locomotion subset into `scripts_dir`; returns what was placed."""
    placed = []
    _place(HERE / "pfnn_maya", scripts_dir / "pfnn_maya", link)
    placed.append(scripts_dir / "pfnn_maya")
    _place(HERE / PLUGIN_FILE, scripts_dir / PLUGIN_FILE, link)
    placed.append(scripts_dir / PLUGIN_FILE)
    target = scripts_dir / "pfnn_locomotion"
    if target.is_symlink():
        target.unlink()
    target.mkdir(parents=True, exist_ok=True)
    for rel in VENDORED:
        _place(PACKAGE / rel, target / rel, link)
        placed.append(target / rel)
    return placed


def add_user_setup(scripts_dir: Path) -> Path:
    path = scripts_dir / "userSetup.py"
    text = path.read_text() if path.exists() else ""
    for mark, lines in ((USER_SETUP_MARK, USER_SETUP_LINES), (PLUGIN_SETUP_MARK, PLUGIN_SETUP_LINES)):
        if mark not in text:
            text += ("\n" if text and not text.endswith("\n") else "") + lines
    path.write_text(text)
    return path


def install(
    scripts_dir: Path | None = None, mayapy: str | None = None, link: bool = False, skip_pip: bool = False
) -> Path:
    scripts_dir = Path(scripts_dir or default_scripts_dir()).expanduser()
    if not skip_pip:
        mayapy = mayapy or find_mayapy()
        if not mayapy:
            raise SystemExit("could not find mayapy: pass --mayapy /path/to/maya/bin/mayapy")
        pip_install(mayapy)
    copy_modules(scripts_dir, link)
    add_user_setup(scripts_dir)
    print(f"PFNN locomotion installed into {scripts_dir}")
    return scripts_dir


def onMayaDroppedPythonFile(*_):  # noqa: N802 (Maya's name)
    """Maya's drag-and-drop hook: install, then show the menu and window right away."""
    from maya import cmds

    try:
        scripts_dir = install()
    except (subprocess.CalledProcessError, SystemExit, OSError) as err:
        cmds.confirmDialog(
            title="PFNN locomotion",
            message=f"install failed: {err}\nSee the Script Editor; the README explains the manual steps.",
            button=["OK"],
        )
        return
    if str(scripts_dir) not in sys.path:
        sys.path.insert(0, str(scripts_dir))
    import pfnn_maya.keys as keys
    import pfnn_maya.ui as ui

    keys.load_plugin()
    ui.install_menu()
    ui.show()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scripts-dir", type=Path, help="Maya's user scripts directory (default: ~/maya/scripts)")
    p.add_argument("--mayapy", help="Maya's Python (default: found next to the running Python)")
    p.add_argument("--link", action="store_true", help="symlink the modules instead of copying (developers)")
    p.add_argument("--skip-pip", action="store_true", help="do not pip-install grpcio/protobuf")
    args = p.parse_args(argv)
    install(args.scripts_dir, args.mayapy, args.link, args.skip_pip)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
