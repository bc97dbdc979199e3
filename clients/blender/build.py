"""Build the Blender extension zip: `python clients/blender/build.py --out dist/`.

The zip holds the add-on modules, `blender_manifest.toml` and the light half of the project package
(`pfnn_locomotion/__init__.py`, `proto/`, `client/`, `data/skeleton.json`) under the add-on, so the
extension needs no numpy and no checkout. grpcio, protobuf and googleapis-common-protos (google.rpc, the
rich error details) come as wheels listed in the manifest (Blender installs them on enable); `--no-wheels`
leaves them out (for a Blender whose Python already has them, and for tests), `--platform` picks the
wheels' platform (default: this machine's).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
PACKAGE = ROOT / "service" / "pfnn_locomotion"
ADDON_FILES = (
    "__init__.py",
    "_deps.py",
    "character.py",
    "crowd.py",
    "crowd_ui.py",
    "demo_mesh.py",
    "key_plan.py",
    "keys.py",
    "live.py",
    "operators.py",
    "scene_read.py",
    "session.py",
    "settings.py",
    "ui.py",
    "workflow.py",
)
VENDORED = ("__init__.py", "proto/*.py", "client/*.py", "data/skeleton.json")
# googleapis-common-protos: the `google.rpc` messages of the server's rich errors (the field at fault)
WHEEL_REQUIREMENTS = ("grpcio>=1.66", "protobuf>=7.35", "googleapis-common-protos>=1.63")
# pip platform tags -> Blender manifest platforms
PLATFORMS = {
    "manylinux2014_x86_64": "linux-x64",
    "manylinux2014_aarch64": "linux-arm64",
    "win_amd64": "windows-x64",
    "macosx_11_0_arm64": "macos-arm64",
    "macosx_10_15_x86_64": "macos-x64",
}


def manifest_version() -> str:
    for line in (HERE / "blender_manifest.toml").read_text().splitlines():
        if line.startswith("version"):
            return line.split("=", 1)[1].strip().strip('"')
    raise SystemExit("blender_manifest.toml has no version")


def host_platform() -> str:
    import platform

    machine = platform.machine().lower()
    if sys.platform.startswith("linux"):
        return "manylinux2014_aarch64" if machine in ("aarch64", "arm64") else "manylinux2014_x86_64"
    if sys.platform == "win32":
        return "win_amd64"
    return "macosx_11_0_arm64" if machine == "arm64" else "macosx_10_15_x86_64"


def download_wheels(platform_tag: str, dest: Path) -> list[Path]:
    """The WHEEL_REQUIREMENTS wheels for Blender's Python (3.11) on `platform_tag`."""
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "download",
            "--quiet",
            "--no-deps",
            "--only-binary=:all:",
            "--python-version",
            "3.11",
            "--implementation",
            "cp",
            "--platform",
            platform_tag,
            "-d",
            str(dest),
            *WHEEL_REQUIREMENTS,
        ],
        check=True,
    )
    return sorted(dest.glob("*.whl"))


def build(out_dir: Path, wheels: bool = True, platform_tag: str | None = None) -> Path:
    """Write `pfnn_locomotion-<version>.zip` into `out_dir`; returns its path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    version = manifest_version()
    manifest = (HERE / "blender_manifest.toml").read_text()
    suffix = ""
    with tempfile.TemporaryDirectory() as tmp:
        wheel_files = []
        if wheels:
            platform_tag = platform_tag or host_platform()
            wheel_files = download_wheels(platform_tag, Path(tmp))
            listed = ", ".join(f'"./wheels/{w.name}"' for w in wheel_files)
            top_level = f'wheels = [{listed}]\nplatforms = ["{PLATFORMS[platform_tag]}"]\n\n'
            head, table, rest = manifest.partition("\n[")  # top-level keys must precede the first table
            manifest = head + "\n" + top_level + table.lstrip("\n") + rest
            suffix = "-" + PLATFORMS[platform_tag]
        target = out_dir / f"pfnn_locomotion-{version}{suffix}.zip"
        with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("blender_manifest.toml", manifest)
            for name in ADDON_FILES:
                z.write(HERE / name, name)
            for pattern in VENDORED:
                for f in sorted(PACKAGE.glob(pattern)):
                    z.write(f, "pfnn_locomotion/" + f.relative_to(PACKAGE).as_posix())
            for w in wheel_files:
                z.write(w, "wheels/" + w.name)
    return target


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "dist", help="output folder (default: dist/)")
    ap.add_argument(
        "--no-wheels", action="store_true", help="do not bundle the grpcio/protobuf/googleapis-common-protos wheels"
    )
    ap.add_argument("--platform", choices=sorted(PLATFORMS), help="wheel platform (default: this machine's)")
    args = ap.parse_args(argv)
    print(build(args.out, wheels=not args.no_wheels, platform_tag=args.platform))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
