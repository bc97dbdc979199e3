"""A jump that jumps (issue 15): a virtual obstacle in the heights the network is shown.

The network learned its jumps from obstacles in its terrain input: on flat ground the jump gait alone lifts
the hips by about 1-4 cm, over a 40 cm box in the terrain the character clears it. So a GAIT_JUMP segment
shows the network a box across the path at the segment's middle, `JUMP_HEIGHT_CM` high by default (the
request's `jump_height_cm`): only in the heights of the network's input, relative to a root height that is
the real terrain's (the ground under the feet is flat: a root height lifted by the box lifted planted feet too,
which IK then pulled down, the sharpest accelerations of the take-off); never in the terrain that foot IK and
the metrics use. A height other than the default also lifts the body in the flight (`Obstacles.lift`). Obstacles
are intervals of distance along the eased path (network cm), so a sample's
obstacle height is a look-up of its distance along the path.
"""

from __future__ import annotations

import dataclasses

import numpy as np

# The default obstacle height (world cm x scale, as `jump_height_cm = 0` documents): the 40 cm box the probe
# jumped cleanly over in the terrain.
JUMP_HEIGHT_CM = 40.0
# The obstacle's length along the path (network cm), and the ramp of each of its edges. Measured on a jog
# with a 150 cm jump segment, 40 cm high (benchmarks/quality.py's jump_flat): a 60 cm box gives a hips rise
# of about 20 cm and a clean take-off; much shorter boxes fall between the 10-frame samples (about 29 cm
# apart at a jog) and the jump is smaller; a box as long as the segment is jumped onto and off. The ramps
# ease the box into the samples as they reach it: 10 cm ramps (with the box in the root height) gave
# transition ratios 1.10-1.73 over six jog jumps, 60 cm ramps (box not in the root height) 1.29-1.42, hips
# rise 16-19 cm instead of 23-26, 37-41 airborne frames.
JUMP_LENGTH_CM = 60.0
JUMP_RAMP_CM = 60.0
# The network's own jump grows little with the box it is shown (hips rise 14.9 / 17.8 / 19.4 / 20.5 cm over 20 /
# 40 / 60 / 80 cm boxes, the box not in the root height): a box higher or lower than the default also lifts or
# lowers the body during the flight (measured on jump_flat: airborne from 63 cm before the box centre to 43 cm
# after it) by a share of the difference, so `jump_height_cm` sets the jump; the default jump is the network's.
LIFT_HALF_CM, LIFT_SHIFT_CM, LIFT_SHARE = 35.0, -10.0, 0.25


@dataclasses.dataclass(frozen=True)
class Obstacles:
    """Virtual obstacles of a batch, padded to `K` per character: centre, half length and height, `[B,K]`
    (network cm; height 0 pads)."""

    centre: np.ndarray
    half: np.ndarray
    height: np.ndarray

    def heights(self, d: np.ndarray) -> np.ndarray:
        """Obstacle height `[B,S]` (network cm) at distances along the path `d [B,S]` (network cm): a box
        with linear edges `JUMP_RAMP_CM` wide."""
        off = np.abs(d[:, :, None] - self.centre[:, None, :]) - self.half[:, None, :]  # [B,S,K]
        w = np.clip(0.5 - off / JUMP_RAMP_CM, 0.0, 1.0)
        return (w * self.height[:, None, :]).sum(-1)

    def lift(self, d: np.ndarray) -> np.ndarray:
        """The body's lift `[B]` (network cm) with the root at distance `d [B]` along the path: a raised cosine
        `LIFT_HALF_CM` either side of `LIFT_SHIFT_CM` past each box's centre (inside the flight), `LIFT_SHARE` of
        the box's height above the default at the top (a lower box lowers it)."""
        x = np.clip(np.abs(d[:, None] - self.centre - LIFT_SHIFT_CM) / LIFT_HALF_CM, 0.0, 1.0)  # [B,K]
        extra = np.where(self.height > 0.0, self.height - JUMP_HEIGHT_CM, 0.0)
        return (LIFT_SHARE * extra * 0.5 * (1.0 + np.cos(np.pi * x))).sum(-1)


def obstacles(per_character: list[list[tuple[float, float]]]) -> Obstacles | None:
    """The batch's obstacles from each character's `(centre_cm, height_cm)` list (network cm); None when no
    character jumps."""
    K = max((len(c) for c in per_character), default=0)
    if K == 0:
        return None
    B = len(per_character)
    centre, height = np.zeros((B, K)), np.zeros((B, K))
    for b, items in enumerate(per_character):
        for k, (c, h) in enumerate(items):
            centre[b, k], height[b, k] = c, h
    return Obstacles(centre, np.full((B, K), 0.5 * JUMP_LENGTH_CM), height)


def segment_obstacles(segments, specs, scale: float) -> list[tuple[float, float]]:
    """`(centre_cm, height_cm)` at network size of a character's jump segments: `segments` the plan's (eased
    distances, network cm), `specs` the request's `SegmentSpec`s in the same order (`jump_height_cm` world
    cm, 0 = the default), `scale` the character's."""
    out = []
    for sg, sp in zip(segments, specs):
        if sg.gait == "jump":
            h = sp.jump_height_cm / scale if sp.jump_height_cm > 0 else JUMP_HEIGHT_CM
            out.append((0.5 * (sg.start_cm + sg.end_cm), h))
    return out
