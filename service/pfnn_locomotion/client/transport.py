"""Where a bearer token may go: never in clear to another machine unless the caller says so.

A token sent over a plaintext channel can be read by anyone on the network path. `check_token_transport`
refuses that for a host that is not this machine (`InsecureTokenError`, naming the two fixes: a TLS CA,
or `allow_insecure_token=True` / the CLI's `--insecure` / the DCC's "allow token without TLS" option),
and warns (`InsecureTokenWarning`) when it is allowed: on loopback, or when the caller opted in.
Import-light (standard library only): the DCC clients vendor it.
"""

from __future__ import annotations

import ipaddress
import warnings

LOOPBACK_NAMES = {"localhost", "localhost.localdomain", "ip6-localhost", "ip6-loopback"}


class InsecureTokenError(ValueError):
    """A bearer token would travel over plaintext to a host that is not this machine."""


class InsecureTokenWarning(UserWarning):
    """A bearer token travels over plaintext (to this machine, or because the caller allowed it)."""


def target_host(target: str) -> str:
    """The host of a gRPC target: "host:port", "[v6]:port", "dns:///host:port", "ipv4:a.b.c.d:port",
    "ipv6:[::1]:port", "unix:/path" ("" for a unix socket: this machine)."""
    t = target.strip()
    scheme, sep, rest = t.partition(":")
    if sep and scheme in ("unix", "unix-abstract"):
        return ""
    if sep and scheme in ("dns", "ipv4", "ipv6"):
        t = rest.lstrip("/")
        if scheme == "dns" and "/" in t:  # dns://authority/host:port
            t = t.rsplit("/", 1)[1]
    if t.startswith("["):
        return t[1:].partition("]")[0]
    if t.count(":") > 1:  # a bare IPv6 address, no port
        return t
    return t.rpartition(":")[0] if ":" in t else t


def is_loopback_host(host: str) -> bool:
    """True when `host` (an address or name, IPv6 with or without brackets) is this machine's loopback.
    Names are not resolved: a name's address is not the caller's to vouch for. The server's bind checks
    use it too."""
    host = host.strip("[]").lower().rstrip(".")
    if host in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def is_loopback(target: str) -> bool:
    """True when the gRPC `target` names this machine (a loopback address or name, a unix socket)."""
    host = target_host(target)
    return host == "" or is_loopback_host(host)


def check_token_transport(target: str, token: str | None, tls, allow_insecure_token: bool = False) -> None:
    """Raise InsecureTokenError when `token` would go in clear to another machine, unless allowed; warn
    whenever it goes in clear. Nothing to check with TLS or without a token."""
    if not token or tls:
        return
    if not allow_insecure_token and not is_loopback(target):
        raise InsecureTokenError(
            f"refusing to send the bearer token in clear to {target}: connect with TLS (give the server's CA "
            f"certificate: tls=<PEM path>, the CLI's --tls-ca, the DCC's TLS option), or accept the risk "
            f"explicitly with allow_insecure_token=True (the CLI's --insecure, the DCC's 'allow token without "
            f"TLS' option)"
        )
    where = "this machine" if is_loopback(target) else target
    warnings.warn(
        f"the bearer token goes in clear (no TLS) to {where}; use TLS outside a trusted machine",
        InsecureTokenWarning,
        stacklevel=3,
    )
