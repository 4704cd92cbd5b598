"""The tune's journal: every finished flight, one JSON line each, written as it arrives.

A stopped tune resumes from it (`--resume`): the search is deterministic for its settings
(the draws and CMA-ES's seed), so it asks for the same candidates again, and every flight
the journal holds is taken from it instead of flown. The first line holds the settings; a
journal written with other settings is refused (its flights were other flights).
"""

from __future__ import annotations

import json
from pathlib import Path

from rov_hil.errors import UserError
from rov_hil.tune.flights import FlightResult

VERSION = 1


class Journal:
    """`Journal.create(path, settings)` or `Journal.resume(path, settings)`; get/put flights."""

    def __init__(self, path: Path, settings: dict, flights: dict[str, FlightResult]) -> None:
        self.path = path
        self.settings = settings
        self.flights = flights
        self.reused = 0

    @classmethod
    def create(cls, path: str | Path, settings: dict) -> Journal:
        p = Path(path)
        with open(p, "w", encoding="utf-8") as fh:
            fh.write(json.dumps({"hil_tune_journal": VERSION, "settings": settings}) + "\n")
        return cls(p, settings, {})

    @classmethod
    def resume(cls, path: str | Path, settings: dict) -> Journal:
        p = Path(path)
        if not p.exists():
            raise UserError(f"--resume: no journal {p} (a tune with these --out writes it as it goes)")
        try:
            lines = p.read_text(encoding="utf-8").splitlines()
            head = json.loads(lines[0]) if lines else {}
        except (UnicodeDecodeError, json.JSONDecodeError):
            raise UserError(f"--resume: {p} is not a tune journal") from None
        if not isinstance(head, dict) or head.get("hil_tune_journal") != VERSION:
            raise UserError(f"--resume: {p} is not a tune journal of this version")
        old = head.get("settings", {})
        if old != settings:
            differ = sorted(k for k in set(old) | set(settings) if old.get(k) != settings.get(k))
            raise UserError(f"--resume: {p} was written with other settings ({', '.join(differ)}); "
                            "resume with the same command, or start anew with --force")
        flights: dict[str, FlightResult] = {}
        for number, line in enumerate(lines[1:], start=2):
            try:
                row = json.loads(line)
                flights[row["key"]] = FlightResult(**row["result"])
            except (json.JSONDecodeError, KeyError, TypeError):
                if number == len(lines):
                    break  # the line being written when the tune stopped
                raise UserError(f"--resume: {p}:{number} is not a journal line") from None
        return cls(p, settings, flights)

    def get(self, key: str) -> FlightResult | None:
        found = self.flights.get(key)
        if found is not None:
            self.reused += 1
        return found

    def put(self, key: str, result: FlightResult) -> None:
        self.flights[key] = result
        with open(self.path, "a", encoding="utf-8") as fh:
            fh.write(json.dumps({"key": key, "result": result.as_json()}) + "\n")
