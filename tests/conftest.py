"""Shared fixtures: the packaged vehicle, and variants of it for physics checks."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import pytest

from rov_hil.model import Vehicle, load_vehicle

# Rerun's CLI must never phone home from a test run.
os.environ.setdefault("RERUN_ANALYTICS", "0")
# The emulated firmware keeps lifetime relay counts in $XDG_STATE_HOME: a test run keeps its
# own, never the user's.
os.environ["XDG_STATE_HOME"] = __import__("tempfile").mkdtemp(prefix="rov-hil-test-state-")


@pytest.fixture(scope="session")
def vehicle() -> Vehicle:
    return load_vehicle()


@pytest.fixture(scope="session")
def undamped(vehicle: Vehicle) -> Vehicle:
    return dataclasses.replace(vehicle, damping_linear=(0.0,) * 6, damping_quadratic=(0.0,) * 6)


TARGETS = ["firmware_sim", "board"]


def _target(kind: str):
    from rov_hil.simboard.testing import Target, require_toolchain

    t = Target(kind)
    if t.is_board:
        require_toolchain()
    return t


@pytest.fixture(params=TARGETS)
def target(request):
    """The vehicle a contract test runs against: "firmware_sim" (the emulated firmware in
    Python) or "board" (the compiled firmware image on simboard, the emulated ATmega2560).

        with target.link(speed=SPEED) as (vehicle, link): ...   # time with vehicle.speed

    The board runs in real time (rov_hil.simboard.testing.BOARD_SPEED) whatever speed is asked.
    A test that pairs the target with other parameters names it in its own parametrize
    (indirect=["target"]) to leave out combinations the board need not run twice."""
    return _target(request.param)


@pytest.fixture(scope="module", params=TARGETS)
def module_target(request):
    """The same two targets, once per module: for a module-scoped fixture that keeps one
    vehicle running for all of a suite's tests (a vehicle starts in seconds; the board in
    real time)."""
    return _target(request.param)


# MAVProxy as users install it, less its map and plotting extras (VTK, OpenCV, matplotlib: over
# a gigabyte that the headless console never imports). It runs on this venv's pymavlink and
# pyserial, which are the versions it requires.
MAVPROXY_VERSION = "1.8.75"


@pytest.fixture(scope="session")
def mavproxy() -> str:
    """The path of a runnable mavproxy.py: $MAVPROXY if set, otherwise MAVProxy from PyPI
    installed once into this venv (`pip install --no-deps --target`) behind a small launcher."""
    if os.environ.get("MAVPROXY"):
        return os.environ["MAVPROXY"]
    home = Path(sys.prefix) / f"mavproxy-{MAVPROXY_VERSION}"
    launcher = home / "mavproxy"
    if not launcher.exists():
        proc = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(home),
                               f"MAVProxy=={MAVPROXY_VERSION}"], capture_output=True, text=True, timeout=600)
        if proc.returncode != 0:
            why = f"MAVProxy {MAVPROXY_VERSION} did not install: {proc.stderr.strip().splitlines()[-1:]}"
            if os.environ.get("CI"):
                pytest.fail(why)
            pytest.skip(why)
        launcher.write_text(f"#!/bin/sh\nPYTHONPATH={home} exec {sys.executable} {home}/bin/mavproxy.py \"$@\"\n")
        launcher.chmod(0o755)
    return str(launcher)

