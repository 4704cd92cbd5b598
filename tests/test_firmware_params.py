"""The parameter protocol: list, read, set, refuse, apply; on the emulated firmware and on
the compiled firmware running on the emulated board (the `target` fixture). What only one of
them has is tested on that one: firmware_sim's plant and sensor-noise parameters (SIM_*,
SENS_*) and its boot --param; the board's battery divider and its EEPROM."""

from __future__ import annotations

import math
import statistics

import pytest

from rov_hil.core.parameters import TABLE
from rov_hil.errors import UserError
from rov_hil.link.pty_pair import collect, sim_link
from rov_hil.telemetry import (
    MAV_PARAM_TYPE_INT8,
    MAV_PARAM_TYPE_REAL32,
    Attitude,
    ParamSet,
    ParamValue,
    StatusText,
    SysStatus,
)

SPEED = 5.0


@pytest.fixture
def link(target):
    with target.link(speed=SPEED) as (sim, link):
        yield link


@pytest.fixture(scope="module")
def refusing_link(module_target):
    """One vehicle of each kind for all the refusal cases: a refused set changes nothing."""
    with module_target.link(speed=SPEED) as (sim, link):
        yield link


@pytest.fixture
def sim_only_link():
    """The emulated firmware only: for its plant and sensor parameters."""
    with sim_link(speed=SPEED) as (sim, link):
        yield link


def test_param_list_returns_every_parameter_once_with_count_index_and_defaults(link):
    params = link.param_list()
    assert len(params) >= 20
    values = list(params.values())
    assert sorted(p.param_index for p in values) == list(range(len(values)))
    assert {p.param_count for p in values} == {len(values)}
    # Each travels as the table's type: whole-number ones as integers, C-cast into the float.
    table = {row.name: row for row in TABLE.rows}
    assert all(p.param_type == table[p.param_id].mav_param_type for p in values)
    assert params["FS_GCS_ENABLE"].param_type == MAV_PARAM_TYPE_INT8 and params["FS_GCS_ENABLE"].value == 1.0
    assert params["FS_GCS_TIMEOUT"].param_type == MAV_PARAM_TYPE_REAL32
    assert params["FS_GCS_TIMEOUT"].value == 5.0
    assert params["FS_PILOT_TIMEOUT"].value == 3.0
    assert params["RELAY_MODE"].value == 0.0
    assert params["RELAY_DWELL_S"].value == pytest.approx(0.05)
    assert params["DEPTH_KP"].value == pytest.approx(4.0)


def test_the_emulated_firmware_lists_its_plant_and_sensor_parameters(sim_only_link):
    params = sim_only_link.param_list()
    assert params["SIM_SPEED"].value == SPEED
    assert {"SENS_ACC_NSE", "SENS_GYR_NSE", "SENS_PRS_NSE", "SIM_SUPPLY_V", "SIM_THR_K"} <= set(params)


def test_param_set_round_trips_through_set_read_and_list(link):
    echo = link.param_set("FS_GCS_TIMEOUT", 7.5)
    assert (echo.param_id, echo.value) == ("FS_GCS_TIMEOUT", 7.5)
    assert link.param_get("FS_GCS_TIMEOUT").value == 7.5
    assert link.param_list()["FS_GCS_TIMEOUT"].value == 7.5
    assert link.param_set("RELAY_DWELL_S", 0.1).value == pytest.approx(0.1)


@pytest.mark.parametrize("name, bad, why", [
    ("FS_GCS_TIMEOUT", math.nan, "not finite"),
    ("FS_GCS_TIMEOUT", math.inf, "not finite"),
    ("FS_GCS_TIMEOUT", -1.0, "range"),
    ("FS_PILOT_TIMEOUT", 1e9, "range"),
    ("RELAY_MODE", 0.5, "not whole"),
    ("RELAY_MODE", 2.0, "range"),
    ("RELAY_OFF_THR", 0.9, "> RELAY_ON_THR"),
])
def test_a_bad_value_is_refused_the_old_value_echoed_and_the_reason_given(refusing_link, name, bad, why):
    link = refusing_link
    old = link.param_get(name).value
    echo = link.wait_for(lambda f: isinstance(f.record, ParamValue) and f.record.param_id == name, 2.0,
                         before=lambda: link.send(ParamSet(name, bad)))
    assert echo is not None, "a refused PARAM_SET must still be answered with PARAM_VALUE"
    assert echo.record.value == old
    # Frames read while waiting stay queued for the next poll: the STATUSTEXT is among them.
    texts = [f.record.text for f in collect(link, 0.3) if isinstance(f.record, StatusText)]
    assert any(t.startswith(f"{name}=") and "refused" in t and why in t for t in texts), texts
    assert link.param_get(name).value == old


def test_an_unknown_parameter_is_reported_not_ignored(link):
    with pytest.raises(UserError, match="no parameter NO_SUCH_PARAM"):
        link.param_set("NO_SUCH_PARAM", 1.0)


def test_zero_noise_parameters_make_the_sensors_ideal(sim_only_link):
    link = sim_only_link
    # At rest, noisy attitude samples scatter; with every sigma 0 they repeat exactly.
    rolls = [r.roll_rad for r in _of(collect(link, 1.0 / SPEED), Attitude)]
    assert statistics.pstdev(rolls) > 1e-4
    for name in ("SENS_ATT_NSE", "SENS_GYR_NSE", "SENS_ACC_NSE", "SENS_MAG_NSE", "SENS_PRS_NSE"):
        assert link.param_set(name, 0.0).value == 0.0
    # The latest samples: on a loaded machine the line may still hold noisy ones sent before.
    rolls = [r.roll_rad for r in _of(collect(link, 1.0 / SPEED), Attitude)]
    assert len(rolls) > 20 and statistics.pstdev(rolls[-20:]) < 1e-6


def test_supply_parameter_changes_the_reported_battery_voltage(sim_only_link):
    link = sim_only_link
    assert link.param_set("SENS_VOLT_NSE", 0.0).value == 0.0
    assert link.param_set("SIM_SUPPLY_V", 14.0).value == 14.0
    frames = collect(link, 2.5 / SPEED)
    assert _of(frames, SysStatus)[-1].voltage_battery_mV == 14000


def test_boot_parameters_given_on_the_firmware_command_line_are_in_effect():
    with sim_link(speed=SPEED, params={"FS_GCS_TIMEOUT": 9, "RELAY_MODE": 1}) as (sim, link):
        assert link.param_get("FS_GCS_TIMEOUT").value == 9.0
        assert link.param_get("RELAY_MODE").value == 1.0


def _of(frames, cls):
    return [f.record for f in frames if isinstance(f.record, cls) and f.src_system == 1]


def test_sim_speed_changes_the_vehicle_clock_rate_while_running(sim_only_link):
    """Slowed down, not sped up: a clock asked to run faster than a loaded machine allows
    would fail for want of CPU, not for SIM_SPEED."""
    link = sim_only_link
    def clock_rate(wall_s):
        att = _of(collect(link, wall_s), Attitude)
        return (att[-1].time_boot_ms - att[0].time_boot_ms) / 1000.0 / wall_s

    assert clock_rate(0.6) == pytest.approx(SPEED, rel=0.15)
    assert link.param_set("SIM_SPEED", SPEED / 2).value == SPEED / 2
    collect(link, 0.1)
    assert clock_rate(0.6) == pytest.approx(SPEED / 2, rel=0.15)


# --- the board's own: the battery on A0 and parameters kept in EEPROM --------------------------


def test_the_board_reads_the_battery_on_a0_through_its_divider_ratio():
    from rov_hil.simboard import board_link
    from rov_hil.simboard.testing import require_toolchain

    require_toolchain()
    with board_link(battery_V=14.0) as (board, link):
        volts = _of(collect(link, 2.5), SysStatus)[-1].voltage_battery_mV / 1000.0
        assert volts == pytest.approx(14.0, abs=0.05)  # 10-bit ADC over 20 V: 20 mV a step
        assert link.param_set("BATT_DIV_RATIO", 5.0).value == 5.0  # a 40 k / 10 k divider, say
        # The reading is low-passed over a second: five seconds of the board's clock (a loaded
        # machine may run it slower than the wall) settle it to 0.5 %.
        t_set = link.latest(Attitude).time_boot_ms
        frames = collect(link, 15.0, until=lambda f: isinstance(f.record, SysStatus) and f.src_system == 1
                         and link.latest(Attitude).time_boot_ms - t_set > 5000)
        volts = _of(frames, SysStatus)[-1].voltage_battery_mV / 1000.0
        assert volts == pytest.approx(14.0 * 5.0 / 4.0, abs=0.08)


def test_the_board_keeps_its_parameters_in_eeprom_across_a_power_cycle(tmp_path):
    from rov_hil.simboard import board_link
    from rov_hil.simboard.testing import require_toolchain

    require_toolchain()
    eeprom = tmp_path / "eeprom.bin"
    with board_link(eeprom=eeprom) as (board, link):
        assert link.param_set("FS_GCS_TIMEOUT", 9.0).value == 9.0
        assert link.param_set("RELAY_MODE", 1).value == 1.0
        collect(link, 0.5)  # the firmware writes EEPROM one byte per 3.4 ms, behind the link
    with board_link(eeprom=eeprom) as (board, link):
        assert link.param_get("FS_GCS_TIMEOUT").value == 9.0
        assert link.param_get("RELAY_MODE").value == 1.0
