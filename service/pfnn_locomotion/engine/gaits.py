"""The gaits a path can ask for: their network input weights and the speeds the network settles at.

Natural speeds are measured, not tuned: `benchmarks/calibrate_speeds.py` drives the real network along a
straight path at a range of trajectory speeds and finds the speed at which the network's own predicted
root speed equals the speed it is given (see docs/engine.md for the table and the method).
"""

from __future__ import annotations

import numpy as np

from ..client import contract

# Order of the network's gait input blocks (layout.X_GAITS; the sixth block is always 0).
STAND, WALK, JOG, CROUCH, JUMP = range(5)
NAMES = ("stand", "walk", "jog", "crouch", "jump")

# Input weights per gait (6 blocks; the sixth is always 0, as in the reference runtime).
WEIGHTS = {
    "stand": np.array([1, 0, 0, 0, 0, 0], np.float64),
    "walk": np.array([0, 1, 0, 0, 0, 0], np.float64),
    "jog": np.array([0, 0, 1, 0, 0, 0], np.float64),
    "crouch": np.array([0, 0, 0, 1, 0, 0], np.float64),
    "jump": np.array([0, 0, 1, 0, 1, 0], np.float64),  # a jump is taken from a jog
}

# cm per 60 fps frame at network scale (measured; see module docstring). The contract's numbers.
NATURAL_SPEED = contract.NATURAL_SPEED_CM_PER_FRAME
# The network's own root speed (cm/frame) when shown a trajectory at ASKED_SPEEDS, per gait (the same run
# of calibrate_speeds.py). Above its natural speed the network goes slower than it is asked; the engine
# inverts this curve so a character asked for 1.1x jog really moves at 1.1x.
ASKED_SPEEDS = np.round(np.arange(0.6, 4.01, 0.2), 2)
RESPONSE = {
    "walk": [
        0.59,
        0.82,
        1.05,
        1.28,
        1.49,
        1.66,
        1.79,
        1.89,
        2.00,
        2.09,
        2.19,
        2.29,
        2.52,
        2.61,
        2.69,
        2.77,
        2.84,
        2.91,
    ],
    "jog": [0.15, 0.23, 0.97, 1.37, 1.73, 2.06, 2.28, 2.45, 2.57, 2.68, 2.76, 2.84, 2.91, 2.99, 3.04, 3.09, 3.14, 3.18],
    "crouch": [
        0.79,
        0.98,
        1.17,
        1.35,
        1.51,
        1.64,
        1.75,
        1.83,
        1.89,
        1.95,
        2.01,
        2.06,
        2.11,
        2.16,
        2.21,
        2.26,
        2.32,
        2.37,
    ],
    "jump": [
        0.34,
        0.80,
        1.30,
        1.66,
        1.93,
        2.14,
        2.31,
        2.45,
        2.57,
        2.67,
        2.74,
        2.81,
        2.87,
        2.92,
        2.96,
        3.02,
        3.06,
        3.11,
    ],
}


# The inverse of RESPONSE is used only from this share of the natural speed up: below it the measured
# curves are not monotonic (jog barely moves when shown 0.6-0.8 cm/frame; walk has a second, unstable
# solution near 0.72, pfnn-runtime.md), so slower speeds are shown as they are. Chosen, not measured.
INVERT_FROM = 0.8
# The shown speed is never less than this share of the wanted one (where the inverted curve is flat, a
# small dip in the measurements would otherwise show much less). Chosen, not measured.
MIN_SHOWN_SHARE = 0.9


def shown_speed(gait: str, wanted: np.ndarray | float) -> np.ndarray:
    """The trajectory speed (cm/frame, same shape as `wanted`) to show the network so that its root moves
    at `wanted` cm/frame (only from INVERT_FROM x the natural speed up, where the curve is monotonic;
    slower speeds are shown as they are)."""
    got = np.maximum.accumulate(np.asarray(RESPONSE[gait]))
    wanted = np.asarray(wanted, np.float64)
    inv = np.interp(wanted, got, ASKED_SPEEDS)
    return np.where(wanted >= INVERT_FROM * NATURAL_SPEED[gait], np.maximum(inv, wanted * MIN_SHOWN_SHARE), wanted)


# The range the engine may use to meet arrival frames, as a multiple of the natural speed: within it the
# measured response stays close to the asked speed (RESPONSE) and the feet do not slide badly (pfnn-runtime.md:
# jog at 4-6 cm/frame skates 1.1-2.5 cm/frame). The bounds themselves were chosen, not measured.
SPEED_SCALE_RANGE = (0.7, 1.3)
# Range accepted for a segment's speed_scale (the contract's).
USER_SPEED_SCALE_RANGE = contract.USER_SPEED_SCALE_RANGE

# How long a gait change takes (frames at 60 fps): about a third of a second. Measured with the numpy
# prototype (pfnn-runtime.md): an instant switch raises the peak joint acceleration to 2.6-3.5x the steady
# value, a linear ramp over 20 frames keeps it at 0.6-1.0x.
TRANSITION_FRAMES = 20
# Acceleration limit when starting and stopping, cm/frame^2 (walk speed is reached in about 35 frames,
# 0.6 s); chosen, not measured.
ACCELERATION = 0.05


def proto_to_name(value: int) -> str | None:
    """`pb.Gait` enum value -> gait name, None for UNSPECIFIED/unknown."""
    return contract.GAIT_BY_VALUE.get(int(value))


def name_to_proto(name: str) -> int:
    """Gait name -> `pb.Gait` enum value (KeyError for an unknown name)."""
    return contract.GAITS[name]
