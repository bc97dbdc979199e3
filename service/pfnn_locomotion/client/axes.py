"""The one axis change between Z-up scenes and the service's space, in pure Python (no numpy).

The service's space is the contract's: centimetres, Y up, right-handed, characters facing +Z at rest.
A Z-up scene (Blender always, Maya when its up axis is Z) is the same space turned by -90 degrees about
X: `(x, y, z)_z_up -> (x, z, -y)_service`, times the scene's centimetres per unit (100 for Blender's
metres, 1 for Maya's API centimetres). Points are 3-tuples; flat lists are `[N*3]`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

CM_PER_M = 100.0

_H = math.sqrt(0.5)
# Rotations (w, x, y, z) between the two axis conventions: +90 degrees about X takes service vectors to
# Z-up vectors (service +Y up -> +Z up, service +Z forward -> -Y).
Q_Z_UP_FROM_SERVICE = (_H, _H, 0.0, 0.0)
Q_SERVICE_FROM_Z_UP = (_H, -_H, 0.0, 0.0)

Point = Sequence[float]


def service_from_z_up(p: Point, cm_per_unit: float = 1.0) -> tuple:
    """One Z-up point `(x, y, z)` in scene units -> the service point in cm: `cm_per_unit * (x, z, -y)`."""
    x, y, z = p
    return (cm_per_unit * x, cm_per_unit * z, -cm_per_unit * y)


def z_up_from_service(p_cm: Point, cm_per_unit: float = 1.0) -> tuple:
    """One service point in cm -> the Z-up point in scene units (the inverse of `service_from_z_up`)."""
    x, y, z = p_cm
    return (x / cm_per_unit, -z / cm_per_unit, y / cm_per_unit)


def service_from_z_up_flat(flat: Sequence[float], cm_per_unit: float = 1.0) -> list:
    """Flat `[N*3]` Z-up points in scene units -> flat `[N*3]` service cm."""
    out = [0.0] * len(flat)
    out[0::3] = [cm_per_unit * v for v in flat[0::3]]
    out[1::3] = [cm_per_unit * v for v in flat[2::3]]
    out[2::3] = [-cm_per_unit * v for v in flat[1::3]]
    return out


def z_up_from_service_flat(flat_cm: Sequence[float], cm_per_unit: float = 1.0) -> list:
    """Flat `[N*3]` service cm -> flat `[N*3]` Z-up points in scene units."""
    out = [0.0] * len(flat_cm)
    out[0::3] = [v / cm_per_unit for v in flat_cm[0::3]]
    out[1::3] = [-v / cm_per_unit for v in flat_cm[2::3]]
    out[2::3] = [v / cm_per_unit for v in flat_cm[1::3]]
    return out
