"""The FTP server as one more service of the ground link, on a vehicle in one process
(python-can's `virtual` bus, a socket-less endpoint): requests addressed to this vehicle are
answered, others are not, and a burst read streams over the ticks that follow."""

from __future__ import annotations

import pytest

from autopilot.links.ground_link import GroundLink
from autopilot.mavlink.ftp_server import BURST_PACKETS_PER_POLL, FtpServer
from autopilot.mavlink.ftp_wire import (
    ERR_FILE_PROTECTED,
    MAX_DATA_BYTES,
    OP_ACK,
    OP_BURST_READ_FILE,
    OP_LIST_DIRECTORY,
    OP_NAK,
    OP_OPEN_FILE_RO,
    FtpFrame,
    frame_of,
    ftp_message,
)
from messages.geodesy import DEFAULT_ORIGIN

from .can_world import bus_pair
from .vehicle_rig import COMPONENT_ID, VEHICLE_ID, FakeEndpoint, VehicleRig

FILE_BYTES = 10_000
SESSION = 3


@pytest.fixture
def rig(request: pytest.FixtureRequest, tmp_path):
    autopilot_bus, world_bus = bus_pair("virtual", request.node.nodeid)
    rig = VehicleRig(autopilot_bus, world_bus, ground=False)
    (tmp_path / "survey").mkdir()
    (tmp_path / "survey" / "sss_0001.bin").write_bytes(bytes(k % 251 for k in range(FILE_BYTES)))
    rig.endpoint = FakeEndpoint()
    rig.ground = GroundLink(rig.vehicle, rig.params, rig.endpoint, DEFAULT_ORIGIN,
                            [FtpServer(VEHICLE_ID, COMPONENT_ID, tmp_path)])
    yield rig
    autopilot_bus.shutdown()
    world_bus.shutdown()


def request(rig, frame: FtpFrame, target_system: int = VEHICLE_ID) -> None:
    rig.endpoint.deliver(ftp_message(frame, target_system, COMPONENT_ID))


def replies(rig) -> list[FtpFrame]:
    return [frame_of(m) for m in rig.endpoint.take("FILE_TRANSFER_PROTOCOL")]


def named(seq: int, opcode: int, name: str, offset: int = 0, session: int = 0) -> FtpFrame:
    data = name.encode()
    return FtpFrame(seq, session, opcode, len(data), offset=offset, data=data)


def test_a_listing_addressed_to_this_vehicle_is_answered(rig):
    request(rig, named(10, OP_LIST_DIRECTORY, "/"))
    rig.step()
    (reply,) = replies(rig)
    assert (reply.opcode, reply.req_opcode, reply.seq) == (OP_ACK, OP_LIST_DIRECTORY, 11)
    assert reply.data.split(b"\0")[:-1] == [b"Dsurvey", b"Dupload"]


def test_a_request_to_another_vehicle_gets_no_answer(rig):
    request(rig, named(10, OP_LIST_DIRECTORY, "/"), target_system=VEHICLE_ID + 1)
    rig.step()
    assert replies(rig) == []
    assert rig.ground.services[0].stats.requests == 0


def test_a_path_out_of_the_root_is_refused_by_nak(rig):
    request(rig, named(20, OP_OPEN_FILE_RO, "/../secret"))
    rig.step()
    (reply,) = replies(rig)
    assert reply.opcode == OP_NAK and reply.nak_code == ERR_FILE_PROTECTED


def test_a_burst_streams_over_the_following_ticks(rig):
    request(rig, named(1, OP_OPEN_FILE_RO, "survey/sss_0001.bin", session=SESSION))
    rig.step()
    (opened,) = replies(rig)
    assert opened.opcode == OP_ACK
    request(rig, FtpFrame(2, SESSION, OP_BURST_READ_FILE, 0, offset=0))
    per_tick: list[int] = []
    got: list[FtpFrame] = []
    while not got or got[-1].opcode == OP_ACK and not got[-1].burst_complete:
        rig.step()
        frames = replies(rig)
        per_tick.append(len(frames))
        got += frames
    data = b"".join(f.data for f in got if f.opcode == OP_ACK)
    assert data == (rig.ground.services[0].root / "survey" / "sss_0001.bin").read_bytes()
    assert [f.offset for f in got if f.opcode == OP_ACK] == list(range(0, FILE_BYTES, MAX_DATA_BYTES))
    # the request's own answer and the tick's poll, then one poll per tick until the end
    assert per_tick[0] == 2 * BURST_PACKETS_PER_POLL
    assert set(per_tick[1:-1]) == {BURST_PACKETS_PER_POLL} and len(per_tick) > 2
    assert got[-1].burst_complete and len(got[-1].data) == FILE_BYTES % MAX_DATA_BYTES
