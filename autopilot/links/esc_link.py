"""DroneCAN ESC link: the autopilot drives its thrusters only through these CAN frames.

Broadcasts `uavcan.equipment.esc.RawCommand` from the autopilot's node and keeps the
latest `uavcan.equipment.esc.Status` of every ESC. The bus is any python-can bus
(`udp_loopback` in SITL, `socketcan` on a vehicle or a vcan host).

Reads: frames from the bus. Writes: RawCommand frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import can

from messages import dronecan as codec

ESC_STATUS_TYPE = "uavcan.equipment.esc.Status"


@dataclass(frozen=True)
class EscState:
    t_s: float
    rpm: int
    voltage_V: float
    current_A: float
    power_rating_pct: int
    error_count: int


class EscLink:
    def __init__(self, bus: can.BusABC, node_id: int) -> None:
        self.bus = bus
        self.node_id = node_id
        self.decoder = codec.TransferDecoder()
        self._transfer_id = 0
        self.esc: dict[int, EscState] = {}
        self.frames_sent = 0

    @property
    def tx_count(self) -> int:
        return getattr(self.bus, "tx_count", self.frames_sent)

    @property
    def sender_id(self) -> int:
        return getattr(self.bus, "sender_id", 0)

    def send_raw_command(self, raw: list[int], t_s: float) -> None:
        frames = codec.encode_broadcast(codec.raw_command(raw), source_node_id=self.node_id,
                                        transfer_id=self._transfer_id, priority=codec.PRIORITY_RAW_COMMAND,
                                        timestamp_s=t_s)
        self._transfer_id = codec.next_transfer_id(self._transfer_id)
        for f in frames:
            self.bus.send(f)
            self.frames_sent += 1

    def ingest(self, frame: can.Message) -> None:
        """One frame off the bus (when no CanBusPort decodes for this link)."""
        d = self.decoder.feed(frame)
        if d is not None:
            self.on_transfer(d)

    def on_transfer(self, d: codec.DecodedTransfer) -> None:
        if d.data_type_name != ESC_STATUS_TYPE:
            return
        p = d.payload
        self.esc[int(p.esc_index)] = EscState(d.timestamp_s, int(p.rpm), float(p.voltage), float(p.current),
                                              int(p.power_rating_pct), int(p.error_count))
