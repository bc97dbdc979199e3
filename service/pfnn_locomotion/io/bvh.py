"""BVH export of an animation on the network's 31-joint skeleton (any frame rate, centimetres).

Channels follow the PFNN release's `rest.bvh`: the root has `Xposition Yposition Zposition Zrotation
Yrotation Xrotation`, every other joint `Zrotation Yrotation Xrotation` (the rotation is Rz * Ry * Rx).
A BVH joint has no rest rotation of its own, so the local rotations (which include the skeleton's rest
rotations) are written as they are, and the result imports as the same motion.
"""

from __future__ import annotations

import numpy as np

from ..engine import quat


def euler_zyx_deg(q: np.ndarray) -> np.ndarray:
    """Quaternions `[...,4]` to BVH angles `[..., 3]` = (z, y, x) degrees with R = Rz(z) Ry(y) Rx(x)."""
    m = quat.to_matrix(q)
    y = np.arcsin(np.clip(-m[..., 2, 0], -1.0, 1.0))
    z = np.arctan2(m[..., 1, 0], m[..., 0, 0])
    x = np.arctan2(m[..., 2, 1], m[..., 2, 2])
    return np.degrees(np.stack([z, y, x], -1))


def write_bvh(path, names, parents, offsets_cm, hips_cm, local_rot, fps: int) -> None:
    """`offsets_cm [31,3]`, `hips_cm [F,3]` (joint 0 world position), `local_rot [F,31,4]`."""
    n = len(names)
    children = {j: [c for c in range(n) if parents[c] == j] for j in range(n)}
    lines = ["HIERARCHY"]

    def emit(j, depth):
        pad = "\t" * depth
        kind = "ROOT" if parents[j] < 0 else "JOINT"
        lines.append(f"{pad}{kind} {names[j]}")
        lines.append(pad + "{")
        o = offsets_cm[j] if parents[j] >= 0 else np.zeros(3)
        lines.append(f"{pad}\tOFFSET {o[0]:.6f} {o[1]:.6f} {o[2]:.6f}")
        if parents[j] < 0:
            lines.append(f"{pad}\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation")
        else:
            lines.append(f"{pad}\tCHANNELS 3 Zrotation Yrotation Xrotation")
        for c in children[j]:
            emit(c, depth + 1)
        if not children[j]:
            lines.append(f"{pad}\tEnd Site")
            lines.append(pad + "\t{")
            lines.append(f"{pad}\t\tOFFSET 0.000000 0.000000 0.000000")
            lines.append(pad + "\t}")
        lines.append(pad + "}")

    emit(0, 0)
    order = []

    def walk(j):
        order.append(j)
        for c in children[j]:
            walk(c)

    walk(0)
    F = len(hips_cm)
    angles = euler_zyx_deg(local_rot[:, order])  # [F,31,3]
    motion = np.concatenate([hips_cm, angles.reshape(F, -1)], axis=1)
    lines += ["MOTION", f"Frames: {F}", f"Frame Time: {1.0 / fps:.8f}"]
    lines += [" ".join(f"{v:.4f}" for v in row) for row in motion]
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def read_bvh(path):
    """Minimal reader for BVH files with the channel layout above (the release's clips and ours).

    Returns (names, parents, offsets [J,3], fps, root_pos [F,3], local_rot [F,J,4])."""
    with open(path) as f:
        text = f.read().split("MOTION")
    names, parents, offsets, channels = [], [], [], []
    stack: list[int] = []
    tokens = text[0].split()
    i = 0
    last = -1
    while i < len(tokens):
        tok = tokens[i]
        if tok in ("ROOT", "JOINT"):
            names.append(tokens[i + 1])
            parents.append(stack[-1] if stack else -1)
            last = len(names) - 1
            i += 2
        elif tok == "End":
            last = -2
            i += 2
        elif tok == "{":
            stack.append(last)
            i += 1
        elif tok == "}":
            stack.pop()
            i += 1
        elif tok == "OFFSET":
            if last >= 0:
                offsets.append([float(v) for v in tokens[i + 1 : i + 4]])
            i += 4
        elif tok == "CHANNELS":
            k = int(tokens[i + 1])
            channels.append(tokens[i + 2 : i + 2 + k])
            i += 2 + k
        else:
            i += 1
    body = text[1].strip().splitlines()
    frames = int(body[0].split(":")[1])
    fps = round(1.0 / float(body[1].split(":")[1]))
    data = np.array([[float(v) for v in line.split()] for line in body[2 : 2 + frames]])
    J = len(names)
    rots = np.zeros((frames, J, 4))
    root = np.zeros((frames, 3))
    col = 0
    axes = {"X": np.array([1.0, 0, 0]), "Y": np.array([0, 1.0, 0]), "Z": np.array([0, 0, 1.0])}
    for j, ch in enumerate(channels):
        q = np.tile([1.0, 0, 0, 0], (frames, 1))
        for c in ch:
            v = data[:, col]
            col += 1
            if c.endswith("position"):
                root[:, "XYZ".index(c[0])] = v
            else:
                q = quat.mul(q, quat.from_axis_angle(axes[c[0]], np.radians(v)))
        rots[:, j] = q
    return names, np.array(parents), np.array(offsets), fps, root, rots
