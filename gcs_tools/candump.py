"""candump-style CAN sniffer for a vehicle's bus, with optional DroneCAN decoding.

Usage: python -m gcs_tools.candump CHANNEL [-i INTERFACE] [--decode] [--log FILE]
                                   [-n COUNT] [--timeout S] [-t]

Reads:  every frame on CHANNEL of python-can interface INTERFACE (default udp_loopback, where
        the channel is the UDP port; ``-i socketcan vcan0`` works where the kernel has it).
Writes: one line per frame to stdout in can-utils candump's own layout
        (``  42001  1404060A   [5]  E8 0C C3 80 C7``); with --decode the DroneCAN reading of
        each completed transfer beside the frame that completes it (any message type of
        dronecan's DSDL: esc RawCommand and Status, actuator ArrayCommand and Status,
        NodeStatus, ...; what does not decode is counted by reason); with --log FILE the
        candump .log format through python-can's CanutilsLogWriter (readable by can-utils and
        ``can.LogReader``); a summary (frames, transfers, rejects) to stderr on exit.
Parameters: -n COUNT stops after COUNT frames; --timeout S stops after S s with no frame;
        -t prefixes each line with the frame's timestamp as ``candump -ta`` does (simulated
        time in SITL). Ctrl-C exits cleanly. This is a ground tool: wall-clock waits are fine.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from collections.abc import Sequence
from typing import TextIO

import can

from messages.dronecan import TransferDecoder, describe

__all__ = ["format_candump_line", "run", "main"]

DEFAULT_INTERFACE = "udp_loopback"
CAN_ERR_FLAG = 0x20000000
#: Longest a read waits before looking again whether Ctrl-C or SIGTERM asked it to stop, s.
STOP_POLL_S = 0.1
_ID_MASK_29 = 0x1FFFFFFF
_CLASSIC_MAX_BYTES = 8
# Width of the frame text of a full 8-byte extended frame, so decoded text lines up.
_EFF_FRAME_COLUMNS = len("1404060A   [8]  ") + _CLASSIC_MAX_BYTES * 3 - 1
_SFF_INDENT = " " * 5


def _frame_text(msg: can.Message, indent_sff: bool) -> str:
    """can-utils lib.c sprint_long_canframe, default view."""
    if msg.is_error_frame:
        head = f"{CAN_ERR_FLAG | (msg.arbitration_id & _ID_MASK_29):08X}"
    elif msg.is_extended_id:
        head = f"{msg.arbitration_id:08X}"
    else:
        head = f"{_SFF_INDENT if indent_sff else ''}{msg.arbitration_id:03X}"
    if msg.is_fd:
        length = f"  [{len(msg.data):02d}]"
    else:
        length = f"   [{msg.dlc}]"
        if msg.is_remote_frame:
            return f"{head}{length}  remote request"
    data = " ".join(f"{b:02X}" for b in msg.data)
    return f"{head}{length}  {data}" if data else f"{head}{length} "


def _line_prefix(msg: can.Message, channel_name: str, show_timestamp: bool) -> str:
    # candump.c: " ", optional "(%010ld.%06ld) ", " ", the interface name, two spaces.
    stamp = f"({msg.timestamp:017.6f}) " if show_timestamp else ""
    return f" {stamp} {channel_name}  "


def format_candump_line(
    msg: can.Message,
    channel_name: str,
    show_timestamp: bool = False,
    indent_sff: bool = False,
) -> str:
    """One frame as can-utils ``candump`` prints it, without the newline.

    ``show_timestamp`` adds candump -ta's ``(seconds.micros)`` column; ``indent_sff`` shifts
    11-bit ids right as candump does once it has seen a 29-bit id.
    """
    return _line_prefix(msg, channel_name, show_timestamp) + _frame_text(msg, indent_sff)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m gcs_tools.candump", description=__doc__.split("\n")[0])
    parser.add_argument("channel", help="bus channel (the UDP port for udp_loopback, e.g. 42001; vcan0 for socketcan)")
    parser.add_argument("-i", "--interface", default=DEFAULT_INTERFACE,
                        help="python-can interface (default %(default)s)")
    parser.add_argument("--decode", action="store_true", help="append the DroneCAN reading of each completed transfer")
    parser.add_argument("--log", metavar="FILE", help="also write candump .log format to FILE")
    parser.add_argument("-n", "--count", type=int, default=None, help="exit after COUNT frames")
    parser.add_argument("--timeout", type=float, default=None, metavar="S", help="exit after S seconds without a frame")
    parser.add_argument("-t", "--timestamp", action="store_true", help="print each frame's timestamp (candump -ta)")
    return parser


def run(
    argv: Sequence[str],
    out: TextIO = sys.stdout,
    err: TextIO | None = None,
    bus: can.BusABC | None = None,
) -> int:
    """Sniff until -n/--timeout/Ctrl-C; returns the exit status.

    ``bus`` lets a caller hand in an already open bus (the CHANNEL argument then only names
    it in the output); otherwise one is opened from -i and CHANNEL and closed at the end.
    """
    err = sys.stderr if err is None else err
    try:
        args = _parser().parse_args(list(argv))
    except SystemExit as exc:
        return int(exc.code or 0)
    if args.count is not None and args.count < 0:
        print("candump: -n COUNT must be >= 0", file=err)
        return 2
    if args.timeout is not None and not args.timeout > 0.0:
        print("candump: --timeout must be > 0", file=err)
        return 2

    owns_bus = bus is None
    if owns_bus:
        try:
            bus = can.Bus(interface=args.interface, channel=args.channel)
        except (can.CanError, ValueError, OSError, NotImplementedError) as exc:
            print(f"candump: cannot open {args.interface} channel {args.channel}: {exc}", file=err)
            return 1
    stop = _StopRequest()
    stop.install()  # before the line below: a script may signal as soon as it reads it
    # Tools that start a sniffer (tests, scripts) wait for this line before making traffic.
    print(f"candump: listening on {getattr(bus, 'channel_info', args.channel)}", file=err, flush=True)
    decoder = TransferDecoder() if args.decode else None
    writer = can.CanutilsLogWriter(args.log, channel=args.channel) if args.log else None
    frames = 0
    seen_extended = False
    def frames_until_stopped():
        """Frames until -n/--timeout, then on Ctrl-C or SIGTERM those the kernel already
        holds for us, so that stopping a sniffer behind a fast fleet loses none of them.

        The signal only sets a flag (raising from it could land between a read and its
        use, and lose that frame), so reads wait at most STOP_POLL_S at a time."""
        idle_since_s = time.monotonic()
        while not stop.requested:
            wait_s = STOP_POLL_S
            if args.timeout is not None:
                left_s = args.timeout - (time.monotonic() - idle_since_s)
                if left_s <= 0.0:
                    return
                wait_s = min(wait_s, left_s)
            msg = bus.recv(timeout=wait_s)
            if msg is None:
                continue
            idle_since_s = time.monotonic()
            yield msg
        while (msg := bus.recv(timeout=0.0)) is not None:
            yield msg

    try:
        for msg in frames_until_stopped() if args.count != 0 else ():
            frames += 1
            seen_extended = seen_extended or msg.is_extended_id
            frame = _frame_text(msg, seen_extended)
            line = _line_prefix(msg, args.channel, args.timestamp) + frame
            if decoder is not None:
                decoded = decoder.feed(msg)
                if decoded is not None:
                    line = f"{line}{' ' * (_EFF_FRAME_COLUMNS - len(frame))}  {describe(decoded)}"
            out.write(line + "\n")
            out.flush()
            if writer is not None:
                writer.on_message_received(msg)
            if args.count is not None and frames >= args.count:
                break
    except KeyboardInterrupt:
        pass
    except BrokenPipeError:
        pass  # the reader of our output went away (| head); nothing left to tell it
    finally:
        stop.restore()
        if writer is not None:
            writer.stop()
        if owns_bus:
            bus.shutdown()
    summary = f"candump: {frames} frames"
    if decoder is not None:
        rejects = ", ".join(f"{k}={v}" for k, v in sorted(decoder.rejected.items())) or "none"
        summary += f", {decoder.transfers} transfers, rejected: {rejects}"
    bus_rejects = getattr(bus, "rx_rejected", None)
    if bus_rejects:
        summary += f", malformed datagrams: {bus_rejects}"
    print(summary, file=err)
    return 0


class _StopRequest:
    """Ctrl-C or SIGTERM: end the sniff after the frames already received.

    A sniffer started in the background of a non-interactive shell ignores SIGINT, so
    SIGTERM is how scripts stop it. Only the main thread may install handlers.
    """

    def __init__(self) -> None:
        self.requested = False
        self._previous: dict[int, object] = {}

    def install(self) -> None:
        if threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGTERM, signal.SIGINT):
                self._previous[signum] = signal.signal(signum, self._on_signal)

    def restore(self) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous.clear()

    def _on_signal(self, signum: int, frame: object) -> None:
        self.requested = True


def main() -> None:
    sys.exit(run(sys.argv[1:]))


if __name__ == "__main__":
    main()
