"""The behaviour-freeze scenes of the one-boundary redesign (issue 12): the demo and five benchmark-like
scenes covering all three phase modes, a mesh terrain, several characters and scale != 1.

Two records, checked by `tests/test_golden.py`:
- `hashes.json`: the sha256 of the serialized results per platform (`platform()`: the CPU's vector ISA,
  onnxruntime's version and the precision). onnxruntime picks its kernels by CPU, so the bytes are exact
  only on one platform; where none is recorded the hash test is skipped.
- `reference.npz`: the motion itself, compact (frame counts, roots every frame, joints every 15th frame, in
  whole millimetres), checked on every platform within tolerances wider than the int8-vs-fp32 difference.

`python tests/golden/make_golden.py` re-records both after a change that is meant to alter results (with the
reason in its commit): the other platforms' hashes are dropped, as they can only be recorded on such a
machine. `--add-platform` records this platform's hashes beside the others (and the reference only if there is
none): for a new machine whose results pass the reference check."""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

from pfnn_locomotion.proto import locomotion_pb2 as pb
from pfnn_locomotion.scenes import character, demo_request

HERE = Path(__file__).resolve().parent
SCENES = HERE.parent.parent / "benchmarks" / "scenes"


def _scene(name: str) -> pb.AnimateRequest:
    from google.protobuf import json_format

    return json_format.Parse((SCENES / f"{name}.json").read_text(), pb.AnimateRequest())


def _mesh_terrain() -> pb.Terrain:
    """A 6 m x 6 m bumpy mesh (a sine surface) as a triangle list."""
    n = 25
    xs = np.linspace(-300, 300, n)
    gx, gz = np.meshgrid(xs, xs + 200, indexing="ij")
    gy = 8.0 * np.sin(gx / 60.0) * np.cos(gz / 80.0)
    verts = np.stack([gx, gy, gz], -1).reshape(-1, 3)
    idx = []
    for i in range(n - 1):
        for j in range(n - 1):
            a, b, c, d = i * n + j, (i + 1) * n + j, (i + 1) * n + j + 1, i * n + j + 1
            idx += [a, b, c, a, c, d]
    t = pb.Terrain()
    t.mesh.vertices_cm.extend(verts.reshape(-1).tolist())
    t.mesh.indices.extend(idx)
    return t


def requests() -> dict[str, pb.AnimateRequest]:
    """Name -> request; each small enough for the fast test suite."""
    demo, _ = demo_request()
    out = {"demo": demo, "arrival": _scene("arrival"), "zigzag": _scene("zigzag")}
    three = pb.AnimateRequest(
        characters=[
            character(
                [[0, 0], [0, 300], [200, 500]], [("walk", 0, 200), ("jog", 200, 480)], id="const", mode="constant"
            ),
            character([[100, 0], [100, 400]], [("crouch", 0, 400)], id="lin", mode="linear", fps=24),
            character(
                [[-100, 0], [-100, 350]],
                [("walk", 0, 150), ("stand", 150, 150), ("walk", 150, 350)],
                id="cub",
                mode="cubic",
                fps=30,
            ),
        ]
    )
    three.characters[2].segments[1].stand_seconds = 0.5
    out["three_modes"] = three
    mesh = pb.AnimateRequest(
        characters=[
            character([[-150, 0], [-50, 300], [100, 400]], [("walk", 0, 380)], id="m0", mode="cubic"),
            character([[150, 0], [150, 350]], [("jog", 0, 350)], id="m1", mode="linear"),
        ]
    )
    mesh.terrain.CopyFrom(_mesh_terrain())
    out["mesh_two"] = mesh
    scaled = pb.AnimateRequest(
        characters=[
            character([[0, 0], [0, 400], [300, 600]], [("walk", 0, 300), ("jog", 300, 760)], id="big", fps=25),
            character([[200, 0], [200, 300]], [("walk", 0, 300)], id="small", mode="cubic"),
        ]
    )
    scaled.characters[0].scale = 1.4
    scaled.characters[1].scale = 0.7
    scaled.terrain.flat.height_cm = 12.0
    out["scaled"] = scaled
    return out


def digest(response: pb.AnimateResponse) -> str:
    """sha256 of the serialized character results (the stats carry timings, so they are left out; the quality
    report is measured from the motion, so the motion's hash says it all)."""
    h = hashlib.sha256()
    for res in response.characters:
        motion = pb.CharacterResult()
        motion.CopyFrom(res)
        motion.ClearField("quality")
        h.update(motion.SerializeToString(deterministic=True))
    return h.hexdigest()


JOINT_STRIDE = 15  # reference.npz keeps every 15th frame's joints (the roots every frame)


def platform() -> str:
    """What the exact bytes depend on: the CPU's widest vector ISA (onnxruntime's MLAS picks kernels by it) and
    whether onnxruntime sums uint8 x int8 exactly there (the int8 models' form follows it: `onnx_int8.has_vnni`,
    `mixed_form`), onnxruntime's major.minor and the network precision."""
    import onnxruntime

    from pfnn_locomotion.engine import network, onnx_int8

    flags: set[str] = set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                flags = set(line.split(":", 1)[1].split())
                break
    except OSError:
        pass
    isa = "avx512" if "avx512f" in flags else "avx2" if "avx2" in flags else "other"
    isa += "vnni" if onnx_int8.has_vnni() else ""
    ort = ".".join(onnxruntime.__version__.split(".")[:2])
    return f"{isa}-ort{ort}-{network.default_precision()}"


def load_hashes() -> dict[str, dict[str, str]]:
    """Platform -> scene -> sha256."""
    return json.loads((HERE / "hashes.json").read_text())["platforms"]


def reference_arrays(results: dict[str, pb.AnimateResponse]) -> dict[str, np.ndarray]:
    """The motion in whole millimetres (int32): `<scene>/<i>/root` [F,3], `<scene>/<i>/joints` [F/15,31,3]."""
    out: dict[str, np.ndarray] = {}
    for name, response in results.items():
        for i, res in enumerate(response.characters):
            root = np.asarray(res.root_position_cm, np.float64).reshape(res.frame_count, 3)
            joints = np.asarray(res.joint_positions_cm, np.float64).reshape(res.frame_count, -1, 3)
            out[f"{name}/{i}/root"] = np.rint(root * 10).astype(np.int32)
            out[f"{name}/{i}/joints"] = np.rint(joints[::JOINT_STRIDE] * 10).astype(np.int32)
    return out


def main(argv: list[str]) -> int:
    from pfnn_locomotion.codec import Locomotion

    engine = Locomotion()
    results = {name: engine.animate(req) for name, req in requests().items()}
    hashes = {name: digest(res) for name, res in results.items()}
    here = platform()
    if "--add-platform" in argv:
        platforms = load_hashes()
        platforms[here] = hashes
        if not (HERE / "reference.npz").exists():
            np.savez_compressed(HERE / "reference.npz", **reference_arrays(results))
    else:
        platforms = {here: hashes}
        np.savez_compressed(HERE / "reference.npz", **reference_arrays(results))
    (HERE / "hashes.json").write_text(json.dumps({"platforms": platforms}, indent=1) + "\n")
    print(f"{here}: " + json.dumps(hashes, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
