"""The request a server runs once before its health turns SERVING."""

from __future__ import annotations

from ..proto import locomotion_pb2 as pb


def warmup_request() -> pb.AnimateRequest:
    """The small request run once before health turns SERVING, so the first real one neither loads nor compiles
    a kernel: four constant-mode walkers side by side (the batch path's bin grouping, avoidance's check) and one
    cubic facing a fixed way (its spline coefficients, the facing plan's kernels), 60 cm each, settling 1 s (a
    settled foot held: the IK's hold kernels)."""
    fixed = pb.GaitSegment(gait=pb.GAIT_WALK, start_cm=0.0, end_cm=60.0, facing=pb.FACING_FIXED, facing_yaw_rad=0.0)
    modes = [pb.PHASE_MODE_CONSTANT] * 4 + [pb.PHASE_MODE_CUBIC]
    return pb.AnimateRequest(
        characters=[
            pb.CharacterRequest(
                id=f"warmup{i}",
                path_xz_cm=[100.0 * i, 0.0, 100.0 * i, 60.0],
                options=pb.CharacterOptions(mode=mode, settle_seconds=1.0),
                segments=[fixed] if mode == pb.PHASE_MODE_CUBIC else [],
            )
            for i, mode in enumerate(modes)
        ]
    )
