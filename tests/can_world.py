"""In-process stand-ins for the world's side of one vehicle's CAN bus, for the subsystem tests.

`bus_pair(backend, key)` opens two buses on one channel, the autopilot's and the world's:
python-can's `virtual` backend (in process, frames delivered as they are sent) or the
project's `udp_loopback` (the backend of the multi-process fleet, frames numbered per
sender). `CanWorld` holds the world's two ESC nodes (sitl.devices.esc) and a thruster bank,
and optionally the optical head's pan servo (sitl.devices.pan_servo), takes in what the
autopilot sent, and answers with their status, exactly as `sitl.world` does.
No process is started and simulated time is whatever the test passes.
"""

from __future__ import annotations

import can

from autopilot.subsystems.can_bus import LockstepBus
from messages import dronecan as codec
from messages import lockstep as ls
from sitl.devices.esc import EscNode, EscParams
from sitl.devices.pan_servo import PanServoNode
from sitl.dynamics.thrusters import ThrusterBank, ThrusterParams

from .vcan_ports import pick_port

BACKENDS = ("virtual", "udp_loopback")
US_PER_S = 1_000_000
PHYSICS_DT_S = 0.01
#: wall seconds a udp_loopback receiver waits for frames already sent: a guard against a
#: hang if they never come, not a bound on how fast they come
DELIVERY_GUARD_S = 10.0
IDLE_THRUST_N = 0.0


def open_bus(backend: str, channel: str | int) -> can.BusABC:
    if backend == "virtual":
        return can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
    return can.Bus(interface="udp_loopback", channel=channel, sim_time=True, drop_own_in_kernel=True)


def bus_pair(backend: str, key: str) -> tuple[can.BusABC, can.BusABC]:
    """(autopilot bus, world bus) on a channel no other test uses."""
    channel: str | int = f"test-{key}" if backend == "virtual" else pick_port(key)
    return open_bus(backend, channel), open_bus(backend, channel)


def frames_from(receiver: can.BusABC, sender: can.BusABC) -> list[can.Message]:
    """Every frame ``sender`` has put on the bus that ``receiver`` has not taken yet."""
    if isinstance(receiver, LockstepBus) and isinstance(sender, LockstepBus):  # wait for the sender's count
        return receiver.recv_until(sender.sender_id, sender.tx_count, DELIVERY_GUARD_S)
    frames = []
    while (f := receiver.recv(0.0)) is not None:
        frames.append(f)
    return frames


class CanWorld:
    def __init__(self, bus: can.BusABC, pan: PanServoNode | None = None) -> None:
        self.bus = bus
        self.pan = pan
        self.bank = ThrusterBank(1, ThrusterParams(), PHYSICS_DT_S)
        self.escs = [EscNode(nid, k, 0, self.bank, EscParams()) for k, nid in enumerate(codec.ESC_NODE_IDS)]
        self.decoder = codec.TransferDecoder()
        self.raw_commands: list[tuple[float, list[int]]] = []   # (timestamp_s, cmd) as received
        self.silent: set[int] = set()                           # esc_index of ESCs that stopped talking

    def step(self, t_us: int, autopilot_bus: can.BusABC) -> None:
        """Take in the autopilot's frames, then let every ESC that still talks send what is due."""
        for frame in frames_from(self.bus, autopilot_bus):
            decoded = self.decoder.feed(frame)
            if decoded is None:
                continue
            if decoded.data_type_name == "uavcan.equipment.esc.RawCommand":
                self.raw_commands.append((decoded.timestamp_s, [int(c) for c in decoded.payload.cmd]))
            for esc in self.escs:
                esc.on_transfer(t_us, decoded)
            if self.pan is not None:
                self.pan.on_transfer(t_us, decoded)
        if self.pan is not None:
            for f in self.pan.step(t_us):
                self.bus.send(f)
        for k, esc in enumerate(self.escs):
            frames = esc.step(t_us, IDLE_THRUST_N)
            if k not in self.silent:
                for f in frames:
                    self.bus.send(f)

    def tick(self, seq: int, t_us: int, readings: tuple[ls.SensorSample, ...] = ()) -> ls.Tick:
        """The TICK the world would send now: time, readings, and its CAN count."""
        if isinstance(self.bus, LockstepBus):
            return ls.Tick(seq, t_us, self.bus.sender_id, self.bus.tx_count, readings)
        return ls.Tick(seq, t_us, 0, 0, readings)
