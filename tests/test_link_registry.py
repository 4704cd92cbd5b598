"""One record registry: every record the link knows encodes to MAVLink and decodes back to itself,
and every side (codec, parser, the link's rate figures) names it the same way."""

from __future__ import annotations

import dataclasses
import typing

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rov_hil.telemetry as telemetry
from rov_hil.link.frame_codec import REGISTRY, Codec, FrameParser, message_name

# Values that survive the wire exactly: small integers fit every MAVLink integer type, and
# binary fractions are exact in float32.
_INT = st.integers(min_value=0, max_value=100)
_FLOAT = st.sampled_from([0.0, 0.5, -1.25, 2.0, 100.5])
_TEXT = st.text(alphabet="ABCDEFGH_", min_size=1, max_size=16)


def _strategy(cls):
    hints = typing.get_type_hints(cls)
    fields = {}
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        origin = typing.get_origin(hint)
        if hint is int:
            fields[f.name] = _INT
        elif hint is float:
            fields[f.name] = _FLOAT
        elif hint is str:
            fields[f.name] = _TEXT
        elif hint is bytes:  # FILE_TRANSFER_PROTOCOL's payload: always its 251 bytes
            fields[f.name] = st.binary(min_size=251, max_size=251)
        elif origin is tuple:
            args = typing.get_args(hint)
            if len(args) == 2 and args[1] is Ellipsis:  # servo_us: the 16 servos SERVO_OUTPUT_RAW carries
                elem = _INT if args[0] is int else _FLOAT
                fields[f.name] = st.tuples(*([elem] * 16))
            else:
                fields[f.name] = st.tuples(*[_INT if a is int else _FLOAT for a in args])
        else:
            raise AssertionError(f"{cls.__name__}.{f.name}: no strategy for {hint}")
    return st.builds(cls, **fields)


def test_the_registry_has_one_row_per_record_class_and_name():
    classes = [s.cls for s in REGISTRY]
    names = [s.name for s in REGISTRY]
    assert len(set(classes)) == len(classes) and len(set(names)) == len(names)
    typed = {obj for obj in vars(telemetry).values()
             if isinstance(obj, type) and dataclasses.is_dataclass(obj) and obj.__module__ == telemetry.__name__}
    # every record the ground station and firmware exchange is in the registry
    missing = {c.__name__ for c in typed if c not in set(classes)} - {"Frame", "OtherMessage"}
    assert not missing, f"records without a registry row: {missing}"


@pytest.mark.parametrize("spec", REGISTRY, ids=lambda s: s.name)
def test_every_record_round_trips_through_the_wire(spec):
    @settings(max_examples=25, deadline=None)
    @given(_strategy(spec.cls))
    def round_trip(record):
        codec = Codec(1, 1)
        frames = FrameParser(Codec(255, 190)).feed(codec.encode(record))
        assert len(frames) == 1
        back = frames[0].record
        if spec.name == "STATUSTEXT":
            record = dataclasses.replace(record, text=record.text[:50])
        assert back == record
        assert message_name(back) == spec.name

    round_trip()
