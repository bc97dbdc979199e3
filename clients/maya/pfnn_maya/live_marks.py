"""Live updates from the timing bookmarks (maya.cmds): with Live on, dragging a PFNN time-slider bookmark
retimes its gait row (`arrive=` the bookmark's frame, as "Retime from bookmarks") and re-animates through
`live.Live`. An attributeChange scriptJob on each bookmark's start frame calls the updater's debounced
`changed`; its `flush` reads the moved bookmarks into the rows (`retimed_rows`), and an update that fails puts
the bookmarks back where they were placed (`put_back`; the rows go back in `live`). Each apply makes the
bookmarks anew, so the window calls `watch` again after it.
"""

from __future__ import annotations

from maya import cmds

from . import keys, scene_read, timing
from .settings import strip_summary, with_option

JOBS: list = []  # the scriptJob ids watching the bookmarks (cmds.scriptJob is typed int | list[str])


def kill_jobs(jobs) -> None:
    for job in jobs:
        if cmds.scriptJob(exists=job):
            cmds.scriptJob(kill=job, force=True)


def watch(updater) -> int:
    """Watch every PFNN bookmark's start frame for `updater.changed` (earlier bookmark jobs killed); returns
    how many are watched."""
    unwatch()
    for node, *_ in scene_read.read_bookmarks(keys.BOOKMARK_PREFIX):
        JOBS.append(cmds.scriptJob(attributeChange=(node + ".timeRangeStart", updater.changed), killWithScene=True))
    return len(JOBS)


def unwatch(others=()) -> None:
    """Kill the bookmark jobs (and `others`, the window's other live jobs)."""
    kill_jobs([*others, *JOBS])
    JOBS.clear()


def retimed_rows(rows: list) -> tuple[list, list]:
    """`(rows, moved)`: the gait rows with each moved bookmark's row arriving at its frame now, and the moved
    bookmarks `(row, name, frame placed, frame now)` (none moved: the rows unchanged, `[]`)."""
    moved = timing.moved_bookmarks(scene_read.read_bookmarks(keys.BOOKMARK_PREFIX), len(rows))
    out = [strip_summary(r) for r in rows]
    for row, _name, _placed, now in moved:
        out[row] = with_option(out[row], "arrive", f"{now:g}")
    return out, moved


def put_back(moved) -> None:
    """The `moved` bookmarks back at the frames they were placed at."""
    names = {name for _row, name, _placed, _now in moved}
    for node, name, _now, _row, placed in scene_read.read_bookmarks(keys.BOOKMARK_PREFIX):
        if name in names:
            cmds.setAttr(node + ".timeRangeStart", placed)
            cmds.setAttr(node + ".timeRangeStop", placed + 1)
