"""Clients of the pfnn-locomotion service. Import-light (grpc and protobuf only, never numpy): the Blender
and Maya clients vendor this package.

`LocomotionClient(target, token=None, tls=None)` is the typed remote client (see `remote`). It is loaded
on first use, so that importing a sibling module does not need grpc. The plain-Python core both DCC
clients share, one job per module: `contract` (the service's facts), `axes` (the Z-up swap), `rotations`
(quaternions, continuity, two-joint IK), `skeleton` (the network skeleton, FK), `request_build` (gait
marks to an AnimateRequest), `transport` (where a token may go in clear), `errors` (an error as the artist
reads it), `retarget` and `rig_presets` (the artist's own rig).
"""

__all__ = ["InsecureTokenError", "LocomotionClient", "RemoteError"]


def __getattr__(name):
    if name in __all__:
        from . import remote

        return getattr(remote, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
