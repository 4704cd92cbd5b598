"""A campaign's folder: one record per finished task, written the moment it arrives.

DIR/.campaign/manifest.json says what campaign the folder holds (its kind and a fingerprint
of its inputs), DIR/.campaign/done/ID.json one finished task each (written whole or not at
all, rov_hil.files.write_atomic). `--resume` reads them back and skips the tasks that
succeeded; failed ones are tried again; `--force` starts the campaign anew (its earlier
records are dropped when the new one records its first task).

Making a store checks and reads; it creates nothing. open() makes the folder and the
manifest, once the campaign can start (its cluster answers); close(ok=False) removes what
open() made when no task finished, so a campaign refused or failed before its first result
leaves nothing behind. A finished task's record is data: it stays, for --resume.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import shutil
from pathlib import Path
from typing import Any

from rov_hil.errors import UserError
from rov_hil.files import write_atomic

STATE_DIR = ".campaign"


def fingerprint(obj: Any) -> str:
    """A short stable hash of a campaign's inputs (what makes two runs the same campaign)."""
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


class CampaignStore:
    """The records of one campaign folder; see the module doc for the layout."""

    def __init__(self, out: str | Path, kind: str, inputs: Any, *, resume: bool, force: bool = False) -> None:
        self.out = Path(out)
        self.state = self.out / STATE_DIR
        self.done_dir = self.state / "done"
        self.manifest = self.state / "manifest.json"
        self.kind = kind
        self.fingerprint = fingerprint(inputs)
        self._made: list[Path] = []  # what open() created, newest last
        self._wrote = False
        # A manifest without a finished task (a campaign stopped before its first result) holds nothing.
        earlier = self.manifest.exists() and any(self.done_dir.glob("*.json"))
        self.replacing = earlier and force
        if earlier and not force:
            try:
                have = json.loads(self.manifest.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                raise UserError(f"{self.manifest}: damaged campaign manifest; --force to start anew, or choose "
                                "another --out") from None
            if not resume:
                raise UserError(f"{self.out} already holds a campaign: --resume to continue it, --force to start "
                                "it anew, or choose another --out")
            if have.get("kind") != kind or have.get("fingerprint") != self.fingerprint:
                raise UserError(
                    f"{self.out} holds a different campaign ({have.get('kind')}, other inputs): "
                    "--resume continues only the same one"
                )
        elif resume and not earlier:
            raise UserError(f"{self.out}: nothing to resume here (no campaign with a finished task)")

    def open(self, *subfolders: str) -> None:
        """Make the folder, its state, the campaign's own subfolders and (for a new campaign)
        the manifest."""
        for folder in (self.out, self.state, self.done_dir, *(self.out / name for name in subfolders)):
            if not folder.exists():
                folder.mkdir()
                self._made.append(folder)
        if not self.manifest.exists() and not self.replacing:
            self._write_manifest()
            self._made.append(self.manifest)

    def _write_manifest(self) -> None:
        write_atomic(self.manifest, json.dumps({"kind": self.kind, "fingerprint": self.fingerprint}, indent=1))

    def close(self, *, ok: bool) -> None:
        """After the run: when it failed before any task finished, remove what open() made."""
        if ok or self._wrote:
            return
        for made in reversed(self._made):
            with contextlib.suppress(OSError):
                if made.is_dir():
                    shutil.rmtree(made)
                else:
                    made.unlink()
        self._made = []

    def _path(self, task_id: str) -> Path:
        return self.done_dir / f"{task_id}.json"

    def write(self, task_id: str, record: dict) -> None:
        """Record one finished task (success or failure), replacing an earlier attempt. The
        first record of a campaign started anew (--force) drops the earlier campaign's."""
        if self.replacing and not self._wrote:
            for old in self.done_dir.glob("*.json"):
                old.unlink()
            self._write_manifest()
        write_atomic(self._path(task_id), json.dumps(record, default=_jsonable))
        self._wrote = True

    def records(self) -> dict[str, dict]:
        """Every task recorded so far, by id (none of an earlier campaign being replaced)."""
        if self.replacing and not self._wrote:
            return {}
        out = {}
        for p in sorted(self.done_dir.glob("*.json")):
            try:
                out[p.stem] = json.loads(p.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                continue  # a damaged record is a task to do again
        return out

    def succeeded(self) -> set[str]:
        return {k for k, r in self.records().items() if r.get("ok")}


def _jsonable(v):
    try:
        import numpy as np

        if isinstance(v, np.generic):
            return v.item()
        if isinstance(v, np.ndarray):
            return v.tolist()
    except ImportError:  # pragma: no cover
        pass
    return str(v)


__all__ = ["STATE_DIR", "CampaignStore", "fingerprint"]
