"""asyncio MAVLink link layer (MAVLink 2, common dialect, pymavlink's codec).

::

    from offboard.link import open_link, Link, LinkStats, parse_endpoint

    link = await open_link("udpin://:14540", system_id=1, component_id=191, on_message=callback,
                           tlog_path=Path("flight.tlog"))
    link.send(msg)       # non-blocking, never raises; errors are counted in link.stats
    link.lock_peer(silence_s)  # in on_message, for the vehicle's heartbeat: talk to that address only (UDP)
    await link.close()   # flushes the tlog

See ``docs/service.md`` for the endpoint forms and the counters.
"""

from offboard.link.codec import FrameParser, new_codec
from offboard.link.endpoint import Endpoint, EndpointError, endpoint_from_flags, parse_endpoint
from offboard.link.link import Link, LinkError, LinkStats, open_link
from offboard.link.tlog import TlogWriter

__all__ = [
    "Endpoint",
    "EndpointError",
    "FrameParser",
    "Link",
    "LinkError",
    "LinkStats",
    "TlogWriter",
    "endpoint_from_flags",
    "new_codec",
    "open_link",
    "parse_endpoint",
]
