"""A ground station and a vehicle parser for the protocol-server tests: every message really
goes through MAVLink 2 pack and parse."""

from messages.dialect import load

mav = load()
GCS_SYS, GCS_COMP = 255, 190


class Wire:
    def __init__(self, vehicle_sys: int, vehicle_comp: int):
        self.gcs = mav.MAVLink(None, srcSystem=GCS_SYS, srcComponent=GCS_COMP)
        self.vehicle = mav.MAVLink(None, srcSystem=vehicle_sys, srcComponent=vehicle_comp)

    def to_vehicle(self, msg):
        (parsed,) = self.vehicle.parse_buffer(msg.pack(self.gcs))
        return parsed

    def to_gcs(self, msgs):
        out = []
        for m in msgs:
            out += self.gcs.parse_buffer(m.pack(self.vehicle)) or []
        return out
