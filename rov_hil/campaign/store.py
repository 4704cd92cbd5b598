"""A campaign's folder: one record per finished task, written the moment it arrives.

DIR/.campaign/manifest.json says what campaign the folder holds (its kind and a fingerprint
of its inputs), DIR/.campaign/done/ID.json one finished task each (written to a temporary
name and renamed, so a crash leaves either the whole record or none). `--resume` reads them
back and skips the tasks that succeeded; failed ones are tried again.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

from rov_hil.errors import UserError

STATE_DIR = ".campaign"


def fingerprint(obj: Any) -> str:
    """A short stable hash of a campaign's inputs (what makes two runs the same campaign)."""
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


def write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


class CampaignStore:
    """The records of one campaign folder; see the module doc for the layout."""

    def __init__(self, out: str | Path, kind: str, inputs: Any, *, resume: bool) -> None:
        self.out = Path(out)
        self.state = self.out / STATE_DIR
        self.done_dir = self.state / "done"
        self.kind = kind
        self.fingerprint = fingerprint(inputs)
        manifest = self.state / "manifest.json"
        if manifest.exists() and not any(self.done_dir.glob("*.json")):
            manifest.unlink()  # a campaign that never finished a task (e.g. no scheduler): nothing to keep
        if manifest.exists():
            try:
                have = json.loads(manifest.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                raise UserError(f"{manifest}: damaged campaign manifest; choose another --out") from None
            if not resume:
                raise UserError(
                    f"{self.out} already holds a campaign: --resume to continue it, or choose another --out"
                )
            if have.get("kind") != kind or have.get("fingerprint") != self.fingerprint:
                raise UserError(
                    f"{self.out} holds a different campaign ({have.get('kind')}, other inputs): "
                    "--resume continues only the same one"
                )
        elif resume and self.out.exists() and any(self.out.iterdir()):
            raise UserError(f"{self.out}: nothing to resume here (no {STATE_DIR}/manifest.json)")
        self.done_dir.mkdir(parents=True, exist_ok=True)
        if not manifest.exists():
            write_atomic(manifest, json.dumps({"kind": kind, "fingerprint": self.fingerprint}, indent=1))

    def _path(self, task_id: str) -> Path:
        return self.done_dir / f"{task_id}.json"

    def write(self, task_id: str, record: dict) -> None:
        """Record one finished task (success or failure), replacing an earlier attempt."""
        write_atomic(self._path(task_id), json.dumps(record, default=_jsonable))

    def records(self) -> dict[str, dict]:
        """Every task recorded so far, by id."""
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


__all__ = ["STATE_DIR", "CampaignStore", "fingerprint", "write_atomic"]
