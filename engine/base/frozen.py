"""`@frozen`: @dataclass(frozen=True) without its start-up cost, for classes on `tiltlab check`'s path.

@dataclass(frozen=True) compiles six functions per class, each by its own exec() (__init__, __repr__,
__eq__, __hash__, __setattr__, __delattr__), paid at import by every command for every class. `frozen`
lets @dataclass compile none of them. __repr__, __eq__ and __hash__ are written once here and read
each class's fields from tuples made at decoration (the fields @dataclass would use, in its order:
repr=False fields left out of __repr__, compare=False ones out of __eq__ and __hash__);
__setattr__/__delattr__ always raise, as frozen's do for an instance of the class itself (these
classes are not subclassed); __init__, the one @dataclass(frozen=True) writes, is compiled on the
class's first instantiation, so a class the command never builds costs no exec() at all.
tests/base/test_frozen.py proves every decorated class equal to its @dataclass(frozen=True) twin.
"""

from __future__ import annotations

from dataclasses import MISSING, FrozenInstanceError, dataclass, fields
from operator import attrgetter


def getter(names: tuple[str, ...]):
    """A function giving the tuple of those attributes (attrgetter gives a bare value for one name)."""
    if len(names) == 1:
        one = attrgetter(names[0])
        return lambda self: (one(self),)
    return attrgetter(*names) if names else (lambda self: ())


class HasFactory:  # dataclasses' own sentinel is private: this one plays its part
    def __repr__(self):
        return "<factory>"


HAS_FACTORY = HasFactory()


def _stores_in_dict(cls) -> bool:
    """True when a field can be set by writing the instance's __dict__, as object.__setattr__ would
    (the class has a __dict__ and no field is a data descriptor): twice as fast, and a check makes a
    Loc for every token and a Span for every YAML node."""
    if not any("__dict__" in vars(k) for k in cls.__mro__):
        return False
    for f in fields(cls):
        for k in cls.__mro__:
            if f.name in vars(k):
                if hasattr(type(vars(k)[f.name]), "__set__"):
                    return False
                break
    return True


def init_source(cls, name: str, ns: dict, frozen: bool = True) -> str:
    """The source of the __init__ @dataclass(frozen=True) writes for cls, as function `name`; the
    defaults and factories it refers to are put in ns. Fields go straight into the instance's
    __dict__ where that is the same (_stores_in_dict), else through object.__setattr__ as
    @dataclass's do."""
    direct = frozen and _stores_in_dict(cls)
    params, body = ["self"], ["    __d = self.__dict__"] if direct else []
    for f in fields(cls):
        if not f.init:
            raise TypeError(f"{cls.__name__}.{f.name}: init=False fields are not supported here")
        if f.default_factory is not MISSING:
            ns[f"{name}_f_{f.name}"] = f.default_factory
            params.append(f"{f.name}=_HAS_DEFAULT_FACTORY")
            value = f"{name}_f_{f.name}() if {f.name} is _HAS_DEFAULT_FACTORY else {f.name}"
        else:
            if f.default is not MISSING:
                ns[f"{name}_d_{f.name}"] = f.default
                params.append(f"{f.name}={name}_d_{f.name}")
            else:
                params.append(f.name)
            value = f.name
        if not frozen:  # as @dataclass writes a mutable class's __init__
            body.append(f"    self.{f.name} = {value}")
        else:
            body.append(f"    __d[{f.name!r}] = {value}" if direct else
                        f"    __dataclass_builtins_object__.__setattr__(self, {f.name!r}, {value})")
    if hasattr(cls, "__post_init__"):
        body.append("    self.__post_init__()")
    return f"def {name}({', '.join(params)}):\n" + ("\n".join(body) or "    pass") + "\n"


def compile_inits(classes, frozen: bool = True) -> None:
    """Give each class its __init__ (frozen's, or a mutable @dataclass's), all compiled by one exec()."""
    ns: dict = {"__dataclass_builtins_object__": object, "_HAS_DEFAULT_FACTORY": HAS_FACTORY}
    src = [init_source(cls, f"_init{k}", ns, frozen) for k, cls in enumerate(classes)]
    exec("\n".join(src), ns)
    for k, cls in enumerate(classes):
        init = ns[f"_init{k}"]
        init.__name__ = "__init__"
        init.__qualname__ = f"{cls.__qualname__}.__init__"
        type.__setattr__(cls, "__init__", init)


def fields_only(cls):
    """cls as a dataclass with its fields and nothing compiled (no __init__, __repr__ or __eq__, and no
    docstring built by inspect.signature: time, and nobody reads it), with its field getters."""
    if not cls.__doc__:
        cls.__doc__ = cls.__name__
    cls = dataclass(init=False, repr=False, eq=False)(cls)
    field_getters(cls)
    return cls


def _init_on_first_use(cls, frozen: bool) -> None:
    """An __init__ that compiles the class's real one (compile_inits) on its first call, then calls it:
    a class the command never builds costs no exec() at all."""

    def __init__(self, *args, **kwargs):
        compile_inits([cls], frozen=frozen)
        cls.__init__(self, *args, **kwargs)

    __init__.__qualname__ = f"{cls.__qualname__}.__init__"
    type.__setattr__(cls, "__init__", __init__)


def field_getters(cls) -> None:
    """The fields @dataclass's methods read, as getters on cls: repr'd (`_repr_names`, `_repr_get`),
    compared (`_cmp_get`) and hashed (`_hash_get`: hash=None and compare=True, or hash=True)."""
    fs = fields(cls)
    cls._repr_names = tuple(f.name for f in fs if f.repr)
    cls._repr_get = staticmethod(getter(cls._repr_names))
    cls._cmp_get = staticmethod(getter(tuple(f.name for f in fs if f.compare)))
    cls._hash_get = staticmethod(getter(tuple(f.name for f in fs if (f.compare if f.hash is None else f.hash))))


def _repr(self):
    values = self._repr_get(self)
    inner = ", ".join(f"{n}={v!r}" for n, v in zip(self._repr_names, values))
    return f"{self.__class__.__qualname__}({inner})"


def _eq(self, other):
    if other.__class__ is self.__class__:
        return self._cmp_get(self) == other._cmp_get(other)
    return NotImplemented


def _hash(self):
    return hash(self._hash_get(self))


def _setattr(self, name, value):
    raise FrozenInstanceError(f"cannot assign to field {name!r}")


def _delattr(self, name):
    raise FrozenInstanceError(f"cannot delete field {name!r}")


# what @dataclass(frozen=True) writes per class, written once (ir._Node takes them too)
FROZEN_METHODS = {"__repr__": _repr, "__eq__": _eq, "__hash__": _hash, "__setattr__": _setattr,
                  "__delattr__": _delattr}


def _set_methods(cls, methods: dict, instead: str) -> None:
    """The methods from here, on a class that defines none of them itself."""
    for name, fn in methods.items():
        if name in cls.__dict__:
            raise TypeError(f"{cls.__name__} defines {name}: use {instead}")
        type.__setattr__(cls, name, fn)


FROZEN: list[type] = []  # every class made by `frozen`, for tests/base/test_frozen.py


def frozen(cls):
    """@dataclass(frozen=True) for a class that is not subclassed (see the module's docstring)."""
    cls = fields_only(cls)
    _set_methods(cls, FROZEN_METHODS, "@dataclass(frozen=True)")
    _init_on_first_use(cls, frozen=True)
    FROZEN.append(cls)
    return cls


RECORDS: list[type] = []  # every class made by `record`, for tests/base/test_frozen.py


def record(cls):
    """@dataclass (mutable: eq=True, so unhashable) for a class that is not subclassed, without its
    start-up cost: the fields only, __repr__ and __eq__ from here, __init__ compiled on the first
    instance (as `frozen` does). tests/base/test_frozen.py proves each equal to its @dataclass twin."""
    cls = fields_only(cls)
    _set_methods(cls, {"__repr__": _repr, "__eq__": _eq}, "@dataclass")
    cls.__hash__ = None  # what @dataclass(eq=True) sets on a mutable class
    _init_on_first_use(cls, frozen=False)
    RECORDS.append(cls)
    return cls
