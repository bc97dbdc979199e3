"""Legs that do not pass through each other (issue 15): a minimum separation of the shins in the foot IK.

Side steps and strafing make the network cross its legs (crossover steps are natural), and it sometimes crosses
them through each other: measured on a 6 m strafe 90 degrees off the path, the two knee-to-heel segments came
within 0.01 cm with foot IK on (0.3 cm without), over 51 of 471 frames (issue 15's probe: heels crossing by
up to 24 cm). Where the shins' centre lines come closer than `MIN_SHIN_GAP_CM`, the swing leg's heel target
(the leg less in contact) is moved along the character's forward axis, to the side of the stance shin it is
already on, by what is missing; the move is spread over neighbouring frames so it never pops. Network cm.
"""

from __future__ import annotations

import numpy as np

from . import layout

# The shins' centre lines are kept this far apart (network cm; the quality target is 4 cm x scale).
MIN_SHIN_GAP_CM = 5.0
# A move of the heel target moves the shins' closest point by about the share of the shin below it (the knee
# follows partly): the move is divided by that share, at least this (so a crossing at the knee is not flung).
MIN_LEVER = 0.35
SPREAD_HALF_FRAMES = 4  # the moves ramp in and out over 2*4+1 frames (chosen: no pop at the 60 fps)


def closest_points(p0, p1, q0, q1):
    """Closest points of the segments `p0-p1` and `q0-q1` (`[N,3]` each): `(gap [N], s [N], t [N], cp, cq)`
    with `cp = p0 + s (p1 - p0)` and `cq = q0 + t (q1 - q0)`, `s, t` in [0, 1]."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e = np.einsum("ij,ij->i", d1, d1), np.einsum("ij,ij->i", d2, d2)
    b, c, f = np.einsum("ij,ij->i", d1, d2), np.einsum("ij,ij->i", d1, r), np.einsum("ij,ij->i", d2, r)
    denom = np.maximum(a * e - b * b, 1e-9)
    s = np.clip((b * f - c * e) / denom, 0.0, 1.0)
    t = (b * s + f) / np.maximum(e, 1e-9)
    s = np.where(
        t < 0.0,
        np.clip(-c / np.maximum(a, 1e-9), 0.0, 1.0),
        np.where(t > 1.0, np.clip((b - c) / np.maximum(a, 1e-9), 0.0, 1.0), s),
    )
    t = np.clip(t, 0.0, 1.0)
    cp, cq = p0 + d1 * s[:, None], q0 + d2 * t[:, None]
    return np.linalg.norm(cp - cq, axis=-1), s, t, cp, cq


def _events(mask: np.ndarray, bounds) -> list[tuple[int, int]]:
    """Runs `[a, b)` of True in `mask [N]`, split at the animations' `bounds`."""
    out = []
    for lo, hi in bounds:
        m = np.r_[False, mask[lo:hi], False].astype(np.int8)
        edges = np.flatnonzero(np.diff(m))
        out += [(lo + a, lo + b) for a, b in zip(edges[::2], edges[1::2])]
    return out


def heel_moves(g_pos: np.ndarray, contacts: np.ndarray, bounds) -> np.ndarray | None:
    """Moves `[N,2,3]` (left, right leg) of the heel targets that open the shins to `MIN_SHIN_GAP_CM`, from the
    solved pose's joint positions `g_pos [N,>=11,3]` and `contacts [N,4]`; None where nothing is too close."""
    from .ik import spread_animations  # the foot IK's time filter (imported late: ik imports this module)

    kl, hl, kr, hr = (g_pos[:, j] for j in (layout.KNEE_L, layout.HEEL_L, layout.KNEE_R, layout.HEEL_R))
    gap, s, t, cp, cq = closest_points(kl, hl, kr, hr)
    need = np.maximum(MIN_SHIN_GAP_CM - gap, 0.0)
    if not need.any():
        return None
    across = g_pos[:, layout.HIP_L] - g_pos[:, layout.HIP_R]
    fwd = np.stack([-across[:, 2], np.zeros(len(across)), across[:, 0]], -1)  # across x up
    fwd /= np.maximum(np.linalg.norm(fwd, axis=-1, keepdims=True), 1e-9)
    depth = np.einsum("ij,ij->i", cp - cq, fwd)  # the left shin ahead of the right (> 0) or behind
    c = np.asarray(contacts)
    left_swings = c[:, [layout.CONTACT_HEEL_L, layout.CONTACT_TOE_L]].max(1) <= c[
        :, [layout.CONTACT_HEEL_R, layout.CONTACT_TOE_R]
    ].max(1)
    push = np.zeros((len(gap), 2))  # signed move along fwd, per leg
    for a, b in _events(need > 0, bounds):
        side = 1.0 if depth[a:b].sum() >= 0 else -1.0  # keep the side it is on for the whole crossing
        lever = np.maximum(np.where(left_swings[a:b], s[a:b], t[a:b]), MIN_LEVER)
        amount = need[a:b] / lever
        push[a:b, 0] = np.where(left_swings[a:b], side * amount, 0.0)
        push[a:b, 1] = np.where(left_swings[a:b], 0.0, -side * amount)
    spread = spread_animations(np.maximum(push, 0.0), bounds, SPREAD_HALF_FRAMES) - spread_animations(
        np.maximum(-push, 0.0), bounds, SPREAD_HALF_FRAMES
    )
    return spread[..., None] * fwd[:, None, :]
