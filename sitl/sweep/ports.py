"""Port blocks for fleets that share a host: each running fleet holds one block, alone.

A sweep's runs go side by side on every worker host, from one sweep or from several, and a
fleet binds fixed loopback UDP ports (vehicle i's CAN bus at ``can_port_base + i``, its
MAVLink at ``mavlink_port_base + i``) and streams telemetry to a ground port. So each run
takes a *slot*: an exclusive ``flock`` on one file of a lock folder of the host, held by the
task and by the fleet it starts (the descriptor is inherited), and released by the kernel
when both have ended, however they end (SIGKILL included). Slot k owns

    CAN ports      port_base + k * 2 * BLOCK_PORTS        + vehicle id (1..BLOCK_PORTS - 1)
    MAVLink ports  port_base + k * 2 * BLOCK_PORTS + BLOCK_PORTS + vehicle id
    ground port    the MAVLink block's first port (no vehicle has id 0)

A slot whose ports another program holds is skipped. Everything is on 127.0.0.1.

Reads and writes: the lock folder's files (empty; only their locks matter).
"""

from __future__ import annotations

import errno
import fcntl
import os
import socket
import tempfile
from dataclasses import dataclass
from pathlib import Path

from messages.ports import LOOPBACK_HOST, PORT_MAX, UNPRIVILEGED_PORT_MIN

#: Ports of one kind (CAN or MAVLink) in a slot: room for vehicle ids 1..BLOCK_PORTS - 1.
BLOCK_PORTS = 100
#: Slots per host: fleets at once on one host, at most.
SLOTS = 32
#: First port of slot 0 by default: below the single-fleet defaults (MAVLink 14600 + i,
#: ground 14550) and the demo's and tests' ranges, and below Linux's ephemeral ports.
DEFAULT_PORT_BASE = 8000
MAX_VEHICLES = BLOCK_PORTS - 1


class NoFreeSlot(RuntimeError):
    """Every slot of the host is held or has a port in use."""


@dataclass(frozen=True)
class PortBlock:
    slot: int
    can_port_base: int
    mavlink_port_base: int
    gcs_port: int


def block_of(slot: int, port_base: int = DEFAULT_PORT_BASE) -> PortBlock:
    can_base = port_base + slot * 2 * BLOCK_PORTS
    mavlink_base = can_base + BLOCK_PORTS
    return PortBlock(slot, can_base, mavlink_base, mavlink_base)


def check_port_base(port_base: int) -> None:
    """ValueError when the slots starting at port_base leave the unprivileged UDP ports."""
    last = block_of(SLOTS - 1, port_base).mavlink_port_base + BLOCK_PORTS - 1
    if port_base < UNPRIVILEGED_PORT_MIN or last > PORT_MAX:
        raise ValueError(f"port base {port_base}: the {SLOTS} slots span {port_base}..{last}, which must lie "
                         f"within {UNPRIVILEGED_PORT_MIN}..{PORT_MAX}")


def default_lock_dir() -> Path:
    return Path(tempfile.gettempdir()) / f"medusa-port-slots-{os.getuid()}"


class PortSlot:
    """``with PortSlot(vehicles) as slot:`` one free block, held until the block ends; pass
    ``slot.fd`` to the fleet (``pass_fds``) so that it holds the block as long as it runs."""

    def __init__(self, vehicles: int, port_base: int = DEFAULT_PORT_BASE, lock_dir: Path | None = None) -> None:
        if not 1 <= vehicles <= MAX_VEHICLES:
            raise ValueError(f"a port block has room for 1..{MAX_VEHICLES} vehicles, not {vehicles}")
        check_port_base(port_base)
        self.vehicles = vehicles
        self.port_base = port_base
        self.lock_dir = lock_dir or default_lock_dir()
        self.fd: int | None = None
        self.block: PortBlock | None = None

    def __enter__(self) -> PortBlock:
        self.lock_dir.mkdir(parents=True, exist_ok=True)
        for slot in range(SLOTS):
            fd = os.open(self.lock_dir / f"slot-{self.port_base}-{slot}.lock", os.O_RDWR | os.O_CREAT, 0o600)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                os.close(fd)
                if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                    continue
                raise
            block = block_of(slot, self.port_base)
            if _ports_free(block, self.vehicles):
                self.fd, self.block = fd, block
                return block
            os.close(fd)  # another program has one of its ports: leave this slot
        raise NoFreeSlot(f"all {SLOTS} port slots from {self.port_base} on this host are in use "
                         f"(lock folder {self.lock_dir})")

    def __exit__(self, *exc) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


def _ports_free(block: PortBlock, vehicles: int) -> bool:
    ports = [block.gcs_port, *(block.can_port_base + i for i in range(1, vehicles + 1)),
             *(block.mavlink_port_base + i for i in range(1, vehicles + 1))]
    for port in ports:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            try:
                probe.bind((LOOPBACK_HOST, port))
            except OSError:
                return False
    return True
