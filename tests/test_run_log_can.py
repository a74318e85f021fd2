"""RunLog.can_frame writes exactly the candump log lines python-can's CanutilsLogWriter writes."""

from __future__ import annotations

import random

import can

from sitl.run_log import RunLog

FRAMES = 3000


def _frames(rng: random.Random) -> list[can.Message]:
    out = []
    t_s = 5.0
    for _ in range(FRAMES):
        kind = rng.random()
        # Mostly the SITL kind (extended data frames, time going forward), with every other kind mixed in.
        t_s += rng.choice((0.0, 0.001, 0.0123456789, -0.5, 1e-7))
        timestamp = None if rng.random() < 0.01 else t_s
        extended = kind < 0.85 or kind > 0.97
        msg = can.Message(
            timestamp=timestamp or 0.0,
            arbitration_id=rng.randrange(1 << 29) if extended else rng.randrange(1 << 11),
            is_extended_id=extended,
            is_remote_frame=0.90 < kind < 0.92,
            is_error_frame=0.92 < kind < 0.94,
            is_fd=0.94 < kind < 0.97,
            bitrate_switch=rng.random() < 0.5,
            error_state_indicator=rng.random() < 0.5,
            is_rx=rng.random() < 0.8,
            data=bytes(rng.randrange(256) for _ in range(rng.randrange(9))),
        )
        if timestamp is None:
            msg.timestamp = None
        out.append(msg)
    return out


def _copy(msg: can.Message) -> can.Message:
    copy = can.Message(arbitration_id=msg.arbitration_id, is_extended_id=msg.is_extended_id,
                       is_remote_frame=msg.is_remote_frame, is_error_frame=msg.is_error_frame, is_fd=msg.is_fd,
                       bitrate_switch=msg.bitrate_switch, error_state_indicator=msg.error_state_indicator,
                       is_rx=msg.is_rx, data=msg.data, dlc=msg.dlc)
    copy.timestamp = msg.timestamp
    return copy


def test_can_log_lines_match_python_can_writer(tmp_path):
    for seed, label in ((1, "can1"), (2, "7"), (3, "vcan0")):
        frames = _frames(random.Random(seed))
        run_dir = tmp_path / f"run{seed}"
        log = RunLog(run_dir, [1], [None], [label])
        for msg in frames:
            log.can_frame(0, _copy(msg))
        log.close()
        reference = tmp_path / f"ref{seed}.log"
        writer = can.CanutilsLogWriter(str(reference), channel=label)
        for msg in frames:
            copy = _copy(msg)
            copy.channel = label
            writer.on_message_received(copy)
        writer.stop()
        assert (run_dir / "vehicle_1_can.log").read_bytes() == reference.read_bytes()
        assert log.can_frames == [FRAMES]
