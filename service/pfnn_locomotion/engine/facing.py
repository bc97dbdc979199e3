"""Which way a character faces, separately from where it goes (issue 15).

The path says where the root goes; the facing is shown to the network through its own trajectory-direction
inputs (the future samples' directions), as the reference runtime's strafe does, and the network turns and
steps by itself. A facing is a `Spec` `(kind, param)`: along the path, a fixed world direction, against the
path, or toward a point (network cm). Per plan frame the plan holds two specs and a blend weight, so a change
between segments turns the shown direction over `BLEND_FRAMES` (a turn in place over the whole turn).
Ground-plane points and directions are complex `x + i*z`, as in `controller.py`.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .controller import Controller

PATH, FIXED, BACKWARD, TARGET = 0, 1, 2, 3
KINDS = {"path": PATH, "fixed": FIXED, "backward": BACKWARD, "target": TARGET}
Spec = tuple[int, complex]  # (kind, param): param is a unit direction (FIXED) or a point in network cm (TARGET)
ALONG_PATH: Spec = (PATH, 0j)
# A facing change between segments is shown over this many frames, centred on the change (the issue asks
# for at least 20; the gait transitions use 20 too).
BLEND_FRAMES = 20
# Turning on the spot (walk gait at zero speed, the turn shown ahead): a probe measured 3-4 steps over
# 60-90 frames for 180 deg, the root about 20 frames behind the shown turn. The shown facing turns over
# TURN_BASE_FRAMES + TURN_FRAMES_PER_RAD x angle, then the character keeps stepping TURN_SETTLE_FRAMES more.
TURN_BASE_FRAMES = 30.0
TURN_FRAMES_PER_RAD = 60.0 / np.pi  # 90 frames for 180 deg, 45 for 45 deg
TURN_SETTLE_FRAMES = 30


# Strafing, the network's root trails the shown trajectory in its own facing direction (measured on `strafe`,
# walk facing 90 deg off a straight path: 6 cm behind the path on average, path deviation mean 4.9 cm / max
# 10.0 against 3 / 10): a steady offset the controller's proportional pull (CROSS_TRACK) leaves. Rows whose
# shown facing is off the path integrate their offset from it in the path's frame (x along the tangent, so it
# follows a curve), weighted by |sin| of that angle (0 facing along or against the path: those rows are
# untouched), and the shown future positions aim that much further the other way.
# The offset grows with the speed (a stand has none): the integral is taken, and shown, in proportion to
# the planned speed up to CROSS_FULL_SPEED (cm/frame), so it fades as a character stops at an end.
CROSS_INTEGRAL_GAIN = 0.05
CROSS_INTEGRAL_CM = 15.0  # the integral's magnitude is clamped to this (network cm)
CROSS_FULL_SPEED = 1.0
CROSS_EXTRA_PULL = 1.0  # ...and the proportional pull of those rows is this much stronger (x |sin|)


def cross_integral(total: np.ndarray, cross: np.ndarray, side: np.ndarray, tangent: np.ndarray) -> np.ndarray:
    """The strafe offset integral `[B]` (complex, network cm, in the path's frame: real along the tangent) after
    a frame: `total` before, the root's offset from the path `cross` (world), the path's `tangent` at the first
    future sample (complex units) and `side`, the row's weight (`steer`: |sin| of the shown facing off the
    path x the speed ramp)."""
    total = total + CROSS_INTEGRAL_GAIN * side * (cross * np.conj(tangent))
    n = np.abs(total)
    return total * np.minimum(1.0, CROSS_INTEGRAL_CM / np.maximum(n, 1e-9))


def cross_lead(total: np.ndarray, cross: np.ndarray, off: np.ndarray, tangent: np.ndarray, ramp: np.ndarray):
    """How much further `[B]` (complex, world) the future samples aim: the integral (`total`, path frame) at
    the speed ramp `ramp`, plus the stronger pull on the root's offset `cross` by `off` (|sin| of the shown
    facing off the path, the first future sample's `tangent`)."""
    return total * tangent * ramp + CROSS_EXTRA_PULL * off * cross


# Facing off the path, the root's yaw is also pulled toward the direction of motion: 3-5 deg strafing 90 deg
# off, 5-8 deg facing a target 140 deg off (face_target_pass). The same rows integrate the root's facing error
# against the facing asked now, and the shown future directions are turned by it, in proportion to the planned
# speed as the offset's lead (so a turn on the spot after arriving is shown as asked).
YAW_INTEGRAL_GAIN = 0.06
YAW_INTEGRAL_RAD = np.radians(15.0)


def yaw_integral(total: np.ndarray, asked: np.ndarray, actual: np.ndarray, side: np.ndarray) -> np.ndarray:
    """The facing error integral `[B]` (rad, a turn of the complex directions) after a frame: `total` before,
    the facing asked now `asked` and the root's `actual` (complex units), weighted by `side` as in
    `cross_integral`."""
    return np.clip(total + YAW_INTEGRAL_GAIN * side * np.angle(asked / actual), -YAW_INTEGRAL_RAD, YAW_INTEGRAL_RAD)


def yaw_lead(total: np.ndarray, ramp: np.ndarray) -> np.ndarray:
    """The turn `[B]` (complex unit) applied to the shown directions: the integral `total` at the speed ramp."""
    return np.exp(1j * total * ramp)


def steer(c: Controller, fut_xz: np.ndarray, tangent: np.ndarray, plan_d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The future samples' positions and directions `[B,5]` (complex) a controller `c` shows: its planned
    facings (`Controller._facing_dirs`) on the path positions `fut_xz` with tangents `tangent`; rows facing off
    the path also get the leads of their integrals (`c.steer [B,2]`: offset, yaw), updated here from the last
    frame's offset `c.cross` and the root's yaw. `plan_d [B,7]` the plan's distances (now, the samples, next).
    The rows' weights are computed once a frame: `off` (|sin| of the shown facing off the path) and `ramp` (the
    planned speed up to CROSS_FULL_SPEED: the leads fade as a character stops)."""
    dirs = c._facing_dirs(tangent, fut_xz)
    if c.facing_flat is None:
        return fut_xz, dirs
    t0, shown, speed = tangent[:, 0], dirs[:, 0], (plan_d[:, 1] - plan_d[:, 0]) * 0.1
    off = np.abs((shown * np.conj(t0)).imag)
    ramp = np.minimum(speed / CROSS_FULL_SPEED, 1.0)
    side = off * ramp
    c.steer[:, 0] = cross_integral(c.steer[:, 0], c.cross, side, t0)
    tan_now = c.path_dir_flat.take(c.path_idx + c.path_base[:, 0])[:, None]
    now = c._facing_dirs(tan_now, c.root[:, None], slice(0, 1))[:, 0]
    yaw = yaw_integral(c.steer[:, 1].real, now, np.sin(c.yaw) + 1j * np.cos(c.yaw), side)
    c.steer[:, 1] = yaw
    fut_xz = fut_xz - cross_lead(c.steer[:, 0], c.cross, off, t0, ramp)[:, None]
    return fut_xz, dirs * yaw_lead(yaw, ramp)[:, None]


def yaw_dir(yaw: float) -> complex:
    """The unit facing of a yaw (rad about +Y, `atan2(dir.x, dir.z)`) as `x + i*z`."""
    return complex(np.sin(yaw), np.cos(yaw))


@dataclasses.dataclass(frozen=True)
class Directing:
    """A character's facings at network size: one spec per segment, the facing it starts with (a turn in
    place blends from it), the end facing, and the frames of the turns in place (0: none)."""

    specs: tuple[Spec, ...]  # per plan segment
    start: Spec = ALONG_PATH
    end: Spec | None = None
    turn_start_frames: int = 0
    turn_start_blend: int = 0  # frames over which the start turn is shown
    turn_end_frames: int = 0
    turn_end_blend: int = 0

    @property
    def default(self) -> bool:
        """True when nothing differs from facing along the path (the plan then stores no facing)."""
        return all(s[0] == PATH for s in self.specs) and not self.turn_start_frames and self.end is None


# Jogging with the facing off the path (sideways, backwards) the network is weak: a probe measured strafe and
# backward jogs at 1.35-1.39 m/s, about 85% of the forward jog (1.72 m/s). A jog or jump segment whose asked
# facing is more than this far off the path somewhere gets a warning in the result (FACING_BACKWARD is refused).
JOG_OFF_PATH_WARN_DEG = 45.0
FAST_GAITS = ("jog", "jump")


def jog_off_path_warnings(specs, segments, xz: np.ndarray, tangent: np.ndarray, s: np.ndarray, field: str) -> list[str]:
    """What to say about jog/jump segments facing off the path: `specs` and `segments` (plan.Segment, eased
    distances) per segment, the eased path's points `xz [M,2]`, unit tangents `[M,2]` and distances `s [M]`
    (network cm), `field` the character's request field."""
    out = []
    for spec, sg in zip(specs, segments):
        if sg.gait not in FAST_GAITS or spec[0] not in (FIXED, TARGET):
            continue
        m = (s >= sg.start_cm - 1e-6) & (s <= sg.end_cm + 1e-6)
        if not m.any():
            continue
        tan, pos = tangent[m] @ np.array([1.0, 1j]), xz[m] @ np.array([1.0, 1j])
        off = np.degrees(np.abs(np.angle(directions(np.array(spec[0]), np.array(spec[1]), tan, pos) / tan))).max()
        if off > JOG_OFF_PATH_WARN_DEG:
            kind = "FACING_FIXED" if spec[0] == FIXED else "FACING_TARGET"
            out.append(
                f"{field}.segments[{sg.index}]: GAIT_{sg.gait.upper()} with {kind} faces up to {off:.0f} deg off the "
                "path: the network jogs sideways or backwards at only about 85% of its forward speed, so this "
                "stretch runs slower than planned (and arrival frames may be missed); use GAIT_WALK for strafing, "
                "or expect slower motion"
            )
    return out


def turn_frames(angle_rad: float) -> tuple[int, int]:
    """(total frames standing on the spot, frames over which the turn is shown) for a turn of `angle_rad`."""
    blend = int(round(TURN_BASE_FRAMES + TURN_FRAMES_PER_RAD * abs(angle_rad)))
    return blend + TURN_SETTLE_FRAMES, blend


def directions(kind: np.ndarray, param: np.ndarray, tangent: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """Unit facings (complex, any shape) of specs `(kind, param)` for characters at `pos` on a path whose
    tangent there is `tangent` (all broadcast together). A target under the character faces along the path."""
    toward = param - pos
    n = np.abs(toward)
    toward = np.where(n > 1e-6, toward / np.maximum(n, 1e-9), tangent)
    out = np.where(kind == FIXED, param, tangent)
    out = np.where(kind == BACKWARD, -tangent, out)
    return np.where(kind == TARGET, toward, out)


def blend(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Unit directions turned from `a` toward `b` by the share `w` of the (shorter) angle between them."""
    return a * np.exp(1j * w * np.angle(b / a))


@dataclasses.dataclass(frozen=True)
class FacingPlan:
    """Per plan frame `[T]`: two specs and the weight of the second (kinds int8, params complex)."""

    kind_a: np.ndarray
    param_a: np.ndarray
    kind_b: np.ndarray
    param_b: np.ndarray
    w: np.ndarray


def facing_plan(T: int, times: np.ndarray, spec_at: list[Spec], spans: dict[int, tuple[float, float]]) -> FacingPlan:
    """The facing of every plan frame from the timeline: `spec_at[k]` holds from `times[k]`; a change at
    entry `k` is shown over `spans[k]` (frames, a turn in place) or else over `BLEND_FRAMES` centred on it."""
    frame_t = np.arange(T, dtype=np.float64)
    which = np.clip(np.searchsorted(times, frame_t, side="right") - 1, 0, len(spec_at) - 1)
    kinds = np.array([s[0] for s in spec_at], np.int8)
    params = np.array([s[1] for s in spec_at], complex)
    ka, pa = kinds[which], params[which]
    kb, pb, w = ka.copy(), pa.copy(), np.zeros(T)
    for k in range(1, len(spec_at)):
        if spec_at[k] == spec_at[k - 1]:
            continue
        lo, hi = spans.get(k, (times[k] - BLEND_FRAMES / 2, times[k] + BLEND_FRAMES / 2))
        m = (frame_t >= lo) & (frame_t < hi)
        ka[m], pa[m] = kinds[k - 1], params[k - 1]
        kb[m], pb[m] = kinds[k], params[k]
        w[m] = (frame_t[m] - lo) / max(hi - lo, 1.0)
        done = (frame_t >= hi) & (which == k - 1)  # a shown turn that ends before its entry: the new spec
        ka[done], pa[done], kb[done], pb[done] = kinds[k], params[k], kinds[k], params[k]
    return FacingPlan(ka, pa, kb, pb, w)
