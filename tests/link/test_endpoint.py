from __future__ import annotations

import pytest

from offboard.link import EndpointError, endpoint_from_flags, parse_endpoint


def test_udpin_defaults_to_all_interfaces() -> None:
    ep = parse_endpoint("udpin://:14540")
    assert (ep.scheme, ep.host, ep.port) == ("udpin", "0.0.0.0", 14540)


def test_udpout_with_local_port_and_follow() -> None:
    ep = parse_endpoint("udpout://127.0.0.1:14540?local=127.0.0.1:14580&follow=1")
    assert (ep.host, ep.port, ep.local_host, ep.local_port, ep.follow) == ("127.0.0.1", 14540, "127.0.0.1",
                                                                          14580, True)
    assert parse_endpoint(ep.url) == ep


def test_serial_with_baud() -> None:
    ep = parse_endpoint("serial:///dev/ttyACM0?baud=57600")
    assert (ep.device, ep.baud) == ("/dev/ttyACM0", 57600)


@pytest.mark.parametrize("url", ["udp://:1", "udpout://:14540", "tcp://host:x", "udpin://:70000",
                                 "udpout://h:1?bogus=1", "serial://", "udpout://h:1?follow=2", "tcpin://nocolon"])
def test_malformed_endpoint_is_one_line_error(url: str) -> None:
    with pytest.raises(EndpointError) as info:
        parse_endpoint(url)
    assert url in str(info.value) and "\n" not in str(info.value)


def test_cli_flags_map_onto_endpoints() -> None:
    assert endpoint_from_flags(udp=":14540").url == "udpin://0.0.0.0:14540"
    assert endpoint_from_flags(udp_out="127.0.0.1:14550").url == "udpout://127.0.0.1:14550"
    assert endpoint_from_flags(tcp="localhost:5760").url == "tcp://localhost:5760"
    assert endpoint_from_flags(serial="/dev/ttyUSB0:57600").baud == 57600
    assert endpoint_from_flags(serial="/dev/ttyUSB0").device == "/dev/ttyUSB0"
    with pytest.raises(EndpointError):
        endpoint_from_flags(udp=":1", tcp="h:2")
    with pytest.raises(EndpointError):
        endpoint_from_flags()
