"""MAVLink 2 signing (ROV-LINK.md, optional): with a key, the vehicle ignores unsigned or
wrongly signed commands but still answers heartbeats and requests for data."""

from __future__ import annotations

import pytest

from hil.link.vehicle_link import LinkTimeout
from hil.link.mavlink_io import signing_key_from_text
from hil.link.pty_pair import collect, sim_link
from hil.telemetry import Heartbeat

PASSPHRASE = "amc-pool-2026"


@pytest.mark.parametrize("key", [None, signing_key_from_text("not the key")], ids=["unsigned", "wrong_key"])
def test_commands_without_the_right_signature_are_ignored(key):
    with sim_link(speed=5.0, signing_key=key, signing_key_text=PASSPHRASE) as (sim, link):
        assert link.param_get("FS_GCS_TIMEOUT").value == 5.0  # a data request: still answered
        with pytest.raises(LinkTimeout, match="no COMMAND_ACK"):
            link.command(400, (1.0,), timeout_s=0.4, retries=0)
        collect(link, 0.5)
        assert not link.latest(Heartbeat).armed


def test_signed_commands_are_obeyed():
    with sim_link(speed=5.0, signing_key=signing_key_from_text(PASSPHRASE), signing_key_text=PASSPHRASE) as (sim, link):
        assert link.arm().result == 0
        assert link.param_set("FS_GCS_TIMEOUT", 8.0).value == 8.0
        collect(link, 0.5)
        assert link.latest(Heartbeat).armed
