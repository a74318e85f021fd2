"""Free UDP ports for the virtual CAN bus tests, one per test so tests never hear each other."""

import socket
import zlib

import pytest

from sitl.vcan.udp_bus import BROADCAST_ADDRESS

PORT_LOW = 43000
PORT_SPAN = 1000


def pick_port(key: str) -> int:
    """A port in 43000-43999 no socket holds, starting from a per-test offset."""
    start = zlib.crc32(key.encode()) % PORT_SPAN
    for i in range(PORT_SPAN):
        port = PORT_LOW + (start + i) % PORT_SPAN
        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            probe.bind((BROADCAST_ADDRESS, port))
        except OSError:
            continue
        finally:
            probe.close()
        return port
    raise RuntimeError("no free port in 43000-43999")


@pytest.fixture
def port(request: pytest.FixtureRequest) -> int:
    return pick_port(request.node.nodeid)
