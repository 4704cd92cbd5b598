"""Vehicle files: the packaged copy holds the paper's values, and every error is one clear line."""

from __future__ import annotations

import pytest

from rov_hil.model import VehicleFileError, default_vehicle_path, load_vehicle


def test_packaged_vehicle_holds_the_papers_values():
    v = load_vehicle()
    assert v.mass_kg == 2.965 and v.k_N_per_V == 0.373 and v.deadband_V == 2.0
    assert v.added_mass == (1.251, 1.919, 2.11, 0.0335, 0.045, 0.025)


def test_packaged_vehicle_file_records_provenance_of_every_value():
    for line in default_vehicle_path().read_text().splitlines():
        code = line.split("#", 1)[0]
        if "=" in code and not code.strip().startswith("name") and "[" not in code.split("=")[0]:
            key = code.split("=")[0].strip()
            if key in ("name", "direction", "position_m", "levels"):
                continue
            assert "#" in line, f"no provenance comment on: {line}"


def _edit(tmp_path, old, new):
    text = default_vehicle_path().read_text()
    assert old in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(
    "old,new,expected",
    [
        ("Xuu = 10.88", "", "missing key 'Xuu' in [damping.quadratic]"),
        ("Xuu = 10.88", "Xuuu = 10.88", "unknown key 'Xuuu' in [damping.quadratic] (did you mean 'Xuu'?)"),
        ("mass_kg = 2.965", 'mass_kg = "heavy"', "key 'mass_kg' in [rigid_body] must be a number"),
        ("mass_kg = 2.965", "mass_kg = 0.0", "key 'mass_kg' in [rigid_body] must be positive"),
        ("Ix_kg_m2 = 0.067072131", "Ix_kg_m2 = -0.06", "key 'Ix_kg_m2' in [rigid_body] must be positive"),
        ("Zw = 2.0", "Zw = -2.0", "key 'Zw' in [damping.linear] must not be negative"),
        ("Iz_kg_m2 = 0.050413326", "Iz_kg_m2 = 0.5", "key 'Iz_kg_m2' in [rigid_body]"),
        ("[relays]", "[relay]", "unknown section [relay]"),
        ("k_N_per_V = 0.373", "k_N_per_V = nan", "must be finite"),
    ],
)
def test_bad_vehicle_file_is_refused_in_one_line_naming_key_and_file(tmp_path, old, new, expected):
    path = _edit(tmp_path, old, new)
    with pytest.raises(VehicleFileError) as err:
        load_vehicle(path)
    message = str(err.value)
    assert expected in message
    assert str(path) in message
    assert "\n" not in message


def test_effect_tables_are_validated(tmp_path):
    base = default_vehicle_path().read_text()
    good = tmp_path / "good.toml"
    good.write_text(base + "\n[effects.current]\nnorth_m_s = -0.21\n")
    assert load_vehicle(good).effects.get("current", "north_m_s") == -0.21
    bad = tmp_path / "bad.toml"
    bad.write_text(base + "\n[effects.curent]\nnorth_m_s = -0.21\n")
    with pytest.raises(VehicleFileError, match=r"unknown effect \[effects.curent\] \(did you mean 'current'\?\)"):
        load_vehicle(bad)


def test_missing_vehicle_file_is_one_line(tmp_path):
    with pytest.raises(VehicleFileError, match="no such vehicle file"):
        load_vehicle(tmp_path / "nope.toml")
