"""The survey recorder on a vehicle in one process (python-can's `virtual` bus, no socket):
side-scan records while the mission runs, files closed into the manifest, and the record
format they are written in."""

from __future__ import annotations

import os

import pytest

from autopilot.mavlink.ftp_manifest import MANIFEST_NAME, PARTIAL_SUFFIX, file_sha256, read_manifest
from autopilot.scheduler import US_PER_S
from autopilot.subsystems.mission_manager import vehicle_mission
from autopilot.subsystems.survey_recorder import SURVEY_DIR, SurveyRecorder, record_bytes, survey_file_name
from messages import lockstep as ls
from messages.geodesy import DEFAULT_ORIGIN
from messages.survey_record import (
    RECORD_OVERHEAD_BYTES,
    SurveyRecord,
    iter_records,
    pack_record,
    ping_payload,
)

from .vehicle_rig import CRUISE_M_S, VEHICLE_ID, VehicleRig, make_params, mission_items

#: Short files, so that a test sees several close within a few simulated seconds.
FILE_S = 2.0
RECORD_FOR_S = 7.0


class Seen:
    """The vehicle's status as the recorder asked for it, by time, to hold records against."""

    def __init__(self) -> None:
        self.rig: VehicleRig | None = None
        self.by_t_us: dict[int, object] = {}

    def __call__(self):
        status = self.rig.vehicle.status()
        self.by_t_us[self.rig.t_us] = status
        return status


def make_rig(buses, root, overrides=None):
    """A vehicle with a survey recorder among its subsystems, as autopilot.main builds it."""
    seen = Seen()
    params = make_params({"SURVEY_FILE_S": FILE_S, **(overrides or {})})
    recorder = SurveyRecorder(params, VEHICLE_ID, root, seen)
    rig = VehicleRig(*buses, params=params, extra_subsystems=[recorder])
    seen.rig = rig
    return rig, recorder, seen


def start(rig: VehicleRig) -> None:
    v = rig.vehicle
    assert v.load_mission(vehicle_mission(mission_items(), DEFAULT_ORIGIN, CRUISE_M_S)).accepted
    assert v.arm().accepted and v.start_mission().accepted


def records_of(path) -> list[SurveyRecord]:
    return list(iter_records(path.read_bytes()))


def test_the_recorder_is_one_more_row_of_the_task_table(buses, tmp_path):
    rig, _, _ = make_rig(buses, tmp_path)
    rows = [(t.name, t.rate_hz) for t in rig.scheduler.tasks]
    assert ("survey_record", rig.params["SURVEY_PING_HZ"]) in rows
    names = [name for name, _ in rows]
    assert names.index("survey_record") == names.index("pan_command") + 1  # right after the vehicle's own rows


def test_nothing_is_recorded_before_the_mission_runs(buses, tmp_path):
    rig, recorder, _ = make_rig(buses, tmp_path)
    rig.run_until(3.0)
    assert os.listdir(tmp_path / SURVEY_DIR) == []
    assert recorder.status().pings == 0 and not recorder.status().recording


def test_records_carry_time_and_belief_at_the_declared_rate(buses, tmp_path):
    rig, recorder, seen = make_rig(buses, tmp_path)
    rig.pose_ne_psi = (12.0, -4.0, 0.3)
    start(rig)
    rig.run_until(RECORD_FOR_S)
    recorder.close()
    survey = tmp_path / SURVEY_DIR
    names = sorted(p.name for p in survey.iterdir() if p.name != MANIFEST_NAME)
    assert names == [survey_file_name(k) for k in range(1, len(names) + 1)]
    records = [r for name in names for r in records_of(survey / name)]
    ping_hz = rig.params["SURVEY_PING_HZ"]
    period_us = round(US_PER_S / ping_hz)
    assert [r.ping for r in records] == list(range(len(records)))
    assert [r.t_us for r in records] == [records[0].t_us + k * period_us for k in range(len(records))]
    assert len(records) == round(RECORD_FOR_S * ping_hz) + 1  # from t = 0 to RECORD_FOR_S inclusive
    for r in records:
        e = seen.by_t_us[r.t_us].navigation.estimate
        assert (r.north_m, r.east_m) == (e.north_m, e.east_m)
        assert r.heading_rad == pytest.approx(e.psi_rad, abs=1e-6)  # float32 on disk
        assert r.vehicle_id == VEHICLE_ID
        assert r.payload == ping_payload(VEHICLE_ID, r.t_us, len(r.payload))
    # the belief, not a constant: the vehicle believes it is where its sensors put it
    assert records[-1].north_m == pytest.approx(12.0, abs=0.5)
    # the declared stream rate, bytes per second of recording
    total = sum((survey / n).stat().st_size for n in names)
    assert total / len(records) == record_bytes(rig.params["SURVEY_RATE_B_S"], ping_hz)
    assert total / len(records) * ping_hz == rig.params["SURVEY_RATE_B_S"]


def test_a_new_file_every_survey_file_s_each_listed_once_complete(buses, tmp_path):
    rig, recorder, _ = make_rig(buses, tmp_path)
    start(rig)
    rig.run_until(RECORD_FOR_S)
    survey = tmp_path / SURVEY_DIR
    listed = {e.name: e for e in read_manifest(survey)}
    partial = [p.name for p in survey.iterdir() if p.name.endswith(PARTIAL_SUFFIX)]
    assert partial == [survey_file_name(len(listed) + 1) + PARTIAL_SUFFIX]  # the one being written
    assert len(listed) == int(RECORD_FOR_S // FILE_S)
    assert recorder.status().files_completed == len(listed)
    for name, entry in listed.items():
        path = survey / name
        assert entry.size_bytes == path.stat().st_size and entry.sha256 == file_sha256(path)
        times = [r.t_us for r in records_of(path)]
        assert times[-1] - times[0] < FILE_S * US_PER_S <= times[-1] - times[0] + US_PER_S / rig.params[
            "SURVEY_PING_HZ"]


def test_the_open_file_is_finished_when_the_mission_stops(buses, tmp_path):
    rig, recorder, _ = make_rig(buses, tmp_path)
    start(rig)
    rig.run_until(1.0)
    assert recorder.status().recording
    assert rig.vehicle.disarm().accepted
    rig.run_until(1.5)
    survey = tmp_path / SURVEY_DIR
    assert not recorder.status().recording
    assert not [p for p in survey.iterdir() if p.name.endswith(PARTIAL_SUFFIX)]
    assert [e.name for e in read_manifest(survey)] == [survey_file_name(1)]
    pings = recorder.status().pings
    rig.run_until(3.0)
    assert recorder.status().pings == pings  # idle: nothing more


def test_a_paused_mission_records_nothing(buses, tmp_path):
    rig, recorder, _ = make_rig(buses, tmp_path)
    start(rig)
    rig.run_until(1.0)
    assert rig.vehicle.pause().accepted
    pings = recorder.status().pings
    rig.run_until(2.0)
    assert recorder.status().pings == pings and recorder.status().recording


def test_same_run_same_bytes_and_a_restart_never_rewrites_a_listed_file(buses, tmp_path):
    rig, recorder, _ = make_rig(buses, tmp_path / "a")
    start(rig)
    rig.run_until(3.0)
    recorder.close()
    first = {p.name: p.read_bytes() for p in (tmp_path / "a" / SURVEY_DIR).iterdir()}
    # the same vehicle and times again, on a root that already holds files
    rig2, recorder2, _ = make_rig(buses, tmp_path / "a")
    start(rig2)
    rig2.run_until(3.0)
    recorder2.close()
    survey = tmp_path / "a" / SURVEY_DIR
    for name, data in first.items():
        if name != MANIFEST_NAME:
            assert (survey / name).read_bytes() == data
    names = [e.name for e in read_manifest(survey)]
    n = len(first) - 1
    assert names == [survey_file_name(k) for k in range(1, 2 * n + 1)]
    for k in range(1, n + 1):  # same seed of payloads, same bytes
        assert (survey / survey_file_name(k)).read_bytes() == (survey / survey_file_name(k + n)).read_bytes()


def test_the_ping_rate_parameter_retimes_the_task(buses, tmp_path):
    rig, recorder, _ = make_rig(buses, tmp_path)
    rig.params.set("SURVEY_PING_HZ", 5)
    assert rig.vehicle.parameter_changed("SURVEY_PING_HZ").accepted
    assert recorder.tasks()[0].rate_hz == 5


def test_a_file_system_error_is_counted_and_the_vehicle_goes_on(buses, tmp_path):
    rig, recorder, _ = make_rig(buses, tmp_path)
    start(rig)
    rig.run_until(0.5)
    survey = tmp_path / SURVEY_DIR
    for p in survey.iterdir():
        p.unlink()
    survey.rmdir()  # the open file is gone with its directory: finishing it fails
    rig.run_until(3.0)
    assert recorder.status().write_errors > 0
    assert rig.vehicle.status().mission.state == ls.MISSION_ACTIVE


# ------------------------------------------------------------------ record format
def test_record_round_trip_and_damage_is_found():
    recs = [SurveyRecord(3, k, 1_000_000 + k, 1.5, -2.25, 0.5, ping_payload(3, 1_000_000 + k, 100 + k))
            for k in range(3)]
    data = b"".join(pack_record(r) for r in recs)
    assert list(iter_records(data)) == recs
    assert len(pack_record(recs[0])) == RECORD_OVERHEAD_BYTES + 100
    damaged = bytearray(data)
    damaged[RECORD_OVERHEAD_BYTES + 10] ^= 0xFF
    with pytest.raises(ValueError, match="CRC"):
        list(iter_records(bytes(damaged)))
    with pytest.raises(ValueError, match="truncated"):
        list(iter_records(data[:-1]))


def test_ping_payload_depends_on_vehicle_and_time_only():
    assert ping_payload(1, 500, 64) == ping_payload(1, 500, 64)
    assert ping_payload(1, 500, 64) != ping_payload(2, 500, 64)
    assert ping_payload(1, 500, 64) != ping_payload(1, 600, 64)
    assert ping_payload(1, 500, 32) == ping_payload(1, 500, 64)[:32]


def test_a_closed_file_is_on_disk_before_it_is_renamed_and_listed(buses, tmp_path, monkeypatch):
    steps: list[str] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        steps.append("fsync " + ("dir" if os.path.isdir(f"/proc/self/fd/{fd}") else "file"))
        real_fsync(fd)

    def replace(src, dst, **kw):
        steps.append("replace " + os.path.basename(dst))
        real_replace(src, dst, **kw)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    rig, recorder, _ = make_rig(buses, tmp_path)
    start(rig)
    rig.run_until(FILE_S + 1.0)
    recorder.close()
    first = survey_file_name(1)
    at = steps.index("replace " + first)
    assert steps[at - 1:at + 2] == ["fsync file", "replace " + first, "fsync dir"]
    # then the manifest naming it, by the same steps
    assert steps[at + 2:at + 5] == ["fsync file", "replace " + MANIFEST_NAME, "fsync dir"]
