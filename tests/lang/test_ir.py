"""engine/lang/ir.py: the IR classes' __repr__, __eq__ and __hash__ (written once in ir._Node, not
compiled per class at import) are exactly what @dataclass(frozen=True) would give them."""

import dataclasses
from pathlib import Path

import pytest
from dataclass_twin import reference

from tiltlab.engine.lang import ir
from tiltlab.engine.lang import parser as dsl
from tiltlab.engine.lang.diagnostics import Loc

ROOT = Path(__file__).resolve().parents[1].parent
CLASSES = [c for c in vars(ir).values() if isinstance(c, type) and dataclasses.is_dataclass(c)]


REFERENCE = {c: reference(c) for c in CLASSES}


def nodes(x):
    """Every IR node under x."""
    if type(x) in REFERENCE:
        yield x
        for f in dataclasses.fields(x):
            yield from nodes(getattr(x, f.name))
    elif isinstance(x, tuple):
        for item in x:
            yield from nodes(item)


def as_reference(node):
    return REFERENCE[type(node)](**{f.name: getattr(node, f.name) for f in dataclasses.fields(node)})


SHIPPED = sorted((ROOT / "procedures").glob("*.yaml"))


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_repr_eq_and_hash_are_the_dataclass_ones_on_every_node_of_the_shipped_procedures(path):
    proc = dsl.load_procedure(path)
    again = dsl.load_procedure(path)  # equal trees made of other objects
    seen = list(nodes(proc))
    assert {type(n) for n in seen} >= {ir.Procedure, ir.Step}
    for n, m in zip(seen, nodes(again)):
        r = as_reference(n)
        assert repr(n) == repr(r)
        assert hash(n) == hash(r)
        assert (n == m) is (r == as_reference(m)) is True
    for n, m in zip(seen, seen[1:]):  # neighbours: mostly different nodes, often of different classes
        assert (n == m) is (as_reference(n) == as_reference(m))
        assert (n != m) is (as_reference(n) != as_reference(m))


def test_compare_false_fields_are_left_out_and_nodes_stay_frozen():
    a = dsl.parse_procedure("tiltlab: 1\nprocedure: p\nsteps: [home]\n", "a.yaml")
    b = dataclasses.replace(a, source="other text")
    assert a == b and hash(a) == hash(b) and "source=" not in repr(a)
    assert a != dataclasses.replace(a, name="q")
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.steps[0].stmt.loc = None
    assert (ir.Home(a.steps[0].loc) == 1) is False and ir.Home.__eq__(a.steps[0].stmt, 1) is NotImplemented


def test_a_class_made_with_node_after_the_import_is_a_whole_ir_class():
    """ir.py deleted _PENDING once its own classes were built, so a later `@_node` raised NameError."""

    @ir._node
    class Later(ir._Node):
        value: float
        loc: Loc
        unit: str = ""

    a, b = Later(1.5, Loc("f.yaml", 2, 3)), Later(1.5, Loc("f.yaml", 2, 3))
    assert a == b and hash(a) == hash(b) and a != Later(2.0, a.loc)
    ref = reference(Later)(1.5, Loc("f.yaml", 2, 3))
    assert repr(a) == repr(ref) and a.unit == ""
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.value = 2.0
