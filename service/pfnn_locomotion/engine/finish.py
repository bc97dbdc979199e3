"""After the frame loop: rotations fitted to the predicted pose, foot IK, output frame rate, continuous
quaternions and FK, for all characters at once (their frames side by side), then back to world size.

The per-frame maths is compiled (`finish_kernels.py`, `ik_kernels.py`: one loop over the frames per step, each
frame from its own inputs). The local rotations are indexed component-major (`[4, 31, N]`, as the resampling
reads them) over frames-major memory (`[N, 31, 4]`, as the kernels read them); the last FK writes the float32
results directly.
"""

from __future__ import annotations

import numpy as np

from ..client.contract import INTERNAL_FPS
from . import finish_buffers, ik, layout, quat
from . import finish_kernels as fk
from . import skeleton as sk_mod
from .loop import Raw
from .prepare import Prepared
from .specs import CharacterMotion, Terrain
from .units import ScaledTerrain, to_world

# Standing still: on frames fully in the stand gait a foot that moves less than this (cm/frame at network
# size, the network's predicted foot) is planted, so foot IK holds it. Measured on a 3 s stand after a walk:
# the network squares up with one re-plant (8.8 cm/10 frames), then its feet creep 0.1-0.3 cm per 10
# frames with contacts of 0.5-0.9, which unlocked left a foot 2-9 cm from where it stood.
STAND_FOOT_SPEED_CM = 0.3
STAND_FULL = 0.999  # stand weight of a frame "fully standing" (gait transitions ramp over 20 frames)
# Holding the root in a stand: while the stand gait ramps in, each frame's root move is scaled by (1 - stand)
# (on top of the network's own (1 - stand)^0.25), the body moved with it; the offset this leaves is held
# while it stands and fades out over this many frames once it leaves (or a ramp-in ends short of standing).
# Measured on jump_flat before: the root swayed 3.7 cm sideways over the 20-frame ramp after the jog.
ROOT_RELEASE_FRAMES = 20
# Holding a settled foot in a stand: once the network's foot (heel and toe) has moved less than this over the
# last SETTLE_WINDOW frames in a full stand, foot IK holds the whole foot (position and orientation) until
# the stand ends; the squaring-up step comes before. Measured on rough before: the network's standing feet
# sway 2-5 cm per 10 frames, contacts flicker 0.5-1 and each re-lock let the heel swing about the held toe
# (1.03 cm); on flat ground a squaring-up step moves 6-9 cm per 10 frames.
SETTLE_CM = 3.0
SETTLE_WINDOW = 10

TIMED_OUT_WARNING = (
    "did not reach the end of the path in time; check the path for spots the character "
    "cannot pass (very sharp turns, steep terrain)"
)


def finish_all(
    sk: sk_mod.Skeleton, prepared: list[Prepared], raws: list[Raw], terrain: Terrain, timed_out: np.ndarray
) -> list[CharacterMotion]:
    """Every character's motion at its output frame rate, world size, in `prepared` order."""
    lengths = np.array([len(r["yaw"]) for r in raws])
    ends = np.cumsum(lengths)
    bounds = list(zip(ends - lengths, ends))
    cat = {
        k: np.concatenate([r[k] for r in raws])
        for k in ("root", "root_h", "yaw", "j_xz", "j_y", "rot", "contacts", "phase", "progress", "gait")
    }
    hold = hold_standing_root(cat["root"], cat["gait"][:, 0], ends)
    cat["root"] += hold  # in place: `cat`'s arrays are this block's own concatenations
    cat["j_xz"] += hold[:, None]
    cat["contacts"] = plant_standing_feet(cat["contacts"], cat["j_xz"], cat["j_y"], cat["gait"][:, 0], ends)
    held = settled_feet(cat["j_xz"], cat["j_y"], cat["gait"][:, 0], ends)
    for leg, cols in enumerate(zip(layout.CONTACT_HEELS, layout.CONTACT_TOES)):
        cat["contacts"][:, list(cols)] = np.where(held[:, leg, None], 1.0, cat["contacts"][:, list(cols)])
    N = len(cat["yaw"])
    scale = np.repeat([p.spec.scale for p in prepared], lengths)
    hips = np.stack([cat["j_xz"][:, 0].real, cat["j_y"][:, 0], cat["j_xz"][:, 0].imag], -1)  # [N,3]
    # The network's rotations are relative to the root's facing (global = yaw rotation * quat(v)). Fitting
    # commutes with turning everything about +Y, so it runs in that facing frame, on the joint positions turned
    # by -yaw; only the root's local rotation then needs the yaw back (every other local rotation is relative to
    # a parent that carries the same yaw). One compiled pass per frame (finish_kernels.fit_local). [4, 31, N]
    # frames-major memory, seen component-major (the kernels read it per frame); pooled (finish_buffers)
    local_nj = finish_buffers.take("local", N, (31, 4))
    local = local_nj.T
    kid_start, kids = fk.children_table(sk)
    fk.fit_local(
        cat["rot"], cat["j_xz"], cat["j_y"], cat["yaw"], sk.parents, sk.rest_translation_cm, kid_start, kids, local.T
    )
    use_ik = [i for i, p in enumerate(prepared) if p.spec.foot_ik]
    if use_ik:
        every = len(use_ik) == len(prepared)
        rows = slice(None) if every else np.concatenate([np.arange(*bounds[i]) for i in use_ik])
        sub_ends = np.cumsum(lengths[use_ik])
        # ik takes [N,31,4]: the transposed view is one, and ik's own copy of it keeps this memory
        # order, so its result transposes back to component-major without a copy.
        ik_local, hips[rows] = ik.solve(
            sk,
            hips[rows],
            local[:, :, rows].T,
            cat["contacts"][rows],
            ScaledTerrain(terrain, scale[rows]).heights,
            list(zip(sub_ends - lengths[use_ik], sub_ends)),
            ground_ref=cat["root_h"][rows],
            hold=held[rows],
            overwrite=True,  # `local[:, :, rows]` is a copy (rows given) or `local` itself, replaced below
        )
        if every:
            local = np.asarray(ik_local).T
        else:
            local[:, :, rows] = np.asarray(ik_local).T
    # Per character: output frame rate (linear / slerp resampling of the few not at 60 fps).
    # World size for the whole block at once (each row times its character's scale: the same numbers).
    root_w = to_world(np.stack([cat["root"].real, cat["root_h"], cat["root"].imag], -1), scale[:, None])
    hips_w, progress_w = to_world(hips, scale[:, None]), to_world(cat["progress"], scale)
    series = []
    for i, p in enumerate(prepared):
        a, b = bounds[i]
        series.append(
            resample(
                {
                    "root": root_w[a:b],
                    "hips": hips_w[a:b],
                    "yaw": np.unwrap(cat["yaw"][a:b]),
                    "contacts": cat["contacts"][a:b],
                    "phase": np.unwrap(cat["phase"][a:b]),
                    "progress": progress_w[a:b],
                    "local": local[:, :, a:b],
                },
                p.spec.output_fps,
            )
        )
    out_len = np.array([len(s["yaw"]) for s in series])
    out_end = np.cumsum(out_len)
    all_60 = all(p.spec.output_fps == INTERNAL_FPS for p in prepared)
    if all_60:
        out_local = local
    else:
        out_local = np.concatenate([s["local"] for s in series], -1)
    del local
    # One FK for everyone (network size, scaled after) with continuous quaternions per character, written as
    # float32 [N, 31, 3|4] (finish_kernels.fk_out).
    first = np.zeros(len(out_local[0, 0]), bool)
    first[(out_end - out_len)[out_end - out_len < len(first)]] = True
    out_scale = np.repeat([p.spec.scale for p in prepared], out_len)
    joints = np.empty((len(first), 31, 3), np.float32)
    rotations = np.empty((len(first), 31, 4), np.float32)
    out_hips = hips_w if all_60 else np.concatenate([s["hips"] for s in series])
    fk.fk_out(out_local.T, first, sk.parents, sk.rest_translation_cm, out_scale, out_hips, joints, rotations)
    motions = [
        _motion(sk, p, s, joints[e - n : e], rotations[e - n : e], bool(t))
        for p, s, n, e, t in zip(prepared, series, out_len, out_end, timed_out)
    ]
    del series, out_local
    finish_buffers.give("local", local_nj)  # nothing reads it now (the motions hold copies)
    return motions


def hold_standing_root(root: np.ndarray, stand: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Offsets `[N]` (complex x + iz, network cm) that hold the ground position of a root `root [N]`
    (complex) coming to a stand: on frames where the stand weight `stand [N]` rises, the root's move is
    scaled by (1 - stand); the offset is held while the character stands (>= STAND_FULL) and fades out
    linearly over ROOT_RELEASE_FRAMES once the stand weight falls below that. `ends` are the characters'
    frame ends: nothing carries across them."""
    N = len(root)
    off = np.zeros(N, complex)
    first = np.zeros(N, bool)
    first[np.r_[0, ends[:-1]]] = True
    move = np.zeros(N, complex)
    move[1:] = np.diff(root)
    rising = np.zeros(N, bool)
    rising[1:] = stand[1:] > stand[:-1] + 1e-9
    rising &= ~first
    move[~rising] = 0.0
    starts = np.flatnonzero(rising & ~np.r_[False, rising[:-1]])
    if not len(starts):
        return off
    char_end = ends[np.searchsorted(ends, starts, side="right")]
    nxt = np.r_[starts[1:], N]
    prev_end, held, leave = -1, 0j, 0
    for a, e, n in zip(starts.tolist(), char_end.tolist(), nxt.tolist()):
        # A fade of the previous stand's offset still running at this ramp-in is carried into it.
        carry = held * max(0.0, 1.0 - (a - leave) / ROOT_RELEASE_FRAMES) if e == prev_end else 0j
        done = np.flatnonzero(~rising[a:e])
        b = a + int(done[0]) if len(done) else e  # the ramp-in's end (exclusive)
        off[a:b] = carry - np.cumsum(stand[a:b] * move[a:b])
        held = off[b - 1]
        left = np.flatnonzero(stand[b:e] < STAND_FULL)
        leave = b + int(left[0]) if len(left) else e
        off[b:leave] = held
        stop = min(e, n, leave + ROOT_RELEASE_FRAMES)
        off[leave:stop] = _fade(held, stop - leave)
        prev_end = e
    return off


def _fade(value: complex, n: int) -> np.ndarray:
    """`value` fading linearly to zero over ROOT_RELEASE_FRAMES, its first `n` frames."""
    return value * np.maximum(0.0, 1.0 - np.arange(1, n + 1) / ROOT_RELEASE_FRAMES)


def settled_feet(j_xz: np.ndarray, j_y: np.ndarray, stand: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Frames `[N,2]` (bool, left and right foot) on which a foot has settled in a stand: in a run of fully
    standing frames (`stand [N]` weight), from the first frame its heel and toe joints (from `j_xz`
    complex `[N,31]`, `j_y [N,31]`, network cm) moved less than SETTLE_CM over the last SETTLE_WINDOW
    frames, to the run's end; not in the stand a character starts in. `ends` are the characters' frame ends
    (runs and windows never cross them)."""
    N = len(stand)
    full = stand >= STAND_FULL
    if not full.any():
        return np.zeros((N, 2), bool)
    starts = np.r_[0, ends[:-1]]
    char_start = np.repeat(starts, np.diff(np.r_[0, ends]))
    back = np.maximum(np.arange(N) - SETTLE_WINDOW, char_start)
    # how far each foot moved over the window, on the fully standing frames only (no other frame reads it)
    rows = np.flatnonzero(full)
    moved = np.full((N, 2), np.inf)
    moved[rows] = (
        np.linalg.norm(_feet(j_xz, j_y, rows) - _feet(j_xz, j_y, back[rows]), axis=-1).reshape(-1, 2, 2).max(-1)
    )
    run_start = full & ~np.r_[False, full[:-1]]
    run_start[starts] = full[starts]
    first = np.maximum.accumulate(np.where(run_start, np.arange(N), 0))  # each frame's run start
    idx = np.where(full[:, None] & (moved < SETTLE_CM), np.arange(N)[:, None], -1)
    since = np.maximum.accumulate(idx, axis=0)  # the latest settled frame so far
    # The stand a character starts in is left out: its pose blends from the given one into the network's
    # (held there, a raised foot of a mid-stride pose popped 4.1 cm in a frame on release).
    return full[:, None] & (since >= first[:, None]) & (first != char_start)[:, None]


def plant_standing_feet(
    contacts: np.ndarray, j_xz: np.ndarray, j_y: np.ndarray, stand: np.ndarray, ends: np.ndarray
) -> np.ndarray:
    """Contacts `[N,4]` with the feet of fully standing frames (`stand [N]` weight) that barely move
    planted: the foot joints' speed from `j_xz` (complex `[N,31]`) and `j_y` `[N,31]` (network cm);
    `ends` are the characters' frame ends (a character's first frame has no speed)."""
    full = stand >= STAND_FULL
    rows = np.flatnonzero(full[1:]) + 1  # the foot speeds of fully standing frames (no other frame reads them)
    if not len(rows):
        return contacts.copy()
    speed = np.zeros((len(stand), 4))
    speed[rows] = np.linalg.norm(_feet(j_xz, j_y, rows) - _feet(j_xz, j_y, rows - 1), axis=-1)
    speed[ends[:-1]] = 0.0
    still = full[:, None] & (speed < STAND_FOOT_SPEED_CM)
    return np.where(still, np.maximum(contacts, 1.0), contacts)


def _feet(j_xz: np.ndarray, j_y: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """The foot joints' positions `[len(rows),4,3]` (x, y, z) on frames `rows` of `j_xz` (complex `[N,31]`), `j_y`."""
    feet = list(layout.FOOT_JOINTS)
    c, y = j_xz[rows][:, feet], j_y[rows][:, feet]
    return np.stack([c.real, y, c.imag], -1)


def _motion(
    sk: sk_mod.Skeleton, p: Prepared, series: dict, joints: np.ndarray, rotations: np.ndarray, timed_out: bool
) -> CharacterMotion:
    return CharacterMotion(
        id=p.spec.id,
        fps=p.spec.output_fps,
        root_position_cm=series["root"],
        root_yaw_rad=np.mod(series["yaw"] + np.pi, 2 * np.pi) - np.pi,
        joint_positions_cm=joints,
        joint_rotations=rotations,
        contacts=np.clip(series["contacts"], 0, 1),
        phase_rad=np.mod(series["phase"], 2 * np.pi),
        path_distance_cm=np.maximum.accumulate(np.maximum(series["progress"] - p.lead_in_cm, 0.0)),
        bone_offsets_cm=to_world(sk.rest_translation_cm, p.spec.scale),
        warnings=[TIMED_OUT_WARNING] if timed_out else [],
    )


def resample(series: dict, fps: int) -> dict:
    """60 fps series to `fps`: linear for vectors `[T, ...]`, slerp for `local` quaternions, component-major
    `[4, 31, T]` (time last)."""
    T = len(series["yaw"])
    if fps == INTERNAL_FPS or T < 2:
        return series
    n = int(np.floor((T - 1) * fps / float(INTERNAL_FPS))) + 1
    t = np.arange(n) * float(INTERNAL_FPS) / fps
    i0 = np.minimum(t.astype(np.int64), T - 2)
    f = t - i0
    out = {}
    for key, val in series.items():
        if key == "local":
            out[key] = quat.slerp_cmajor(val[..., i0], val[..., i0 + 1], f)
        else:
            ff = f.reshape((-1,) + (1,) * (val.ndim - 1))
            out[key] = val[i0] * (1 - ff) + val[i0 + 1] * ff
    return out
