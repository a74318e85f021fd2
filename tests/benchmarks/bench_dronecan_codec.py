"""Benchmark: our DroneCAN codec (messages.dronecan) against dronecan's own, on the ESC messages.

Run with ``python -m tests.benchmarks.bench_dronecan_codec`` (not part of the test suite).
For uavcan.equipment.esc.RawCommand (two thruster commands: one frame) and
uavcan.equipment.esc.Status (three frames), on identical field values, it times with each
codec:

- serialise: payload object -> payload bytes;
- deserialise: payload bytes -> payload object;
- encode: field values -> payload object -> CAN frames as python-can messages (what the
  ESC link and the ESC nodes do per message; for dronecan ``Transfer.to_frames`` and one
  ``can.Message`` per frame, as its python-can driver sends them);
- decode: python-can messages -> reassembled, CRC-checked transfer -> payload object (for
  dronecan ``Frame``, ``TransferManager.receive_frame`` and ``Transfer.from_frames``, as its
  node does).

It first checks that both give the same bytes, frames and field values, then prints the
best time per message in microseconds and the ratio (dronecan / ours), and the round trip
(encode + decode). Times are this process's CPU time (what a message costs a core; steadier
than the wall clock on a shared machine), best of --repeat runs of --number calls.

Usage: python -m tests.benchmarks.bench_dronecan_codec [--number 5000] [--repeat 7]
"""

from __future__ import annotations

import argparse
import sys
import time
import timeit
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import can
import dronecan
from dronecan import transport as T

from messages import dronecan as dc
from messages.dronecan.dsdl_compiler import compile_compound
from tests.dronecan_reference import dronecan_body, to_dronecan

DEFAULT_NUMBER = 5000
DEFAULT_REPEAT = 7
US_PER_S = 1e6
SOURCE_NODE_ID = dc.ESC_NODE_IDS[0]
TRANSFER_ID = 3
TIMESTAMP_S = 1.0

RAW_COMMAND_CMD = [1000, -2000]
ESC_STATUS_FIELDS = {"esc_index": 1, "rpm": -1200, "voltage": 12.5, "current": 3.5, "temperature": 300.0,
                     "power_rating_pct": 50, "error_count": 3}


@dataclass(frozen=True)
class Case:
    """One message type, built and framed both ways from the same field values."""

    name: str
    priority: int
    ours: Callable[[], dc.DsdlPayload]
    theirs: Callable[[], Any]


CASES = (
    Case("esc.RawCommand", dc.PRIORITY_RAW_COMMAND,
         lambda: dc.raw_command(RAW_COMMAND_CMD),
         lambda: dronecan.uavcan.equipment.esc.RawCommand(cmd=RAW_COMMAND_CMD)),
    Case("esc.Status", dc.PRIORITY_ESC_STATUS,
         lambda: dc.esc_status(ESC_STATUS_FIELDS["esc_index"], ESC_STATUS_FIELDS["rpm"], ESC_STATUS_FIELDS["voltage"],
                               ESC_STATUS_FIELDS["current"], ESC_STATUS_FIELDS["temperature"],
                               ESC_STATUS_FIELDS["power_rating_pct"], ESC_STATUS_FIELDS["error_count"]),
         lambda: dronecan.uavcan.equipment.esc.Status(**ESC_STATUS_FIELDS)),
)


# ---- the two codecs, one operation each ------------------------------------------------------


def ours_encode(case: Case) -> list[can.Message]:
    return dc.encode_broadcast(case.ours(), SOURCE_NODE_ID, TRANSFER_ID, case.priority, TIMESTAMP_S)


def theirs_encode(case: Case) -> list[can.Message]:
    transfer = T.Transfer(transfer_id=TRANSFER_ID, source_node_id=SOURCE_NODE_ID, payload=case.theirs(),
                          transfer_priority=case.priority)
    return [can.Message(timestamp=TIMESTAMP_S, arbitration_id=f.message_id, is_extended_id=True, data=f.bytes)
            for f in transfer.to_frames()]


def ours_decoder() -> Callable[[list[can.Message]], Any]:
    decoder = dc.TransferDecoder()

    def decode(frames: list[can.Message]) -> Any:
        out = None
        for msg in frames:
            out = decoder.feed(msg)
        return out.payload

    return decode


def theirs_decoder() -> Callable[[list[can.Message]], Any]:
    manager = T.TransferManager()

    def decode(frames: list[can.Message]) -> Any:
        for msg in frames:
            frame = T.Frame(msg.arbitration_id, msg.data, ts_monotonic=msg.timestamp, ts_real=msg.timestamp)
            done = manager.receive_frame(frame)
            if done is not None:
                transfer = T.Transfer()
                transfer.from_frames(done)
                return transfer.payload
        raise AssertionError("dronecan did not complete the transfer")

    return decode


def theirs_serialise(value: Any) -> bytes:
    # What Transfer.__init__ does with a payload (without its data type lookups).
    return bytes(T.bytes_from_bits(value._pack(True)))


def theirs_deserialise(dtype: Any, body: bytes) -> Any:
    value = dtype()
    value._unpack(T.bits_from_bytes(body), True)
    return value


# ---- checks ---------------------------------------------------------------------------------


def _same_fields(ours: dc.DsdlPayload, theirs: Any) -> bool:
    return to_dronecan(ours)._pack(True) == theirs._pack(True)


def check(case: Case) -> None:
    """Both codecs agree on this case's bytes, frames and values; raises if not."""
    payload, value = case.ours(), case.theirs()
    spec = compile_compound(payload.dsdl_type)
    body = spec.encode(payload)
    if not body == dronecan_body(value) == theirs_serialise(value):
        raise AssertionError(f"{case.name}: payload bytes differ")
    ours_frames, theirs_frames = ours_encode(case), theirs_encode(case)
    if ([(m.arbitration_id, bytes(m.data)) for m in ours_frames]
            != [(m.arbitration_id, bytes(m.data)) for m in theirs_frames]):
        raise AssertionError(f"{case.name}: frames differ")
    if not _same_fields(ours_decoder()(theirs_frames), theirs_decoder()(ours_frames)):
        raise AssertionError(f"{case.name}: decoded values differ")
    if not _same_fields(spec.decode(body), theirs_deserialise(value._type, body)):
        raise AssertionError(f"{case.name}: deserialised values differ")


# ---- timing ---------------------------------------------------------------------------------


def best_us(fn: Callable[[], Any], number: int, repeat: int) -> float:
    return min(timeit.repeat(fn, timer=time.process_time, number=number, repeat=repeat)) / number * US_PER_S


def measure(case: Case, number: int, repeat: int) -> dict[str, tuple[float, float]]:
    """Per operation, (ours, dronecan) in microseconds per message."""
    payload, value = case.ours(), case.theirs()
    spec = compile_compound(payload.dsdl_type)
    body = spec.encode(payload)
    dtype = value._type
    frames = ours_encode(case)
    ours_decode, theirs_decode = ours_decoder(), theirs_decoder()
    pairs = {
        "serialise": (lambda: spec.encode(payload), lambda: theirs_serialise(value)),
        "deserialise": (lambda: spec.decode(body), lambda: theirs_deserialise(dtype, body)),
        "encode": (lambda: ours_encode(case), lambda: theirs_encode(case)),
        "decode": (lambda: ours_decode(frames), lambda: theirs_decode(frames)),
    }
    return {op: (best_us(a, number, repeat), best_us(b, number, repeat)) for op, (a, b) in pairs.items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--number", type=int, default=DEFAULT_NUMBER,
                        help="calls per timing run (default %(default)s)")
    parser.add_argument("--repeat", type=int, default=DEFAULT_REPEAT,
                        help="timing runs, best kept (default %(default)s)")
    args = parser.parse_args(argv)
    if args.number < 1 or args.repeat < 1:
        parser.error("--number and --repeat must be >= 1")

    for case in CASES:
        check(case)
    print("both codecs give the same bytes, frames and values for every case")
    print(f"{'message':<16} {'operation':<12} {'ours us':>9} {'dronecan us':>12} {'ratio':>7}")
    for case in CASES:
        times = measure(case, args.number, args.repeat)
        for op, (ours_us, theirs_us) in times.items():
            print(f"{case.name:<16} {op:<12} {ours_us:>9.2f} {theirs_us:>12.2f} {theirs_us / ours_us:>6.1f}x")
        ours_rt = times["encode"][0] + times["decode"][0]
        theirs_rt = times["encode"][1] + times["decode"][1]
        print(f"{case.name:<16} {'round trip':<12} {ours_rt:>9.2f} {theirs_rt:>12.2f} {theirs_rt / ours_rt:>6.1f}x",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
