"""Iterating on a result, pure Python over `workflow`, `scene_read` and `keys`: "Retime from bookmarks" (a
moved timing bookmark sets its row's arrival frame and re-animates) and "Bake" (the layers merged into plain
keys), each in one undo step, as the Blender add-on's Retime from Markers and Bake operators.
"""

from __future__ import annotations

import dataclasses

from . import keys, scene_read, timing, workflow
from .errors import UserError
from .settings import Settings, strip_summary, with_option


def retime(settings: Settings) -> workflow.Outcome:
    """Set each moved PFNN bookmark's row to arrive at the bookmark's frame (`arrive=`) and animate again.
    On success `settings.gait_rows` carries the new arrivals; a frame the gaits cannot reach raises UserError
    with the reachable range (from the server's plan) and leaves the scene and the rows as they were."""
    rows = [strip_summary(r) for r in settings.gait_rows]
    moved = timing.moved_bookmarks(scene_read.read_bookmarks(keys.BOOKMARK_PREFIX), len(rows))
    if not moved:
        raise UserError("no PFNN timing bookmark was moved: drag one on the time slider, then press Retime")
    for row, _name, _placed, now in moved:
        rows[row] = with_option(rows[row], "arrive", f"{now:g}")
    outcome = workflow.generate(dataclasses.replace(settings, gait_rows=rows))
    settings.gait_rows[:] = rows
    return outcome


def bake(settings: Settings) -> str:
    """Merge the character's generated layer and every layer above it into plain keys on the base, one key
    per frame of the generated range, in one undo step. Returns what was done."""
    if not settings.character_root:
        raise UserError("Character root is empty: pick the character whose layers to bake")
    layer = keys.layer_name(settings.character_root)
    if not scene_read.is_anim_layer(layer):
        raise UserError(f"there is no generated layer '{layer}' to bake: press Generate first")
    try:
        with keys.undo_chunk("PFNN bake"):
            first, last, n = keys.bake(layer)
    except RuntimeError as err:
        raise UserError(f"Maya refused to bake ({err}); the scene was restored") from None
    return f"baked {n} attributes over frames {first:g}-{last:g} into plain keys; '{layer}' removed (Ctrl+Z undoes it)"
