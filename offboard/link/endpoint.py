"""Endpoint URLs of the link layer (``udpin://``, ``udpout://``, ``tcp://``, ``tcpin://``, ``serial://``).

The CLI flags of ``offboard run`` map onto these forms (see :func:`endpoint_from_flags`)::

    --udp [HOST]:PORT        udpin://HOST:PORT       (listen, reply to whoever sent last, like MAVSDK's udpin;
                                                      only to the locked peer after Link.lock_peer)
    --udp-out HOST:PORT      udpout://HOST:PORT      (send to HOST:PORT)
    --tcp HOST:PORT          tcp://HOST:PORT         (connect, reconnect with backoff)
    --serial DEVICE[:BAUD]   serial://DEVICE?baud=N  (raw termios)
"""

from __future__ import annotations

from dataclasses import dataclass
from urllib.parse import parse_qs

SCHEMES: tuple[str, ...] = ("udpin", "udpout", "tcp", "tcpin", "serial")
DEFAULT_BAUD: int = 921600


class EndpointError(ValueError):
    """A malformed endpoint URL or flag; ``str()`` is one line naming the URL and the problem."""


@dataclass(frozen=True)
class Endpoint:
    """A parsed endpoint.

    Attributes
    ----------
    scheme
        One of :data:`SCHEMES`.
    host, port
        Address to bind (udpin, tcpin) or to reach (udpout, tcp). Unused for serial.
    local_host, local_port
        udpout only: fixed local address to send from (``?local=HOST:PORT``), or None.
    follow
        udpout only: answer whichever address talks to us (``&follow=1``).
    device, baud
        serial only.
    """

    scheme: str
    host: str = ""
    port: int = 0
    local_host: str | None = None
    local_port: int | None = None
    follow: bool = False
    device: str = ""
    baud: int = DEFAULT_BAUD

    @property
    def url(self) -> str:
        """The canonical URL of this endpoint."""
        if self.scheme == "serial":
            return f"serial://{self.device}?baud={self.baud}"
        url = f"{self.scheme}://{self.host}:{self.port}"
        query = []
        if self.local_port is not None:
            query.append(f"local={self.local_host or '0.0.0.0'}:{self.local_port}")
        if self.follow:
            query.append("follow=1")
        return url + ("?" + "&".join(query) if query else "")


def _host_port(text: str, url: str, *, default_host: str | None) -> tuple[str, int]:
    host, sep, port_text = text.rpartition(":")
    if not sep:
        raise EndpointError(f"{url}: expected HOST:PORT, got {text!r}")
    host = host.strip("[]")
    if not host:
        if default_host is None:
            raise EndpointError(f"{url}: a host is required")
        host = default_host
    try:
        port = int(port_text)
    except ValueError:
        raise EndpointError(f"{url}: port must be an integer, got {port_text!r}") from None
    if not 0 <= port <= 65535:
        raise EndpointError(f"{url}: port must be in 0..65535, got {port}")
    return host, port


def parse_endpoint(url: str) -> Endpoint:
    """Parse an endpoint URL (forms in the module docstring); raise :class:`EndpointError` on a bad one."""
    scheme, sep, rest = url.partition("://")
    if not sep or scheme not in SCHEMES:
        forms = ", ".join(s + "://" for s in SCHEMES)
        raise EndpointError(f"{url}: unknown endpoint (expected one of {forms})")
    address, _, query_text = rest.partition("?")
    try:
        query = {k: v[-1] for k, v in parse_qs(query_text, strict_parsing=bool(query_text)).items()}
    except ValueError:
        raise EndpointError(f"{url}: malformed query {query_text!r}") from None
    allowed = {"udpout": {"local", "follow"}, "serial": {"baud"}}.get(scheme, set())
    for key in query:
        if key not in allowed:
            raise EndpointError(f"{url}: unknown option {key!r}")
    if scheme == "serial":
        if not address:
            raise EndpointError(f"{url}: a device is required")
        baud = DEFAULT_BAUD
        if "baud" in query:
            try:
                baud = int(query["baud"])
            except ValueError:
                raise EndpointError(f"{url}: baud must be an integer, got {query['baud']!r}") from None
        return Endpoint("serial", device=address, baud=baud)
    if scheme in ("udpin", "tcpin"):
        host, port = _host_port(address, url, default_host="0.0.0.0")
        return Endpoint(scheme, host, port)
    host, port = _host_port(address, url, default_host=None)
    if port == 0:
        raise EndpointError(f"{url}: a remote port is required")
    local_host = local_port = None
    if "local" in query:
        local_host, local_port = _host_port(query["local"], url, default_host="0.0.0.0")
    follow = False
    if "follow" in query:
        if query["follow"] not in ("0", "1"):
            raise EndpointError(f"{url}: follow must be 0 or 1, got {query['follow']!r}")
        follow = query["follow"] == "1"
    return Endpoint(scheme, host, port, local_host, local_port, follow)


def endpoint_from_flags(*, udp: str | None = None, udp_out: str | None = None, tcp: str | None = None,
                        serial: str | None = None) -> Endpoint:
    """Map exactly one of the CLI flags ``--udp``, ``--udp-out``, ``--tcp``, ``--serial`` onto an endpoint."""
    given = [(name, value) for name, value in (("--udp", udp), ("--udp-out", udp_out), ("--tcp", tcp),
                                                ("--serial", serial)) if value is not None]
    if len(given) != 1:
        raise EndpointError("give exactly one of --udp, --udp-out, --tcp, --serial")
    name, value = given[0]
    if name == "--udp":
        return parse_endpoint(f"udpin://{value}")
    if name == "--udp-out":
        return parse_endpoint(f"udpout://{value}")
    if name == "--tcp":
        return parse_endpoint(f"tcp://{value}")
    device, sep, baud = value.rpartition(":")
    if sep and baud.isdigit():
        return parse_endpoint(f"serial://{device}?baud={baud}")
    return parse_endpoint(f"serial://{value}")
