"""Helpers for tests that run the emulated board.

A missing toolchain (gcc-avr, simavr) skips those tests on a developer's machine with the
reason, but fails them in CI (the CI environment variable set), where .ci/run installs
the Debian packages: CI must never go green by skipping the real image.
"""

from __future__ import annotations

import os

from rov_hil.simboard.build import DEBIAN_PACKAGES, missing_tools


def in_ci() -> bool:
    return bool(os.environ.get("CI"))


def require_toolchain() -> None:
    """pytest.skip (outside CI) or pytest.fail (in CI) when the board cannot be built."""
    import pytest

    missing = missing_tools()
    if not missing:
        return
    reason = f"the emulated board needs {', '.join(missing)} (apt-get install {DEBIAN_PACKAGES})"
    if in_ci():
        pytest.fail(f"CI without the AVR toolchain: {reason}")
    pytest.skip(reason)


BOARD_SPEED = 1.0  # the board runs in real time: simavr cannot keep up with firmware_sim's 5-20x


class Target:
    """One kind of vehicle the contract tests run against: "firmware_sim" (the Python
    emulation) or "board" (the compiled firmware on simboard).

        with target.link(speed=5) as (vehicle, link): ...   # vehicle.speed: the speed it runs at

    The board always runs at BOARD_SPEED, whatever speed is asked: a test times itself
    with vehicle.speed. Options as rov_hil.link.pty_pair.sim_link's; for the board, signing_key_text
    boots it with that key in EEPROM (as after a SETUP_SIGNING), params are set over the
    link before the test starts (a board whose EEPROM holds them), hil_sensors=True feeds it
    nothing but what the HIL bridge sends."""

    def __init__(self, kind: str) -> None:
        if kind not in ("firmware_sim", "board"):
            raise ValueError(kind)
        self.kind = kind

    @property
    def is_board(self) -> bool:
        return self.kind == "board"

    def __repr__(self) -> str:
        return self.kind

    def vehicle(self, *, speed: float = 1.0, baud: int = 115200):
        """The vehicle alone on its pty (no link): a context manager with .path and .speed."""
        if not self.is_board:
            from rov_hil.link.pty_pair import SimVehicle

            return SimVehicle(speed=speed, baud=baud)
        from rov_hil.simboard.board import SimBoard

        return SimBoard(speed=BOARD_SPEED, baud=baud)

    def link(self, *, speed: float = 1.0, **options):
        if not self.is_board:
            from rov_hil.link.pty_pair import sim_link

            return sim_link(speed=speed, **options)
        return _board_link(**options)


def _board_link(
    *,
    params: dict[str, float] | None = None,
    signing_key_text: str | None = None,
    hil_sensors: bool = False,
    no_noise: bool = False,
    baud: int | None = None,
    seed: int = 0,
    **link_options,
):
    import contextlib

    from rov_hil.link.frame_codec import signing_key_from_text
    from rov_hil.simboard.board import board_link

    if baud not in (None, 115200):
        raise ValueError("the board's UART speed is the firmware's (115200); a test of another baud is firmware_sim's")

    @contextlib.contextmanager
    def _cm():
        key = signing_key_from_text(signing_key_text) if signing_key_text is not None else None
        with board_link(
            speed=BOARD_SPEED,
            board_key=key,
            sensors="hil" if hil_sensors else "model",
            no_noise=no_noise,
            seed=seed,
            **link_options,
        ) as (board, link):
            for name, value in (params or {}).items():
                echo = link.param_set(name, float(value))
                assert echo.value == float(value), f"board refused boot parameter {name}={value}"
            yield board, link

    return _cm()
