"""Acceptance check of the bulk-data path: 100 survey-file transfers from one vehicle's FTP
server to its neighbour's FtpClient over a lossy in-process link with random link drops
(random start times and lengths from a seeded numpy Generator, simulated time).

The sender produces its files in rounds, as a survey does, and the receiver pulls what is
new after each round.  Every file must arrive byte-identical (SHA-256), every transfer
that a drop interrupted must have resumed (with a new session, from its last good offset),
and nothing may be corrupted or lost.
"""

from __future__ import annotations

import numpy as np

from autopilot.mavlink.ftp_client import FtpClient
from autopilot.mavlink.ftp_manifest import add_to_manifest, file_sha256
from autopilot.mavlink.ftp_server import FtpServer
from messages.dialect import load
from tests.ftp_link import Drop, LossyLink

mav = load()
SENDER = (2, mav.MAV_COMP_ID_AUTOPILOT1)
RECEIVER = (3, mav.MAV_COMP_ID_AUTOPILOT1)
SEED = 8
ROUNDS = 4
FILES_PER_ROUND = 25
MIN_FILE_BYTES = 2_000
MAX_FILE_BYTES = 100_000
#: Frames lost at random besides the drops (the optical channel's frame errors).
FRAME_LOSS = 0.01
#: Drops: time up between two drops is exponential with this mean; a drop lasts a time
#: drawn uniformly from the range.  Dense enough that many transfers are cut.
MEAN_UP_S = 0.6
DROP_S = (0.02, 2.0)
DROP_HORIZON_S = 600.0
#: Simulated time allowed for one round (only to stop a broken run).
ROUND_LIMIT_S = 300.0
#: The schedule must cut at least this many transfers for the check to mean something.
MIN_DROPPED_TRANSFERS = 10


def drop_schedule(rng: np.random.Generator) -> list[Drop]:
    drops, t = [], 0.0
    while t < DROP_HORIZON_S:
        t += rng.exponential(MEAN_UP_S)
        length = rng.uniform(*DROP_S)
        drops.append(Drop(t, t + length))
        t += length
    return drops


def test_hundred_transfers_with_random_drops(tmp_path):
    rng = np.random.default_rng(SEED)
    sender_root = tmp_path / "vehicle_2_fs"
    survey = sender_root / "survey"
    survey.mkdir(parents=True)
    dest = tmp_path / "vehicle_3_fs" / "received" / "from_2"
    server = FtpServer(*SENDER, sender_root, burst_packets_per_poll=1)
    client = FtpClient(*RECEIVER, *SENDER, dest)
    link = LossyLink(client, server, RECEIVER, SENDER, rng=np.random.default_rng(SEED + 1),
                     loss_probability=FRAME_LOSS, drops=drop_schedule(rng))
    sizes = {}
    for round_index in range(ROUNDS):
        for i in range(FILES_PER_ROUND):
            name = f"sss_{round_index:02d}_{i:03d}.bin"
            size = int(rng.integers(MIN_FILE_BYTES, MAX_FILE_BYTES + 1))
            (survey / name).write_bytes(rng.bytes(size))
            add_to_manifest(survey, name)
            sizes[name] = size
        client.sync("/survey")
        assert link.run_until_idle(link.now_s + ROUND_LIMIT_S), f"round {round_index} did not finish"

    c = client.counters
    assert c.files_completed == ROUNDS * FILES_PER_ROUND == len(sizes)
    assert c.bytes_delivered == sum(sizes.values())
    assert c.bytes_corrupted == 0 and c.bytes_lost == 0
    for name in sizes:
        assert file_sha256(dest / name) == file_sha256(survey / name), name
    assert sorted(p.name for p in dest.iterdir()) == sorted(sizes)  # no partial file left

    dropped = [r for r in client.records.values()
               if any(down < r.data_done_s and up > r.started_s for down, up in link.outages)]
    assert len(dropped) >= MIN_DROPPED_TRANSFERS
    assert all(r.resumes >= 1 for r in dropped), [r for r in dropped if r.resumes < 1]
    assert c.resumes >= len(dropped)
    undropped = [r for r in client.records.values() if r not in dropped]
    assert all(r.resumes == 0 for r in undropped)  # a resume only after a drop
    assert link.frames_lost > 0
