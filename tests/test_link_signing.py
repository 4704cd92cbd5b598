"""MAVLink 2 signing (ROV-LINK.md, optional): with a key, the vehicle ignores unsigned or
wrongly signed commands but still answers heartbeats and requests for data; the emulated
firmware and the compiled firmware on the emulated board (its key in EEPROM) alike."""

from __future__ import annotations

import pytest

from rov_hil.link.frame_codec import signing_key_from_text
from rov_hil.link.pty_pair import collect
from rov_hil.link.vehicle_link import LinkTimeout
from rov_hil.telemetry import Heartbeat

PASSPHRASE = "amc-pool-2026"


@pytest.mark.parametrize("key", [None, signing_key_from_text("not the key")], ids=["unsigned", "wrong_key"])
def test_commands_without_the_right_signature_are_ignored(target, key):
    with target.link(speed=5.0, signing_key=key, signing_key_text=PASSPHRASE) as (sim, link):
        assert link.param_get("FS_GCS_TIMEOUT").value == 5.0  # a data request: still answered
        with pytest.raises(LinkTimeout, match="no COMMAND_ACK"):
            link.command(400, (1.0,), timeout_s=0.4, retries=0)
        collect(link, 2.5 / sim.speed)
        assert not link.latest(Heartbeat).armed


def test_signed_commands_are_obeyed(target):
    with target.link(speed=5.0, signing_key=signing_key_from_text(PASSPHRASE), signing_key_text=PASSPHRASE) as (
        sim,
        link,
    ):
        assert link.arm().result == 0
        assert link.param_set("FS_GCS_TIMEOUT", 8.0).value == 8.0
        collect(link, 2.5 / sim.speed)  # a heartbeat or two, on the vehicle's clock
        assert link.latest(Heartbeat).armed
