"""The request a server runs once before its health turns SERVING."""

from __future__ import annotations

from ..engine.specs import Limits
from ..proto import locomotion_pb2 as pb

# The longest plan of the full warm-up (a 60 cm walk settling 1 s: 143 frames), with room
FULL_FRAMES = 160
FULL_MODES = (pb.PHASE_MODE_CONSTANT,) * 4 + (pb.PHASE_MODE_CUBIC,)


def warmup_request(limits: Limits | None = None) -> pb.AnimateRequest:
    """The small request run once before health turns SERVING, so the first real one neither loads nor compiles
    a kernel: four constant-mode walkers side by side on the bins' route (the batch path's bin grouping, which a
    request of four would otherwise leave to the control points; avoidance's check) and one cubic facing a fixed
    way (its spline coefficients, the facing plan's kernels), 60 cm each, settling 1 s (a settled foot held: the
    IK's hold kernels). Where the server's `limits` do not allow that much (a server started with a few
    characters or frames per request), one constant walker settling 0.1 s."""
    full = limits is None or (
        limits.max_characters >= len(FULL_MODES)
        and limits.max_frames >= FULL_FRAMES
        and limits.max_character_frames >= len(FULL_MODES) * FULL_FRAMES
    )
    modes, settle = (FULL_MODES, 1.0) if full else ((pb.PHASE_MODE_CONSTANT,), 0.1)
    fixed = pb.GaitSegment(gait=pb.GAIT_WALK, start_cm=0.0, end_cm=60.0, facing=pb.FACING_FIXED, facing_yaw_rad=0.0)
    return pb.AnimateRequest(
        constant_route=pb.CONSTANT_ROUTE_BINS,
        characters=[
            pb.CharacterRequest(
                id=f"warmup{i}",
                path_xz_cm=[100.0 * i, 0.0, 100.0 * i, 60.0],
                options=pb.CharacterOptions(mode=mode, settle_seconds=settle),
                segments=[fixed] if mode == pb.PHASE_MODE_CUBIC else [],
            )
            for i, mode in enumerate(modes)
        ],
    )
