"""Clients of the pfnn-locomotion service. Import-light (grpc and protobuf only, never numpy): the Blender
and Maya clients vendor this package.

`LocomotionClient(target, token=None, tls=None)` is the typed remote client (see `remote`). It is loaded
on first use, so that importing a sibling module (the DCC core) does not need grpc.
"""

__all__ = ["LocomotionClient", "RemoteError"]


def __getattr__(name):
    if name in __all__:
        from . import remote

        return getattr(remote, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
