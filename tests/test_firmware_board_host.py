"""The board firmware (firmware/) builds for the ATmega2560 within its RAM budget, its logic
passes its host-native tests, its relay logic is the model's, and the image boots on an
emulated ATmega2560.

The AVR toolchain is installed by CI (.ci/run -> tools/debian-packages.sh): these tests are
skipped only on a developer's machine without avr-gcc, never in CI.
"""

from __future__ import annotations

import fcntl
import os
import random
import re
import shutil
import subprocess
from contextlib import contextmanager
from pathlib import Path

import pytest

from rov_hil.model.relays import RelayBank

ROOT = Path(__file__).resolve().parent.parent
FIRMWARE = ROOT / "firmware"
RAM_BUDGET_BYTES = 6144
LOCK = ROOT / "simboard" / ".build.lock"  # the lock rov_hil.simboard.build takes around make


def _require_toolchain(*tools: str) -> None:
    missing = [t for t in ("make", "g++", "avr-gcc", *tools) if shutil.which(t) is None]
    if missing and not os.environ.get("CI"):
        pytest.skip(f"the board firmware needs {', '.join(missing)} (apt-get install gcc-avr avr-libc simavr make g++)")


@contextmanager
def _build_lock():
    LOCK.parent.mkdir(exist_ok=True)
    fd = os.open(LOCK, os.O_CREAT | os.O_RDWR, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


def _make(*target: str, timeout: float = 600) -> subprocess.CompletedProcess:
    with _build_lock():
        return subprocess.run(
            ["make", "--no-print-directory", "-C", str(FIRMWARE), *target],
            capture_output=True,
            text=True,
            timeout=timeout,
        )


def test_the_image_builds_and_its_static_ram_fits_the_budget():
    _require_toolchain()
    out = _make()
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    ram = re.search(r"^RAM: (\d+) bytes", out.stdout, re.M)
    flash = re.search(r"^flash: (\d+) bytes", out.stdout, re.M)
    assert ram and flash, f"make printed no flash/RAM use:\n{out.stdout[-1000:]}"
    assert int(ram.group(1)) <= RAM_BUDGET_BYTES, f"data + bss {ram.group(1)} B over the {RAM_BUDGET_BYTES} B budget"
    assert int(flash.group(1)) < 256 * 1024
    assert (FIRMWARE / "build" / "rov.elf").stat().st_size > 0
    hex_lines = (FIRMWARE / "build" / "rov.hex").read_text().splitlines()
    assert hex_lines[0].startswith(":") and hex_lines[-1] == ":00000001FF"
    # The MAVLink headers are generated, not committed.
    tracked = subprocess.run(["git", "-C", str(ROOT), "ls-files", "firmware"], capture_output=True, text=True).stdout
    assert "mavlink_helpers.h" not in tracked and "build/" not in tracked


def test_the_host_tests_of_the_firmware_logic_pass():
    _require_toolchain()
    out = _make("host-test")
    last = [ln for ln in out.stdout.splitlines() if ln.strip()][-1:] or ["(no output)"]
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    m = re.fullmatch(r"(\d+) passed, 0 failed", last[0])
    assert m and int(m.group(1)) >= 28, last[0]


def _trace(lines: list[str]) -> list[tuple[int, int, int]]:
    exe = FIRMWARE / "build" / "relay-trace"
    out = subprocess.run([str(exe)], input="\n".join(lines) + "\n", capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return [tuple(int(v) for v in ln.split()) for ln in out.stdout.splitlines()]


@pytest.mark.parametrize("mode", ["synchronous", "proportional", "threshold"])
def test_the_firmware_relay_logic_is_the_models(mode):
    """The C++ port and rov_hil/model/relays.py on the same demands give the same levels, with the
    packaged vehicle's switching budget (as firmware_sim and the simulator run it). The
    firmware keeps time in integer milliseconds and float32: a rare switch one 5 ms tick
    apart at an exact tie is the only difference allowed."""
    _require_toolchain()
    from rov_hil.model import load_vehicle

    out = _make("relay-trace")
    assert out.returncode == 0, out.stderr
    rng = random.Random(12)
    dwell, on, off = 0.05, 0.5, 0.25
    cycle = 1.2 if mode == "synchronous" else 0.2
    budget = load_vehicle().relay_budget
    assert (budget.enable_rated_ops, budget.reverse_rated_ops, budget.target_life_h, budget.priority) == (
        100000.0,
        100000.0,
        10.0,
        "wear",
    ), "the firmware's budget constants are the packaged vehicle's"
    model = RelayBank(3, min_dwell_s=dwell, mode=mode, on_threshold=on, off_threshold=off, cycle_s=cycle, budget=budget)
    share = float(
        re.search(r"RELAY_MIN_PULSE_OF_CYCLE = ([0-9.]+)f;", (FIRMWARE / "src" / "relays.h").read_text()).group(1)
    )
    assert model.min_pulse_s == pytest.approx(max(dwell, share * cycle)), (
        f"the model's synchronous minimum pulse is {model.min_pulse_s:g} s, "
        f"the firmware's max(dwell, {share:g} x cycle): "
        "update RELAY_MIN_PULSE_OF_CYCLE in firmware/src/relays.h"
    )
    code = {"proportional": 0, "threshold": 1, "synchronous": 2}[mode]
    vertical = mode == "synchronous"
    if vertical:
        # As firmware_sim and the simulator set the bank up (rov_hil.model.simulator.vertical_relays).
        from rov_hil.model.simulator import vertical_relays

        vertical_relays(model, load_vehicle())
    lines = [f"{code} {dwell} {on} {off} {cycle} 1 {int(vertical)}"]
    expected = []
    demands = [0.0, 0.0, 0.0]
    for k in range(24000):  # 120 s at the 200 Hz control tick: long enough to drain the buckets
        t_ms = 5 * k
        if k % 97 == 0 or (mode == "synchronous" and k % 701 == 0):
            # Steps, sign changes and full levels, the cases the relay logic branches on. (Demands
            # such as 0.5 or 0.75 make the error integral land exactly on a hysteresis, where
            # float32 and float64 round to different sides: the same algorithm, a tick apart.)
            demands = [
                rng.choice((-1.0, 0.0, 1.0, rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-0.2, 0.2)))
                for _ in range(3)
            ]
        if k % 1500 == 1499:
            lines.append(f"{t_ms} off")
            expected.append(model.force(t_ms / 1000.0, (0, 0, 0)))
            continue
        lines.append(f"{t_ms} {demands[0]!r} {demands[1]!r} {demands[2]!r}")
        expected.append(model.command(t_ms / 1000.0, demands))
    got = _trace(lines)
    assert len(got) == len(expected)
    agree = sum(g == tuple(e) for g, e in zip(got, expected)) / len(got)
    switches = lambda seq: sum(a != b for a, b in zip(seq, seq[1:]))
    assert agree >= 0.995, f"levels agree in {agree:.2%} of the ticks"
    assert abs(switches(got) - switches([tuple(e) for e in expected])) <= max(3, switches(got) // 50)
    if mode == "threshold":
        assert agree == 1.0


def test_the_image_boots_on_an_emulated_atmega2560_with_no_sensor_and_says_so():
    """A smoke test on plain simavr (rov_hil/simboard/ runs it properly, with the sensors)."""
    _require_toolchain("simavr")
    assert _make().returncode == 0
    try:
        out = subprocess.run(
            ["simavr", "-m", "atmega2560", "-f", "16000000", str(FIRMWARE / "build" / "rov.elf")],
            capture_output=True,
            timeout=4,
        )
        text = out.stdout + out.stderr
    except subprocess.TimeoutExpired as exc:  # simavr runs until stopped
        text = (exc.stdout or b"") + (exc.stderr or b"")
    for words in (
        b"ROV board 1.0 ready",
        b"IMU missing: no MPU-9250 at 0x68",
        b"Depth sensor missing: no MS5837 at 0x76",
    ):
        assert words in text, f"{words!r} not in the emulated board's UART output"


def _logic(lines: list[str]) -> list[tuple[float, ...]]:
    out = _make("logic-trace")
    assert out.returncode == 0, out.stderr
    run = subprocess.run(
        [str(FIRMWARE / "build" / "logic-trace")],
        input="\n".join(lines) + "\n",
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 0, run.stderr
    return [tuple(float(v) for v in ln.split()) for ln in run.stdout.splitlines()]


def test_the_firmware_attitude_filter_is_firmware_sims():
    """The C++ filter (float32) follows firmware_sim's ComplementaryAhrs (float64) through a
    tumbling, turning run to within a milliradian."""
    _require_toolchain()
    import math

    from rov_hil.firmware_sim.ahrs import EARTH_FIELD_NED_GAUSS, ComplementaryAhrs

    decl = math.atan2(EARTH_FIELD_NED_GAUSS[1], EARTH_FIELD_NED_GAUSS[0])
    py = ComplementaryAhrs(tau_s=0.5)
    rng = random.Random(4)
    lines = [f"T 0.5 {decl!r}"]
    expected = []
    roll = pitch = yaw = 0.0
    for k in range(1500):  # 30 s at 50 Hz
        t = k * 0.02
        rates = (0.4 * math.sin(0.7 * t), 0.3 * math.cos(0.5 * t), 0.6 * math.sin(0.2 * t))
        roll, pitch, yaw = roll + 0.02 * rates[0], pitch + 0.02 * rates[1], yaw + 0.02 * rates[2]
        cr, sr, cp, sp, cy, sy = (
            math.cos(roll),
            math.sin(roll),
            math.cos(pitch),
            math.sin(pitch),
            math.cos(yaw),
            math.sin(yaw),
        )
        g = 9.80665
        acc = (g * sp + rng.gauss(0, 0.03), -g * sr * cp + rng.gauss(0, 0.03), -g * cr * cp + rng.gauss(0, 0.03))
        mn, me, md = EARTH_FIELD_NED_GAUSS
        x1, y1 = cy * mn + sy * me, -sy * mn + cy * me
        x2, z2 = cp * x1 - sp * md, sp * x1 + cp * md
        mag = (x2, cr * y1 + sr * z2, -sr * y1 + cr * z2)
        gyro = tuple(r + rng.gauss(0, 0.002) for r in rates)
        lines.append("A 0.02 " + " ".join(repr(v) for v in (*acc, *gyro, *mag)))
        expected.append(py.update(0.02, acc, gyro, mag))
    got = _logic(lines)
    assert len(got) == len(expected)
    wrap = lambda a: (a + math.pi) % (2 * math.pi) - math.pi
    worst = max(abs(wrap(g - e)) for gs, es in zip(got, expected) for g, e in zip(gs, es))
    assert worst < 1e-3, f"largest difference {worst:.2e} rad"


@pytest.mark.parametrize(
    ("steer_timed", "trim", "trim_ki", "trim_kp"),
    [(1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), (1.0, 0.3, 0.0, 0.0), (1.0, -0.2, 0.8, 0.0), (1.0, 0.25, 0.3, 1.5)],
    ids=["timed_steering", "pd_steering", "timed_steering_trimmed", "timed_steering_trim_learnt",
         "timed_steering_trim_steers"],
)
def test_the_firmware_mode_laws_are_the_autopilots(steer_timed, trim, trim_ki, trim_kp):
    """STABILIZE, ALT_HOLD and SURFACE of the firmware against rov_hil/control/autopilot.py's
    Autopilot with the same default gains, on the same navigation states and sticks, with
    either steering of the main pair (STEER_TIMED), and the timed one with a fixed or a
    learnt trim (STEER_TRIM, STEER_TRIM_KI), and one that steers by the heading error too
    (STEER_TRIM_KP)."""
    _require_toolchain()
    import math

    from rov_hil.control.autopilot import Autopilot, AutopilotParams, NavState, PilotInput

    params = AutopilotParams(steer_timed=steer_timed, steer_trim=trim, steer_trim_ki=trim_ki, steer_trim_kp=trim_kp)
    py = Autopilot(params)
    rng = random.Random(8)
    modes = {0: "STABILIZE", 2: "ALT_HOLD", 9: "SURFACE"}
    gains = (
        params.depth_kp,
        params.depth_ki,
        params.depth_kd,
        params.depth_boundary_m,
        params.depth_deadzone,
        params.heading_kp,
        params.heading_ki,
        params.heading_kd,
        params.heading_boundary_rad,
        params.heading_deadzone,
        params.surface_depth_m,
        params.steer_timed,
        params.steer_band_rad,
        params.steer_lead_s,
        params.steer_gap_s,
        params.steer_surge_cycle_s,
        params.steer_turn_rad,
        params.pivot_turn_rad,
        params.steer_trim,
        params.steer_trim_ki,
        params.steer_trim_kp,
    )
    lines, expected = ["G " + " ".join(repr(float(v)) for v in gains)], []
    mode = 2
    depth, yaw = 1.0, 0.2
    x = z = r = 0
    for k in range(6000):  # 30 s at the 200 Hz control tick
        t_ms = 5 * k
        if k % 400 == 0:
            mode = rng.choice(list(modes))
        if k % 150 == 0:
            x = rng.choice((0, 0, 300, -500, 1000))
            z = rng.choice((500, 500, 500, 800, 200))
            r = rng.choice((0, 0, 0, 400, -30))
        depth += 0.005 * math.sin(k / 90.0) + rng.gauss(0, 0.001)
        yaw = (yaw + 0.002 * math.cos(k / 70.0) + math.pi) % (2 * math.pi) - math.pi
        rate, yaw_rate = math.cos(k / 90.0), 0.4 * math.cos(k / 70.0)
        lines.append(f"C {mode} {t_ms} {depth!r} {rate!r} {yaw!r} {yaw_rate!r} {x} {z} {r}")
        pilot = PilotInput(
            max(-1.0, min(1.0, x / 1000)), max(-1.0, min(1.0, r / 1000)), max(-1.0, min(1.0, (z - 500) / 500))
        )
        expected.append(py.update(modes[mode], NavState(t_ms / 1000.0, depth, rate, yaw, yaw_rate), pilot))
    got = _logic(lines)
    assert len(got) == len(expected)
    close = sum(all(abs(g - e) <= 1e-3 for g, e in zip(gs, es)) for gs, es in zip(got, expected))
    # float32 against float64: only a demand right at a deadzone edge may fall the other way.
    assert close / len(got) >= 0.999, f"{len(got) - close} of {len(got)} ticks differ"


def test_the_firmware_manual_mode_is_the_laws():
    """MANUAL of the firmware against rov_hil/law/autopilot.py's manual_demands (what
    firmware_sim flies in MANUAL) on sticks inside, at and beyond MANUAL_CONTROL's range."""
    _require_toolchain()
    from rov_hil.law.autopilot import manual_demands

    rng = random.Random(19)
    edges = (-32768, -1500, -1000, -999, -1, 0, 1, 499, 500, 501, 999, 1000, 1001, 32767)
    sticks = [(x, z, r) for x in edges for z in edges[::3] for r in edges[::2]]
    sticks += [(rng.randint(-1200, 1200), rng.randint(-200, 1200), rng.randint(-1200, 1200)) for _ in range(2000)]
    got = _logic([f"M {x} {z} {r}" for x, z, r in sticks])
    assert len(got) == len(sticks)
    for (x, z, r), g in zip(sticks, got):
        assert g == pytest.approx(manual_demands(x, r, z), abs=1e-6), (x, z, r)


def test_the_firmware_refuses_switch_ons_its_relay_budget_cannot_pay_for_as_the_model_does():
    """A pilot flapping a thruster every 60 ms for a minute: both banks make the same
    switches and refuse the same switch-ons once the budget's bucket is empty."""
    _require_toolchain()
    from rov_hil.model import load_vehicle

    assert _make("relay-trace").returncode == 0
    model = RelayBank(
        3,
        min_dwell_s=0.05,
        mode="threshold",
        on_threshold=0.5,
        off_threshold=0.25,
        cycle_s=1.2,
        budget=load_vehicle().relay_budget,
    )
    lines, expected = ["1 0.05 0.5 0.25 1.2 1"], []
    for k in range(12000):
        t_ms = 5 * k
        d = 1.0 if (k // 12) % 2 == 0 else 0.0
        demands = (d, -d, 0.3)
        lines.append(f"{t_ms} {demands[0]!r} {demands[1]!r} {demands[2]!r}")
        expected.append(model.command(t_ms / 1000.0, demands))
    got = _trace(lines)
    assert model.refused_count > 100, "the flapping should empty the bucket"
    assert got == [tuple(e) for e in expected]


def _firmware_table() -> dict[str, tuple[float, float, float, bool, bool, int]]:
    """The firmware's parameter table as the build generates it (build/gen/params_table.h):
    name -> (default, lo, hi, whole numbers only, read-only, MAV_PARAM_TYPE)."""
    made = _make("params")
    assert made.returncode == 0, made.stdout + made.stderr
    text = (FIRMWARE / "build" / "gen" / "params_table.h").read_text()
    rows = re.findall(r'\{"([A-Z0-9_]+)", ([-0-9.e+f]+), ([-0-9.e+f]+), ([-0-9.e+f]+), (\d+), ([A-Z_0-9| ]+)\}', text)
    num = lambda v: float(v.rstrip("f"))
    return {n: (num(d), num(lo), num(hi), "PF_INT" in f, "PF_RO" in f, int(t)) for n, d, lo, hi, t, f in rows}


def test_the_firmware_parameters_have_firmware_sims_names_defaults_and_ranges():
    """Every parameter both firmwares have: the same default, range, whole-number rule and
    read-only flag (the board's EEPROM table against firmware_sim's, HIL flavour: the board
    has no simulated plant)."""
    from rov_hil.core.parameters import load_table
    from rov_hil.firmware_sim.board_params import param_specs
    from rov_hil.model import load_vehicle

    board = _firmware_table()
    assert len(board) >= 40, "the table was not found in params.cpp"
    sim = {s.name: s for s in param_specs(load_vehicle(), 1.0, True)}
    # The board's own, and firmware_sim's that need a position source or a simulated plant:
    # as the one table's `on` lists say (HIL flavour), and each generated table follows them.
    table = load_table()
    board_only = {r.name for r in table.on("board")} - {r.name for r in table.on("hil")}
    sim_only = {r.name for r in table.on("hil")} - {r.name for r in table.on("board")}
    assert board_only and sim_only  # the flavours differ (no sets that pass by being empty)
    assert set(board) - set(sim) == board_only, (
        f"board parameters firmware_sim lacks: {set(board) - set(sim) - board_only}; "
        f"board-only parameters firmware_sim has: {board_only - (set(board) - set(sim))}"
    )
    assert set(sim) - set(board) == sim_only, (
        f"firmware_sim parameters the board lacks: {set(sim) - set(board) - sim_only}; "
        f"firmware_sim-only parameters the board has: {sim_only - (set(sim) - set(board))}"
    )
    for name in set(board) & set(sim):
        default, lo, hi, whole, read_only, mav_type = board[name]
        spec = sim[name]
        assert mav_type == spec.mav_type, f"{name}: MAV_PARAM_TYPE {mav_type} on the board, {spec.mav_type} on the sim"
        assert read_only == spec.read_only, (
            f"{name}: read-only {read_only} on the board, {spec.read_only} in firmware_sim"
        )
        if read_only:
            continue
        assert (default, lo, hi) == pytest.approx((spec.default, spec.lo, spec.hi), rel=1e-6), (
            f"{name}: board {default:g} in {lo:g}..{hi:g}, firmware_sim {spec.default:g} in {spec.lo:g}..{spec.hi:g}"
        )
        assert whole == spec.integer, f"{name}: whole numbers only on one side"
