"""An error as the artist reads it, from whatever a DCC client caught: a `RemoteError` (its status code,
message and offending request field, as data) or a local ValueError. The wording is the contract's
(`contract.explain`); this only takes the exception apart."""

from __future__ import annotations

from . import contract
from .transport import InsecureTokenError


def explain_error(err: BaseException, target: str, settings_hint: str) -> str:
    """What went wrong and what to do. `target`: the server address; `settings_hint`: where this DCC keeps
    the server address and token. A RemoteError's `field` (the server's `google.rpc.BadRequest` field
    violation, "" when none was sent) names the request field; other exceptions read as their text."""
    if isinstance(err, InsecureTokenError):
        return (
            f"Refused to send the token in clear to {target}: turn on TLS (with the server's CA certificate), "
            f"or, on a network you trust, turn on 'Allow token without TLS', in {settings_hint}. "
            f"Nothing was sent; the scene is unchanged"
        )
    code = getattr(err, "code", None)
    if code is None:
        return contract.explain(None, str(err) or type(err).__name__, target, settings_hint=settings_hint)
    return contract.explain(
        code,
        getattr(err, "details", "") or str(err),
        target,
        field=getattr(err, "field", "") or "",
        settings_hint=settings_hint,
    )
