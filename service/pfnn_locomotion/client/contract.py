"""The contract's facts in pure Python, one definition for the engine, the server and both DCC clients.

Everything here is what `proto/pfnn/locomotion/v1/locomotion.proto` and the service promise: frame
rates, phase modes, gaits, the per-frame result fields, the retry hint key, the terrain id and how an
error reads to an artist. No numpy, no grpc: the Blender and Maya clients vendor this module. Clients
prefer what `GetServerInfo` reports (a newer server may offer more) and fall back to these values.
"""

from __future__ import annotations

import hashlib
import re

# The network's own clock: every plan and frame loop runs at this rate; results are resampled after.
INTERNAL_FPS = 60
OUTPUT_FPS = (24, 25, 30, 50, 60)

# Phase modes: name -> PhaseMode enum value (0, UNSPECIFIED, means constant).
MODES = {"constant": 1, "linear": 2, "cubic": 3}
MODE_BY_VALUE = {0: "constant", **{v: k for k, v in MODES.items()}}
# Constant mode's routes through the network: name -> ConstantRoute enum value (0, AUTO: by the request's size).
CONSTANT_ROUTES = {"auto": 0, "bins": 1, "control_points": 2}
CONSTANT_ROUTE_BY_VALUE = {v: k for k, v in CONSTANT_ROUTES.items()}

# Gaits: name -> Gait enum value, in the order the service lists them.
GAITS = {"stand": 1, "walk": 2, "jog": 3, "crouch": 4, "jump": 5}
GAIT_BY_VALUE = {v: k for k, v in GAITS.items()}
# Facing modes of a segment: name -> Facing enum value (0, UNSPECIFIED, means along the path).
FACINGS = {"path": 1, "fixed": 2, "backward": 3, "target": 4}
FACING_BY_VALUE = {0: "path", **{v: k for k, v in FACINGS.items()}}
# Speeds the network settles at, cm per 60 fps frame at network scale (measured by
# benchmarks/calibrate_speeds.py; docs/engine.md has the method). GetServerInfo reports the server's own.
NATURAL_SPEED_CM_PER_FRAME = {"stand": 0.0, "walk": 1.76, "jog": 2.87, "crouch": 1.69, "jump": 2.81}
# Range accepted for a segment's speed_scale.
USER_SPEED_SCALE_RANGE = (0.5, 1.5)

# The per-frame array fields of a CharacterResult and their values per frame (stream chunks are
# slices of these; the client joins them).
FRAME_FIELDS = {
    "root_position_cm": 3,
    "root_yaw_rad": 1,
    "joint_positions_cm": 93,
    "joint_rotations": 124,
    "contacts": 4,
    "phase_rad": 1,
    "path_distance_cm": 1,
}

# Trailing metadata key of a refusal that waiting would cure (RESOURCE_EXHAUSTED, UNAVAILABLE while loading).
RETRY_AFTER_KEY = "retry-after-ms"


def terrain_id(serialized_terrain: bytes) -> str:
    """The content address of a terrain: `sha256:<hex>` of its deterministic serialization
    (`Terrain.SerializeToString(deterministic=True)`), the same on client and server."""
    return "sha256:" + hashlib.sha256(serialized_terrain).hexdigest()


_INDEX = re.compile(r"\[(\d+)\]")


def field_label(field: str, single_character: bool = True) -> str:
    """A request field path (`characters[0].segments[2].end_cm`) as an artist reads it
    (`gait segment 3: end_cm`). `single_character` drops the character when a DCC sent one."""
    label = field
    if single_character:
        label = re.sub(r"^characters\[\d+\]\.?", "", label)
    label = re.sub(r"segments\[(\d+)\]", lambda m: f"gait segment {int(m.group(1)) + 1}", label)
    label = re.sub(r"characters\[(\d+)\]", lambda m: f"character {int(m.group(1)) + 1}", label)
    label = label.replace("path_xz_cm", "path curve").replace("joint_positions_cm", "start pose")
    return label.replace(".", ": ", 1) if "." in label else label or "request"


def explain(
    code: str | None,
    details: str,
    target: str,
    field: str = "",
    settings_hint: str = "the settings",
    single_character: bool = True,
) -> str:
    """What went wrong and what to do, for the artist. `code` is the grpc status name (None for a local
    error), `field` the offending request field from the status details (errors as data: the server's
    `google.rpc.BadRequest`), `settings_hint` where this DCC keeps the server address and token."""
    if code == "UNAVAILABLE":
        port = target.rpartition(":")[2]
        return (
            f"No PFNN server answers at {target}: start one with 'pfnn-locomotion serve --port {port}', "
            f"or correct the server address in {settings_hint}. The scene is unchanged"
        )
    if code in ("UNAUTHENTICATED", "PERMISSION_DENIED"):
        return (
            f"The server at {target} refused the token ({details}): set the server's token in "
            f"{settings_hint}. The scene is unchanged"
        )
    if code in ("INVALID_ARGUMENT", "FAILED_PRECONDITION", "OUT_OF_RANGE"):
        if field:
            prefix = field + ": "
            reason = details[len(prefix) :] if details.startswith(prefix) else details
            return f"The server rejected {field_label(field, single_character)}: {reason}. The scene is unchanged"
        return f"The server rejected the scene: {details}. The scene is unchanged"
    if code == "RESOURCE_EXHAUSTED":
        return f"The server is busy or the scene is too large: {details}. Try again, or shorten the path"
    if code == "DEADLINE_EXCEEDED":
        return f"The server at {target} took too long ({details}). Try again, or shorten the path"
    if code == "CANCELLED":
        return "Cancelled. The scene is unchanged"
    if code == "NOT_FOUND":
        return f"The server at {target} no longer has what was referred to ({details}). Try again"
    if code is not None:
        return f"The server at {target} failed ({code}: {details}). The scene is unchanged; report it if it repeats"
    return f"{details}. The scene is unchanged"


def progress_line(p) -> tuple[float, str]:
    """A streamed `Progress` as the DCCs show it: (fraction 0-1, text). Before the first frame of a crowd the
    server plans avoidance (`planned` of `planning_total` characters); after it, frames done of the total."""
    planning = getattr(p, "planning_total", 0)
    if planning and not p.frames_done:
        return min(1.0, p.planned / planning), f"planning avoidance {p.planned}/{planning} characters"
    total = p.frames_total
    return (min(1.0, p.frames_done / total) if total else 0.0), f"frame {p.frames_done}/{total or '?'}"
