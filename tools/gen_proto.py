"""Generate the Python protobuf/gRPC stubs from proto/ into service/pfnn_locomotion/proto/.

Run `python tools/gen_proto.py` after editing the .proto (needs grpcio-tools); `--check` exits 1 when
the committed stubs are stale. The stubs use a relative import so the package can be vendored
(the DCC clients bundle `pfnn_locomotion.proto` and `pfnn_locomotion.client`).
"""

from __future__ import annotations

import argparse
import filecmp
import re
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PROTO_DIR = ROOT / "proto"
PROTO = "pfnn/locomotion/v1/locomotion.proto"
OUT = ROOT / "service" / "pfnn_locomotion" / "proto"


def generate(out: Path) -> None:
    import grpc_tools
    from grpc_tools import protoc

    include = str(Path(grpc_tools.__file__).parent / "_proto")
    with tempfile.TemporaryDirectory() as tmp:
        rc = protoc.main(
            [
                "protoc",
                f"-I{PROTO_DIR}",
                f"-I{include}",
                f"--python_out={tmp}",
                f"--pyi_out={tmp}",
                f"--grpc_python_out={tmp}",
                str(PROTO_DIR / PROTO),
            ]
        )
        if rc != 0:
            raise SystemExit(f"protoc failed ({rc})")
        gen = Path(tmp) / "pfnn" / "locomotion" / "v1"
        out.mkdir(parents=True, exist_ok=True)
        for src in sorted(gen.glob("locomotion_pb2*")):
            text = src.read_text()
            text = re.sub(
                r"^from pfnn\.locomotion\.v1 import locomotion_pb2", "from . import locomotion_pb2", text, flags=re.M
            )
            (out / src.name).write_text(text)
    (out / "__init__.py").write_text(
        '"""Generated from proto/pfnn/locomotion/v1/locomotion.proto by tools/gen_proto.py; do not edit."""\n'
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--check", action="store_true", help="exit 1 if the committed stubs are stale")
    args = ap.parse_args()
    if not args.check:
        generate(OUT)
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        generate(Path(tmp))
        stale = [
            p.name
            for p in Path(tmp).iterdir()
            if not (OUT / p.name).is_file() or not filecmp.cmp(p, OUT / p.name, shallow=False)
        ]
    if stale:
        print("stale generated stubs: " + ", ".join(stale) + "; run `python tools/gen_proto.py`")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
