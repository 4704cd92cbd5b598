"""The board's relay operation counters, kept across power cycles in a small state file.

The real board keeps them in EEPROM; the emulated firmware keeps them in a JSON file (by
default ~/.local/state/rov-hil/relay_ops.json, or $XDG_STATE_HOME/rov-hil/relay_ops.json;
`python -m rov_hil.firmware_sim --state PATH` chooses another, `--state none` keeps nothing). The
counts are exposed as read-only parameters RLY_OPS_P_EN, RLY_OPS_P_REV, RLY_OPS_S_EN,
RLY_OPS_S_REV, RLY_OPS_V_EN, RLY_OPS_V_REV (rov_hil.core.wear names them), which the console
reads. The file is written atomically (a temporary file renamed over it) so a crash or a
kill mid-write never loses the old total.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

from rov_hil.core.wear import RELAY_NAMES

STATE_VERSION = 1


def default_state_path() -> Path:
    base = os.environ.get("XDG_STATE_HOME") or os.path.join(os.path.expanduser("~"), ".local", "state")
    return Path(base) / "rov-hil" / "relay_ops.json"


class RelayOpsStateError(ValueError):
    """A state file that cannot be used; the message is one line naming the file."""


class RelayOpsStore:
    """Lifetime operations per physical relay: loaded at boot, saved while running and at exit."""

    def __init__(self, path: str | Path | None) -> None:
        self.path = Path(path) if path is not None else None
        self.base = dict.fromkeys(RELAY_NAMES, 0)  # what earlier power cycles counted
        if self.path is not None and self.path.exists():
            self.base = self._load(self.path)
        self._saved_session = dict.fromkeys(RELAY_NAMES, 0)  # this run's counts at the last save

    @staticmethod
    def _load(path: Path) -> dict[str, int]:
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise RelayOpsStateError(f"{path}: cannot read relay state file ({exc.strerror})") from None
        except json.JSONDecodeError:
            raise RelayOpsStateError(f"{path}: not a relay state file (invalid JSON); move it away to start "
                                     "the counts afresh") from None
        ops = data.get("relay_ops") if isinstance(data, dict) else None
        if not isinstance(ops, dict):
            raise RelayOpsStateError(f"{path}: not a relay state file (no 'relay_ops' table)")
        out = dict.fromkeys(RELAY_NAMES, 0)
        for name in RELAY_NAMES:
            v = ops.get(name, 0)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise RelayOpsStateError(f"{path}: relay_ops.{name} must be a count >= 0, got {v!r}")
            out[name] = int(v)
        return out

    def totals(self, session: dict[str, int]) -> dict[str, int]:
        """Lifetime counts: what the file held at boot (and at the last save) plus this run's since."""
        return {n: self.base[n] + int(session.get(n, 0)) - self._saved_session[n] for n in RELAY_NAMES}

    def save(self, session: dict[str, int]) -> None:
        """Add this run's new operations to the file; never raises (a full disk must not stop the board).

        Under an exclusive lock the file is read again and only the operations since the
        last save are added, so two emulated boards sharing a state file both count, and a
        crash between saves loses at most the last interval.
        """
        if self.path is None:
            return
        delta = {n: int(session.get(n, 0)) - self._saved_session[n] for n in RELAY_NAMES}
        if not any(delta.values()):
            return
        tmp = None
        try:
            import fcntl

            self.path.parent.mkdir(parents=True, exist_ok=True)
            with open(self.path.with_name(self.path.name + ".lock"), "a") as lock:
                fcntl.flock(lock, fcntl.LOCK_EX)
                try:
                    current = self._load(self.path) if self.path.exists() else dict.fromkeys(RELAY_NAMES, 0)
                except RelayOpsStateError:
                    return  # someone broke the file while we ran: leave it for the next boot to report
                totals = {n: current[n] + delta[n] for n in RELAY_NAMES}
                fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=".relay_ops.")
                with os.fdopen(fd, "w", encoding="utf-8") as f:
                    json.dump({"version": STATE_VERSION, "relay_ops": totals}, f)
                os.replace(tmp, self.path)
                tmp = None
            self.base = totals
            self._saved_session = {n: int(session.get(n, 0)) for n in RELAY_NAMES}
        except OSError:
            pass
        finally:
            if tmp is not None:
                try:
                    os.unlink(tmp)
                except OSError:
                    pass


__all__ = ["RelayOpsStateError", "RelayOpsStore", "default_state_path"]
