"""The light half of the `pfnn_locomotion` package: bundled inside the extension zip (build.py), or, when
the add-on runs from the source tree (tests, development), the repo's `service/` on `sys.path`."""

import importlib.util

if importlib.util.find_spec(__package__ + ".pfnn_locomotion") is not None:  # the extension zip
    from .pfnn_locomotion import client as remote
    from .pfnn_locomotion.client import (
        axes,
        contract,
        crowd_report,
        errors,
        quality,
        request_build,
        retarget,
        rotations,
    )
    from .pfnn_locomotion.client.skeleton import SkeletonDef
    from .pfnn_locomotion.proto import locomotion_pb2 as pb2
else:  # the source tree
    from pfnn_locomotion import client as remote
    from pfnn_locomotion.client import axes, contract, crowd_report, errors, quality, request_build, retarget, rotations
    from pfnn_locomotion.client.skeleton import SkeletonDef
    from pfnn_locomotion.proto import locomotion_pb2 as pb2

__all__ = [
    "SkeletonDef",
    "axes",
    "contract",
    "crowd_report",
    "errors",
    "pb2",
    "quality",
    "remote",
    "request_build",
    "retarget",
    "rotations",
]
