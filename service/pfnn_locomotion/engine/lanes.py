"""Lanes: groups of rows of a `controller.Controller` that join and leave a shared batch at frame boundaries.

A lane is one request's characters of one phase mode, stepping together from their first frame. The
controller does every per-frame operation per row, or per lane where a lane alone would decide for all its
rows (its terrain look-ups and the start-pose blend; its network calls unless the network's rows
never depend on the rest of a call, `Network.rows_independent`), so merging lanes into one batch and
splitting them again never changes a lane's numbers.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import record as frame_record
from . import tables
from .units import ScaledGridTerrain


@dataclasses.dataclass(eq=False)
class Lane:
    """One group of rows that stepped together from its first frame (one request's characters of one mode):
    its own terrain (and network calls where rows are not call-independent), so each row's result never
    depends on rows of other lanes."""

    terrain: ScaledGridTerrain
    given: bool  # some character of the lane has a given start pose (the start blend runs on its rows)
    facing: bool  # the lane has a facing plan (directions blended on its rows)
    age: int = 0  # frames stepped
    network_seconds: float = 0.0  # time inside Network.evaluate for this lane


# Per-row state packed by kind (axis 1 = rows; kernels.py's S_*, SC_*, SI_*, J_*, H_* order): the controller's
# fields of these names are views of them (`state_views`); `hist_*` are rings (last axis).
PACKED = {
    "state_f": ("tau", "progress", "lag_sum", "yaw", "phase"),
    "state_c": ("root", "cross"),
    "state_i": ("waited", "path_idx", "gait_q"),
    "joints_c": ("j_xz", "v_xz"),
    "joints_f": ("j_y", "v_y"),
    "hist_c": ("hist_xz", "hist_dir"),
    "hist_f": ("hist_h", "hist_d"),
}
# Other per-row state (axis 0 = rows) that `Controller.merge` concatenates and `split` slices; `hist_*` are rings.
ROW_FIELDS = [
    "given",
    "pose_local",
    "pose_y",
    "steer",
    "gait_now",
    "hist_gait",
    "jump_rows",
    "x",
    "end_cm",
    "last_idx",
    "end_xz",
    "end_dir",
    "spacing",
    "inv_spacing",
    "last_seg",
    "plan_last",
]
PATH_FLAT = ("path_xz_flat", "path_dir_flat", "path_seg_flat")
PLAN_FLAT = (
    "plan_dist_flat",
    "plan_gait_flat",
    "plan_stand_flat",
    "plan_phase_gain_flat",
    "plan_stand_in_flat",
    "plan_gain_flat",
    "plan_stop_xz_flat",
    "plan_stop_dir_flat",
    "plan_stop_cm_flat",
)
JUMP_FIELDS = ("jump_centre", "jump_half", "jump_height")  # [B,K] per row, padded to the widest K on merge


def state_views(c) -> None:
    """Set the controller's named per-row fields as views of its packed arrays (`PACKED`)."""
    for name, fields in PACKED.items():
        packed = getattr(c, name)
        for i, field in enumerate(fields):
            setattr(c, field, packed[i])


def merge(parts: list):
    """One controller stepping the lanes of `parts` (same network and mode) side by side, in order.
    The history rings are turned to the first part's head; flat path/plan tables are concatenated."""
    first = parts[0]
    if len(parts) == 1:
        return first
    c = object.__new__(type(first))
    c.net, c.mode, c.head = first.net, first.mode, first.head
    for name in ROW_FIELDS:
        arrs = [getattr(p, name) for p in parts]
        if name.startswith("hist_"):
            arrs = [_turned(a, c.head - p.head, 1) for a, p in zip(arrs, parts)]
        setattr(c, name, np.concatenate(arrs))
    for name in PACKED:
        arrs = [getattr(p, name) for p in parts]
        if name.startswith("hist_"):
            arrs = [_turned(a, c.head - p.head, -1) for a, p in zip(arrs, parts)]
        setattr(c, name, np.concatenate(arrs, axis=1))
    state_views(c)
    K = max(getattr(p, JUMP_FIELDS[0]).shape[1] for p in parts)
    for name in JUMP_FIELDS:
        setattr(c, name, _padded_rows([getattr(p, name) for p in parts], K))
    c.B = c.state_f.shape[1]
    c.rows = np.arange(c.B)
    c.lanes, c.bounds, c.flat_ranges = [], [], []
    path_off = plan_off = row_off = 0
    bases: dict[str, list] = {"path_base": [], "plan_base": [], "gait_q": []}
    for p in parts:
        c.lanes += p.lanes
        c.bounds += [(a + row_off, b + row_off) for a, b in p.bounds]
        c.flat_ranges += [(a + path_off, b + path_off, e + plan_off, f + plan_off) for a, b, e, f in p.flat_ranges]
        bases["path_base"].append(p.path_base + path_off)
        bases["plan_base"].append(p.plan_base + plan_off)
        bases["gait_q"].append(p.gait_q + plan_off)
        path_off += len(p.path_xz_flat)
        plan_off += len(p.plan_dist_flat)
        row_off += p.B
    c.path_base, c.plan_base = np.concatenate(bases["path_base"]), np.concatenate(bases["plan_base"])
    c.gait_q[:] = np.concatenate(bases["gait_q"])
    for name in PATH_FLAT + PLAN_FLAT:
        setattr(c, name, np.concatenate([getattr(p, name) for p in parts]))
    if all(p.facing_flat is None for p in parts):
        c.facing_flat = None
    else:  # parts without a facing plan get zeros (their rows show the tangents: Lane.facing is False)
        c.facing_flat = tuple(
            np.concatenate(
                [
                    np.zeros(len(p.plan_dist_flat), first_dtype) if p.facing_flat is None else p.facing_flat[k]
                    for p in parts
                ]
            )
            for k, first_dtype in enumerate((np.int8, complex, np.int8, complex, np.float64))
        )
    c.project_window = first.project_window
    c.any_jumps = bool(c.jump_rows.any())
    flats = [p.flat_heights for p in parts]
    c.flat_heights = None if any(f is None for f in flats) else tuple(np.concatenate(v) for v in zip(*flats))
    return c


def _turned(a: np.ndarray, shift: int, axis: int) -> np.ndarray:
    """`np.roll(a, shift, axis)`, or `a` itself when nothing turns (the caller concatenates: a copy either way)."""
    return a if shift % a.shape[axis] == 0 else np.roll(a, shift, axis=axis)


def _padded_rows(arrs: list, width: int) -> np.ndarray:
    """`arrs` (`[B_i, K_i]`) stacked by rows, each zero-padded on the right to `width` columns (as `np.pad`, whose
    per-call cost was most of a merge of a few single-character lanes)."""
    out = np.zeros((sum(len(a) for a in arrs), width), np.result_type(*arrs))
    r = 0
    for a in arrs:
        out[r : r + len(a), : a.shape[1]] = a
        r += len(a)
    return out


def split(self) -> list:
    """One controller per lane (copies of its rows and of its part of the flat tables)."""
    if len(self.lanes) == 1:
        return [self]
    out = []
    for ln, (a, b), (pa, pb, qa, qb) in zip(self.lanes, self.bounds, self.flat_ranges):
        c = object.__new__(type(self))
        c.net, c.mode, c.head, c.project_window = self.net, self.mode, self.head, self.project_window
        for name in ROW_FIELDS + list(JUMP_FIELDS):
            setattr(c, name, getattr(self, name)[a:b].copy())
        for name in PACKED:
            setattr(c, name, getattr(self, name)[:, a:b].copy())
        state_views(c)
        c.B, c.rows = b - a, np.arange(b - a)
        c.any_jumps = bool(c.jump_rows.any())
        c.lanes, c.bounds, c.flat_ranges = [ln], [(0, b - a)], [(0, pb - pa, 0, qb - qa)]
        c.path_base, c.plan_base = self.path_base[a:b] - pa, self.plan_base[a:b] - qa
        c.gait_q -= qa
        for name in PATH_FLAT:
            setattr(c, name, getattr(self, name)[pa:pb].copy())
        for name in PLAN_FLAT:
            setattr(c, name, getattr(self, name)[qa:qb].copy())
        c.facing_flat = None if not ln.facing else tuple(f[qa:qb].copy() for f in self.facing_flat)
        c.flat_heights = (
            tables.flat_heights(ln.terrain, b - a)
            if self.flat_heights is None
            else tuple(v[a:b].copy() for v in self.flat_heights)
        )
        out.append(c)
    return out


def start_blend(c, rec: np.ndarray, e: np.ndarray, root: np.ndarray, frames: int) -> None:
    """Lanes of controller `c` younger than `frames` with given start poses: their rows' recorded joints (`rec`,
    `record.F64_COLUMNS`) blend from the start pose carried by the frame's root (`root`, heading `e`) into the
    network's (smoothstep weights)."""
    for ln, (a, b) in zip(c.lanes, c.bounds):
        if ln.age < frames and ln.given:
            u = ln.age / frames
            w = np.where(c.given[a:b], u * u * (3.0 - 2.0 * u), 1.0)[:, None]  # the network's share
            placed = c.pose_local[a:b] * (1.0 / e[a:b, None]) + root[a:b, None]
            c0, c1 = frame_record.F64_COLUMNS["j_xz"][:2]
            rec[a:b, c0:c1] = (w * c.j_xz[a:b] + (1.0 - w) * placed).view(np.float64)
            c0, c1 = frame_record.F64_COLUMNS["j_y"][:2]
            rec[a:b, c0:c1] = w * c.j_y[a:b] + (1.0 - w) * c.pose_y[a:b]
