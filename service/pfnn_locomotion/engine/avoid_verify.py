"""A final check of a planned part (issue 18): every pair of its planned tracks, the way the network will
follow them (lagged after a stop, `avoid_fixed.lagged`), against the sum of their radii.

Planning in priority order (engine/avoid.py) keeps each character clear of those planned before it; a pair it
could not part either way (each one's way out meets someone else, or the reorderings a part allows are spent)
is left as planned. Here such pairs are found, and one of the two is planned again clear of *all* its
neighbours' final tracks (those planned after it too): the one planned earlier first (it kept its way, the
other could not give it), then the other. A new plan is kept only when its character comes closer than the
radii to fewer neighbours than before (and to none it was clear of): every pair not holding it is untouched,
so the part's count only falls, and the pass ends after VERIFY_ROUNDS rounds at most. Everything depends on
the part alone (its tracks, in its order), so sharded crowds plan as one server does, and a part with no such
pair is left exactly as planned.
"""

from __future__ import annotations

import numpy as np

from .avoid_fixed import lagged, sq
from .avoid_graph import Track

VERIFY_ROUNDS = 3  # passes over the part's pairs still closer than their radii
VERIFY_TRIES = 12  # replans per round at most (each is one character's planning)
NUDGE_TRIES = 12  # final plans given one wait more per round at most (`avoid_nudge`)


def _as_followed(tr: Track, memo: dict) -> np.ndarray:
    got = memo.get(id(tr))
    if got is None or got[0] is not tr:
        lg = lagged(tr.xz)
        got = memo[id(tr)] = (tr, tr.xz if lg is None else lg[0])
    return got[1]


def apart(a: Track, b: Track, memo: dict | None = None) -> float:
    """The closest two tracks come (world cm), as planned and as the network follows them after a stop, each
    standing at its end after it."""
    memo = {} if memo is None else memo
    best = np.inf
    for x, y in ((a.xz, b.xz), (_as_followed(a, memo), _as_followed(b, memo))):
        n = max(len(x), len(y))
        best = min(best, float(np.sqrt(sq(Track(x, 0.0).at(n) - Track(y, 0.0).at(n)).min())))
    return best


def _close(k: int, track: Track, tracks: dict, nbrs, memo: dict) -> set[int]:
    """The neighbours of `k` whose tracks come closer to `track` than the sum of their radii."""
    out = set()
    for j in sorted(nbrs.get(k, ())):
        if j in tracks and apart(track, tracks[j], memo) < track.radius + tracks[j].radius:
            out.add(j)
    return out


def _pairs(group, tracks: dict, nbrs, memo: dict) -> set[tuple[int, int]]:
    """The pairs closer than their radii that hold a character of `group`."""
    return {(min(k, j), max(k, j)) for k in group for j in _close(k, tracks[k], tracks, nbrs, memo)}


def verify(order: list[int], done: dict, nbrs, replan, check=None, nudge=None) -> int:
    """Re-plan characters of a planned part (`done`: character -> (Prepared, Track, delay)) that come closer
    than their radii to a neighbour, in place; `replan(k, others)` plans `k` clear of `[(j, Track)]` and
    returns `(Prepared, Track, delay)`. A replan that meets someone new has those replanned around it in
    turn (once); the lot is kept when the part then has fewer such pairs. A pair the replans do not part has
    `nudge(k, j, others)` (the same result, or None) change one's final plan instead, then the other's
    (`avoid_nudge`), kept by the same rule. Returns how many plans changed."""
    rank: dict[int, int] = {k: n for n, k in enumerate(order)}
    changed = 0
    memo: dict = {}  # each track as the network follows it (kept with the track itself)
    tried: set[tuple] = set()  # (character, its neighbours' plan versions) tried: the same inputs, the same plan
    version = dict.fromkeys(done, 0)  # how often the check changed each plan (ids of tracks could be reused)
    for _ in range(VERIFY_ROUNDS):
        tracks = {k: v[1] for k, v in done.items()}
        bad = sorted(
            {(a, b) if rank[a] < rank[b] else (b, a) for a in order for b in _close(a, tracks[a], tracks, nbrs, memo)},
            key=lambda ab: (rank[ab[0]], rank[ab[1]]),
        )
        if not bad:
            break
        improved, tries, nudges = False, 0, 0
        for first, second in bad:
            parted = False
            for k in (first, second):
                if tries >= VERIFY_TRIES:
                    break
                before = _close(k, tracks[k], tracks, nbrs, memo)
                if not before:
                    continue  # parted already this round
                key = (k, tuple((j, version[j]) for j in sorted(nbrs.get(k, ())) if j in tracks))
                if key in tried:
                    continue
                tried.add(key)
                if check is not None:
                    check()
                tries += 1
                trial, got = dict(tracks), {}
                got[k] = replan(k, [(j, tracks[j]) for j in sorted(nbrs.get(k, ())) if j in tracks])
                trial[k] = got[k][1]
                for j in sorted(_close(k, trial[k], trial, nbrs, memo) - before):  # those it meets now
                    if check is not None:
                        check()
                    got[j] = replan(j, [(i, trial[i]) for i in sorted(nbrs.get(j, ())) if i in trial])
                    trial[j] = got[j][1]
                if _keep(got, trial, tracks, done, version, nbrs, memo):
                    changed += len(got)
                    improved = parted = True
                    break
            if parted or nudge is None:
                continue
            for k, j in ((first, second), (second, first)):  # its final plan, one wait more
                if nudges >= NUDGE_TRIES or j not in _close(k, tracks[k], tracks, nbrs, memo):
                    break
                if check is not None:
                    check()
                nudges += 1
                g = nudge(k, j, [(i, tracks[i]) for i in sorted(nbrs.get(k, ())) if i in tracks])
                if g is not None and _keep({k: g}, {**tracks, k: g[1]}, tracks, done, version, nbrs, memo):
                    changed += 1
                    improved = True
                    break
        if not improved:
            break
    return changed


def _keep(got: dict, trial: dict, tracks: dict, done: dict, version: dict, nbrs, memo: dict) -> bool:
    """Keep the new plans `got` (in `done` and `tracks`) when the pairs holding them are fewer in `trial`."""
    if len(_pairs(got, trial, nbrs, memo)) >= len(_pairs(got, tracks, nbrs, memo)):
        return False
    for i, g in got.items():
        done[i], tracks[i] = g, g[1]
        version[i] += 1
    return True
