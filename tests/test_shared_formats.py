"""The formats the vehicle, the ground tool and the launcher share live in messages/, on their own.

The ground tool reads and writes missions, parameter files and geodetic positions through
messages.wpl, messages.param_file and messages.geodesy, never through the autopilot's code;
those modules in turn depend on no part of the stack but the dialect.
"""

import json
import subprocess
import sys

import pytest

STACK_PACKAGES = ("autopilot", "gcs_tools", "sitl")


def _stack_modules_after_import(module: str) -> list[str]:
    code = (f"import json, sys; import {module}; "
            f"print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in {STACK_PACKAGES!r})))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(done.stdout)


@pytest.mark.parametrize("module", ["gcs_tools.mission", "gcs_tools.survey", "gcs_tools.status"])
def test_the_ground_tool_loads_no_autopilot_code(module):
    loaded = _stack_modules_after_import(module)
    assert module in loaded
    assert [m for m in loaded if m.split(".")[0] == "autopilot"] == []


@pytest.mark.parametrize("module", ["messages.wpl", "messages.param_file", "messages.geodesy",
                                    "messages.optical_plan"])
def test_a_shared_format_depends_on_no_part_of_the_stack(module):
    assert _stack_modules_after_import(module) == []
