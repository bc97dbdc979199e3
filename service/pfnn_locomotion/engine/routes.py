"""Constant mode's routes through the network, chosen once per request (never by what shares its batch).

"bins": each row through its phase bin's one-bin model (`Network.evaluate`: one session call per distinct bin of
the batch); "control_points": each row through the cubic model with its bin's spline coefficients
(`weights.bin_spline_matrix`: the 50 bins are the cubic phase function at 2*pi*i/50), one call whatever the
phases. The motion is the same phase function either way; the bits differ by the int8 rounding of the weights.
The frame loop runs the second as the network key `CONSTANT_CONTROL`, in lanes of their own (a lane never shares
calls with another key's). No numpy, no onnxruntime: the crowd client resolves a request's route with it.
"""

from __future__ import annotations

from ..client.contract import CONSTANT_ROUTES

ROUTES = tuple(r for r in CONSTANT_ROUTES if r != "auto")  # ("bins", "control_points"), the wire's names
CONSTANT_CONTROL = "constant_control"
# A request with this many constant-mode characters or more takes the control points by default (measured end
# to end, docs/engine.md "Constant mode's routes": 2 characters about even, 4 and more 1.3-2.2x): a lone
# character streams one bin a frame (a quarter of the control points' bytes), a crowd's spread phases one bin
# per character.
CONTROL_POINTS_CHARACTERS = 4


def route_for(requested: str, constant_characters: int) -> str:
    """Constant mode's route (`ROUTES`) for a request asking `requested` ("auto" or a route) with
    `constant_characters` constant-mode characters in all (the whole request: a crowd's shards pass its route)."""
    if requested != "auto":
        return requested
    return "control_points" if constant_characters >= CONTROL_POINTS_CHARACTERS else "bins"


def network_key(mode: str, route: str) -> str:
    """What `Network.evaluate` runs for a character of phase `mode` on constant mode's `route`."""
    return CONSTANT_CONTROL if mode == "constant" and route == "control_points" else mode
