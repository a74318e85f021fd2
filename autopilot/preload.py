"""What a fork server of autopilots does once, before it forks any (sitl.autopilot_process).

Importing this module imports the autopilot (`autopilot.main`) and designs the control laws
of a vehicle with the default parameters, whose pure designs are kept by the laws
(`autopilot.control.inner_loops.design_yaw_rate_schedule`). An autopilot forked afterwards
starts with both done; one with other parameters designs its own, as any would. Nothing
else happens at import: no file, socket or parameter store is touched beyond the defaults.
"""

from __future__ import annotations

import autopilot.main  # noqa: F401  (the import is the point)
from autopilot import law_config
from autopilot.control.vehicle_model import VehicleModel
from autopilot.params import ParamStore

law_config.yaw_rate_controller(ParamStore(), VehicleModel())
