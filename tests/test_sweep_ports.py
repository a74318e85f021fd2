"""Each running fleet's own port block on its host (sitl.sweep.ports), and a fleet that dies
with the worker that started it (sitl.sweep.orphan_guard)."""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys

import pytest

from messages.ports import LOOPBACK_HOST
from sitl.sweep.ports import BLOCK_PORTS, SLOTS, NoFreeSlot, PortSlot, block_of, check_port_base

#: A port base of this test's own, clear of the other tests' fleets.
TEST_PORT_BASE = 2000
#: Wall-clock seconds a child gets to end after its signal.
EXIT_TIMEOUT_S = 30


def _ports(block, vehicles):
    return {block.gcs_port, *(block.can_port_base + i for i in range(1, vehicles + 1)),
            *(block.mavlink_port_base + i for i in range(1, vehicles + 1))}


def test_blocks_of_slots_never_overlap():
    seen: set[int] = set()
    for slot in range(SLOTS):
        ports = _ports(block_of(slot, TEST_PORT_BASE), BLOCK_PORTS - 1)
        assert not ports & seen
        seen |= ports


def test_port_base_must_leave_room_for_every_slot():
    with pytest.raises(ValueError, match="port base"):
        check_port_base(65000)
    with pytest.raises(ValueError, match="port base"):
        check_port_base(80)


def test_concurrent_holders_get_distinct_slots_and_a_released_slot_is_reused(tmp_path):
    with PortSlot(3, TEST_PORT_BASE, tmp_path) as a, PortSlot(3, TEST_PORT_BASE, tmp_path) as b:
        assert a.slot != b.slot
    with PortSlot(3, TEST_PORT_BASE, tmp_path) as c:
        assert c.slot == min(a.slot, b.slot)


def test_a_slot_stays_held_while_a_child_that_inherited_it_runs(tmp_path):
    slot = PortSlot(3, TEST_PORT_BASE, tmp_path)
    block = slot.__enter__()
    child = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"], stdin=subprocess.PIPE,
                             pass_fds=(slot.fd,))
    slot.__exit__(None, None, None)  # the task is done with it; its fleet is not
    try:
        with PortSlot(3, TEST_PORT_BASE, tmp_path) as other:
            assert other.slot != block.slot
        child.stdin.close()
        child.wait(timeout=EXIT_TIMEOUT_S)
        with PortSlot(3, TEST_PORT_BASE, tmp_path) as again:
            assert again.slot == block.slot
    finally:
        child.kill()


def test_a_slot_with_a_port_in_use_is_skipped(tmp_path):
    busy = block_of(0, TEST_PORT_BASE).can_port_base + 2
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as holder:
        holder.bind((LOOPBACK_HOST, busy))
        with PortSlot(3, TEST_PORT_BASE, tmp_path) as block:
            assert block.slot != 0 and busy not in _ports(block, 3)


def test_no_free_slot_is_a_clear_error(tmp_path):
    # Hold every slot this host can give (another program may hold some slot's ports already).
    held = []
    try:
        for _ in range(SLOTS):
            slot = PortSlot(1, TEST_PORT_BASE, tmp_path)
            slot.__enter__()
            held.append(slot)
    except NoFreeSlot:
        pass
    try:
        assert held, "no slot at all could be taken"
        with pytest.raises(NoFreeSlot, match="port slots"), PortSlot(1, TEST_PORT_BASE, tmp_path):
            pass
    finally:
        for s in held:
            s.__exit__(None, None, None)


def test_fleet_too_large_for_a_block_is_refused(tmp_path):
    with pytest.raises(ValueError, match="vehicles"):
        PortSlot(BLOCK_PORTS, TEST_PORT_BASE, tmp_path)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="parent-death signal is Linux's prctl")
def test_guarded_command_ends_when_its_starter_is_killed():
    # The starter stands for a Dask worker: it starts a guarded command (standing for a fleet:
    # it waits for a signal) and prints its pid; then it is SIGKILLed, as a lost worker is.
    starter_code = (
        "import os, subprocess, sys\n"
        "p = subprocess.Popen([sys.executable, '-m', 'sitl.sweep.orphan_guard', str(os.getpid()), '--',\n"
        "                      sys.executable, '-c', 'import signal; signal.pause()'])\n"
        "print(p.pid, flush=True)\n"
        "sys.stdin.read()\n")
    starter = subprocess.Popen([sys.executable, "-c", starter_code], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                               text=True)
    try:
        guarded_pid = int(starter.stdout.readline())
        pidfd = os.pidfd_open(guarded_pid)
        starter.send_signal(signal.SIGKILL)
        starter.wait(timeout=EXIT_TIMEOUT_S)
        poller = select.poll()
        poller.register(pidfd, select.POLLIN)
        assert poller.poll(EXIT_TIMEOUT_S * 1000), "the guarded command outlived its starter"
        os.close(pidfd)
    finally:
        starter.kill()


def test_guard_without_a_command_is_a_usage_error():
    done = subprocess.run([sys.executable, "-m", "sitl.sweep.orphan_guard", "12"], capture_output=True, text=True,
                          timeout=EXIT_TIMEOUT_S)
    assert done.returncode == 2 and "usage" in done.stderr
