"""Named terms of a generic force: the `[effects.extra_force]` effect and its catalogue.

A diagnosis whose flight misses something no named effect of the library explains proposes
the missing generalised force as a sum of a few physically meaningful terms, each a
quantity the model knows at every step (depth, a body velocity, a product of two, the
sine of roll, a thruster's relay state, the time since the start...) times a coefficient.
The vehicle file carries them per degree of freedom:

    [effects.extra_force.sway]      # force along body y [N]
    sin_roll = -0.30                # N per unit sin(roll)
    v_m_s = 0.8                     # N s/m

Translational DOFs take forces [N], rotational ones moments [N m]. State terms are
evaluated inside the rate function from the state components (so every RK4 stage sees its
own state); input terms (time, supply voltage, relay states) are constant over a step and
are added to the thrusters' generalised force by the simulators.

Product terms multiply an input by the state: whether a thruster runs times the water's
speed along it (a propeller whose thrust falls with its advance speed), and a swell, sin or
cos(2 pi t / T) x exp(-depth / L) (a surface wave's force decays with depth). They too are
held over a step, evaluated at the step's start: Simulator takes the state it is at,
simulate_batch takes their values from its caller (a diagnosis's replay takes them from the
measured track). A swell's period and decay depth are the settings of the table
[effects.extra_force.swell] (period_s, decay_m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

DOFS = ("surge", "sway", "heave", "roll", "pitch", "yaw")
_VEL = ("u", "v", "w", "p", "q", "r")
_VEL_UNIT = {"u": "m/s", "v": "m/s", "w": "m/s", "p": "rad/s", "q": "rad/s", "r": "rad/s"}
_VEL_NAME = {"u": "u_m_s", "v": "v_m_s", "w": "w_m_s", "p": "p_rad_s", "q": "q_rad_s", "r": "r_rad_s"}
THRUSTER_TERMS = ("port", "starboard", "vertical")


@dataclass(frozen=True)
class Term:
    """One quantity a generic force may be proportional to."""

    name: str  # key in the vehicle file
    words: str  # what it is, for reports ("sin(roll)", "u |u|")
    unit: str  # unit of the quantity ("" for dimensionless)
    kind: str  # "state" (from the model state) or "input" (time, supply, relays)


def _catalogue() -> tuple[Term, ...]:
    out = [Term("constant", "1", "", "state"), Term("depth_m", "depth", "m", "state")]
    for a in _VEL:
        out.append(Term(_VEL_NAME[a], a, _VEL_UNIT[a], "state"))
    for a in _VEL:
        out.append(Term(f"{a}_abs_{a}", f"{a} |{a}|", f"({_VEL_UNIT[a]})^2", "state"))
    for a in _VEL:
        out.append(Term(f"{a}2", f"{a}^2", f"({_VEL_UNIT[a]})^2", "state"))
    for i, a in enumerate(_VEL):
        for b in _VEL[i + 1:]:
            unit = f"({_VEL_UNIT[a]})^2" if _VEL_UNIT[a] == _VEL_UNIT[b] else f"{_VEL_UNIT[a]} {_VEL_UNIT[b]}"
            out.append(Term(f"{a}_{b}", f"{a} {b}", unit, "state"))
    out += [Term("sin_roll", "sin(roll)", "", "state"), Term("sin_pitch", "sin(pitch)", "", "state"),
            Term("sin_heading", "sin(heading)", "", "state"), Term("cos_heading", "cos(heading)", "", "state")]
    out += [Term("time_s", "time since the start", "s", "input"),
            Term("supply_sag_V", "supply below the vehicle file's", "V", "input")]
    out += [Term(f"relay_{n}", f"{n} relay level (-1, 0, +1)", "", "input") for n in THRUSTER_TERMS]
    out += [Term(f"on_{n}", f"{n} thruster on (0 or 1)", "", "input") for n in THRUSTER_TERMS]
    # |thrust| x speed, not the relay's signed level x speed: a propeller loses thrust with
    # the water's speed along its thrust (K_T = K_T0 (1 - J / J0)), forward or reversed, so
    # the loss is -c |T| V_a either way; the signed product would make a reversed propeller
    # stronger as the vehicle backs, a law no propeller follows.
    out += [Term(f"on_{n}_x_speed", f"{n} thruster on x water speed along it", "m/s", "product")
            for n in THRUSTER_TERMS]
    out += [Term("swell_sin", "sin(2 pi t / T) x exp(-depth / L)", "", "product"),
            Term("swell_cos", "cos(2 pi t / T) x exp(-depth / L)", "", "product")]
    return tuple(out)


TERMS: tuple[Term, ...] = _catalogue()
TERM_INDEX: dict[str, int] = {t.name: i for i, t in enumerate(TERMS)}
STATE_TERMS = tuple(i for i, t in enumerate(TERMS) if t.kind == "state")
INPUT_TERMS = tuple(i for i, t in enumerate(TERMS) if t.kind == "input")
PRODUCT_TERMS = tuple(i for i, t in enumerate(TERMS) if t.kind == "product")
STEP_TERMS = INPUT_TERMS + PRODUCT_TERMS  # held over a step and added to the thrusters' force
SWELL_TERMS = (TERM_INDEX["swell_sin"], TERM_INDEX["swell_cos"])
N_TERMS = len(TERMS)
COEFFICIENT_BOUND = 1000.0  # |coefficient| refused above this in a vehicle file
# [effects.extra_force.swell]: the swell terms' period and decay depth, with their bounds.
SWELL = "swell"
SETTINGS: dict[str, tuple[float, float]] = {"swell.period_s": (0.2, 600.0), "swell.decay_m": (0.01, 1000.0)}


def is_setting(key: str) -> bool:
    return key in SETTINGS


def check_setting(key: str, value) -> None:
    """Raise ValueError (one line) unless a swell setting is a number within its bounds."""
    where = f"'{key.partition('.')[2]}' in [effects.extra_force.swell]"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{where} must be a number")
    lo, hi = SETTINGS[key]
    if not (math.isfinite(value) and lo <= value <= hi):
        raise ValueError(f"{where} must be in [{lo:g}, {hi:g}], got {value}")


def force_unit(dof: str) -> str:
    return "N" if DOFS.index(dof) < 3 else "N m"


def coefficient_unit(dof: str, term: str) -> str:
    """Unit of a coefficient: the DOF's force unit per unit of the term's quantity."""
    u = TERMS[TERM_INDEX[term]].unit
    return force_unit(dof) if not u else f"{force_unit(dof)} per {u}"


def parse_key(key: str) -> tuple[int, int]:
    """'sway.sin_roll' -> (DOF index, term index); ValueError (one line) otherwise."""
    import difflib

    dof, sep, term = key.partition(".")
    if dof == SWELL:
        close = difflib.get_close_matches(key, list(SETTINGS), n=1)
        hint = f" (did you mean '{close[0].partition('.')[2]}'?)" if close else ""
        raise ValueError(f"unknown key '{term}' in [effects.extra_force.swell]{hint}; it takes period_s and decay_m")
    if not sep or dof not in DOFS:
        close = difflib.get_close_matches(dof, DOFS, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise ValueError(f"unknown degree of freedom '{dof}' in [effects.extra_force]{hint}; "
                         f"use one of {', '.join(DOFS)}")
    if term not in TERM_INDEX:
        close = difflib.get_close_matches(term, list(TERM_INDEX), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise ValueError(f"unknown term '{term}' in [effects.extra_force.{dof}]{hint}")
    return DOFS.index(dof), TERM_INDEX[term]


def coefficient_matrix(table: dict[str, float]) -> np.ndarray:
    """(6, N_TERMS) coefficients from flat 'dof.term' keys."""
    out = np.zeros((6, N_TERMS))
    for key, value in table.items():
        if is_setting(key):
            continue
        i, j = parse_key(key)
        out[i, j] = float(value)
    return out


def words(table: dict[str, float], dof: str | None = None, digits: int = 3) -> list[str]:
    """'sway force = -0.30 N x sin(roll) + 0.8 N per m/s x v', one line per DOF; a swell's
    sin and cos as one wave: 'heave force = 0.8 N x sin(2 pi t / 3 s + 0.5) x exp(-depth / 0.6 m)'."""
    lines = []
    period, decay = table.get("swell.period_s"), table.get("swell.decay_m")
    for d in DOFS if dof is None else (dof,):
        parts = [(k.split(".", 1)[1], v) for k, v in table.items() if k.startswith(d + ".") and v != 0]
        if not parts:
            continue
        kind = "force" if DOFS.index(d) < 3 else "moment"
        pieces = []
        for t, v in parts:
            if t in ("swell_sin", "swell_cos"):
                continue
            pieces.append(f"{v:.{digits}g} {coefficient_unit(d, t)} x {TERMS[TERM_INDEX[t]].words}"
                          if t != "constant" else f"{v:.{digits}g} {force_unit(d)}")
        a, b = table.get(f"{d}.swell_sin", 0.0), table.get(f"{d}.swell_cos", 0.0)
        if a or b:
            pieces.append(swell_words(a, b, period, decay, force_unit(d), digits))
        lines.append(f"{d} {kind} = {' + '.join(pieces).replace('+ -', '- ')}")
    return lines


def swell_words(a: float, b: float, period_s: float | None, decay_m: float | None, unit: str, digits: int = 3) -> str:
    """a sin + b cos of the swell as one wave: '0.8 N x sin(2 pi t / 3 s + 0.5) x exp(-depth / 0.6 m)'."""
    amp, phase = math.hypot(a, b), math.atan2(b, a)
    when = f"2 pi t / {period_s:.{digits}g} s" if period_s else "2 pi t / T"
    if abs(phase) >= 0.005:
        when += f" {'+' if phase > 0 else '-'} {abs(phase):.2f}"
    decay = f" x exp(-depth / {decay_m:.{digits}g} m)" if decay_m else ""
    return f"{amp:.{digits}g} {unit} x sin({when}){decay}"


def state_term_values(index, x):
    """Values of the state terms `index` at the state components x (floats or (N,) rows)."""
    n, e, d, qw, qx, qy, qz, u, v, w, p, q, r = x
    out = []
    vel = {"u": u, "v": v, "w": w, "p": p, "q": q, "r": r}
    for j in index:
        name = TERMS[j].name
        if name == "constant":
            out.append(1.0 + 0.0 * u)
        elif name == "depth_m":
            out.append(d)
        elif name in ("sin_roll", "sin_pitch", "sin_heading", "cos_heading"):
            r20 = 2.0 * (qx * qz - qw * qy)
            cp = np.sqrt(np.maximum(1.0 - r20 * r20, 1e-12))
            if name == "sin_pitch":
                out.append(-r20)
            elif name == "sin_roll":
                out.append(2.0 * (qy * qz + qw * qx) / cp)
            elif name == "cos_heading":
                out.append((1.0 - 2.0 * (qy * qy + qz * qz)) / cp)
            else:
                out.append(2.0 * (qx * qy + qw * qz) / cp)
        elif name.endswith(("_m_s", "_rad_s")):
            out.append(vel[name[0]])
        elif "_abs_" in name:
            a = vel[name[0]]
            out.append(a * abs(a))
        elif name.endswith("2"):
            a = vel[name[0]]
            out.append(a * a)
        else:
            a, b = name.split("_")
            out.append(vel[a] * vel[b])
    return out


def input_term_values(time_s, supply_sag_V, levels) -> dict[int, object]:
    """Input terms from the time since the start, the supply's sag below the vehicle file's
    value and the contacts' levels (port, starboard, vertical; step means in a batch)."""
    out = {TERM_INDEX["time_s"]: time_s, TERM_INDEX["supply_sag_V"]: supply_sag_V}
    for k, n in enumerate(THRUSTER_TERMS):
        if k < len(levels):
            out[TERM_INDEX[f"relay_{n}"]] = levels[k]
            out[TERM_INDEX[f"on_{n}"]] = abs(levels[k])
    return out


def product_term_values(levels, speeds=None, time_s=None, depth_m=None, swell=None) -> dict[int, object]:
    """Product terms from the contacts' levels, the water's speed along each thruster
    (`speeds`, as along_speeds gives them), the time since the start and the depth; `swell`:
    (period_s, decay_m), each a float or one per vehicle. Terms whose quantities are not
    given are left out (a vehicle that uses one is refused by its simulator)."""
    out = {}
    if speeds is not None:
        for k, n in enumerate(THRUSTER_TERMS):
            if k < len(levels) and k < len(speeds):
                out[TERM_INDEX[f"on_{n}_x_speed"]] = abs(levels[k]) * speeds[k]
    if swell is not None and time_s is not None and depth_m is not None:
        period, decay = swell
        phase = 2.0 * np.pi * np.asarray(time_s) / np.asarray(period)
        fade = np.exp(-np.maximum(np.asarray(depth_m), 0.0) / np.asarray(decay))
        out[TERM_INDEX["swell_sin"]] = np.sin(phase) * fade
        out[TERM_INDEX["swell_cos"]] = np.cos(phase) * fade
    return out


def along_speeds(alloc: np.ndarray, nu) -> list:
    """The water's speed along each thruster: its allocation column (direction; lever arm x
    direction) dotted with the body velocity through the water (u, v, w, p, q, r)."""
    return [sum(float(alloc[i, k]) * nu[i] for i in range(6) if alloc[i, k] != 0) for k in range(alloc.shape[1])]


def swell_settings(table) -> tuple[float, float] | None:
    """(period_s, decay_m) of [effects.extra_force.swell] when both are set, else None."""
    if "swell.period_s" in table and "swell.decay_m" in table:
        return float(table["swell.period_s"]), float(table["swell.decay_m"])
    return None


def input_force(coef: np.ndarray, values: dict[int, object]):
    """Generalised force (6 components) of the terms held over a step (input and product
    terms); coef (6, T) or (N, 6, T)."""
    tau = [0.0] * 6
    for j in STEP_TERMS:
        c = coef[..., :, j]
        if not np.any(c):
            continue
        val = values.get(j, 0.0)
        for i in range(6):
            ci = c[..., i]
            if np.any(ci):
                tau[i] = tau[i] + ci * val
    return tau


__all__ = ["DOFS", "INPUT_TERMS", "N_TERMS", "PRODUCT_TERMS", "SETTINGS", "STATE_TERMS", "STEP_TERMS", "SWELL",
           "SWELL_TERMS", "TERMS", "TERM_INDEX", "Term", "along_speeds", "check_setting", "coefficient_matrix",
           "coefficient_unit", "force_unit", "input_force", "input_term_values", "is_setting", "parse_key",
           "product_term_values", "state_term_values", "swell_settings", "swell_words", "words"]
