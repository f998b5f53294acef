"""Server-side request forgery guard of webhook URLs: only http(s) to public addresses.

A job's ``webhook_url`` is a request the service makes for its client, from inside its
network; without a guard, a client could make it POST to the metadata endpoint of its cloud
(169.254.169.254), a database port on loopback, or any private host. So a URL whose host
resolves to any loopback, private, link-local, multicast, reserved, unspecified or shared
(100.64/10) address is refused at submit (422) and again before each delivery (DNS can change
in between), unless ``OVERTURE_WEBHOOK_ALLOW_PRIVATE`` (tests, a receiver on the same host).
Redirects are never followed (a 3xx is a failed attempt), so a public URL cannot bounce a
delivery to a private one. What remains is a name that resolves differently between the check
and the connection made just after it (DNS rebinding inside one attempt); a deployment that
cares routes its workers' egress through a proxy.
"""

from __future__ import annotations

import ipaddress
import socket
from urllib.parse import urlsplit


class UnsafeUrl(ValueError):
    """The URL may not be called: ``reason`` says why, for the client."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


def _blocked(address: ipaddress.IPv4Address | ipaddress.IPv6Address) -> bool:
    if isinstance(address, ipaddress.IPv6Address) and address.ipv4_mapped is not None:
        address = address.ipv4_mapped
    return not address.is_global or address.is_multicast


def check_url(url: str, *, allow_private: bool) -> None:
    """Raise :class:`UnsafeUrl` unless ``url`` is http(s) with a host that resolves to public
    addresses only (every address it resolves to is checked)."""
    try:
        parts = urlsplit(url)
        port = parts.port
    except ValueError:
        raise UnsafeUrl("not a valid URL") from None
    if parts.scheme not in ("http", "https"):
        raise UnsafeUrl("only http and https URLs are allowed")
    if not parts.hostname:
        raise UnsafeUrl("the URL has no host")
    if parts.username or parts.password:
        raise UnsafeUrl("the URL may not carry a user name or password")
    if allow_private:
        return
    try:
        infos = socket.getaddrinfo(
            parts.hostname,
            port or (443 if parts.scheme == "https" else 80),
            type=socket.SOCK_STREAM,
        )
    except (OSError, UnicodeError):
        raise UnsafeUrl(f"the host {parts.hostname!r} does not resolve") from None
    for info in infos:
        address = ipaddress.ip_address(str(info[4][0]).split("%", 1)[0])
        if _blocked(address):
            raise UnsafeUrl(
                f"the host {parts.hostname!r} resolves to {address}, a loopback, private, "
                "link-local, multicast or reserved address"
            )
