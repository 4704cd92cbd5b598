"""Writing the finding back: the vehicle file with the named effect added as [effects.NAME].

The input vehicle file is edited with tomlkit, so its comments (the provenance of every
value) survive; the result is validated by the same loader `hil sim` uses.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import tomlkit

from rov_hil.model.effects import EFFECT_PARAMETERS, EXTRA_FORCE, nest_extra_force
from rov_hil.model.force_terms import SWELL, coefficient_unit, words
from rov_hil.model.vehicle import Vehicle, default_vehicle_path, vehicle_from_dict


def effect_table(vehicle: Vehicle, effect: str, revealed: dict[str, bool] | None = None) -> dict[str, float]:
    """The [effects.NAME] table of an augmented vehicle: non-neutral values, and every one
    the fit estimated (neutral keys it could not estimate are left out)."""
    values = dict(vehicle.effects.values.get(effect, {}))
    if effect == EXTRA_FORCE:
        return {k: round(float(v), 6) for k, v in values.items() if v != 0 or (revealed or {}).get(k, False)}
    neutral = EFFECT_PARAMETERS[effect]
    out = {}
    for key, value in values.items():
        estimated = revealed is None or revealed.get(key, False)
        if value != neutral[key] or estimated:
            out[key] = round(float(value), 6)
    return out


def augmented_vehicle_text(base: Vehicle, augmented: Vehicle, effect: str | None, header: str,
                           revealed: dict[str, bool] | None = None,
                           more: list[tuple[str, str, dict[str, bool] | None]] = ()) -> str:
    """Text of the vehicle file with the effect's table set (or unchanged for no effect);
    `more`: further effects found, each (effect, header, revealed), in the order found."""
    src = Path(base.source)
    text = src.read_text(encoding="utf-8") if src.exists() else default_vehicle_path().read_text(encoding="utf-8")
    doc = tomlkit.parse(text)
    tables = ([(effect, header, revealed)] if effect is not None else []) + list(more)
    if tables:
        effects = doc.get("effects")
        if effects is None:
            effects = tomlkit.table(is_super_table=True)
            doc.add(tomlkit.nl())
            doc.add("effects", effects)
        for name, head, shown in tables:
            table = tomlkit.table()
            for line in head.splitlines():
                table.add(tomlkit.comment(line))
            values = effect_table(augmented, name, shown)
            if name == EXTRA_FORCE:
                # One sub-table per degree of freedom, its force in words above it.
                for dof, terms in nest_extra_force(values).items():
                    sub = tomlkit.table()
                    if dof == SWELL:
                        sub.add(tomlkit.comment("the swell terms' period [s] and decay depth [m]"))
                    else:
                        for line in words(values, dof):
                            sub.add(tomlkit.comment(line))
                    for term, value in terms.items():
                        sub.add(term, value)
                        sub[term].comment("s" if term == "period_s" else "m" if dof == SWELL
                                          else coefficient_unit(dof, term))
                    table.add(dof, sub)
            else:
                for key, value in values.items():
                    table.add(key, value)
            if name in effects:
                del effects[name]
            effects.add(name, table)
    out = tomlkit.dumps(doc)
    if effect is None:
        out = "".join(f"# {line}\n" for line in header.splitlines()) + out
    vehicle_from_dict(tomllib.loads(out), source="<augmented vehicle>")  # must load as `hil sim` would
    return out
