"""Build the firmware image and the emulator when they are stale (make is idempotent).

    ensure_built() -> Images(elf=firmware/build/rov.elf, simboard=simboard/build/simboard)

Both makes run under one file lock, so two test processes never build at once. A failure
is one line naming what failed and make's last line of output; a missing toolchain says
which Debian packages to install.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from rov_hil.errors import UserError


def find_root() -> Path:
    """The checkout that holds firmware/ and simboard/src: the folder above rov_hil/ in a source
    tree or an editable install, else $ROV_HIL_ROOT, else the current directory."""
    source_tree = Path(__file__).resolve().parents[2]
    for cand in (source_tree, Path(os.environ.get("ROV_HIL_ROOT", "")), Path.cwd()):
        if (cand / "simboard" / "src" / "simboard.c").exists():
            return cand
    return source_tree


ROOT = find_root()
FIRMWARE_DIR = ROOT / "firmware"
SIMBOARD_DIR = ROOT / "simboard"
FIRMWARE_ELF = FIRMWARE_DIR / "build" / "rov.elf"
SIMBOARD_BIN = SIMBOARD_DIR / "build" / "simboard"
PROBE_ELF = SIMBOARD_DIR / "build" / "probe.elf"
DEBIAN_PACKAGES = "gcc-avr avr-libc simavr libsimavr-dev libelf-dev"


@dataclass(frozen=True)
class Images:
    elf: Path
    simboard: Path


def missing_tools() -> list[str]:
    """Programs the build needs that are not on PATH (empty when all are there)."""
    need = ["make", "gcc", "avr-gcc"]
    missing = [t for t in need if shutil.which(t) is None]
    if not Path("/usr/include/simavr/sim_avr.h").exists():
        missing.append("libsimavr-dev (/usr/include/simavr)")
    return missing


def _make(directory: Path, what: str) -> None:
    try:
        out = subprocess.run(["make", "-C", str(directory)], capture_output=True, text=True, timeout=600)
    except FileNotFoundError:
        raise UserError(
            f"cannot build {what}: make is not installed (apt-get install make {DEBIAN_PACKAGES})"
        ) from None
    except subprocess.TimeoutExpired:
        raise UserError(f"building {what} took more than 10 minutes") from None
    if out.returncode != 0:
        lines = [ln for ln in (out.stderr + out.stdout).splitlines() if ln.strip()]
        last = lines[-1] if lines else "no output"
        hint = f" (needs {DEBIAN_PACKAGES})" if missing_tools() else ""
        raise UserError(f"building {what} failed: {last}{hint}")


_BUILT: set[bool] = set()  # what this process has built already (firmware True / emulator only False)


def ensure_built(*, firmware: bool = True, again: bool = False) -> Images:
    """make -C firmware and make -C simboard, under a lock; the paths of the results.
    Once per process (a test session starts many boards): again=True makes again."""
    if not again and (firmware in _BUILT or (not firmware and True in _BUILT)):
        return Images(FIRMWARE_ELF, SIMBOARD_BIN)
    if not (SIMBOARD_DIR / "src" / "simboard.c").exists():
        raise UserError(
            "the emulated board builds from the repository's sources: run from the checkout or set ROV_HIL_ROOT to it"
        )
    missing = missing_tools()
    if missing:
        raise UserError(
            f"cannot build the emulated board: missing {', '.join(missing)} (apt-get install {DEBIAN_PACKAGES})"
        )
    lock_path = SIMBOARD_DIR / ".build.lock"
    fd = os.open(lock_path, os.O_CREAT | os.O_RDWR, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        _make(SIMBOARD_DIR, "the emulated board (simboard)")
        if firmware:
            if not (FIRMWARE_DIR / "Makefile").exists():
                raise UserError(f"no firmware to build: {FIRMWARE_DIR / 'Makefile'} is missing")
            _make(FIRMWARE_DIR, "the firmware")
    finally:
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)
    if firmware and not FIRMWARE_ELF.exists():
        raise UserError(f"the firmware build made no {FIRMWARE_ELF}")
    _BUILT.add(firmware)
    return Images(FIRMWARE_ELF, SIMBOARD_BIN)
