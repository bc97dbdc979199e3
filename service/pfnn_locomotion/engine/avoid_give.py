"""Sideways gives within a corridor (issue 18, `avoid_corridor_cm`): a yielder meeting someone head-on steps
aside along its own path instead of waiting, at as many meetings as it has (engine/avoid.py decides when).

A character's gives are kept as `(s, side)` pairs in its *drawn* eased path's arc length (network cm): each
is a plateau of `half` around `s` with smooth ramps, to the side away from the one it meets. The eased path
is rebuilt from the drawn one with all of them (their sum clipped to the corridor, so the path never leaves
it), and what the plan had along the previous path (segments, the unavoided plan's distances) is carried
over through the drawn path's arc length."""

from __future__ import annotations

import dataclasses

import numpy as np

from . import avoid_yield as ay
from .avoid_graph import plan_xz
from .geometry import path as path_mod

# A sideways give ramps in and out over this much path (world cm) around the stretch where two pass.
CORRIDOR_RAMP_CM = 150.0
# Plan frames after a conflict begins in which the two are looked at for where they pass closest.
PASS_WINDOW = 120
# The other passes this close (world cm) to the yielder's line or closer: either side will do, the right.
SIDE_TIE_CM = 1.0


@dataclasses.dataclass
class Given:
    """A yielder's eased path with its gives: `path`, and `cum [M]` the new arc length at each sample of the
    drawn eased path (None while there is none: the drawn path itself)."""

    drawn: path_mod.EasedPath
    path: path_mod.EasedPath
    gives: tuple[tuple[float, float, float], ...] = ()  # (s on the drawn path, side +-1, half)
    cum: np.ndarray | None = None

    def to_drawn(self, d):
        """Current-path distances -> drawn-path ones."""
        return d if self.cum is None else np.interp(d, self.cum, self.drawn.s)

    def from_drawn(self, s):
        """Drawn-path distances -> current-path ones."""
        return s if self.cum is None else np.interp(s, self.drawn.s, self.cum)


def with_give(g: Given, corridor_cm: float, scale: float, s_meet: float, side: float, half: float) -> Given:
    """`g` with one more give: `s_meet` and `half` in network cm on the *current* path (as the plan sees
    it), `side` +1 (the path's right) or -1."""
    s0 = float(g.to_drawn(s_meet))
    gives = g.gives + ((s0, side, half),)
    drawn = g.drawn
    s = drawn.s
    ramp = CORRIDOR_RAMP_CM / scale
    total = np.zeros_like(s)
    for at, sd, hw in gives:
        rise = np.clip((s - (at - hw - ramp)) / ramp, 0, 1)
        fall = np.clip(((at + hw + ramp) - s) / ramp, 0, 1)
        ends = np.clip(np.minimum(s, drawn.length - s) / ramp, 0, 1)  # the drawn start and end stay put
        w = np.minimum(rise, fall) * ends
        total = total + sd * (w * w * (3 - 2 * w))  # smoothstep
    total = np.clip(total, -1.0, 1.0)
    right = np.stack([-drawn.tangent[:, 1], drawn.tangent[:, 0]], -1)
    moved = drawn.xz + (corridor_cm / scale) * total[:, None] * right
    cum = path_mod.polyline_length(moved)
    pts, s_new = path_mod.resample(moved)
    tan = path_mod.tangents(pts)
    orig_at = np.interp(s_new, cum, drawn.original_at)
    new = path_mod.EasedPath(xz=pts, s=s_new, tangent=tan, radius_cm=drawn.radius_cm, original_at=orig_at)
    return Given(drawn=drawn, path=new, gives=gives, cum=cum)


def remap(old: Given, new: Given, d):
    """Distances along `old`'s path -> along `new`'s (through the drawn path)."""
    return new.from_drawn(old.to_drawn(d))


def meeting(xz: np.ndarray, other_xz: np.ndarray, t_c: int) -> tuple[int, float]:
    """Where a head-on meeting that begins at frame `t_c` passes closest: its frame, and the side (+1 the
    yielder's right, -1 its left) *away* from the other there."""
    n = len(xz)
    t1 = min(t_c + PASS_WINDOW, n)
    theirs = np.vstack([other_xz, np.repeat(other_xz[-1:], max(0, t1 - len(other_xz)), 0)])[:t1]
    d = theirs[t_c:t1] - xz[t_c:t1]
    t_m = t_c + int(np.argmin(np.einsum("ij,ij->i", d, d)))
    v = ay.direction(xz, t_m)
    right = np.array([-v[1], v[0]])
    lateral = float((theirs[t_m] - xz[t_m]) @ right)
    return t_m, (1.0 if abs(lateral) < SIDE_TIE_CM else -float(np.sign(lateral)))


def give_sideways(p, corridor_cm: float, fixed, state, t_c: int, j: int, thr: float):
    """A sideways give for a head-on conflict with `j` that begins at frame `t_c`: the path given aside around
    where the two pass closest (a plateau of the threshold + 40 cm each side), the plan rebuilt along it, kept
    when it moves the first conflict with `j`'s track (in `fixed`, an `avoid_fixed.Fixed`) further along the path
    (one it makes with another is resolved in the next round, as a wait's is).
    `state`: `(segments, directing, plan, xz, Given)`. Returns `(segments, plan, xz, Given, notes)` or None."""
    segs, directing, plan, xz, given = state
    sc = p.spec.scale
    t_m, side = meeting(xz, fixed.tracks[j].xz, t_c)
    s_m = float(plan.distance_cm[min(t_m, plan.frames - 1)])
    s_c = float(plan.distance_cm[min(t_c, plan.frames - 1)])
    new = with_give(given, corridor_cm, sc, s_m, side, (thr + 40.0) / sc)
    segs2 = [
        dataclasses.replace(
            sg, start_cm=float(remap(given, new, sg.start_cm)), end_cm=float(remap(given, new, sg.end_cm))
        )
        for sg in segs
    ]
    got = ay.replan_within(p, segs2, new.path, directing)
    if got is None:
        return None
    plan2, notes = got
    xz2 = plan_xz(new.path.xz, new.path.s, plan2.distance_cm, sc)
    c2 = fixed.first_conflict(xz2, set(fixed.ids) - {j})  # new conflicts with others come next
    if c2 is not None and float(plan2.distance_cm[min(c2[0], plan2.frames - 1)]) <= float(remap(given, new, s_c)):
        return None
    return segs2, plan2, xz2, new, notes
