"""Type-check the Maya client against published Maya stubs, so every `maya.cmds` flag and API 2.0 name it uses exists.

    python tools/maya_typecheck.py [--client-dir clients/maya]

Runs mypy (config `clients/maya/mypy.ini`) over `pfnn_maya/`, `install.py` and the key-command plug-in in
the client directory, against one stub tree built from two PyPI packages that cannot share a site-packages
(both install a `maya-stubs/` directory):
  * `types-maya` (the `dev` extra, installed in the venv): precise `maya.cmds` overloads (every flag, query
    and edit forms) and the API 2.0 classes it types (MTime, MSelectionList, MDagPath, MPoint, MMatrix, ...);
  * `maya-stubs` (pinned in the `maya-api-stubs` extra, pip-installed with `--target` into the venv's
    `share/pfnn-maya-stubs/<version>` the first time): every API 2.0 class with its real method and constant
    names but `(*args, **kwargs)` signatures. It fills the classes `types-maya` leaves `Incomplete`
    (MFnNurbsCurve, MFnMesh, MFnPlugin, MPxCommand, MArgList, ...) and the whole of OpenMayaAnim.
So a misspelt cmds flag, a wrong flag type, or a missing API method or constant fails; argument types of the
`maya-stubs` classes are not checked. Exit status: mypy's. `./dev.sh lint` runs it (`maya_typecheck`).
"""

from __future__ import annotations

import argparse
import ast
import importlib.metadata
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "clients" / "maya" / "mypy.ini"
PLUGIN = "pfnn_maya_keys_cmd.py"
FILLED_MODULES = ("OpenMaya",)  # types-maya modules whose `Incomplete` classes come from maya-stubs
REPLACED_MODULES = ("OpenMayaAnim",)  # types-maya has every class `Incomplete`: maya-stubs' module whole


def pinned(extra: str, name: str) -> str:
    """The `name==version` pin of `name` in pyproject's optional dependency group `extra`."""
    groups = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    for req in groups[extra]:
        if re.fullmatch(rf"{re.escape(name)}==[\w.]+", req):
            return req
    raise SystemExit(f"pyproject.toml: no pinned {name}==... in the '{extra}' extra")


def types_maya_dir() -> Path:
    """The installed `types-maya` stub package (a `maya-stubs/` directory in site-packages)."""
    want = pinned("dev", "types-maya").split("==")[1]
    try:
        dist = importlib.metadata.distribution("types-maya")
    except importlib.metadata.PackageNotFoundError:
        raise SystemExit(f"types-maya is not installed: pip install 'types-maya=={want}' (the dev extra)") from None
    if dist.version != want:
        raise SystemExit(f"types-maya {dist.version} is installed, pyproject pins {want}: ./dev.sh setup")
    path = Path(str(dist.locate_file("maya-stubs")))
    if not (path / "cmds.pyi").is_file() or (path / "cmds").is_dir():
        raise SystemExit(f"{path} is not types-maya's alone (is the maya-stubs package installed there too?)")
    return path


def maya_stubs_dir() -> Path:
    """maya-stubs' `maya-stubs/` directory, pip-installed on first use beside the venv (not into it)."""
    req = pinned("maya-api-stubs", "maya-stubs")
    target = Path(sys.prefix) / "share" / "pfnn-maya-stubs" / req.split("==")[1]
    if not (target / "maya-stubs" / "api" / "OpenMayaAnim.pyi").is_file():
        print(f"== installing {req} into {target}", file=sys.stderr)
        cmd = [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target), req]
        subprocess.run(cmd, check=True)
    return target / "maya-stubs"


def _classes(source: str) -> dict[str, str]:
    tree = ast.parse(source)
    return {
        node.name: ast.get_source_segment(source, node) or "" for node in tree.body if isinstance(node, ast.ClassDef)
    }


def fill_incomplete(typed: str, loose: str) -> str:
    """`typed` (types-maya) with each module-level `Name: Incomplete` replaced by `loose`'s (maya-stubs) class."""
    classes = _classes(loose)
    filled = []
    lines = typed.splitlines()
    for node in ast.parse(typed).body:
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(node.annotation, ast.Name)
            and node.annotation.id == "Incomplete"
            and node.target.id in classes
        ):
            lines[node.lineno - 1] = ""
            filled.append(classes[node.target.id])
    header = "\n# --- from maya-stubs: the classes types-maya leaves Incomplete\nUnknown = Any\n\n"
    return "\n".join(lines) + header + "\n\n".join(filled) + "\n"


def build_stub_tree(out: Path) -> Path:
    """Write the combined `maya` stub package under `out` (for MYPYPATH); returns `out`."""
    typed, loose = types_maya_dir(), maya_stubs_dir()
    for src in typed.rglob("*.pyi"):
        rel = src.relative_to(typed)
        dst = out / "maya" / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        text = src.read_text()
        if rel.parent.name == "api" and rel.stem in FILLED_MODULES:
            text = fill_incomplete(text, (loose / rel).read_text())
        elif rel.parent.name == "api" and rel.stem in REPLACED_MODULES:
            text = (loose / rel).read_text()
        dst.write_text(text)
    return out


def cmds_flags() -> dict[str, set[str]]:
    """Every `maya.cmds` function of types-maya with the union of its overloads' flag names (long and short)."""
    flags: dict[str, set[str]] = {}
    for line in (types_maya_dir() / "cmds.pyi").read_text().splitlines():
        m = re.fullmatch(r"def (\w+)\((.*)\) -> .*: \.\.\.", line)
        if m:
            names = set(re.findall(r"(?:^|, )\*{0,2}(\w+):", m[2])) - {"args"}
            flags.setdefault(m[1], set()).update(names)
    return flags


def api_constants(module: str) -> dict[str, dict[str, int]]:
    """The integer class constants of maya-stubs' `maya.api.<module>` ({class: {name: value}}), as Maya has them."""
    found: dict[str, dict[str, int]] = {}
    cls = ""
    for line in (maya_stubs_dir() / "api" / f"{module}.pyi").read_text().splitlines():
        if m := re.match(r"class (\w+)", line):
            cls = m[1]
        elif m := re.fullmatch(r"    (k\w+): int = (-?\d+)", line):
            found.setdefault(cls, {})[m[1]] = int(m[2])
    return found


def targets(client_dir: Path) -> list[str]:
    paths = [client_dir / "pfnn_maya", client_dir / "install.py", client_dir / PLUGIN]
    return [str(p) for p in paths if p.exists()]


def run(client_dir: Path = ROOT / "clients" / "maya") -> subprocess.CompletedProcess:
    """mypy over the Maya-facing files in `client_dir`; output captured."""
    client_dir = client_dir.resolve()
    stubs = build_stub_tree(Path(sys.prefix) / "share" / "pfnn-maya-stubs" / "combined")
    env = dict(os.environ, MYPYPATH=os.pathsep.join([str(stubs), str(ROOT / "service"), str(client_dir)]))
    cmd = [sys.executable, "-m", "mypy", "--config-file", str(CONFIG), *targets(client_dir)]
    return subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--client-dir", type=Path, default=ROOT / "clients" / "maya", help="default: clients/maya")
    args = p.parse_args(argv)
    print(f"== maya typecheck: {' '.join(targets(args.client_dir))} against types-maya + maya-stubs")
    done = run(args.client_dir)
    sys.stdout.write(done.stdout)
    sys.stderr.write(done.stderr)
    return done.returncode


if __name__ == "__main__":
    raise SystemExit(main())
