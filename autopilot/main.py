"""Autopilot process, one per vehicle: builds everything and holds the task table.

    python -m autopilot.main --vehicle-id 1 --lockstep 127.0.0.1:41000 \
        --can-interface udp_loopback --can-channel 42001 \
        [--mission vehicle_1.waypoints] [--params vehicle_1.param] [--set NAME=VALUE ...]

Every periodic task and its rate is in `task_table` below (ArduPilot's SCHED_TASK
table): one screen says what the firmware runs and how often. Rates are parameters.
Time comes only from the lockstep TICKs of the SITL world.

Reads: TICKs (time, sensor readings), CAN frames from the ESCs, the mission file and
the parameter file. Writes: CAN RawCommand frames, DONE frames, the parameter file.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

import can

from autopilot.links.esc_link import EscLink
from autopilot.links.lockstep_client import LockstepClient
from autopilot.mission.geo import DEFAULT_ORIGIN, GeodeticOrigin
from autopilot.mission.wpl import mission_from_items, read_wpl
from autopilot.params import ParamError, ParamStore
from autopilot.scheduler import US_PER_S, Scheduler, Task
from autopilot.vehicle import Vehicle

log = logging.getLogger("autopilot")

# How long (wall time) the autopilot waits for the world's CAN frames of a tick
# before it gives up on the world.
CAN_SYNC_TIMEOUT_S = 10.0


def task_table(v: Vehicle, p: ParamStore) -> list[Task]:
    """Every periodic task of the firmware, in the order they run within a tick."""
    return [
        #     name            rate (Hz)                  function
        Task("control",      p["CTRL_RATE_HZ"],         v.control_task),
        Task("esc_command",  p["ESC_CMD_RATE_HZ"],      v.esc_command_task),
        Task("esc_monitor",  p["ESC_MON_RATE_HZ"],      v.esc_monitor_task),
    ]


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m autopilot.main", description=__doc__.split("\n")[0])
    ap.add_argument("--vehicle-id", type=int, required=True, help="vehicle id = MAVLink system id (1..255)")
    ap.add_argument("--lockstep", required=True, help="HOST:PORT of the SITL world's lockstep server")
    ap.add_argument("--can-interface", default="udp_loopback", help="python-can interface (udp_loopback, socketcan, ...)")
    ap.add_argument("--can-channel", required=True, help="python-can channel (udp_loopback: the bus port)")
    ap.add_argument("--mission", type=Path, help="QGC WPL 110 mission file to load at boot")
    ap.add_argument("--params", type=Path, help="parameter file, read at boot and written on every change")
    ap.add_argument("--origin", default=None, help="geodetic origin LAT,LON in degrees of the local frame")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="parameter override")
    return ap.parse_args(argv)


def build_params(args: argparse.Namespace) -> ParamStore:
    overrides: dict[str, float] = {"SYSID_THISMAV": args.vehicle_id}
    for item in args.set:
        name, sep, value = item.partition("=")
        if not sep:
            raise ParamError(f"--set expects NAME=VALUE, got {item!r}")
        overrides[name.strip()] = float(value)
    return ParamStore(args.params, overrides)


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.WARNING, format="autopilot %(levelname)s: %(message)s")
    args = parse_args(argv)
    if not 1 <= args.vehicle_id <= 255:
        print(f"autopilot: vehicle id must be 1..255, got {args.vehicle_id}", file=sys.stderr)
        return 2
    try:
        params = build_params(args)
        origin = GeodeticOrigin(*(float(x) for x in args.origin.split(","))) if args.origin else DEFAULT_ORIGIN
        mission = None
        if args.mission is not None:
            mission = mission_from_items(read_wpl(args.mission), origin, params["MIS_SPEED_M_S"])
    except (ValueError, OSError) as exc:
        print(f"autopilot {args.vehicle_id}: {exc}", file=sys.stderr)
        return 2

    # The loopback bus carries simulated timestamps; SocketCAN stamps frames in the kernel.
    bus_options = {"sim_time": True} if args.can_interface == "udp_loopback" else {}
    bus = can.Bus(interface=args.can_interface, channel=args.can_channel, **bus_options)
    esc = EscLink(bus, params.get_int("CAN_NODE_ID"))
    vehicle = Vehicle(params, esc, mission)
    scheduler = Scheduler(task_table(vehicle, params))
    tick_period_us = round(US_PER_S / params["SCHED_LOOP_HZ"])

    host, _, port = args.lockstep.rpartition(":")
    client = LockstepClient(host, int(port))
    client.hello(args.vehicle_id, esc.sender_id, tick_period_us)
    try:
        while (tick := client.next_tick()) is not None:
            esc.sync(tick.world_can_sender_id, tick.world_can_tx_count, CAN_SYNC_TIMEOUT_S)
            for reading in tick.readings:
                vehicle.ingest_reading(reading)
            scheduler.run(tick.t_us)
            client.done(tick.seq, esc.tx_count, vehicle.belief())
    except (ConnectionError, TimeoutError) as exc:
        log.warning("vehicle %d: lockstep ended: %s", args.vehicle_id, exc)
    except KeyboardInterrupt:
        pass
    finally:
        client.close()
        bus.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
