"""Shared fixtures: the packaged vehicle, and variants of it for physics checks."""

from __future__ import annotations

import dataclasses
import os

import pytest

from hil.model import Vehicle, load_vehicle

# Rerun's CLI must never phone home from a test run.
os.environ.setdefault("RERUN_ANALYTICS", "0")


@pytest.fixture(scope="session")
def vehicle() -> Vehicle:
    return load_vehicle()


@pytest.fixture(scope="session")
def undamped(vehicle: Vehicle) -> Vehicle:
    return dataclasses.replace(vehicle, damping_linear=(0.0,) * 6, damping_quadratic=(0.0,) * 6)
