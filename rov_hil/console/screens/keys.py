"""Every key of the console in one table: the main screen binds from it, the help lists it."""

from __future__ import annotations

from dataclasses import dataclass

from rov_hil.console.piloting import AXIS_KEYS, FIRST_HOLD_S, REPEAT_HOLD_S
from rov_hil.telemetry import MODES


@dataclass(frozen=True)
class KeyHelp:
    keys: str  # as the pilot reads them
    what: str


# mode keys: 1..7
MODE_KEYS: dict[str, str] = {
    "1": "MANUAL", "2": "STABILIZE", "3": "ALT_HOLD", "4": "POSHOLD", "5": "SURFACE", "6": "GUIDED", "7": "AUTO",
}
assert all(m in MODES for m in MODE_KEYS.values())


def _axis_help() -> list[KeyHelp]:
    by_label: dict[str, list[str]] = {}
    for key, ak in AXIS_KEYS.items():
        by_label.setdefault(ak.label, []).append({"up": "↑", "down": "↓", "left": "←", "right": "→",
                                                  "pageup": "PgUp", "pagedown": "PgDn"}.get(key, key.upper()))
    return [KeyHelp(" / ".join(keys), label) for label, keys in by_label.items()]


def help_rows() -> list[tuple[str, list[KeyHelp]]]:
    return [
        ("Piloting (hold the key)", _axis_help() + [
            KeyHelp("Space", "ALL-STOP: every thruster demand to neutral at once"),
            KeyHelp("+ / -", "pilot gain up / down (0.1 .. 1.0)"),
        ]),
        ("Vehicle", [
            KeyHelp("Shift+A", "arm / disarm (asks for confirmation: Y confirms)"),
        ] + [KeyHelp(k, f"mode {m}" + (" (depth hold)" if m == "ALT_HOLD" else "")) for k, m in MODE_KEYS.items()]),
        ("Console", [
            KeyHelp("? / F1", "this help"),
            KeyHelp("Ctrl+Q", "quit (sends a neutral demand first)"),
        ]),
    ]


ACTION_HELP = {
    "arm": "arm (asks for confirmation: the same button again confirms)",
    "disarm": "disarm (asks for confirmation: the same button again confirms)",
    "arm_toggle": "arm / disarm (asks for confirmation: the same button again confirms)",
    "all_stop": "ALL-STOP (the sticks count again once let go)",
    "gain_up": "pilot gain up", "gain_down": "pilot gain down",
}


def gamepad_help(mapping) -> list[tuple[str, list[KeyHelp]]]:
    """The help's gamepad section, from the mapping in use (rov_hil.console.gamepad.Mapping)."""
    rows = []
    for name in ("forward", "lateral", "vertical", "yaw"):
        a = mapping.axes.get(name)
        if a is None:
            continue
        what = name + (" (no lateral thruster on this vehicle: sent, not acted on)" if name == "lateral" else "")
        rows.append(KeyHelp(a.source + (" inverted" if a.invert else ""),
                            f"{what}: deadzone {a.deadzone:.2f}, expo {a.expo:.2f}"))
    from rov_hil.console.gamepad.mapping import pad_label

    for b in mapping.buttons:
        rows.append(KeyHelp(pad_label(b.control), ACTION_HELP.get(b.action, b.action)))
    return [(f"Gamepad ({mapping.source})", rows)]


HOLD_NOTE = (
    "Terminals report key presses, never releases. A piloting key acts while you hold it: the "
    "terminal repeats a held key, every repeat renews the demand, and the demand returns to "
    f"neutral {REPEAT_HOLD_S:.1f} s after the last repeat (a single tap lasts {FIRST_HOLD_S:.1f} s, "
    "to bridge the terminal's delay before it starts repeating). The opposite key reverses at "
    "once. MANUAL_CONTROL goes out 20 times a second, neutral when no key is held."
)
