"""Foot IK: contact-driven foot locking, two-joint leg IK, feet kept above the terrain.

Runs on a whole animation at once (frames are the batch axis), after the rotations have been fitted to the
network's pose. For each foot: while its heel (or, at push-off, its toe) is in contact, the foot is held
where it touched down; on release the hold fades out over `FADE_FRAMES`. While planted, heel and toe each
keep their animated height above the ground the network assumed under them (its root height moved by
`NETWORK_TERRAIN_GAIN` of the terrain's offset), but over the terrain under each: the foot is pitched about
the heel by the ground line's rise from heel to toe (at most `MAX_PITCH_RAD`; the toe lock then holds the
pitched toe) and moved vertically by the lower of the two joints' moves. The heel target is also kept
`HEEL_CLEARANCE_CM` above the terrain and the toe `TOE_CLEARANCE_CM` (a lift spread over frames, hips
lowered where a leg cannot reach); hip and knee are solved analytically in the leg's own plane (Holden's
two-joint IK), the foot takes its animated world orientation with that pitch, then is pitched up about the
heel if the toe would still go through the ground. Output rotations and positions stay consistent:
positions are always rebuilt by FK from the rotations.
"""

from __future__ import annotations

import threading

import numpy as np

from . import finish_buffers, ik_kernels, layout, shins
from . import skeleton as S

CONTACT_THRESHOLD = 0.5  # the contact outputs were trained on 0/1 labels: the midpoint
FADE_FRAMES = 10  # a released hold fades out over a sixth of a second; chosen, not measured
# Heel (ankle joint) and toe kept this far above the terrain. Chosen below the planted heights of mocap
# (quality.md: heel 8-11 cm, toe 3-4.4) and above the penetration bounds quality.md counts (heel 5, toe 2),
# so a planted foot is never lifted and a foot is never counted as through the ground.
HEEL_CLEARANCE_CM = 6.0
TOE_CLEARANCE_CM = 3.0
NETWORK_TERRAIN_GAIN = 0.5  # share of the terrain's offset from the root height the network's feet already follow
MAX_PITCH_RAD = np.radians(30.0)  # most a planted foot is pitched to follow the ground line
# Target pitches stay within arcsin(0.95) = 72 degrees of horizontal, where arcsin is still well conditioned
# (a foot is never turned vertical); chosen, not measured.
MAX_PITCH_SINE = 0.95
# A leg is asked to reach at most this share of its full length (hip to knee to heel), so the two-joint
# solve stays off the straight-leg singularity; the rest lowers the hips. Chosen, not measured.
MAX_REACH = 0.995
SPREAD_HALF_FRAMES = 3  # a terrain lift and a hip drop are spread over 2*3+1 frames (no pops); chosen
SHIN_PASSES = 3  # shin separation (shins.py): each pass re-measures the solved legs; 3 met 5 cm on the strafe
# (hip, knee, heel, toe, heel contact column, toe contact column) per leg.
LEGS = (
    (S.HIP_L, S.KNEE_L, S.HEEL_L, S.TOE_L, layout.CONTACT_HEEL_L, layout.CONTACT_TOE_L),
    (S.HIP_R, S.KNEE_R, S.HEEL_R, S.TOE_R, layout.CONTACT_HEEL_R, layout.CONTACT_TOE_R),
)


def two_joint(
    a: np.ndarray,
    b: np.ndarray,
    c: np.ndarray,
    t: np.ndarray,
    a_gr: np.ndarray,
    b_gr: np.ndarray,
    a_lr: np.ndarray,
    b_lr: np.ndarray,
    eps: float = 0.01,
) -> tuple[np.ndarray, np.ndarray]:
    """Local rotations `[...,4]` of joints a (hip) and b (knee) that bring c (heel) to t, keeping the leg's
    plane. Positions `[...,3]` (cm), `a_gr`, `b_gr` global and `a_lr`, `b_lr` local rotations `[...,4]`.
    The hip-target distance is kept `eps` cm (chosen) inside the reachable range, so the triangle never
    degenerates."""
    args = [np.asarray(x, np.float64) for x in (a, b, c, t, a_gr, b_gr, a_lr, b_lr)]
    shape = np.broadcast_shapes(*(x.shape[:-1] for x in args))
    rows = [np.ascontiguousarray(np.broadcast_to(x, shape + x.shape[-1:])).reshape(-1, x.shape[-1]) for x in args]
    hip, knee = np.empty((len(rows[0]), 4)), np.empty((len(rows[0]), 4))
    ik_kernels.two_joint(rows[0], rows[1], rows[2], rows[3], rows[4], rows[5], rows[6], rows[7], float(eps), hip, knee)
    return hip.reshape(shape + (4,)), knee.reshape(shape + (4,))


def _leg_offsets(heel, toe, hc, tc, first):
    """One leg over all animations at once: `heel`, `toe` `[N,3]`, contacts `hc`, `tc` `[N]` bool, `first`
    `[N]` bool (True on each animation's first frame) -> offsets `[N,3]`. Vectorised over contact intervals;
    only the carry of a fading hold into the next touchdown is a (short) recurrence."""
    N = len(heel)
    off = np.zeros((N, 3))
    inc = hc | tc
    starts = np.flatnonzero(inc & ~(np.r_[False, inc[:-1]] & ~first))
    if not len(starts):
        return off
    ends = np.flatnonzero(inc & ~(np.r_[inc[1:], False] & ~np.r_[first[1:], True])) + 1  # exclusive
    anim = np.cumsum(first) - 1
    # Heel phase: from the touchdown while the heel stays down (only if the heel touched down first).
    nonheel = np.r_[np.flatnonzero(~hc), N]  # N: the heel never lifts again
    next_lift = nonheel[np.searchsorted(nonheel, starts)]
    H = np.where(hc[starts], np.minimum(next_lift, ends), starts)
    has_heel, has_toe = starts < H, ends > H
    Hm1, Hc = np.maximum(H - 1, 0), np.minimum(H, N - 1)
    S, E1 = starts, ends - 1
    # Offset at an interval's last frame, without the carry (it adds linearly).
    base = np.where(
        ~has_heel[:, None],
        toe[S] - toe[E1],
        np.where(has_toe[:, None], toe[Hc] + heel[S] - heel[Hm1] - toe[E1], heel[S] - heel[E1]),
    )
    # A hold still fading out when the next touchdown comes is carried into the new lock.
    gap = np.r_[FADE_FRAMES, starts[1:] - ends[:-1]]
    same = np.r_[False, anim[starts[1:]] == anim[starts[:-1]]]
    w = np.where(same & (gap < FADE_FRAMES), np.maximum(0.0, 1.0 - (gap + 1) / FADE_FRAMES), 0.0)
    carry = np.zeros((len(starts), 3))
    for i in np.flatnonzero(w > 0):  # ascending, so carry[i - 1] is final
        carry[i] = w[i] * (base[i - 1] + carry[i - 1])
    toe_lock = np.where(has_heel[:, None], toe[Hc] + heel[S] - heel[Hm1], toe[S]) + carry
    # Frames: the interval each belongs to (or last ended, for the fade after a release).
    k = np.cumsum(np.isin(np.arange(N), starts)) - 1
    valid = (k >= 0) & (anim == anim[S[np.maximum(k, 0)]])
    kk = np.maximum(k, 0)
    f = np.arange(N)
    in_heel = valid & inc & (f < H[kk])
    in_toe = valid & inc & ~in_heel
    off[in_heel] = heel[S[kk[in_heel]]] + carry[kk[in_heel]] - heel[in_heel]
    off[in_toe] = toe_lock[kk[in_toe]] - toe[in_toe]
    d = f - ends[kk]
    fading = valid & ~inc & (d >= 0) & (d < FADE_FRAMES)
    off[fading] = (base[kk[fading]] + carry[kk[fading]]) * (1.0 - (d[fading] + 1) / FADE_FRAMES)[:, None]
    return off


def foot_anchor_offsets(
    heel: np.ndarray, toe: np.ndarray, contacts: np.ndarray, bounds: list[tuple[int, int]] | None = None
) -> np.ndarray:
    """How far to move each foot, per frame, so its locked joint stays where it touched down.

    `heel`, `toe` `[N,2,3]` animated positions of both feet, `contacts [N,4]`; `bounds` splits the frames
    into separate animations (`[(start, end), ...]`; locks never cross them). Returns offsets `[N,2,3]`;
    the vertical part is zero (locks hold a foot horizontally, the terrain clamp comes after).
    While the heel is down the heel is held; when the heel lifts with the toe still down, the toe is held
    from there on (the foot rolls over it); on release the hold fades out over `FADE_FRAMES`."""
    N = len(heel)
    first = np.zeros(N, bool)
    first[[a for a, b in (bounds or [(0, N)]) if b > a]] = True
    off = np.zeros((N, 2, 3))
    hc = contacts[:, layout.CONTACT_HEELS] > CONTACT_THRESHOLD
    tc = contacts[:, layout.CONTACT_TOES] > CONTACT_THRESHOLD
    heel, toe = np.asarray(heel, np.float64), np.asarray(toe, np.float64)
    for leg in range(2):  # compiled (ik_kernels.leg_offsets: `_leg_offsets`, interval by interval)
        ik_kernels.leg_offsets(heel[:, leg], toe[:, leg], hc[:, leg], tc[:, leg], first, FADE_FRAMES, off[:, leg])
    off[..., 1] = 0.0
    return off


def _planted_heights(heel_y, toe_y, ground_heel, ground_toe, ground_ref):
    """Heights `[...]` a planted heel and toe keep above the terrain under them: their animated heights
    above the ground the network assumed there. That ground is not its root height (`ground_ref`) but that
    height moved by NETWORK_TERRAIN_GAIN of the terrain's offset from it: the network sees the terrain and
    already raises a foot over higher ground by about half the difference (measured on the rough scene:
    regression slopes 0.40-0.53 of animated foot height on terrain offset, per joint and leg)."""
    heel_net = ground_ref + NETWORK_TERRAIN_GAIN * (ground_heel - ground_ref)
    toe_net = ground_ref + NETWORK_TERRAIN_GAIN * (ground_toe - ground_ref)
    return heel_y - heel_net, toe_y - toe_net


def pitch_to_ground(v: np.ndarray, rise: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Rotations `[...,4]` pitching foot vectors `v [...,3]` (heel to toe) about the heel, in the foot's
    vertical plane, so the toe rises `rise [...]` cm more relative to the heel than in `v` (the terrain
    under the toe minus the terrain under the heel): the animated pitch is kept relative to the ground line.
    The change is limited to `MAX_PITCH_RAD` and scaled by `weight [...]` (1 while planted)."""
    shape = v.shape[:-1]
    rows = [np.ascontiguousarray(np.broadcast_to(x, shape), np.float64).reshape(-1) for x in (rise, weight)]
    out = np.empty((rows[0].size, 4))
    v3 = np.ascontiguousarray(v, np.float64).reshape(-1, 3)
    ik_kernels.pitch_to_ground(v3, rows[0], rows[1], MAX_PITCH_RAD, MAX_PITCH_SINE, out)  # compiled, per row
    return out.reshape(shape + (4,))  # a positive rotation about (v x up) lifts v


def solve(
    sk: S.Skeleton,
    hips: np.ndarray,
    local: np.ndarray,
    contacts: np.ndarray,
    heights_fn,
    bounds: list[tuple[int, int]] | None = None,
    ground_ref: np.ndarray | None = None,
    hold: np.ndarray | None = None,
    overwrite: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Foot IK over whole animations. `hips [N,3]` (cm), `local [N,31,4]`, `contacts [N,4]`,
    `heights_fn(xz[N,...,2]) -> [N,...]` (network scale), `bounds` as in `foot_anchor_offsets`,
    `ground_ref [N]` the ground height the network posed the feet against (its root height: the mean
    terrain height under the trajectory), `hold [N,2]` (bool) frames on which a whole foot stays as it is on
    the first frame of each held run (heel, toe and orientation: a settled foot in a stand, blended in and
    out over `FADE_FRAMES`). Returns new (local rotations, hips). With `overwrite` a float64 `local` is solved
    in place and returned (no copy: a fresh array's pages cost about 1 us per 4 KB here)."""
    local = local if overwrite and local.dtype == np.float64 else np.array(local, np.float64)
    hips = np.array(hips, np.float64)
    bounds = bounds or [(0, len(hips))]
    g_rot, g_pos = _fk_legs(sk, hips, local, "ik_pre")
    heel = g_pos[:, [S.HEEL_L, S.HEEL_R]]
    foot_rot = g_rot[:, [S.HEEL_L, S.HEEL_R]]
    if hold is not None and np.any(hold):
        heel, foot_rot = hold_feet(heel, foot_rot, np.asarray(hold, bool), bounds)
        v = _rotate(foot_rot, np.stack([sk.rest_translation_cm[S.TOE_L], sk.rest_translation_cm[S.TOE_R]]))
    else:
        v = g_pos[:, [S.TOE_L, S.TOE_R]] - heel  # heel -> toe, [N,2,3]
    pitch = np.zeros(v.shape[:-1] + (4,))
    pitch[..., 0] = 1.0
    v_p = v
    off = foot_anchor_offsets(heel, heel + v_p, contacts, bounds)
    if ground_ref is not None:
        # A planted foot stands on the terrain under it, not on the ground the network assumed: heel and toe
        # each keep their animated height above that ground, over their own ground, the foot pitched about
        # the heel (within MAX_PITCH_RAD) to follow the ground line between them. Twice: the pitch moves the
        # toe, and the locks are re-taken on the pitched toe (so the toe hold holds the real toe). Fades in
        # and out with the contact; nothing moves on flat ground.
        on = (contacts[:, layout.CONTACT_HEELS] > CONTACT_THRESHOLD) | (
            contacts[:, layout.CONTACT_TOES] > CONTACT_THRESHOLD
        )
        planted = spread_animations(on, bounds, FADE_FRAMES // 2)
        heel_y, v64 = np.ascontiguousarray(heel[..., 1]), np.ascontiguousarray(v, np.float64)
        ref, weight = np.ascontiguousarray(ground_ref, np.float64), np.ascontiguousarray(planted, np.float64)
        for _ in range(2):
            ground_heel = np.ascontiguousarray(heights_fn((heel + off)[..., [0, 2]]), np.float64)
            ground_toe = np.ascontiguousarray(heights_fn((heel + v_p + off)[..., [0, 2]]), np.float64)
            # _planted_heights, the rise, pitch_to_ground and the pitched vector in one compiled pass
            pitch, v_p = np.empty(v.shape[:-1] + (4,)), np.empty(v.shape)
            ik_kernels.ground_pitch(
                heel_y, v64, ground_heel, ground_toe, ref, weight, NETWORK_TERRAIN_GAIN, MAX_PITCH_RAD,
                MAX_PITCH_SINE, pitch, v_p,
            )  # fmt: skip
            off = foot_anchor_offsets(heel, heel + v_p, contacts, bounds)
    target_heel = heel + off
    target_toe = heel + v_p + off
    ground_heel = heights_fn(target_heel[..., [0, 2]])
    ground_toe = heights_fn(target_toe[..., [0, 2]])
    if ground_ref is not None:
        # Heel and toe each ask for a vertical move (equal unless the pitch was limited): the foot takes the
        # lower, so neither floats because of the other; the clearance lift below raises it where needed. With
        # the lift that keeps heel and toe above the ground, one compiled pass (ik_kernels.plant_lift).
        lift = np.empty(ground_heel.shape)
        ik_kernels.plant_lift(
            heel_y, v64, target_heel, target_toe, np.ascontiguousarray(ground_heel, np.float64),
            np.ascontiguousarray(ground_toe, np.float64), ref, weight, NETWORK_TERRAIN_GAIN, HEEL_CLEARANCE_CM,
            TOE_CLEARANCE_CM, lift,
        )  # fmt: skip
    else:  # keep heel and toe above the ground
        lift = np.maximum(
            np.maximum(
                ground_heel + HEEL_CLEARANCE_CM - target_heel[..., 1],
                ground_toe + TOE_CLEARANCE_CM - target_toe[..., 1],
            ),
            0.0,
        )
    lift = spread_animations(lift, bounds, SPREAD_HALF_FRAMES)
    target_heel[..., 1] += lift
    # Lower the hips where a leg cannot reach its target (a foot on lower ground than the network assumed).
    reach = np.stack([sk.bone_lengths_cm[knee] + sk.bone_lengths_cm[heel_j] for _, knee, heel_j, *_ in LEGS])
    hip_pos = g_pos[:, [S.HIP_L, S.HIP_R]]
    excess = np.linalg.norm(target_heel - hip_pos, axis=-1) - MAX_REACH * reach[None]
    drop = spread_animations(np.maximum(excess.max(1, keepdims=True), 0.0), bounds, SPREAD_HALF_FRAMES)[:, 0]
    if np.any(drop > 0):
        hips[:, 1] -= drop
        g_rot, g_pos = _fk_legs(sk, hips, local, "ik_pre")  # the first FK's results are all copied out
    # Both legs at once: they are separate chains below the hips.
    # the hips' and knees' local rotations before the solve: one gather of the four joints, each a view of it
    hk = [j for leg in LEGS for j in leg[:2]]
    before = local[:, hk]
    pre_rot, pre_pos, pre_hip_knee = g_rot, g_pos, {j: before[:, i] for i, j in enumerate(hk)}

    def solve_legs(targets: np.ndarray) -> None:
        for leg, (hip, knee, heel_j, _, _, _) in enumerate(LEGS):
            local[:, hip], local[:, knee] = two_joint(
                pre_pos[:, hip],
                pre_pos[:, knee],
                pre_pos[:, heel_j],
                targets[:, leg],
                pre_rot[:, hip],
                pre_rot[:, knee],
                pre_hip_knee[hip],
                pre_hip_knee[knee],
            )

    solve_legs(target_heel)
    g_rot, g_pos = _fk_legs(sk, hips, local, "ik_post")
    for _ in range(SHIN_PASSES):  # shins that pass through each other: open them (shins.py), re-solve
        moves = shins.heel_moves(g_pos, contacts, bounds)
        if moves is None:
            break
        target_heel = target_heel + moves
        solve_legs(target_heel)
        g_rot, g_pos = _fk_legs(sk, hips, local, "ik_post")
    # The foot keeps that orientation, pitched up about the heel where the toe would still go through the
    # ground (a foot lifted off a steep upslope, a slope steeper than MAX_PITCH_RAD); compiled per frame.
    heels, knees = [leg[2] for leg in LEGS], [leg[1] for leg in LEGS]
    toe_rest = sk.rest_translation_cm[[leg[3] for leg in LEGS]]
    heel_pos = np.ascontiguousarray(g_pos[:, heels])
    feet, toes = np.empty(pitch.shape), np.empty(heel_pos.shape)
    ik_kernels.feet_toes(np.ascontiguousarray(pitch), np.ascontiguousarray(foot_rot), toe_rest, heel_pos, feet, toes)
    ground_toe = np.ascontiguousarray(heights_fn(toes[..., [0, 2]]), np.float64)
    out = np.empty(feet.shape)
    ik_kernels.toe_lift(
        feet,
        heel_pos,
        toe_rest,
        ground_toe,
        np.ascontiguousarray(g_rot[:, knees]),
        TOE_CLEARANCE_CM,
        MAX_PITCH_SINE,
        out,
    )
    local[:, heels] = out
    for name in ("ik_pre", "ik_post"):  # nothing reads the FKs' arrays now (pre_* go with this frame)
        _give_fk(name)
    return local, hips


_FK_BUFFERS = threading.local()  # per thread: the pooled arrays of the FK calls in flight (`_fk_legs`)


def _fk_legs(sk: S.Skeleton, hips: np.ndarray, local: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray]:
    """`S.forward_kinematics(sk, hips, local, upto=S.LEG_JOINTS_END)` (float64 `local [N,31,4]`) into joint-major
    arrays from `finish_buffers` (the same compiled pass, the same numbers): `name` "ik_pre" (the leg FK before the
    solve) or "ik_post" (each after it), each call of a name reusing its memory."""
    from . import finish_kernels

    held = getattr(_FK_BUFFERS, name, None)
    n = len(local)
    if held is None or held[0].shape[1] != n:
        if held is not None:
            _give_fk(name)
        held = (finish_buffers.take(name + "_rot", n, (31, 4), 1), finish_buffers.take(name + "_pos", n, (31, 3), 1))
        setattr(_FK_BUFFERS, name, held)
    rot, pos = held[0].transpose(1, 0, 2), held[1].transpose(1, 0, 2)
    root_rows = np.broadcast_to(np.asarray(hips, np.float64), (n, 3))
    finish_kernels.fk(root_rows, local, sk.parents, sk.rest_translation_cm, S.LEG_JOINTS_END, rot, pos)
    return rot, pos


def _give_fk(name: str) -> None:
    held = getattr(_FK_BUFFERS, name, None)
    if held is not None:
        setattr(_FK_BUFFERS, name, None)
        finish_buffers.give(name + "_rot", held[0], 1)
        finish_buffers.give(name + "_pos", held[1], 1)


def hold_feet(
    heel: np.ndarray, rot: np.ndarray, hold: np.ndarray, bounds: list[tuple[int, int]]
) -> tuple[np.ndarray, np.ndarray]:
    """Heel positions `[N,2,3]` and foot global rotations `[N,2,4]` held, on the frames of `hold [N,2]`, as
    on the first frame of each held run; blended in before a run and out after it over FADE_FRAMES (the
    contact fade). Each animation of `bounds` on its own: nothing reaches across them, so a character's
    result never depends on which characters share its block."""
    out_heel, out_rot = heel.copy(), rot.copy()
    spread = spread_animations(hold, bounds, FADE_FRAMES // 2)  # [N,2] every animation's at once
    for a, b in bounds:
        for leg in range(2):
            h = hold[a:b, leg]
            if b > a and h.any():  # one compiled pass per leg (ik_kernels.hold_leg)
                w = np.ascontiguousarray(spread[a:b, leg])
                ik_kernels.hold_leg(
                    heel[a:b, leg], rot[a:b, leg], h, w, FADE_FRAMES, out_heel[a:b, leg], out_rot[a:b, leg]
                )
    return out_heel, out_rot


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """`quat.rotate(q, v)` for rotations `q [...,4]` and vectors `v` broadcasting to `[...,3]`, compiled per row
    (`ik_kernels.rotate`, the same bits): one pass instead of about twenty numpy passes."""
    shape = q.shape[:-1]
    qr = np.ascontiguousarray(q, np.float64).reshape(-1, 4)
    vr = np.ascontiguousarray(np.broadcast_to(np.asarray(v, np.float64), shape + (3,))).reshape(-1, 3)
    out = np.empty((len(qr), 3))
    ik_kernels.rotate(qr, vr, out)
    return out.reshape(shape + (3,))


def spread_animations(values: np.ndarray, bounds: list[tuple[int, int]], half: int) -> np.ndarray:
    """`_spread(values[a:b], half)` of every animation `(a, b)` of `bounds` (which cover `values [N,...]` in
    order), float64, in one compiled call (`ik_kernels.spread`: the same bits as scipy's filters, without their
    per-call cost, which was paid about ten times per character)."""
    v = np.asarray(values, np.float64)
    flat = np.ascontiguousarray(v.reshape(len(v), -1))
    out = flat.copy()
    if bounds:
        ab = np.array(bounds, np.int64).reshape(-1, 2)
        ik_kernels.spread(flat, np.ascontiguousarray(ab[:, 0]), np.ascontiguousarray(ab[:, 1]), half, out)
    return out.reshape(v.shape)


def _spread(values, half: int):
    """A running max then a box filter, both `2*half+1` frames wide along time: a lift or a contact spreads
    smoothly over its neighbouring frames, so clamping never pops and contacts fade in and out."""
    from scipy.ndimage import maximum_filter1d, uniform_filter1d

    values = np.asarray(values, np.float64)
    if len(values) < 3:
        return values
    size = 2 * half + 1
    return uniform_filter1d(maximum_filter1d(values, size, axis=0, mode="nearest"), size, axis=0, mode="nearest")
