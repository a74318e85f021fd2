"""The autopilot's end of the lockstep link to the SITL world.

Connects to the world, introduces itself (vehicle id, CAN sender id, tick period), then
yields TICKs (sensor readings; what the acoustic and optical modems received, with their
status; the optical modem's photodiode readings) and sends DONEs. On a real vehicle this
module does not exist: there the clock is the hardware's and sensor readings come from
drivers.
"""

from __future__ import annotations

from messages import lockstep as ls
from messages import lockstep_address

CONNECT_TIMEOUT_S = 10.0


class LockstepClient:
    def __init__(self, address: str) -> None:
        """``address``: HOST:PORT or unix:NAME (messages.lockstep_address)."""
        sock = lockstep_address.connect(address, CONNECT_TIMEOUT_S)
        sock.settimeout(None)  # the world decides the pace; we wait for it as long as it lives
        self.link = ls.FramedSocket(sock)

    def hello(self, vehicle_id: int, can_sender_id: int, tick_period_us: int) -> None:
        self.link.send(ls.encode_hello(ls.Hello(vehicle_id, can_sender_id, tick_period_us)))

    def next_tick(self) -> ls.Tick | None:
        """The next TICK, or None when the world ends the run (BYE or closed)."""
        try:
            frame = self.link.recv()
        except ls.PeerClosed:
            return None
        if frame is None:
            return None
        if not isinstance(frame, ls.Tick):
            raise ls.ProtocolError(f"expected TICK, got {frame!r}")
        return frame

    def done(self, seq: int, can_tx_count: int, belief: ls.Belief, modem_tx: tuple[bytes, ...] = (),
             optical_tx: tuple[bytes, ...] = ()) -> None:
        """Answer a tick: CAN frames sent, the belief record, and the frames handed to the
        acoustic (``modem_tx``) and optical (``optical_tx``) modems this tick."""
        self.link.send(ls.encode_done(ls.Done(seq, can_tx_count, belief, modem_tx, optical_tx)))

    def done_values(self, seq: int, can_tx_count: int, record: tuple[float | int, ...],
                    coord_rejected: tuple[int, ...], modem_tx: tuple[bytes, ...] = (),
                    optical_tx: tuple[bytes, ...] = ()) -> None:
        """``done`` with the belief as its values (autopilot.vehicle.belief_record): the same
        bytes, without building the Belief and Done of every tick."""
        self.link.send(ls.encode_done_values(seq, can_tx_count, record, coord_rejected, modem_tx, optical_tx))

    def close(self) -> None:
        self.link.close()
