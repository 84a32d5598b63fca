"""A class's twin made by @dataclass itself: the reference that engine/lang/ir.py's nodes and
engine/base/frozen.py's @frozen and @record classes are compared with (tests/test_ir.py,
tests/test_records.py)."""

import dataclasses


def reference(cls, frozen: bool = True):
    """The same class made by @dataclass(frozen=frozen) itself."""
    ns = {"__annotations__": {}, "__qualname__": cls.__qualname__, "__module__": cls.__module__}
    for f in dataclasses.fields(cls):
        ns["__annotations__"][f.name] = f.type
        kw = {"repr": f.repr, "compare": f.compare, "hash": f.hash}
        if f.default is not dataclasses.MISSING:
            kw["default"] = f.default
        if f.default_factory is not dataclasses.MISSING:
            kw["default_factory"] = f.default_factory
        ns[f.name] = dataclasses.field(**kw)
    return dataclasses.dataclass(frozen=frozen)(type(cls.__name__, (), ns))
