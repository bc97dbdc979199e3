"""Errors meant for people: each names the request field at fault and what would be right."""

from __future__ import annotations

from collections.abc import Callable


class RequestError(ValueError):
    """A bad request. `field` is a path like `characters[2].path_xz_cm`; `str()` reads
    `characters[2].path_xz_cm: needs at least 2 distinct points, got 1`. The gRPC layer maps it to
    INVALID_ARGUMENT (or `code` when set, e.g. NOT_FOUND for an evicted terrain id)."""

    def __init__(self, field: str, message: str, code: str = "INVALID_ARGUMENT"):
        self.field = field
        self.detail = message
        self.code = code
        super().__init__(f"{field}: {message}" if field else message)


class Cancelled(RuntimeError):
    """The caller cancelled the work (a cancelled stream, a DCC's Esc)."""


def check_cancel(cancel: Callable[[], bool] | None) -> Callable[[], None] | None:
    """A `check()` for long preparation steps (mesh indexing, rasterising) from a `cancel()` predicate:
    it raises `Cancelled` once `cancel()` is true."""
    if cancel is None:
        return None

    def check() -> None:
        if cancel():
            raise Cancelled("cancelled")

    return check
