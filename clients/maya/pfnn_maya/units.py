"""Maya scene units and axes <-> the service's space (centimetres, Y up, right-handed), pure Python.

Maya's API (OpenMaya) always works in internal units: centimetres and radians. `maya.cmds` works in the
scene's UI units (`currentUnit`). So positions read through the API only need the up-axis change, while
values written with `setAttr` need the linear/angular UI unit as well.
"""

from __future__ import annotations

import math
import re

from pfnn_locomotion.client import axes
from pfnn_locomotion.client.rotations import IDENTITY

from .errors import UserError

LINEAR_UNIT_CM = {
    "mm": 0.1,
    "cm": 1.0,
    "m": 100.0,
    "km": 100000.0,
    "in": 2.54,
    "ft": 30.48,
    "yd": 91.44,
    "mi": 160934.4,
}

TIME_UNIT_FPS = {
    "game": 15.0,
    "film": 24.0,
    "pal": 25.0,
    "ntsc": 30.0,
    "show": 48.0,
    "palf": 50.0,
    "ntscf": 60.0,
    "millisec": 1000.0,
    "sec": 1.0,
    "min": 1.0 / 60.0,
    "hour": 1.0 / 3600.0,
    "23.976fps": 24000 / 1001,
    "29.97fps": 30000 / 1001,
    "29.97df": 30000 / 1001,
    "47.952fps": 48000 / 1001,
    "59.94fps": 60000 / 1001,
}


def linear_unit_cm(unit: str) -> float:
    """Centimetres per scene linear unit (`cmds.currentUnit(q=True, linear=True)`)."""
    try:
        return LINEAR_UNIT_CM[unit]
    except KeyError:
        raise UserError(
            f"the scene's linear unit '{unit}' is not supported: set Preferences > Settings > "
            f"Working Units > Linear to one of {', '.join(LINEAR_UNIT_CM)}"
        ) from None


def time_unit_fps(unit: str) -> float:
    """Frames per second of a Maya time unit (`cmds.currentUnit(q=True, time=True)`), e.g. film -> 24."""
    if unit in TIME_UNIT_FPS:
        return TIME_UNIT_FPS[unit]
    m = re.fullmatch(r"(\d+(?:\.\d+)?)fps", unit)
    if m:
        return float(m.group(1))
    raise UserError(
        f"the scene's time unit '{unit}' is not supported: set Working Units > Time to a "
        f"frame rate such as film (24 fps) or ntsc (30 fps)"
    )


def angle_unit_rad(unit: str) -> float:
    """Radians per scene angular unit (`cmds.currentUnit(q=True, angle=True)`)."""
    return math.pi / 180.0 if unit.startswith("deg") else 1.0


class Space:
    """The change between Maya world space (API units: cm) and the service space.

    Y-up scenes share the service's axes. Z-up scenes are the shared client core's one Z-up swap
    (`axes`: `(x, y, z)_maya -> (x, z, -y)_service`, the rotation `B` of -90 degrees about X).
    """

    def __init__(self, up_axis: str = "y"):
        if up_axis not in ("y", "z"):
            raise UserError(f"up axis '{up_axis}' is not supported: use Y or Z up")
        self.up_axis = up_axis
        # B: maya world -> service; identity for Y up.
        self.basis_q = IDENTITY if up_axis == "y" else axes.Q_SERVICE_FROM_Z_UP

    def point_to_service(self, p_cm) -> tuple:
        """A Maya world point (cm) in service axes."""
        return tuple(p_cm) if self.up_axis == "y" else axes.service_from_z_up(p_cm)

    def point_from_service(self, p_cm) -> tuple:
        """A service point (cm) in Maya world axes."""
        return tuple(p_cm) if self.up_axis == "y" else axes.z_up_from_service(p_cm)
