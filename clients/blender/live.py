"""Live updates: with the panel's "Live" ticked, an edit of the path curve, a gait segment, a facing option,
a facing target or the terrain re-animates the character in the background. A depsgraph handler notes the
edit (`on_depsgraph_update`); a timer (`tick`), about 150 ms after the last edit, cancels the call in flight
and starts another on the worker thread (`session.AnimateJob`), then applies the finished result on the main
thread as one undo step. A request equal to the last one applied is not sent (applying keys updates the
depsgraph too). Moving a PFNN timing marker sends no depsgraph update: a timer (`watch_markers`, every
`MARKER_POLL_S`) compares the markers with where they were placed (`check_markers`) and retimes the segment
as "Retime from Markers" does; an update that fails puts the markers and arrival frames back. Headless
Blender runs no timers: tests call `on_depsgraph_update`, `check_markers`, `flush` and `apply_done`."""

from __future__ import annotations

import bpy

from . import operators, session, workflow
from .settings import current_connection

POLL_S = 0.05
MARKER_POLL_S = 0.25
STATE: dict = {
    "debounce": session.Debouncer(0.15),
    "job": None,
    "prepared": None,
    "key": "",  # of the request in flight
    "applied_key": "",  # of the last request applied
    "message": "",  # why the last update did not apply
    "retime": None,  # markers moved and arrival frames set by check_markers: what to put back on a failure
}


def _watched(settings) -> set:
    """The objects whose edits re-animate: path, terrain, facing targets (and the scene for the panel)."""
    objs = {settings.path, settings.terrain, settings.end_facing_target}
    objs |= {seg.facing_target for seg in settings.segments}
    objs = {o for o in objs if o is not None}
    return objs | {o.data for o in objs if o.data is not None}  # editing a curve's points updates its data


def on_depsgraph_update(scene, depsgraph) -> None:
    """Note an edit of a watched object or of the scene's PFNN settings (debounced, never blocking)."""
    s = scene.pfnn
    if not s.live or s.armature is None:
        return
    watched = _watched(s)
    for update in depsgraph.updates:
        original = getattr(update.id, "original", update.id)
        if original in watched or isinstance(original, bpy.types.Scene):
            STATE["debounce"].changed()
            _ensure_timer()
            return


def _ensure_timer() -> None:
    if not bpy.app.timers.is_registered(tick):
        bpy.app.timers.register(tick, first_interval=POLL_S)


def check_markers(context) -> bool:
    """With Live on, PFNN timing markers the artist moved set their segments' arrival frames and start the
    update now (no debounce: a marker is dropped once); True when an update started."""
    scene = context.scene
    s = scene.pfnn
    if not s.live or s.armature is None:
        return False
    moved = workflow.moved_markers(scene)
    if not moved:
        return False
    saved = workflow.retime_rows(scene, moved)
    STATE["retime"] = (STATE["retime"] or []) + saved
    if not flush(context):
        workflow.restore_timing(scene, list(reversed(STATE["retime"])))
        STATE["retime"] = None
        return False
    _ensure_timer()
    return True


def watch_markers():
    """The persistent timer behind `check_markers` (markers send no depsgraph update)."""
    context = bpy.context
    if getattr(context, "scene", None) is not None and context.scene.pfnn.live:
        check_markers(context)
    return MARKER_POLL_S


def flush(context) -> bool:
    """Start the update now: cancel the call in flight, read the scene, start the job. False when there is
    nothing new to send (the request equals the last applied or the one in flight) or the scene cannot make
    a request."""
    old = STATE["job"]
    running = old is not None and not old.done
    conn = current_connection(context)
    try:
        prepared = workflow.prepare_request(context, conn.cached_info())
    except ValueError as err:
        if running:
            old.cancel()
        STATE["message"] = session.explain(err, conn.target)
        return False
    key = session.request_key(prepared.request)
    if running and key == STATE["key"]:
        return False  # the call in flight is for this very scene
    if running:
        old.cancel()
    if key == STATE["applied_key"]:
        return False
    STATE["prepared"], STATE["key"] = prepared, key
    STATE["job"] = session.AnimateJob(conn, prepared.request, prepared.terrain, live=True).start()
    return True


def apply_done(context) -> bool | None:
    """Apply the finished job (one undo step); None while it runs or when there is none, else whether it
    applied (a failure leaves the scene as it was, with the reason in `STATE["message"]`)."""
    job, prepared = STATE["job"], STATE["prepared"]
    if job is None or not job.done:
        return None
    STATE["job"] = None
    key = STATE["key"]  # of the request as read (the job swaps an uploaded terrain for its id)
    if getattr(job.error, "code", "") == "CANCELLED":
        return False
    done, STATE["message"] = operators.finish_job(context, prepared, job)
    if not done and STATE["retime"]:  # a moved marker the gaits cannot reach: the markers and frames go back
        workflow.restore_timing(context.scene, list(reversed(STATE["retime"])))
    STATE["retime"] = None
    context.scene.pfnn.live_message = "" if done else STATE["message"]
    if done:
        STATE["applied_key"] = key
        bpy.ops.ed.undo_push(message="PFNN live update")
    return done


def tick():
    """The timer: apply what finished, start what is due; keeps polling while anything is pending."""
    context = bpy.context
    apply_done(context)
    if STATE["debounce"].due():
        flush(context)
    busy = STATE["job"] is not None or STATE["debounce"].pending
    return POLL_S if busy else None


def register() -> None:
    if on_depsgraph_update not in bpy.app.handlers.depsgraph_update_post:
        bpy.app.handlers.depsgraph_update_post.append(on_depsgraph_update)
    if not bpy.app.timers.is_registered(watch_markers):
        bpy.app.timers.register(watch_markers, first_interval=MARKER_POLL_S, persistent=True)


def unregister() -> None:
    if on_depsgraph_update in bpy.app.handlers.depsgraph_update_post:
        bpy.app.handlers.depsgraph_update_post.remove(on_depsgraph_update)
    for timer in (tick, watch_markers):
        if bpy.app.timers.is_registered(timer):
            bpy.app.timers.unregister(timer)
    job = STATE["job"]
    if job is not None:
        job.cancel()
    STATE.update(job=None, prepared=None, applied_key="", retime=None)
