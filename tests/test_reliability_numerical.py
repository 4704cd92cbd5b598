"""Numerical faults never stop the firmware: extreme states fly on, a state that goes bad
resets the simulated vehicle with a STATUSTEXT saying so, and bad numbers in parameters are
refused before they reach the model (tests/test_firmware_params.py has the PARAM_SET cases)."""

from __future__ import annotations

import math
import threading

import pytest

from rov_hil.firmware_sim.board import Board
from rov_hil.firmware_sim.runner import Runner
from rov_hil.firmware_sim.uart import FdTransport, Uart
from rov_hil.link.pty_pair import PtyPair, collect, sim_link
from rov_hil.link.vehicle_link import VehicleLink
from rov_hil.telemetry import Attitude, LocalPositionNed, StatusText


def test_pitch_90_and_a_20_rad_s_spin_never_stop_the_firmware_process():
    with sim_link(speed=10.0, extra_args=("--start-attitude", "0,90,0", "--start-rates", "20,20,20")) as (sim, link):
        frames = collect(link, 0.8)
        att = [f.record for f in frames if isinstance(f.record, Attitude)]
        assert att and all(math.isfinite(v) for a in att for v in (a.roll_rad, a.pitch_rad, a.yaw_rad))
        assert max(abs(a.rollspeed_rad_s) for a in att[:5]) > 10  # it really was spinning
        assert link.param_get("FS_GCS_TIMEOUT").value == 5.0  # and still answers
        assert not any(isinstance(f.record, StatusText) and "fault" in f.record.text for f in frames)
        assert sim.alive


class InProcessFirmware:
    """The firmware's board and loop in a thread, on a real pty, so a test can reach into
    the plant the way a bug or a bad number would."""

    def __init__(self, vehicle, speed: float = 4.0) -> None:
        self.pty = PtyPair()
        self.board = Board(vehicle, speed=speed)
        self.runner = Runner(self.board, Uart(FdTransport(self.pty.master), 115200), speed=speed)
        self.thread = threading.Thread(target=self.runner.run, daemon=True)

    def __enter__(self):
        self.thread.start()
        self.link = VehicleLink.open(self.pty.path, 115200, heartbeat_period_s=0.25)
        self.link.wait_heartbeat(5.0)
        return self

    def __exit__(self, *exc):
        self.link.close()
        self.runner.stop("test over")
        self.thread.join(5.0)
        self.pty.close()


@pytest.mark.parametrize("where, value, text", [
    (7, math.nan, "model reset"),  # a NaN surge velocity: the model's own check catches it
    (0, 1e300, "Model fault"),  # finite, but no LOCAL_POSITION_NED can carry it (float32)
], ids=["nan_velocity", "unencodable_position"])
def test_a_state_gone_bad_resets_the_simulated_vehicle_and_says_so(vehicle, where, value, text):
    with InProcessFirmware(vehicle) as fw:
        collect(fw.link, 0.3)
        fw.board.sim.x[where] = value
        frames = collect(fw.link, 1.0)
        texts = [f.record.text for f in frames if isinstance(f.record, StatusText)]
        assert any(t.startswith(text) for t in texts), texts
        positions = [f.record for f in frames if isinstance(f.record, LocalPositionNed)]
        assert positions and abs(positions[-1].x_m) < 1.0 and abs(positions[-1].z_m - 1.0) < 0.5  # back at rest
        assert fw.link.param_get("FS_GCS_TIMEOUT").value == 5.0
        assert fw.thread.is_alive() and fw.board.model_resets >= 1
        assert len(texts) <= 3  # said once (a second), not once a step
