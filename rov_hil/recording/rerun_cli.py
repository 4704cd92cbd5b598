"""The bundled `rerun` CLI and Rerun's usage analytics, for every module that records.

Kept apart from the recorders (recorder.py, diagnosis.py) so both use
one rule for finding the binary; this module makes no Rerun SDK call.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

_analytics_checked = False


def rerun_cli() -> str | None:
    """The bundled `rerun` CLI: beside sys.executable, else rerun_cli's, else on PATH."""
    beside = Path(sys.executable).with_name("rerun")
    if beside.exists():
        return str(beside)
    try:
        import rerun_cli as _package  # the package that ships the binary

        bundled = Path(_package.__file__).with_name("rerun")
        if bundled.exists():
            return str(bundled)
    except ImportError:
        pass
    return shutil.which("rerun")


def disable_analytics() -> bool:
    """Turn Rerun's usage analytics off (the SDK and the viewer read the same config);
    idempotent, once per process. False when the CLI is not found."""
    global _analytics_checked
    if _analytics_checked:
        return True
    cli = rerun_cli()
    if cli is None:
        return False
    try:
        subprocess.run([cli, "analytics", "disable"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                       timeout=20, check=False, env={**os.environ, "RERUN_ANALYTICS": "0"})
    except (OSError, subprocess.SubprocessError):
        return False
    _analytics_checked = True
    return True
