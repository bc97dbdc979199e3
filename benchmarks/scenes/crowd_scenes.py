"""The crowd quality scenes of issue 18 (avoidance), written by `make_scenes.py` with the others.

- `crossing_8`: eight characters through one crossing at the same time: two per direction (one 1.5 m behind
  the other) along four lanes, each beside its street's centre line (two crossing streets): every lane crosses
  two others.
- `plaza_64`: 64 characters on random straight paths across a 20 m square: each starts on the square's edge,
  leaves it at 40 degrees or more and ends 1 m outside another side (starts 1.25 m apart, ends 1.37 m apart:
  nobody starts or stands inside another's radius, and no path runs along a side through the starts on it),
  with corridor_2's 90 cm corridor (many pairs cross nearly head-on for metres).
- `corridor_2`: two characters head-on along one 12 m path, with a 90 cm sideways corridor.
"""

from __future__ import annotations

import numpy as np

from pfnn_locomotion.proto import locomotion_pb2 as pb
from pfnn_locomotion.scenes import character

LANE_CM = 50.0  # a lane's offset from its street's centre line (opposite lanes pass 1 m apart)
HALF_STREET_CM = 600.0  # each lane runs from 6 m before the crossing to 6 m after it
FOLLOW_CM = 150.0  # the second character of a lane starts this far behind the first
PLAZA_CM = 2000.0  # the plaza's side
CORRIDOR_CM = 90.0  # corridor_2's sideways give: more than the sum of radii + the planning margin (75 cm)
# A plaza path leaves its side of the square at this angle or more: at 40 degrees it passes the next start
# along its side (1.25 m on) 80 cm off, clear of the sum of radii + the planning margin (75 cm).
MIN_EDGE_DEG = 40.0


def _walk(path, **kw) -> pb.CharacterRequest:
    path = np.round(np.asarray(path, np.float64), 1)
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=-1).sum())
    return character(path, [("walk", 0.0, length)], **kw)


def crossing_8() -> pb.AnimateRequest:
    chars = []
    for k, (dx, dz) in enumerate(((0, 1), (1, 0), (0, -1), (-1, 0))):
        d = np.array([dx, dz], np.float64)
        side = np.array([dz, -dx], np.float64)  # the lane's side of the centre line (+X when facing +Z)
        for n in range(2):
            start = side * LANE_CM - d * (HALF_STREET_CM + n * FOLLOW_CM)
            chars.append(_walk([start, start + d * 2 * HALF_STREET_CM], id=f"x{k}{n}"))
    return pb.AnimateRequest(characters=chars)


def plaza_64() -> pb.AnimateRequest:
    rng = np.random.default_rng(20)
    h = PLAZA_CM / 2

    def ring(n: int, half: float, offset: float) -> tuple[np.ndarray, np.ndarray]:
        """`n` points evenly round a square of half-side `half` (and the side each is on)."""
        u = (np.arange(n) + offset) / n * 4.0
        side = np.floor(u).astype(int)
        f = u - side
        corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]], np.float64) * half
        return corners[side] + (corners[side + 1] - corners[side]) * f[:, None], side

    starts, s_side = ring(64, h, 0.5)
    ends, e_side = ring(64, h + 100.0, 0.25)
    edge = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]], np.float64)  # along each side

    def crosses(i: np.ndarray, e: np.ndarray) -> np.ndarray:
        """Whether start `i` to end `e` crosses the square: it ends on another side and leaves its own side
        at MIN_EDGE_DEG or more (a path along its side runs through the starts lined up on it)."""
        d = ends[e] - starts[i]
        along = np.abs(np.einsum("ij,ij->i", d, edge[s_side[i]])) / np.linalg.norm(d, axis=-1)
        return (s_side[i] != e_side[e]) & (along <= np.cos(np.radians(MIN_EDGE_DEG)))

    order = rng.permutation(64)
    idx = np.arange(64)
    for _ in range(2000):  # re-draw: swap a path's end with another's while that makes both cross
        bad = np.flatnonzero(~crosses(idx, order))
        if not len(bad):
            break
        i, j = int(bad[0]), int(rng.integers(64))
        swapped = order.copy()
        swapped[[i, j]] = swapped[[j, i]]
        if crosses(np.array([i, j]), swapped[[i, j]]).all() or (not crosses(np.array([j]), order[[j]]).all()):
            order = swapped
    assert crosses(idx, order).all()
    chars = [_walk([starts[i], ends[order[i]]], id=f"p{i:02d}") for i in range(64)]
    req = pb.AnimateRequest(characters=chars)
    req.avoidance.avoid_corridor_cm = CORRIDOR_CM  # many cross nearly head-on for metres: they step aside
    return req


def corridor_2() -> pb.AnimateRequest:
    req = pb.AnimateRequest(characters=[_walk([[0, 0], [0, 1200]], id="north"), _walk([[0, 1200], [0, 0]], id="south")])
    req.avoidance.avoid_corridor_cm = CORRIDOR_CM
    return req


CROWD_SCENES = {f.__name__: f for f in (crossing_8, plaza_64, corridor_2)}


def crowd_groups(characters: int, path_cm: float, group: int = 5, seed: int = 18, settle_seconds: float = 0.2):
    """A large crowd for sharding (tests, `bench_crowd.py`): groups of `group` characters on chords of a
    circle (starts evenly round it, each going about 135 degrees on, so every path crosses several others
    inside the circle; a chord is about `path_cm` long), the groups on a grid far enough apart that no two
    groups can ever meet. Walk at 0.8-1.2 x its natural speed; the phase mode alternates per group so every
    batching path is exercised."""
    rng = np.random.default_rng(seed)
    r = path_cm / (2 * np.sin(3 * np.pi / 8))  # a chord over 135 degrees of a circle of radius r
    pitch = 2 * r + 400.0  # between group centres: more than the sum of radii, the margin and the pads
    cols = int(np.ceil(np.sqrt(characters / group)))
    chars = []
    for i in range(characters):
        g, k = divmod(i, group)
        centre = np.array([pitch * (g % cols), pitch * (g // cols)])
        a = 2 * np.pi * k / group + rng.uniform(-0.1, 0.1)
        b = a + 0.75 * np.pi + rng.uniform(-0.1, 0.1)  # ends stay apart: nobody stands in another
        start, end = centre + r * np.array([np.sin(a), np.cos(a)]), centre + r * np.array([np.sin(b), np.cos(b)])
        mode = ("constant", "linear", "cubic")[g % 3]
        path = np.round([start, end], 1)
        length = float(np.linalg.norm(path[1] - path[0]))
        speed = float(rng.uniform(0.8, 1.2))  # speeds differ, so the crossings do not stay in step
        chars.append(
            character(
                path, [("walk", 0.0, length, speed)], id=f"g{g:03d}c{k}", mode=mode, settle_seconds=settle_seconds
            )
        )
    return pb.AnimateRequest(characters=chars)
