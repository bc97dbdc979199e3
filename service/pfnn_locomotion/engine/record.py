"""A frame record packed in two arrays per frame, so keeping it costs two copies per lane and frame
whatever the number of fields: the float64 fields side by side (complex ones as their real and imaginary
parts), and the network's float32 outputs the finish needs (contacts, rotations) copied out of `y`.
`unpack` gives back the fields, bit for bit what was packed.
"""

from __future__ import annotations

import numpy as np

from . import layout

# float64 fields: name, values per row, complex (two columns per value)
F64_FIELDS = (
    ("root", 1, True),  # cm, x + iz
    ("root_h", 1, False),  # cm
    ("yaw", 1, False),  # rad
    ("j_xz", layout.N_JOINTS, True),  # joint world positions x + iz (cm)
    ("j_y", layout.N_JOINTS, False),  # joint heights (cm)
    ("phase", 1, False),  # rad
    ("progress", 1, False),  # cm along the eased path
    ("gait", layout.N_GAITS, False),  # gait weights
)
F32_FIELDS = (("contacts", layout.Y_CONTACTS), ("rot", layout.Y_JOINT_ROT))  # slices of the network's y


def _columns() -> dict[str, tuple[int, int, int, bool]]:
    out, c = {}, 0
    for name, n, cplx in F64_FIELDS:
        w = 2 * n if cplx else n
        out[name] = (c, c + w, n, cplx)
        c += w
    return out


F64_COLUMNS = _columns()
F64_WIDTH = sum(2 * n if cplx else n for _, n, cplx in F64_FIELDS)
F32_WIDTH = sum(s.stop - s.start for _, s in F32_FIELDS)


def pack(root, root_h, yaw, j_xz, j_y, phase, progress, gait, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`[B]`/`[B,31]`/`[B,6]` fields (complex ones contiguous) and `y [B,311]` -> `([B,F64_WIDTH] float64,
    [B,F32_WIDTH] float32)`."""
    B = len(root)
    f64 = np.concatenate(
        [
            root.view(np.float64).reshape(B, 2),
            root_h[:, None],
            yaw[:, None],
            j_xz.view(np.float64),
            j_y,
            phase[:, None],
            progress[:, None],
            gait,
        ],
        1,
    )
    return f64, pack_network(y)


def pack_network(y: np.ndarray) -> np.ndarray:
    """The float32 part of a record: the network outputs the finish needs, `[B,F32_WIDTH]` from `y [B,311]`."""
    return np.concatenate([y[:, s] for _, s in F32_FIELDS], 1)


def unpack(f64: np.ndarray, f32: np.ndarray) -> dict[str, np.ndarray]:
    """`[T,F64_WIDTH]` and `[T,F32_WIDTH]` (one character's frames, C-contiguous) -> name -> `[T]` or `[T,n]` arrays
    (the packed values: complex128 for the complex fields, float64, float32 for the network's): views of the two
    arrays, no copy (the finish concatenates the fields of its block anyway; a copy per field cost about as much)."""
    out: dict[str, np.ndarray] = {}
    f64 = np.ascontiguousarray(f64)
    f32 = np.ascontiguousarray(f32)
    for name, (a, b, n, cplx) in F64_COLUMNS.items():
        v = f64[:, a:b]
        if cplx:
            v = v.view(np.complex128)  # the columns of a row are contiguous: a view of pairs
        out[name] = v[:, 0] if n == 1 else v
    c = 0
    for name, s in F32_FIELDS:
        w = s.stop - s.start
        out[name] = f32[:, c : c + w]
        c += w
    return out
