"""The exporters' libraries are an optional extra (`pip install 'pfnn-locomotion[export]'`): the service
image does without matplotlib, usd-core and pygltflib. `require` says so in one line instead of a traceback."""

from __future__ import annotations

import importlib
from types import ModuleType

from ..engine.errors import RequestError

EXTRA = "pip install 'pfnn-locomotion[export]'"


def require(module: str, field: str, what: str) -> ModuleType:
    """Import `module` (one of `io`'s writers), or a RequestError on `field` naming the extra to install."""
    try:
        return importlib.import_module(module, __package__)
    except ModuleNotFoundError as exc:
        raise RequestError(field, f"{what} needs the export extra ({exc.name} is not installed): {EXTRA}") from None
