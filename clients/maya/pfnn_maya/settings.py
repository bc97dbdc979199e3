"""What the PFNN window holds, as plain data (pure Python), and the text form of a gait row.

A gait row reads `<gait> <start>[%] [speed] [stand seconds] [face=...] [arrive=<frame>]`: the gait from that
point along the path on (in scene units, or percent of the path), e.g. `walk 0`, `jog 40% 1.2`, `stand 300 1 2`;
`face=` is `path` (default), `backward`, `fixed:<degrees>` (about the up axis from the character's rest facing,
+Z in a Y-up scene, -Y in a Z-up one) or `target:<transform>` (a locator, the camera, any transform: the
character keeps facing it); `arrive=` the scene frame at which the segment's end is reached. The window lists
each row followed by `  # ` and what it does (`row_summary`); the parser ignores that part.
"""

from __future__ import annotations

import dataclasses
import math

from pfnn_locomotion.client import contract
from pfnn_locomotion.client.request_build import GaitMark
from pfnn_locomotion.client.rig_presets import PRESETS

from .errors import UserError

RIG_PRESETS = tuple(PRESETS)
END_FACINGS = ("none", "transform", "curve end")  # what the character turns to face after it arrives
SUMMARY_MARK = "  # "  # a listed row: `<row>  # <what it does>`

DEFAULT_SERVER = "127.0.0.1:50051"


@dataclasses.dataclass
class Settings:
    server: str = DEFAULT_SERVER
    token: str = ""
    use_tls: bool = False
    tls_ca: str = ""  # PEM certificate to trust with TLS (empty: the system's roots)
    allow_insecure_token: bool = False  # send the token without TLS to another machine (off: loopback only)
    character_root: str = ""
    path_curve: str = ""
    terrain_mesh: str = ""  # empty: flat ground at height 0
    gait_rows: list = dataclasses.field(default_factory=lambda: ["walk 0"])
    mode: str = "constant"  # a contract.MODES name
    foot_ik: bool = True
    start_frame: float | None = None  # None: the playback range's start
    fps: int = 0  # output frame rate; 0: the scene's
    rig_preset: str = "auto"  # joint map preset when the root stores none (auto: detect)
    end_facing: str = "none"  # an END_FACINGS value
    end_facing_target: str = ""  # the transform to face at the end ("transform")
    live: bool = False  # re-animate in the background when the path, a facing target or the terrain changes


@dataclasses.dataclass
class ParsedRow:
    """A gait row: its GaitMark (start in scene units or percent, facing and yaw set), the scene frame its
    end is to be reached at (0: none) and the transform it faces (`face=target:<name>`)."""

    mark: GaitMark
    arrive: float = 0.0
    target: str = ""


def _options(where: str, mark: GaitMark, options: list) -> ParsedRow:
    parsed = ParsedRow(mark)
    for opt in options:
        key, _, value = opt.partition("=")
        kind, _, arg = value.partition(":")
        if key == "arrive":
            try:
                parsed.arrive = float(value)
            except ValueError:
                raise UserError(f"{where}: write 'arrive=<scene frame>', e.g. arrive=120") from None
            if mark.gait == "stand":
                raise UserError(f"{where}: a stand has no arrival: put 'arrive=' on the moving row before it")
        elif key == "face" and kind in ("path", "backward") and not arg:
            mark.facing = kind
        elif key == "face" and kind == "fixed":
            try:
                mark.facing, mark.facing_yaw_rad = "fixed", math.radians(float(arg))
            except ValueError:
                raise UserError(f"{where}: write 'face=fixed:<degrees>', e.g. face=fixed:90") from None
        elif key == "face" and kind == "target" and arg:
            mark.facing, parsed.target = "target", arg
        else:
            raise UserError(
                f"{where}: '{opt}' is not an option: use face=path, face=backward, face=fixed:<degrees>, "
                f"face=target:<transform> or arrive=<frame>"
            )
    return parsed


def strip_summary(row: str) -> str:
    """A listed row without its `  # <what it does>` part."""
    return row.split(SUMMARY_MARK, 1)[0].strip()


def parse_row(row: str, index: int = 0) -> ParsedRow:
    """A gait row (a listed one too) -> ParsedRow. UserError naming the row."""
    row = strip_summary(row)
    where = f"gait row {index + 1} ('{row}')"
    options = [p for p in row.split() if "=" in p]
    mark = _parse_positional(" ".join(p for p in row.split() if "=" not in p), where)
    return _options(where, mark, options)


def row_summary(row: str, index: int = 0) -> str:
    """What a gait row does, in words: `walk from 0, faces locator1, arrives at frame 120`."""
    p = parse_row(row, index)
    m = p.mark
    text = f"{m.gait} from {m.start:g}{'%' if m.percent else ''}"
    if m.speed_scale != 1.0:
        text += f" at {m.speed_scale:g}x"
    if m.stand_seconds:
        text += f" for {m.stand_seconds:g} s"
    facing = {
        "path": "",
        "backward": "backward",
        "fixed": f"faces {math.degrees(m.facing_yaw_rad):g} deg",
        "target": f"faces {p.target.split('|')[-1]}",
    }[m.facing]
    text += f", {facing}" if facing else ""
    text += f", arrives at frame {p.arrive:g}" if p.arrive else ""
    return text


def listed_row(row: str, index: int = 0) -> str:
    """A row as the window lists it: the row, then what it does."""
    row = strip_summary(row)
    return f"{row}{SUMMARY_MARK}{row_summary(row, index)}"


def with_option(row: str, key: str, value: str) -> str:
    """`row` with option `key=value` set (replacing an earlier one; an empty value removes it)."""
    parts = [p for p in strip_summary(row).split() if not p.startswith(key + "=")]
    return " ".join(parts + ([f"{key}={value}"] if value else []))


def parse_gait_row(row: str, index: int = 0) -> GaitMark:
    """A gait row -> GaitMark with `start` still in scene units (or percent). UserError naming the row."""
    return parse_row(row, index).mark


def _parse_positional(row: str, where: str) -> GaitMark:
    parts = row.split()
    if not parts:
        raise UserError(f"{where} is empty: write e.g. 'walk 0' or 'jog 50%'")
    gait = parts[0].lower()
    if gait not in contract.GAITS:
        raise UserError(f"{where}: unknown gait '{parts[0]}', use one of {', '.join(contract.GAITS)}")
    try:
        start_text = parts[1] if len(parts) > 1 else "0"
        percent = start_text.endswith("%")
        start = float(start_text.rstrip("%"))
        speed = float(parts[2]) if len(parts) > 2 else 1.0
        stand = float(parts[3]) if len(parts) > 3 else 0.0
    except ValueError:
        raise UserError(
            f"{where}: write '<gait> <start>[%] [speed] [stand seconds]' with numbers, e.g. 'jog 40% 1.2'"
        ) from None
    if len(parts) > 4:
        raise UserError(f"{where}: too many values; the form is '<gait> <start>[%] [speed] [stand seconds]'")
    if start < 0 or (percent and start > 100):
        raise UserError(f"{where}: the start must be between 0 and {'100%' if percent else 'the path length'}")
    low, high = contract.USER_SPEED_SCALE_RANGE
    if not low <= speed <= high:
        raise UserError(f"{where}: speed {speed:g} is outside {low:g}..{high:g} (1 is the gait's natural speed)")
    if stand < 0 or (stand and gait != "stand"):
        raise UserError(f"{where}: stand seconds apply to 'stand' rows only and must be positive")
    return GaitMark(gait, start, percent, speed, stand)


def format_gait_row(
    gait: str, start: float, percent: bool = False, speed: float = 1.0, stand_seconds: float = 0.0
) -> str:
    row = f"{gait.lower()} {start:g}{'%' if percent else ''}"
    if speed != 1.0 or stand_seconds:
        row += f" {speed:g}"
    if stand_seconds:
        row += f" {stand_seconds:g}"
    return row


def set_rows_option(rows, picked, key: str, value: str) -> list:
    """`rows` with `key=value` on the rows at 1-based indices `picked`; UserError when none is picked or a
    changed row no longer parses."""
    if not picked:
        raise UserError("select the gait rows to change (click them in the list), then press the button again")
    new = [with_option(r, key, value) if i + 1 in picked else strip_summary(r) for i, r in enumerate(rows)]
    for i, row in enumerate(new):
        parse_row(row, i)
    return new


def validate(settings: Settings) -> None:
    """Field checks that need no scene or server; UserError naming the field."""
    if ":" not in settings.server:
        raise UserError(f"Server '{settings.server}' needs a port: write host:port, e.g. {DEFAULT_SERVER}")
    if settings.tls_ca and not settings.use_tls:
        raise UserError(f"CA certificate '{settings.tls_ca}' is set but TLS is off: tick TLS, or clear the field")
    if settings.mode not in contract.MODES:
        raise UserError(f"Mode '{settings.mode}' is not one of {', '.join(contract.MODES)}")
    if settings.fps and settings.fps not in contract.OUTPUT_FPS:
        raise UserError(
            f"Fps {settings.fps} is not supported: use 0 (the scene's) or one of "
            f"{', '.join(map(str, contract.OUTPUT_FPS))}"
        )
    if settings.end_facing not in END_FACINGS:
        raise UserError(f"End facing '{settings.end_facing}' is not one of {', '.join(END_FACINGS)}")
    if settings.end_facing == "transform" and not settings.end_facing_target:
        raise UserError("End facing is 'transform': pick the transform to face at the end ('<'), or set it to none")
    if settings.rig_preset != "auto" and settings.rig_preset not in RIG_PRESETS:
        raise UserError(f"Rig preset '{settings.rig_preset}' is not one of auto, {', '.join(RIG_PRESETS)}")
    if not settings.character_root:
        raise UserError(
            "Character root is empty: select the skeleton's root joint and press '<', or press 'Create PFNN skeleton'"
        )
    if not settings.path_curve:
        raise UserError("Path curve is empty: draw a NURBS curve from the character's feet, select it and press '<'")
