"""One vehicle's relay bank: the law of rov_hil.law.relays behind the interface the Simulator,
firmware_sim and the tests use (modes by name, levels as tuples, operations per relay).

The bank's state is one record of the law's bank array (a batch of one); every decision is
the law's. Nothing here can produce a fourth level.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np

from rov_hil.core.wear import RELAY_NAMES, THRUSTER_LETTERS, RelayBudget, WearReport
from rov_hil.law import relays as law
from rov_hil.law.relays import BUCKET_S, MODULATION_SHARE, to_us  # noqa: F401 (part of this module's interface)

RelayMode = Literal["proportional", "threshold", "synchronous"]
RELAY_MODES = ("proportional", "threshold", "synchronous")
LEVELS = (-1, 0, 1)


def cycle_for_budget(budget: RelayBudget, min_dwell_s: float, mode: RelayMode = "synchronous") -> float:
    """Time-proportioning cycle that keeps a steady partial demand within the budget."""
    return law.cycle_for_budget(budget.enable_per_min, min_dwell_s)


def _mode(mode: str) -> int:
    if mode not in RELAY_MODES:
        raise ValueError(f"relay mode must be one of {', '.join(RELAY_MODES)}, got {mode!r}")
    return law.MODE_NAMES.index(mode)


def configure(banks: np.ndarray, j: int, *, mode: RelayMode, min_dwell_s: float, switch_delay_s: float,
              on_threshold: float = 0.5, off_threshold: float = 0.25, cycle_s: float | None = None,
              budget: RelayBudget | None = None, min_pulse_s: float | None = None) -> None:
    """Set up bank j of an array of the law's banks (rov_hil.law.relays.new_banks), buckets full.

    Without a cycle, the budget chooses it (cycle_for_budget), or with no budget it is four
    minimum dwells (the shortest pulse at demands near 0 or 1 is then one dwell)."""
    if not 0 <= off_threshold <= on_threshold <= 1:
        raise ValueError("relay thresholds need 0 <= off <= on <= 1")
    if cycle_s is None:
        cycle_s = cycle_for_budget(budget, min_dwell_s) if budget is not None else 4.0 * max(min_dwell_s, 1e-3)
    if not cycle_s > 0:
        raise ValueError("relay cycle must be positive")
    b = banks[j]
    b["mode"] = _mode(mode)
    b["min_dwell_s"], b["switch_delay_s"], b["cycle_s"] = min_dwell_s, switch_delay_s, cycle_s
    b["on_threshold"], b["off_threshold"] = on_threshold, off_threshold
    b["min_pulse_s"] = np.nan if min_pulse_s is None else min_pulse_s
    b["has_budget"] = budget is not None
    if budget is not None:
        b["wear_priority"] = budget.priority == "wear"
        b["en_rate_per_s"] = budget.allowed_per_min("P_EN") / 60.0
        b["rev_rate_per_s"] = budget.allowed_per_min("P_REV") / 60.0
        b["en_capacity"] = budget.allowed_per_min("P_EN") / 60.0 * BUCKET_S
        b["rev_capacity"] = budget.allowed_per_min("P_REV") / 60.0 * BUCKET_S
    else:
        b["en_capacity"] = b["rev_capacity"] = math.inf
    b["en_tokens"], b["rev_tokens"] = b["en_capacity"], b["rev_capacity"]  # the buckets start full


def vertical_channels(banks: np.ndarray, j: int, vehicle) -> None:
    """Vertical thrusters keep the sigma-delta at 4 x min dwell: a depth law asks for rare,
    small pushes, which a short cycle gives as short pulses (a long one would overshoot and
    chatter); the main pair shares the budget's long synchronous cycle."""
    for i, unit in enumerate(vehicle.thrusters):
        if abs(unit.direction[2]) > 0.5:
            banks[j]["ch_mode"][i] = law.PROPORTIONAL
            banks[j]["ch_cycle_s"][i] = 4.0 * max(vehicle.min_dwell_s, 1e-3)


class RelayBank:
    """Turns continuous demands into relay levels, with dwell time, contact delay and budget."""

    def __init__(
        self,
        n: int = 3,
        *,
        min_dwell_s: float = 0.05,
        switch_delay_s: float = 0.01,
        mode: RelayMode = "proportional",
        on_threshold: float = 0.5,
        off_threshold: float = 0.25,
        cycle_s: float | None = None,
        budget: RelayBudget | None = None,
        min_pulse_s: float | None = None,
    ) -> None:
        self.budget = budget
        self.banks = law.new_banks(1, n)  # the law's state: a batch of one
        configure(self.banks, 0, mode=mode, min_dwell_s=min_dwell_s, switch_delay_s=switch_delay_s,
                  on_threshold=on_threshold, off_threshold=off_threshold, cycle_s=cycle_s, budget=budget,
                  min_pulse_s=min_pulse_s)
        # Views of the record's fields, for reading without a copy.
        self._v = {name: self.banks[name][0][:n] for name in ("level", "contact", "switches", "en_ops", "rev_ops",
                                                          "refused", "pending", "pending_us", "pending_level",
                                                          "ch_mode", "ch_cycle_s", "last_switch_s")}
        self._in = np.zeros((1, n))
        self._levels_in = np.zeros((1, n), dtype=np.int64)

    # -- configuration (the firmware's parameters) --------------------------------------------

    @property
    def mode(self) -> RelayMode:
        return law.MODE_NAMES[int(self.banks["mode"][0])]

    @mode.setter
    def mode(self, value: RelayMode) -> None:
        self.banks["mode"][0] = _mode(value)

    def _field(name: str, doc: str):
        def get(self) -> float:
            return float(self.banks[name][0])

        def put(self, value: float) -> None:
            self.banks[name][0] = value

        return property(get, put, doc=doc)

    min_dwell_s = _field("min_dwell_s", "No relay switches again within this time [s].")
    switch_delay_s = _field("switch_delay_s", "Contacts follow a command this much later [s].")
    cycle_s = _field("cycle_s", "The time-proportioning cycle [s].")
    on_threshold = _field("on_threshold", "Threshold mode: on at or above this demand.")
    off_threshold = _field("off_threshold", "Threshold mode: off below this demand.")
    del _field

    @property
    def min_pulse_s(self) -> float:
        """Synchronous mode: pulses and gaps shorter than this round to off or full."""
        return float(law.min_pulse_of(self.banks, 0))

    def set_channel(self, index: int, mode: RelayMode | None, cycle_s: float | None = None) -> None:
        """Give one thruster its own modulation (None: the bank's mode and cycle)."""
        if cycle_s is not None and not cycle_s > 0:
            raise ValueError("relay cycle must be positive")
        self._v["ch_mode"][index] = law.BANK_MODE if mode is None else _mode(mode)
        self._v["ch_cycle_s"][index] = np.nan if cycle_s is None else cycle_s

    # -- what the bank has done --------------------------------------------------------------

    @property
    def levels(self) -> tuple[int, ...]:
        """Levels the firmware commands now (what SERVO_OUTPUT_RAW reports)."""
        return tuple(self._v["level"].tolist())

    @property
    def switch_count(self) -> int:
        """Thruster level changes so far (the old figure; see `operations` for relay wear)."""
        return int(self._v["switches"].sum())

    def channel_switches(self, index: int) -> int:
        return int(self._v["switches"][index])

    @property
    def operations(self) -> dict[str, int]:
        """Operations of each physical relay so far (P_EN, P_REV, S_EN, ...)."""
        out = dict.fromkeys(RELAY_NAMES, 0)
        for letter, en, rev in zip(THRUSTER_LETTERS, self._v["en_ops"].tolist(), self._v["rev_ops"].tolist()):
            out[f"{letter}_EN"] = en
            out[f"{letter}_REV"] = rev
        return out

    @property
    def operation_count(self) -> int:
        return int(self._v["en_ops"].sum() + self._v["rev_ops"].sum())

    @property
    def refused_count(self) -> int:
        """Switch-ons the budget refused (priority "wear")."""
        return int(self._v["refused"].sum())

    def wear(self, seconds: float) -> WearReport:
        """Operations so far as a WearReport over `seconds` of flight."""
        return WearReport(self.operations, seconds, self.switch_count, self.budget or RelayBudget())

    # -- commanding ---------------------------------------------------------------------------

    def command(self, t_s: float, demands: Sequence[float]) -> tuple[int, ...]:
        """Update with continuous demands in [-1, 1] at time t_s; return commanded levels."""
        d = self._in if len(demands) == self._in.shape[1] else np.zeros((1, len(demands)))
        d[0] = demands
        law.command_bank(self.banks, 0, float(t_s), d)
        return self.levels

    def force(self, t_s: float, levels: Sequence[int]) -> tuple[int, ...]:
        """Set relay levels directly (replaying a log, or a board's reported relay states)."""
        for level in levels:
            if level not in LEVELS:
                raise ValueError(f"relay level must be -1, 0 or 1, got {level!r}")
        lv = self._levels_in if len(levels) == self._levels_in.shape[1] else np.zeros((1, len(levels)), dtype=np.int64)
        lv[0] = levels
        law.force_bank(self.banks, 0, float(t_s), lv)
        return self.levels

    def contacts(self, t_s: float) -> tuple[int, ...]:
        """Levels the contacts are actually at by t_s (commanded level after the delay)."""
        law.contacts_bank(self.banks, 0, float(t_s))
        return tuple(self._v["contact"].tolist())

    def contact_changes(self, t0_s: float, t1_s: float) -> list[list[tuple[int, int]]]:
        """Per relay, the contact changes (microsecond, level) due in (t0_s, t1_s), not yet
        applied: what a simulator step needs to apply a change in the middle of the step."""
        a, b = to_us(t0_s), to_us(t1_s)
        v = self._v
        if not v["pending"].any():
            return [[] for _ in v["pending"]]
        return [[(t, lv) for t, lv in zip(v["pending_us"][c, :k].tolist(), v["pending_level"][c, :k].tolist())
                 if a < t < b] for c, k in enumerate(v["pending"].tolist())]

    def restore(self, contacts: Sequence[int], levels: Sequence[int], commanded_s: Sequence[float | None]) -> None:
        """Start between a command and its contacts: contacts where they were, the commanded
        levels on their way (each reaching the contacts switch_delay_s after commanded_s)."""
        v = self._v
        for c, (contact, level, at) in enumerate(zip(contacts, levels, commanded_s)):
            v["contact"][c], v["level"][c] = int(contact), int(level)
            v["pending"][c] = 0
            if level != contact and at is not None:
                v["pending_us"][c, 0] = to_us(at) + to_us(self.switch_delay_s)
                v["pending_level"][c, 0] = int(level)
                v["pending"][c] = 1
            if at is not None:
                v["last_switch_s"][c] = at


__all__ = ["LEVELS", "RELAY_MODES", "RelayBank", "RelayMode", "configure", "cycle_for_budget", "to_us",
           "vertical_channels"]
