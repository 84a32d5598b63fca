"""engine/base/frozen.py: a class made by @frozen behaves as the same class made by @dataclass(frozen=True):
the same fields and defaults, __init__ (positional, keyword, defaults, wrong calls), __repr__, __eq__,
__hash__, and no assignment or deletion; one made by @record as the same class made by @dataclass:
the same __init__, __repr__ and __eq__, unhashable, its fields assignable."""

import dataclasses

import pytest
from dataclass_twin import reference
from hypothesis import given, settings
from hypothesis import strategies as st

from tiltlab.engine.base import frozen as records
# imported for their records (every module of `check`'s path, the runtime's and the report's):
from tiltlab.engine.core.check import checker  # noqa: F401
from tiltlab.engine.model import calibration_fit  # noqa: F401
from tiltlab.reports.analysis import allan, journal, measurements, samples  # noqa: F401
from tiltlab.engine.core import devices  # noqa: F401  (TableStatus, ImuBatch: the runtime's records)
from tiltlab.reports.render import tables  # noqa: F401

CLASSES = list(records.FROZEN)
VALUES = st.one_of(st.none(), st.booleans(), st.integers(-3, 3), st.sampled_from(["", "a", "é"]),
                   st.tuples(st.integers(0, 2), st.integers(0, 2)), st.floats(allow_nan=False))


REFERENCE = {c: reference(c) for c in CLASSES}


def outcome(fn):
    """What fn() gives, or the type of what it raises."""
    try:
        return ("value", fn())
    except Exception as e:  # noqa: BLE001 (the exception is the result compared)
        return ("raises", type(e))


def test_the_classes_of_the_check_path_are_made_by_frozen():
    names = {c.__name__ for c in CLASSES}
    assert {"Loc", "Diagnostic", "Quantity", "Span", "Station", "Gimbal", "NoiseModel", "MeasureSpec"} <= names
    assert {"Columns", "AxisSolution", "Identifiability"} <= names  # the calibration's solved records


def twins(cls, ref, data):
    """Instances of cls and of its @dataclass twin from the same drawn arguments (positional: every
    required field, some optional ones; then some by keyword), compared as @dataclass's are: repr,
    fields, ==, != against the same or other arguments, and the constructor's refusals.
    Returns (a, r): cls's and the twin's instance, for the checks that differ."""
    fs = dataclasses.fields(cls)
    required = [f for f in fs if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    n = data.draw(st.integers(len(required), len(fs)))
    args = [data.draw(VALUES) for _ in range(n)]
    kwargs = {f.name: data.draw(VALUES) for f in fs[n:] if data.draw(st.booleans())}
    a, r = cls(*args, **kwargs), ref(*args, **kwargs)
    assert repr(a) == repr(r)
    assert repr([getattr(a, f.name) for f in fs]) == repr([getattr(r, f.name) for f in fs])
    other = [data.draw(VALUES) for _ in range(n)] if data.draw(st.booleans()) else list(args)
    b, s = cls(*other, **kwargs), ref(*other, **kwargs)
    assert outcome(lambda: a == b) == outcome(lambda: r == s)  # an array field raises in both
    assert outcome(lambda: a != b) == outcome(lambda: r != s)
    assert (a == 1) is False and a.__eq__(r) is NotImplemented
    assert dataclasses.replace(a) == a
    with pytest.raises(TypeError):
        cls(*args, *[None] * (len(fs) + 1 - n))
    if required:
        with pytest.raises(TypeError):
            cls()
    return a, r


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(CLASSES), st.data())
def test_init_repr_eq_and_hash_are_the_dataclass_ones(cls, data):
    a, r = twins(cls, REFERENCE[cls], data)
    assert outcome(lambda: hash(a)) == outcome(lambda: hash(r))
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.x = 1
    with pytest.raises(dataclasses.FrozenInstanceError):
        del a.__dict__  # any attribute: frozen's __delattr__ refuses them all on the class itself


MUTABLE = list(records.RECORDS)
MUTABLE_REFERENCE = {c: reference(c, frozen=False) for c in MUTABLE}


def test_the_mutable_records_of_the_check_path_are_made_by_record():
    names = {c.__name__ for c in MUTABLE}
    assert {"Measurement", "CheckResult", "PlayHistory", "ImuBatch"} <= names
    # and those every report builds (`tiltlab run` makes them after the scan, before the figures)
    assert {"Run", "Samples", "Criterion", "WindowStats", "AxisResult", "MeasurementResult", "GroupAxis", "Group",
            "AxisResolution", "Analysis", "AxisNoise", "Fit", "TableRow", "TableBlock"} <= names


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(MUTABLE), st.data())
def test_a_record_is_the_mutable_dataclass(cls, data):
    a, r = twins(cls, MUTABLE_REFERENCE[cls], data)
    assert cls.__hash__ is None and MUTABLE_REFERENCE[cls].__hash__ is None
    with pytest.raises(TypeError):
        hash(a)
    fs = dataclasses.fields(cls)
    name = fs[0].name
    setattr(a, name, "changed")
    setattr(r, name, "changed")
    assert getattr(a, name) == "changed" and repr([getattr(a, f.name) for f in fs]) == repr([getattr(r, f.name) for f in fs])
