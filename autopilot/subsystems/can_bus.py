"""The vehicle's CAN bus: one driver that every CAN node of the autopilot listens through.

Each tick it takes in the frames the world has sent (in SITL: exactly up to the count the
TICK announces, which makes a run deterministic; on any other bus: whatever is queued),
reassembles them into DroneCAN transfers once, with one decoder for the bus, and hands
every transfer to each attached node, in the order they were attached. The ESC link is
one node; the pan-axis actuator link is another, on the same bus, without either knowing
of the other.  (Each node decoding every frame itself cost a tenth of an autopilot's CPU.)

Reads: frames from the bus. Writes: nothing (nodes send on the bus themselves).
Parameters: the lockstep sync timeout (wall seconds to wait for the world's frames).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import can

from autopilot.scheduler import Task
from messages import dronecan as codec
from messages import lockstep as ls

#: recv timeout that only drains what is already queued
DRAIN_NOW_S = 0.0


class CanNode(Protocol):
    """A node of the autopilot on this bus: it sees every transfer, and counts what it sends.
    Attached, it shares the port's decoder (its ``decoder``), whose counts of thrown-away
    frames are then the bus's."""

    frames_sent: int
    decoder: codec.TransferDecoder

    def on_transfer(self, transfer: codec.DecodedTransfer) -> None: ...


@runtime_checkable
class LockstepBus(Protocol):
    """A bus that numbers each sender's frames (sitl.vcan's udp_loopback), so a receiver can
    wait until it holds every frame a peer says it has sent."""

    sender_id: int
    tx_count: int

    def recv_until(self, sender_id: int, count: int, timeout_s: float) -> list[can.Message]: ...
    def drain(self) -> list[can.Message]:
        """Every frame already queued, without blocking."""
        ...


class CanBusPort:
    def __init__(self, bus: can.BusABC, sync_timeout_s: float) -> None:
        self.bus = bus
        self.sync_timeout_s = sync_timeout_s
        self._lockstep: LockstepBus | None = bus if isinstance(bus, LockstepBus) else None
        self.decoder = codec.TransferDecoder()
        self._nodes: list[CanNode] = []
        self._ticked = False

    def attach(self, node: CanNode) -> None:
        node.decoder = self.decoder
        self._nodes.append(node)

    @property
    def sender_id(self) -> int:
        """Our id as a lockstep sender (0 on a bus without one)."""
        return self._lockstep.sender_id if self._lockstep is not None else 0

    @property
    def tx_count(self) -> int:
        """Frames this autopilot has put on the bus, as the world counts them."""
        if self._lockstep is not None:
            return self._lockstep.tx_count
        return sum(node.frames_sent for node in self._nodes)

    # ------------------------------------------------------------ Subsystem
    def tasks(self) -> list[Task]:
        return []

    def on_tick(self, tick: ls.Tick) -> None:
        """Every transfer in the frames the world has sent up to the tick's count, to every node."""
        if self._lockstep is not None:
            if self._ticked:
                frames = self._lockstep.recv_until(tick.world_can_sender_id, tick.world_can_tx_count,
                                                   self.sync_timeout_s)
            else:
                # A restarted autopilot joins a bus that has run for a while: frames the world
                # counted before this process bound its socket never reach it, so at the first
                # tick it takes what is queued (loopback delivers before the TICK is sent).
                self._ticked = True
                frames = self._lockstep.drain()
        else:
            frames = []
            while (frame := self.bus.recv(DRAIN_NOW_S)) is not None:
                frames.append(frame)
        decode = self.decoder.feed
        for frame in frames:
            transfer = decode(frame)
            if transfer is not None:
                for node in self._nodes:
                    node.on_transfer(transfer)

    def on_param_changed(self, name: str) -> None:
        pass
