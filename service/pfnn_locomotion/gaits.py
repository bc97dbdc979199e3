"""The gaits a path can ask for: their network input weights and the speeds the network settles at.

Natural speeds are measured, not tuned: `benchmarks/calibrate_speeds.py` drives the real network along a
straight path at a range of trajectory speeds and finds the speed at which the network's own predicted
root speed equals the speed it is given (see docs/engine.md for the table and the method).
"""

from __future__ import annotations

import numpy as np

# Order of the network's 6 gait input blocks.
STAND, WALK, JOG, CROUCH, JUMP, BUMP = range(6)
NAMES = ("stand", "walk", "jog", "crouch", "jump")

# Input weights per gait (6 blocks; the sixth is always 0, as in the reference runtime).
WEIGHTS = {
    "stand": np.array([1, 0, 0, 0, 0, 0], np.float64),
    "walk": np.array([0, 1, 0, 0, 0, 0], np.float64),
    "jog": np.array([0, 0, 1, 0, 0, 0], np.float64),
    "crouch": np.array([0, 0, 0, 1, 0, 0], np.float64),
    "jump": np.array([0, 0, 1, 0, 1, 0], np.float64),  # a jump is taken from a jog
}

# cm per 60 fps frame at network scale (measured; see module docstring).
NATURAL_SPEED = {"stand": 0.0, "walk": 1.76, "jog": 2.87, "crouch": 1.69, "jump": 2.81}
# The range the engine may use to meet arrival frames, as a multiple of the natural speed.
SPEED_SCALE_RANGE = (0.7, 1.3)
# Range accepted for a segment's speed_scale.
USER_SPEED_SCALE_RANGE = (0.5, 1.5)

# How long a gait change takes (frames at 60 fps): about a third of a second.
TRANSITION_FRAMES = 20
# Acceleration limit when starting and stopping, cm/frame^2.
ACCELERATION = 0.05


def proto_to_name(value: int) -> str | None:
    """`pb.Gait` enum value -> gait name, None for UNSPECIFIED/unknown."""
    return {1: "stand", 2: "walk", 3: "jog", 4: "crouch", 5: "jump"}.get(int(value))


def name_to_proto(name: str) -> int:
    return {"stand": 1, "walk": 2, "jog": 3, "crouch": 4, "jump": 5}[name]
