"""Which `Host` headers the live station page answers (docs/console.md, "Who can reach it").

A page on another origin can point a name it controls at this server's address (DNS rebinding):
the browser then sends the page's requests here, and lets that page read the answers, because to it
they come from its own origin. What gives such a request away is its `Host`: the attacker's name.
So the server answers only a `Host` that is what it was bound to:

- the address it was bound to (`127.0.0.1`, `[::1]` …), with the bound port or without a port;
- the name it was bound to (`--serve station-7.lab:8765`), and the addresses that name gave;
- `localhost`, where it is bound to a loopback address;
- bound to every interface (`0.0.0.0`, `::`): the address the connection reached it at, this
  machine's host names, and `localhost` on a loopback connection.

Anything else, a malformed or missing `Host` included, is refused (421 Misdirected Request).
"""

from __future__ import annotations

import ipaddress
import re
import socket
from dataclasses import dataclass, field

_NAME = re.compile(r"[A-Za-z0-9](?:[A-Za-z0-9-]*[A-Za-z0-9])?(?:\.[A-Za-z0-9](?:[A-Za-z0-9-]*[A-Za-z0-9])?)*")


def ip_of(text: str | None):
    """`text` as an IP address (an IPv4-mapped IPv6 address as its IPv4 one), None if it is not one."""
    if not text:
        return None
    try:
        ip = ipaddress.ip_address(text)
    except ValueError:
        return None
    mapped = getattr(ip, "ipv4_mapped", None)
    return mapped if mapped is not None else ip


def parse_host(value: str | None) -> tuple[str, int | None] | None:
    """A `Host` header as (name or address, port or None); None when it is not one. An IPv6 address
    comes in brackets (`[::1]:8765`), as HTTP writes it; the name is lower-cased."""
    if not value:
        return None
    if value.startswith("["):
        end = value.find("]")
        inner, rest = value[1:end], value[end + 1:]
        ip = ip_of(inner) if end > 0 else None
        if ip is None or ip.version != 6 or "%" in inner:
            return None
        host = inner
    else:
        host, sep, rest = value.partition(":")
        rest = sep + rest
        if not _NAME.fullmatch(host):
            return None
    if not rest:
        return host.lower(), None
    if not rest.startswith(":") or not rest[1:].isdigit() or len(rest) > 6:
        return None
    port = int(rest[1:])
    return (host.lower(), port) if 0 < port <= 65535 else None


@dataclass
class HostPolicy:
    """What a server bound to `bound_host` (as given: a name or an address) on `port`, with sockets on
    `socket_addresses`, answers to (module docstring)."""

    bound_host: str
    port: int
    socket_addresses: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.names: set[str] = set()
        self.addresses: set = set()
        self.wildcard = False
        if ip_of(self.bound_host) is None and self.bound_host:
            self.names.add(self.bound_host.lower())
        for text in (self.bound_host, *self.socket_addresses):
            ip = ip_of(text)
            if ip is None:
                continue
            self.wildcard |= ip.is_unspecified
            if not ip.is_unspecified or text == self.bound_host:  # the printed URL's own http://0.0.0.0:PORT/
                self.addresses.add(ip)
        if self.wildcard:
            self.names.update(n.lower() for n in {socket.gethostname(), socket.getfqdn()} if n)
        if any(ip.is_loopback for ip in self.addresses):
            self.names.add("localhost")

    @property
    def reachable_from_others(self) -> bool:
        """Bound to an address other machines can connect to (every interface counts)."""
        return self.wildcard or any(not ip.is_loopback for ip in self.addresses)

    def allows(self, host_header: str | None, local_address: str | None = None) -> bool:
        """Whether to answer a request with this `Host` that reached the server at `local_address`."""
        parsed = parse_host(host_header)
        if parsed is None:
            return False
        host, port = parsed
        if port is not None and port != self.port:
            return False
        local = ip_of(local_address)
        ip = ip_of(host)
        if ip is None:
            if host in self.names:
                return True
            return self.wildcard and host == "localhost" and local is not None and local.is_loopback
        return ip in self.addresses or (self.wildcard and ip == local)
