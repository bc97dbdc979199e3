"""glTF 2.0 export (`.glb` binary or `.gltf` with an embedded buffer), built with `pygltflib`.

The service's space is glTF's (Y up, right-handed, characters facing +Z); lengths become metres. Each
character is a node tree: a `<id>` node (the root-motion channel when the motion has one) above the 31
joint nodes (names of the skeleton), a skin over them with inverse bind matrices of the bind pose (rest
rotations at the character's offsets), and one animation named `<id>`: a rotation channel per joint, the
hips' translation, times `frame / fps` seconds (the output frame rate is in the animation's `extras`).
With `mesh_dir` the demo character's mesh (`character_vertices.bin`) is skinned to each character, so the
file plays in any viewer.
"""

from __future__ import annotations

import numpy as np
import pygltflib as g

from ..engine.skeleton import default_skeleton
from .demo_mesh import load_mesh
from .motion import Motion, matrices

M_PER_CM = 0.01


class _Packer:
    """Appends typed arrays to the one binary buffer as accessors (each view 4-byte aligned)."""

    def __init__(self, gltf: g.GLTF2):
        self.gltf = gltf
        self.blob = bytearray()

    def add(self, data: np.ndarray, kind: str, component: int, target: int | None = None, bounds=False) -> int:
        data = np.ascontiguousarray(data)
        offset = len(self.blob)
        self.blob += data.tobytes()
        self.blob += b"\0" * (-len(self.blob) % 4)
        self.gltf.bufferViews.append(g.BufferView(buffer=0, byteOffset=offset, byteLength=data.nbytes, target=target))
        count = data.shape[0]
        acc = g.Accessor(bufferView=len(self.gltf.bufferViews) - 1, componentType=component, count=count, type=kind)
        if bounds:
            flat = data.reshape(count, -1)
            acc.min, acc.max = flat.min(0).tolist(), flat.max(0).tolist()
        self.gltf.accessors.append(acc)
        return len(self.gltf.accessors) - 1


def _xyzw(q: np.ndarray) -> np.ndarray:
    return np.concatenate([q[..., 1:], q[..., :1]], -1).astype(np.float32)


def write_gltf(path, motions: list[Motion], mesh_dir=None) -> None:
    """Write `motions` (one skin and one animation each) to `path` (`.glb` or `.gltf`); with `mesh_dir`
    the demo mesh skinned to every character (its rest pose scaled by the character's scale)."""
    sk = default_skeleton()
    gltf = g.GLTF2(asset=g.Asset(generator="pfnn-locomotion", version="2.0"), scene=0)
    gltf.scenes.append(g.Scene(nodes=[]))
    pack = _Packer(gltf)
    mesh = load_mesh(mesh_dir) if mesh_dir else None
    shared: dict[str, int] = {}
    for m in motions:
        top = len(gltf.nodes)
        gltf.nodes.append(g.Node(name=m.id, children=[top + 1]))
        gltf.scenes[0].nodes.append(top)
        joint_nodes = [top + 1 + j for j in range(len(sk.names))]
        for j, name in enumerate(sk.names):
            children = [top + 1 + c for c in sk.children(j)]
            t = (m.hips_cm[0] if j == 0 else m.offsets_cm[j]) * M_PER_CM
            gltf.nodes.append(
                g.Node(
                    name=name,
                    children=children,
                    translation=t.tolist(),
                    rotation=_xyzw(m.local_rot[0, j]).astype(float).tolist(),
                )
            )
        bind_rot, bind_pos = m.bind_global(sk)
        ibm = np.linalg.inv(matrices(bind_rot, bind_pos * M_PER_CM))
        # glTF matrices are column-major: the transpose of numpy's row-major layout.
        ibm_acc = pack.add(np.transpose(ibm, (0, 2, 1)).astype(np.float32), "MAT4", g.FLOAT)
        gltf.skins.append(g.Skin(name=m.id, joints=joint_nodes, skeleton=top + 1, inverseBindMatrices=ibm_acc))
        _add_animation(gltf, pack, m, top)
        if mesh is not None:
            _add_mesh(gltf, pack, mesh, m, len(gltf.skins) - 1, shared)
    gltf.buffers.append(g.Buffer(byteLength=len(pack.blob)))
    gltf.set_binary_blob(bytes(pack.blob))
    if str(path).lower().endswith(".gltf"):
        gltf.convert_buffers(g.BufferFormat.DATAURI)
    gltf.save(str(path))


def _add_animation(gltf: g.GLTF2, pack: _Packer, m: Motion, top: int) -> None:
    F = m.frame_count
    times = pack.add((np.arange(F) / m.fps).astype(np.float32), g.SCALAR, g.FLOAT, bounds=True)
    anim = g.Animation(name=m.id, extras={"fps": m.fps, "frame_count": F, "units": "m"})

    def channel(node: int, path: str, values: np.ndarray, kind: str) -> None:
        out = pack.add(values.astype(np.float32), kind, g.FLOAT)
        anim.samplers.append(g.AnimationSampler(input=times, output=out, interpolation="LINEAR"))
        anim.channels.append(
            g.AnimationChannel(sampler=len(anim.samplers) - 1, target=g.AnimationChannelTarget(node=node, path=path))
        )

    channel(top + 1, "translation", m.hips_cm * M_PER_CM, g.VEC3)
    if m.root_cm is not None:
        channel(top, "translation", m.root_cm * M_PER_CM, g.VEC3)
    for j in range(m.local_rot.shape[1]):
        channel(top + 1 + j, "rotation", _xyzw(m.local_rot[:, j]), g.VEC4)
    gltf.animations.append(anim)


def _add_mesh(gltf: g.GLTF2, pack: _Packer, mesh: dict, m: Motion, skin: int, shared: dict) -> None:
    """The demo mesh on skin `skin`: positions scaled to the character, the rest shared between characters."""
    if not shared:
        shared["NORMAL"] = pack.add(mesh["normals"], g.VEC3, g.FLOAT, g.ARRAY_BUFFER)
        shared["JOINTS_0"] = pack.add(mesh["joints"], g.VEC4, g.UNSIGNED_SHORT, g.ARRAY_BUFFER)
        shared["WEIGHTS_0"] = pack.add(mesh["weights"], g.VEC4, g.FLOAT, g.ARRAY_BUFFER)
        shared["indices"] = pack.add(mesh["triangles"], g.SCALAR, g.UNSIGNED_INT, g.ELEMENT_ARRAY_BUFFER)
    # The mesh is modelled on the network-size rest pose; the bind pose of a character of scale s is that
    # pose times s about the origin (hips at s x their rest offset), and so is its mesh.
    pos = mesh["positions_cm"] * np.float32(m.scale * M_PER_CM)
    position = pack.add(pos, g.VEC3, g.FLOAT, g.ARRAY_BUFFER, bounds=True)
    attrs = g.Attributes(
        POSITION=position, NORMAL=shared["NORMAL"], JOINTS_0=shared["JOINTS_0"], WEIGHTS_0=shared["WEIGHTS_0"]
    )
    gltf.meshes.append(
        g.Mesh(name=f"{m.id}_mesh", primitives=[g.Primitive(attributes=attrs, indices=shared["indices"])])
    )
    gltf.nodes.append(g.Node(name=f"{m.id}_mesh", mesh=len(gltf.meshes) - 1, skin=skin))
    gltf.scenes[0].nodes.append(len(gltf.nodes) - 1)


def read_gltf_joints(path) -> dict[str, np.ndarray]:
    """Read a file written by `write_gltf` back (with pygltflib, none of the writer's code) and evaluate
    each animation's joint world positions at its key times (one a frame): {animation name: `[F,31,3]` cm}."""
    gltf = g.GLTF2().load(str(path))
    blob = gltf.binary_blob()
    if blob is None:
        gltf.convert_buffers(g.BufferFormat.BINARYBLOB)
        blob = gltf.binary_blob()
    sizes = {g.SCALAR: 1, g.VEC3: 3, g.VEC4: 4, g.MAT4: 16}

    def array(i: int) -> np.ndarray:
        acc = gltf.accessors[i]
        view = gltf.bufferViews[acc.bufferView]
        n = acc.count * sizes[acc.type]
        return np.frombuffer(blob, np.float32, n, (view.byteOffset or 0) + (acc.byteOffset or 0)).reshape(acc.count, -1)

    parent = {c: i for i, n in enumerate(gltf.nodes) for c in (n.children or [])}
    out = {}
    for anim in gltf.animations:
        k = gltf.accessors[anim.samplers[0].input].count
        local = {}
        for i, n in enumerate(gltf.nodes):
            t = np.tile(np.asarray(n.translation or [0, 0, 0], np.float64), (k, 1))
            r = np.tile(np.asarray(n.rotation or [0, 0, 0, 1], np.float64), (k, 1))
            local[i] = [t, r]
        for ch in anim.channels:
            values = array(anim.samplers[ch.sampler].output).astype(np.float64)
            local[ch.target.node][0 if ch.target.path == "translation" else 1] = values
        skin = next(s for s in gltf.skins if s.name == anim.name)
        world: dict[int, np.ndarray] = {}
        todo = [i for i in range(len(gltf.nodes)) if i not in parent]  # parents before children
        while todo:
            i = todo.pop()
            t, r = local[i]
            mat = matrices(np.concatenate([r[:, 3:], r[:, :3]], 1), t)  # glTF stores x, y, z, w
            world[i] = mat if i not in parent else world[parent[i]] @ mat
            todo += gltf.nodes[i].children or []
        out[anim.name] = np.stack([world[j][:, :3, 3] for j in skin.joints], 1) / M_PER_CM
    return out
