"""The bulk-transfer subsystem: two vehicles pull each other's survey files over sitl's
optical medium (tests/optical_pair.py), through beam drops at seeded random times; the link
manager; the byte budget; the keep-alive; the transfer log; garbage on the optical link."""

from __future__ import annotations

import io
from dataclasses import replace

import numpy as np
import pytest

from autopilot.links.optical_link import OpticalLink
from autopilot.mavlink.ftp_client import TransferRecord
from autopilot.mavlink.ftp_manifest import add_to_manifest, file_sha256
from autopilot.mavlink.ftp_wire import (
    ERR_UNKNOWN_COMMAND,
    OP_ACK,
    OP_BURST_READ_FILE,
    OP_NAK,
    FtpFrame,
    frame_of,
    ftp_message,
)
from autopilot.params import ParamStore
from autopilot.subsystems.bulk_transfer import (
    BITS_PER_BYTE,
    MAX_FTP_FRAME_BYTES,
    BulkStatus,
    BulkTransfer,
    LinkManager,
    TransferLog,
)
from autopilot.vehicle import belief
from messages import lockstep as ls
from messages.dialect import load

from .can_world import bus_pair
from .optical_pair import TICK_US, US_PER_S, VEHICLE_IDS, Drop, OpticalPair
from .vehicle_rig import VEHICLE_ID as RIG_ID
from .vehicle_rig import VehicleRig, make_params

mav = load()
SEED = 5
FILE_BYTES = (20_000, 200_000)
#: Drops last longer than the link-up window, so that each one is noticed.
DROP_S = (1.0, 3.0)
MEAN_UP_S = 2.0
WINDOW_S = 0.5  # OPT_LINK_WIN_S's default


def write_survey(pair: OpticalPair, rng: np.random.Generator, vehicle_id: int, names: list[str]) -> None:
    survey = pair.fs_root(vehicle_id) / "survey"
    survey.mkdir(parents=True, exist_ok=True)
    for name in names:
        (survey / name).write_bytes(rng.bytes(int(rng.integers(*FILE_BYTES))))
        add_to_manifest(survey, name)


def random_drops(rng: np.random.Generator, horizon_s: float) -> list[Drop]:
    drops, t = [], 0.0
    while t < horizon_s:
        t += rng.exponential(MEAN_UP_S)
        length = rng.uniform(*DROP_S)
        drops.append(Drop(t, t + length))
        t += length
    return drops


def received(pair: OpticalPair, receiver: int, sender: int):
    return pair.fs_root(receiver) / "received" / f"from_{sender}"


def clients(pair: OpticalPair, vehicle_id: int):
    return pair.bulk[vehicle_id]._clients  # noqa: SLF001 - the records of each pull


# ------------------------------------------------------------------ transfers
@pytest.fixture
def survey_run(tmp_path):
    """Both vehicles survey in three rounds while they pull each other's files through drops."""
    rng = np.random.default_rng(SEED)
    pair = OpticalPair(tmp_path, seed=SEED, drops=random_drops(rng, horizon_s=60.0))
    rounds = [[f"sss_{r}_{k:02d}.bin" for k in range(8)] for r in range(3)]
    for r, names in enumerate(rounds):
        for vid in VEHICLE_IDS:
            write_survey(pair, rng, vid, names)
        pair.run_until(20.0 * (r + 1))
    pair.run_until(100.0)
    return pair, [n for names in rounds for n in names]


def test_each_vehicle_pulls_every_survey_file_of_the_other_byte_identical(survey_run):
    pair, names = survey_run
    for receiver, sender in ((1, 2), (2, 1)):
        dest = received(pair, receiver, sender)
        assert sorted(p.name for p in dest.iterdir()) == sorted(names)  # no partial file left
        for name in names:
            assert file_sha256(dest / name) == file_sha256(pair.fs_root(sender) / "survey" / name), name
        st = pair.bulk[receiver].status()
        sizes = sum((pair.fs_root(sender) / "survey" / n).stat().st_size for n in names)
        assert (st.files_completed, st.bytes_delivered) == (len(names), sizes)
        assert st.bytes_corrupted == 0 and st.bytes_lost == 0
        assert st.bytes_rx >= sizes and pair.bulk[sender].status().bytes_tx >= sizes


def test_every_transfer_cut_by_a_drop_resumes_and_the_log_says_where(survey_run):
    pair, _ = survey_run
    cut = 0
    resumed_mid_file = 0
    for receiver, sender in ((1, 2), (2, 1)):
        records = clients(pair, receiver)[sender].records
        rows = pair.transfer_rows(receiver)
        resumes = [r for r in rows if r[3] == "resume"]
        for rec in records.values():
            if any(rec.started_s <= d.start_s < rec.data_done_s for d in pair.drops):
                cut += 1
                assert rec.resumes >= 1, rec
            file_resumes = [r for r in resumes if r[2] == rec.name]
            assert len(file_resumes) == rec.resumes
            # each resume goes on from the last good offset: inside the file, never going back
            offsets = [int(r[4]) for r in file_resumes]
            assert offsets == sorted(offsets) and all(0 <= o < rec.size_bytes for o in offsets)
            resumed_mid_file += sum(1 for o in offsets if o > 0)
        assert pair.bulk[receiver].status().resumes == len(resumes)
        events = [r[3] for r in rows]
        assert events.count("start") == events.count("complete") == len(records)
        assert all(r[1] == str(sender) for r in rows)
    assert cut >= 10, "the drop schedule must cut some transfers for this test to mean anything"
    assert resumed_mid_file >= cut // 2  # bytes already here are not fetched again


def test_same_seed_same_transfer_log(tmp_path):
    logs = []
    for run in range(2):
        rng = np.random.default_rng(SEED)
        pair = OpticalPair(tmp_path / str(run), seed=SEED, drops=random_drops(rng, horizon_s=20.0))
        write_survey(pair, rng, 2, [f"f{k}.bin" for k in range(4)])
        pair.run_until(20.0)
        logs.append(pair.logs[1].getvalue())
    assert logs[0] == logs[1] and logs[0].count("\n") > 4


def test_a_file_that_fails_verification_is_pulled_again_then_given_up_and_logged(tmp_path):
    pair = OpticalPair(tmp_path)
    rng = np.random.default_rng(SEED)
    write_survey(pair, rng, 2, ["good.bin", "bad.bin"])
    bad = pair.fs_root(2) / "survey" / "bad.bin"
    bad.write_bytes(bytes(len(bad.read_bytes())))  # same length, other bytes than the manifest says
    pair.run_until(20.0)
    st = pair.bulk[1].status()
    size = bad.stat().st_size
    attempts = clients(pair, 1)[2].max_file_attempts
    assert (st.files_completed, st.bytes_corrupted, st.bytes_lost) == (1, attempts * size, size)
    events = [r[3] for r in pair.transfer_rows(1) if r[2] == "bad.bin"]
    assert events == ["start"] + ["verify_fail"] * (attempts - 1) + ["lost"]
    assert not (received(pair, 1, 2) / "bad.bin").exists()


# ------------------------------------------------------------------ the link
def test_link_manager_counts_a_link_up_only_within_its_window():
    links = LinkManager()
    assert not links.up(2, 0.0, WINDOW_S) and links.links_up(0.0, WINDOW_S) == ()
    links.heard(2, 10.0)
    links.heard(3, 10.2)
    links.heard(2, 9.0)  # an older reception does not move the last one back
    assert links.up(2, 10.0 + WINDOW_S / 2, WINDOW_S) and links.links_up(10.4, WINDOW_S) == (2, 3)
    assert not links.up(2, 10.0 + WINDOW_S, WINDOW_S) and links.links_up(10.6, WINDOW_S) == (3,)


def test_link_goes_down_in_a_drop_and_comes_back_after_it(tmp_path):
    pair = OpticalPair(tmp_path, drops=[Drop(5.0, 7.0)])
    states = {}
    for t_s in (4.9, 5.0 + 2 * WINDOW_S, 6.9, 7.0 + 2 * WINDOW_S):
        pair.run_until(t_s)
        states[t_s] = [pair.bulk[v].status().link_up for v in VEHICLE_IDS]
    assert list(states.values()) == [[True, True], [False, False], [False, False], [True, True]]
    assert pair.bulk[1].status().links_up == (2,)


def test_an_idle_scheduled_pair_keeps_its_link_up_with_keep_alives_alone(tmp_path):
    pair = OpticalPair(tmp_path)
    pair.run_until(1.0)
    ups = []
    while pair.t_s < 10.0:
        pair.step()
        ups += [pair.bulk[v].status().link_up for v in VEHICLE_IDS]
    assert all(ups)
    per_s = sum(pair.frames_per_tick[1][-round(9.0 * US_PER_S / TICK_US):]) / 9.0
    assert per_s == pytest.approx(ParamStore()["OPT_KEEPALIVE_HZ"], rel=0.1)


def test_without_a_partner_the_optical_link_stays_silent(tmp_path):
    pair = OpticalPair(tmp_path)
    pair.partner = {1: 0, 2: 0}
    write_survey(pair, np.random.default_rng(SEED), 2, ["a.bin"])
    pair.run_until(5.0)
    assert sum(pair.frames_per_tick[1]) == sum(pair.frames_per_tick[2]) == 0
    assert not pair.bulk[1].status().link_up and pair.bulk[1].status().partner_id == 0


def test_a_pull_stops_while_the_partner_is_not_scheduled_and_resumes_when_it_is_again(tmp_path):
    pair = OpticalPair(tmp_path)
    write_survey(pair, np.random.default_rng(SEED), 2, ["big.bin"])
    big = pair.fs_root(2) / "survey" / "big.bin"
    big.write_bytes(np.random.default_rng(SEED).bytes(400_000))
    add_to_manifest(big.parent, big.name)
    pair.run_until(1.5)
    assert clients(pair, 1)[2].pulling is not None
    pair.partner = {1: 0, 2: 0}
    pair.run_until(8.0)
    quiet = pair.frames_per_tick[1][-round(3.0 * US_PER_S / TICK_US):]
    assert sum(quiet) == 0  # bursts long over, no keep-alive, no request
    assert pair.bulk[1].status().files_completed == 0
    pair.partner = {1: 2, 2: 1}
    pair.run_until(20.0)
    assert pair.bulk[1].status().files_completed == 1
    assert [r[3] for r in pair.transfer_rows(1)] == ["start", "resume", "complete"]
    assert file_sha256(received(pair, 1, 2) / "big.bin") == file_sha256(big)


def test_the_modem_is_never_handed_more_than_the_link_carries(tmp_path):
    pair = OpticalPair(tmp_path)
    rng = np.random.default_rng(SEED)
    for vid in VEHICLE_IDS:
        write_survey(pair, rng, vid, [f"f{k}.bin" for k in range(6)])
    pair.run_until(15.0)
    p = ParamStore()
    budget_bytes = p["OPT_LINK_BPS"] / BITS_PER_BYTE * p["OPT_LINK_FILL"] / p["OPT_BULK_HZ"]
    for i, vid in enumerate(VEHICLE_IDS):
        # a run stops at the first packet past its budget
        assert max(pair.bytes_per_tick[vid]) <= budget_bytes + 2 * MAX_FTP_FRAME_BYTES
        assert max(pair.bytes_per_tick[vid]) > budget_bytes / 2  # and does fill the link
        assert pair.modems[i].status.drops_queue_full == 0
        assert pair.medium.stats[i].dropped_queue_full == 0
    goodput_bit_s = BITS_PER_BYTE * pair.bulk[1].status().bytes_delivered / 15.0
    assert goodput_bit_s > 0.2 * p["OPT_LINK_BPS"]


# ------------------------------------------------------------------ bad input
def test_garbage_on_the_optical_link_is_counted_and_changes_nothing(tmp_path):
    bulk = BulkTransfer(ParamStore(None, {"SYSID_THISMAV": 1}), OpticalLink(1), tmp_path / "fs",
                        partner=lambda: 2)
    rng = np.random.default_rng(SEED)
    junk = tuple(ls.ModemRx(k, rng.bytes(int(rng.integers(0, 280)))) for k in range(500))
    stranger = OpticalLink(9)
    unknown_opcode = 200
    stranger.send(ftp_message(FtpFrame(4, 0, unknown_opcode, 0), 1, mav.MAV_COMP_ID_AUTOPILOT1))
    stranger.send(ftp_message(FtpFrame(5, 0, OP_ACK, 0, OP_BURST_READ_FILE), 1, mav.MAV_COMP_ID_AUTOPILOT1))
    strange = tuple(ls.ModemRx(990_000, f) for f in stranger.take_outbox())
    bulk.on_tick(ls.Tick(1, 1_000_000, 0, 0, (), optical_rx=junk + strange))
    bulk.bulk_task(1.0, 0.05)
    st = bulk.status()
    assert st.rx_rejected + st.rx_frames == len(junk) + len(strange) and st.rx_frames >= len(strange)
    assert not st.link_up and st.files_completed == 0 and st.links_up == (9,)
    replies = [mav.MAVLink(None).parse_buffer(f)[0] for f in bulk.take_optical_frames()]
    naks = [frame_of(m) for m in replies if m.get_type() == "FILE_TRANSFER_PROTOCOL"]
    # the unknown request gets the protocol's answer, addressed to its sender; the stray ACK nothing
    assert [(n.opcode, n.data[0]) for n in naks] == [(OP_NAK, ERR_UNKNOWN_COMMAND)]
    assert {m.target_system for m in replies if m.get_type() == "FILE_TRANSFER_PROTOCOL"} == {9}


# ------------------------------------------------------------------ in the vehicle
@pytest.fixture
def bulk_rig(request, tmp_path):
    autopilot_bus, world_bus = bus_pair("virtual", request.node.nodeid)
    bulk = BulkTransfer(make_params(), OpticalLink(RIG_ID), tmp_path / "fs", partner=lambda: 2)
    yield VehicleRig(autopilot_bus, world_bus, bulk=bulk), bulk
    autopilot_bus.shutdown()
    world_bus.shutdown()


def test_the_vehicle_runs_the_bulk_task_after_its_own_and_publishes_its_status(bulk_rig):
    rig, bulk = bulk_rig
    names = [t.name for t in rig.scheduler.tasks]
    assert names.index("optical_bulk") == len(rig.vehicle.tasks()) - 1
    assert rig.scheduler.task("optical_bulk").rate_hz == rig.params["OPT_BULK_HZ"]
    rig.run_until(2.0)
    st = rig.vehicle.status()
    assert st.bulk == bulk.status() and st.bulk.partner_id == 2 and not st.bulk.link_up
    frames = bulk.take_optical_frames()
    assert frames and all(mav.MAVLink(None).parse_buffer(f)[0].get_type() == "HEARTBEAT" for f in frames)
    (tlm,) = rig.endpoint.take("MEDUSA_OPTICAL_STATUS")[-1:]
    assert (tlm.link_up, tlm.bytes_rx, tlm.partner, tlm.align_state) == (0, 0, 0, mav.MEDUSA_ALIGN_STATE_IDLE)


def test_the_belief_carries_the_bulk_counters(bulk_rig):
    rig, _ = bulk_rig
    counters = dict(files_completed=3, bytes_delivered=300_000, bytes_corrupted=7, bytes_lost=11, resumes=2)
    b = belief(replace(rig.vehicle.status(), bulk=BulkStatus(**counters)))
    assert {k: getattr(b, k) for k in counters} == counters


class _Pulls:
    """What the transfer log reads of an FTP client: its records and the pull under way."""

    def __init__(self) -> None:
        self.records: dict[str, TransferRecord] = {}
        self.pulling: tuple[str, int] | None = None


def test_the_transfer_log_logs_a_final_record_once_and_a_new_pull_of_the_file_again():
    out = io.StringIO()
    log = TransferLog(out)
    pulls = _Pulls()
    pulls.records["a"] = TransferRecord("a", 10, 1.0)
    log.update(1.0, 2, pulls)
    pulls.records["a"].state = "done"
    for t_s in (2.0, 3.0):
        log.update(t_s, 2, pulls)
    pulls.records["a"] = TransferRecord("a", 10, 4.0)  # pulled again (the file changed)
    log.update(4.0, 2, pulls)
    pulls.records["a"].state = "failed"
    log.update(5.0, 2, pulls)
    log.update(6.0, 2, pulls)
    rows = [line.split(",")[:4] for line in out.getvalue().splitlines()[1:]]
    assert rows == [["1.000", "2", "a", "start"], ["2.000", "2", "a", "complete"],
                    ["4.000", "2", "a", "start"], ["5.000", "2", "a", "lost"]]


def test_the_status_is_kept_while_nothing_in_it_changes_and_follows_the_links_in_time(tmp_path):
    params = ParamStore(None, {"SYSID_THISMAV": 1})
    bulk = BulkTransfer(params, OpticalLink(1), tmp_path / "fs", partner=lambda: 2)
    heartbeat = OpticalLink(2)
    heartbeat.send(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_SUBMARINE, mav.MAV_AUTOPILOT_GENERIC, 0, 0,
                                                 mav.MAV_STATE_ACTIVE, 3))
    rx = tuple(ls.ModemRx(1_000_000, f) for f in heartbeat.take_outbox())
    bulk.on_tick(ls.Tick(1, 1_000_000, 0, 0, (), optical_rx=rx))
    first = bulk.status()
    assert first.links_up == (2,) and first.rx_frames == 1 and bulk.status() is first
    bulk.on_tick(ls.Tick(2, 1_100_000, 0, 0, ()))
    assert bulk.status() is first  # a tick without receptions, the link still up: nothing changed
    params.set("OPT_LINK_WIN_S", 0.05)
    assert bulk.status().links_up == ()  # the window is read at each call
    params.set("OPT_LINK_WIN_S", WINDOW_S)
    bulk.on_tick(ls.Tick(3, 1_000_000 + round(WINDOW_S * US_PER_S), 0, 0, ()))
    assert bulk.status().links_up == () and bulk.status().rx_frames == 1


def test_the_status_is_built_from_its_values_in_the_order_of_its_fields():
    """BulkTransfer._status_values lists the fields positionally, in this order."""
    assert list(BulkStatus.__dataclass_fields__) == [
        "partner_id", "link_up", "links_up", "bytes_rx", "bytes_tx", "files_completed", "bytes_delivered",
        "bytes_corrupted", "bytes_lost", "resumes", "rx_frames", "rx_rejected"]
