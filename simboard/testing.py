"""Helpers for tests that run the emulated board.

A missing toolchain (gcc-avr, simavr) skips those tests on a developer's machine with the
reason, but fails them in CI (the CI environment variable set), where .ci/run installs
the Debian packages: CI must never go green by skipping the real image.
"""

from __future__ import annotations

import os

from simboard.build import DEBIAN_PACKAGES, missing_tools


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
