"""The ground tool's MAVLink FTP commands (ftp-ls, ftp-get, ftp-put; pymavlink's mavftp
underneath) against the vehicle's FtpServer on a loopback UDP socket."""

from __future__ import annotations

import numpy as np
import pytest

from autopilot.mavlink.ftp_server import FtpServer
from gcs_tools import mission as cli
from gcs_tools.cli_args import EXIT_BAD_INPUT, EXIT_FAILURE, EXIT_OK

from .test_ftp_pymavlink import VEHICLE, UdpVehicle

pytest.importorskip("pymavlink.mavftp")

SEED = 8
#: Budget of one protocol step: every step here is answered at once, except the link
#: silence that ends a mkdir (mavftp has no other end for it), s.
STEP_TIMEOUT_S = 3.0
SURVEY_BYTES = 30_000


@pytest.fixture
def vehicle(tmp_path):
    root = tmp_path / "vehicle_7_fs"
    (root / "survey").mkdir(parents=True)
    (root / "survey" / "sss_0001.bin").write_bytes(np.random.default_rng(SEED).bytes(SURVEY_BYTES))
    v = UdpVehicle(FtpServer(*VEHICLE, root))
    yield v
    v.close()


def run(vehicle, *argv: str) -> int:
    vid = VEHICLE[0]
    return cli.main([*argv, "--vehicle", str(vid), "--port-base", str(vehicle.port - vid),
                     "--timeout", str(STEP_TIMEOUT_S)])


def test_ftp_ls_lists_a_directory_with_sizes(vehicle, capsys):
    assert run(vehicle, "ftp-ls", "/") == EXIT_OK
    assert capsys.readouterr().out.split("\n") == [f"{'<dir>':>12}  survey/", f"{'<dir>':>12}  upload/", ""]
    assert run(vehicle, "ftp-ls", "/survey") == EXIT_OK
    assert capsys.readouterr().out == f"{SURVEY_BYTES:>12}  sss_0001.bin\n"


def test_ftp_get_fetches_the_bytes_on_disk(vehicle, tmp_path, capsys):
    out = tmp_path / "got"
    out.mkdir()
    assert run(vehicle, "ftp-get", "/survey/sss_0001.bin", str(out)) == EXIT_OK
    assert (out / "sss_0001.bin").read_bytes() == (vehicle.server.root / "survey" / "sss_0001.bin").read_bytes()
    assert f"({SURVEY_BYTES} bytes)" in capsys.readouterr().out


def test_ftp_put_makes_the_missing_directory_under_upload(vehicle, tmp_path):
    local = tmp_path / "vehicle_2.waypoints"
    local.write_bytes(np.random.default_rng(SEED + 1).bytes(2_000))
    assert run(vehicle, "ftp-put", str(local), "/upload/paths/vehicle_2.waypoints") == EXIT_OK
    assert (vehicle.server.root / "upload" / "paths" / "vehicle_2.waypoints").read_bytes() == local.read_bytes()


@pytest.mark.parametrize("argv, refusal", [
    (["ftp-put", "{local}", "/survey/evil.bin"], "FileProtected"),
    (["ftp-put", "{local}", "/../evil.bin"], "FileProtected"),
    (["ftp-get", "/../secret.txt", "{out}"], "ftp get /../secret.txt: FileProtected"),
    (["ftp-ls", "/../"], "FileProtected"),
    (["ftp-get", "/survey/none.bin", "{out}"], "ftp get /survey/none.bin: FileNotFound"),
])
def test_refusals_exit_1_naming_the_refusal(vehicle, tmp_path, capsys, argv, refusal):
    local = tmp_path / "evil.bin"
    local.write_bytes(b"x" * 10)
    (tmp_path / "secret.txt").write_text("not for the ground")
    args = [a.format(local=local, out=tmp_path / "out.bin") for a in argv]
    assert run(vehicle, *args) == EXIT_FAILURE
    assert refusal in capsys.readouterr().err
    assert not (vehicle.server.root / "survey" / "evil.bin").exists()
    assert not (tmp_path / "out.bin").exists()


def test_bad_local_paths_are_usage_errors(vehicle, tmp_path, capsys):
    assert run(vehicle, "ftp-put", str(tmp_path / "missing"), "/upload/x") == EXIT_BAD_INPUT
    assert run(vehicle, "ftp-get", "/survey/sss_0001.bin", str(tmp_path / "no" / "dir" / "x")) == EXIT_BAD_INPUT
