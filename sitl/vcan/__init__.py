"""Virtual CAN buses for SITL: a python-can backend over loopback UDP broadcast.

Reads/writes nothing by itself; see ``udp_bus`` for the wire format and parameters.
python-can finds the backend as ``interface='udp_loopback'`` through the entry point in
pyproject.toml, so ``can.Bus(interface='udp_loopback', channel=42001)`` works in any process.
"""

from sitl.vcan.udp_bus import LoopbackUdpBus

__all__ = ["LoopbackUdpBus"]
