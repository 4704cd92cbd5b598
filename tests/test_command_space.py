"""Every command of the common dialect, with random parameters, to both firmwares: each is
answered, and arming, the mode and the outputs change only for the commands docs/ROV-LINK.md
says may change them (its Commands table, read here)."""

from __future__ import annotations

import math
import re
from pathlib import Path

from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from rov_hil.link.pty_pair import collect
from rov_hil.telemetry import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_UNSUPPORTED,
    MODES,
    CommandAck,
    CommandLong,
    Heartbeat,
    ManualControl,
    ServoOutputRaw,
)

DOCS = Path(__file__).resolve().parents[1] / "docs" / "ROV-LINK.md"
ALL_COMMANDS = sorted(k for k, v in mavlink2.enums["MAV_CMD"].items() if not v.name.endswith("_ENUM_END"))
MAV_CMD_REQUEST_MESSAGE = 512
NEUTRAL = ManualControl(0, 0, 500, 0)
RESTING = (True, MODES["MANUAL"], (1500, 1500, 1500))  # armed in MANUAL, the stick neutral
# Parameters a command's handler might take literally, beside any float32 at all.
SPECIAL = [0.0, 1.0, -1.0, 2.0, 3.0, 4.0, 9.0, 16.0, 19.0, 21196.0, 0.5, math.nan, math.inf, -math.inf]


def documented() -> dict[int, set[str]]:
    """ROV-LINK.md's Commands table: command id -> what it may change."""
    text = DOCS.read_text()
    table = text[text.index("<!-- commands:"):text.index("<!-- end of commands -->")]
    rows = re.findall(r"^\| (MAV_CMD_[A-Z_0-9]+) \| (\d+) \| ([^|]+) \|", table, re.M)
    assert rows, "no command rows in ROV-LINK.md"
    return {int(i): {w.strip() for w in changes.split(",")} for _, i, changes in rows}


def test_the_documented_commands_are_the_dialects():
    names = {v.name: k for k, v in mavlink2.enums["MAV_CMD"].items()}
    text = DOCS.read_text()
    for name, i in re.findall(r"^\| (MAV_CMD_[A-Z_0-9]+) \| (\d+) \|", text, re.M):
        assert names.get(name) == int(i), f"ROV-LINK.md: {name} is not command {i} of the dialect"


PARAM = st.one_of(st.sampled_from(SPECIAL), st.floats(width=32, allow_nan=True, allow_infinity=True))


# One example sends all the dialect's commands, each with seven parameters drawn afresh; the
# target fixture only names the firmware, so it is safe to share between examples.
@settings(max_examples=1, deadline=None, database=None, phases=[Phase.generate],
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_every_command_is_answered_and_only_documented_ones_change_the_vehicle(target, data):
    may_change = documented()
    with target.link(speed=1.0) as (vehicle, link):
        link.send(NEUTRAL)
        assert link.arm().result == MAV_RESULT_ACCEPTED

        def state() -> tuple[bool, int, tuple[int, ...]]:
            """Armed, mode and thruster outputs now (asked for, not waited for)."""
            link.send(NEUTRAL)  # the pilot failsafe hears a neutral stick
            got = {}
            for msg_id, cls in ((0, Heartbeat), (36, ServoOutputRaw)):
                ack = link.command(MAV_CMD_REQUEST_MESSAGE, (float(msg_id),), timeout_s=3.0)
                assert ack.result == MAV_RESULT_ACCEPTED
                frame = link.wait_for(lambda f, cls=cls: isinstance(f.record, cls) and f.src_system == 1, 2.0)
                assert frame is not None, f"no {cls.__name__} after its request"
                got[cls] = frame.record
            hb, servo = got[Heartbeat], got[ServoOutputRaw]
            return hb.armed, hb.custom_mode, servo.servo_us[:3]

        def restore(now) -> tuple[bool, int, tuple[int, ...]]:
            """Armed in MANUAL again, the thrusters stopped (a mode's law may have run them)."""
            armed, mode, _ = now
            if mode != MODES["MANUAL"]:
                assert link.set_mode("MANUAL").result == MAV_RESULT_ACCEPTED
            if not armed:
                assert link.arm().result == MAV_RESULT_ACCEPTED
            for _ in range(20):
                now = state()
                if now == RESTING:
                    break
                collect(link, 0.1)
            return now

        before = state()
        assert before == RESTING
        for cmd in ALL_COMMANDS:
            params = tuple(data.draw(PARAM, label=f"param{i + 1} of {cmd}") for i in range(7))
            link.send(CommandLong(cmd, params))
            ack = link.wait_for(lambda f, cmd=cmd: isinstance(f.record, CommandAck) and f.record.command == cmd
                                and f.record.target_system == 255, 3.0)
            assert ack is not None, f"command {cmd} {params}: no COMMAND_ACK"
            after = state()
            changes = may_change.get(cmd)
            if changes is None:
                assert ack.record.result in (MAV_RESULT_UNSUPPORTED, MAV_RESULT_DENIED), (cmd, ack.record)
                assert after == before, f"undocumented command {cmd} {params} changed {before} to {after}"
            else:
                changed = {name for name, a, b in zip(("arming", "mode", "outputs"), before, after) if a != b}
                assert changed <= changes, f"command {cmd} {params} changed {changed}; ROV-LINK.md allows {changes}"
                if changed:
                    before = restore(after)
                    assert before == RESTING, f"could not restore after {cmd}"
