"""Records: the part of :mod:`dataclasses` the package uses, without its start-up cost.

``dataclasses`` writes each class's ``__init__``, ``__repr__`` and ``__eq__`` (and a
frozen class's ``__setattr__``, ``__delattr__`` and ``__hash__``) as source text and
compiles it: about 1 ms a class here, 16.6 ms of a warm ``treesynth solve`` for the 16
classes it imports (2026-12-17, docs/speed.md).  :func:`record` gives the same methods
as functions over the class's field list, made in microseconds: fields from the
class's annotations in order, defaults, :func:`field` (``default``,
``default_factory``, ``repr``, ``compare``), ``frozen``, equality between instances of
the same class on the compared fields, a frozen record hashed by them and a mutable
one unhashable, as dataclasses does.
"""

from __future__ import annotations

_MISSING = object()


class FrozenRecordError(AttributeError):
    """An assignment to a field of a frozen record."""


class Field:
    __slots__ = ("name", "default", "default_factory", "repr", "compare")

    def __init__(self, default=_MISSING, default_factory=_MISSING, repr=True, compare=True):
        self.name = None
        self.default, self.default_factory = default, default_factory
        self.repr, self.compare = repr, compare


def field(*, default=_MISSING, default_factory=_MISSING, repr: bool = True,
          compare: bool = True) -> Field:
    """A field's default (or a function making it per instance), and whether it shows in
    the repr and counts in equality."""
    return Field(default, default_factory, repr, compare)


def record(cls=None, *, frozen: bool = False):
    """Make ``cls`` a record (as ``@dataclass`` or ``@dataclass(frozen=True)``)."""
    def wrap(cls):
        fields = []
        for name in cls.__dict__.get("__annotations__", {}):
            f = cls.__dict__.get(name, _MISSING)
            if not isinstance(f, Field):
                f = Field(default=f)
            f.name = name
            if f.default is _MISSING:
                if name in cls.__dict__:
                    delattr(cls, name)
            else:
                setattr(cls, name, f.default)
            fields.append(f)
        _build(cls, tuple(fields), frozen)
        return cls
    return wrap if cls is None else wrap(cls)


def _build(cls, fields: tuple, frozen: bool) -> None:
    names = tuple(f.name for f in fields)
    compared = tuple(f.name for f in fields if f.compare)
    shown = tuple(f.name for f in fields if f.repr)
    put = object.__setattr__ if frozen else setattr

    def __init__(self, *args, **kwargs):
        if len(args) > len(fields):
            raise TypeError(f"{cls.__name__}() takes {len(fields)} arguments, "
                            f"{len(args)} given")
        for f, value in zip(fields, args):
            if f.name in kwargs:
                raise TypeError(f"{cls.__name__}() got {f.name!r} twice")
            put(self, f.name, value)
        for f in fields[len(args):]:
            if f.name in kwargs:
                value = kwargs.pop(f.name)
            elif f.default is not _MISSING:
                value = f.default
            elif f.default_factory is not _MISSING:
                value = f.default_factory()
            else:
                raise TypeError(f"{cls.__name__}() is missing {f.name!r}")
            put(self, f.name, value)
        if kwargs:
            raise TypeError(f"{cls.__name__}() has no field {next(iter(kwargs))!r}")

    def __repr__(self):
        return f"{type(self).__qualname__}(" + ", ".join(
            f"{n}={getattr(self, n)!r}" for n in shown) + ")"

    def __eq__(self, other):
        if other.__class__ is not self.__class__:
            return NotImplemented
        return tuple(getattr(self, n) for n in compared) == \
            tuple(getattr(other, n) for n in compared)

    own = cls.__dict__          # what the class writes itself stays, as with dataclasses
    for name, fn in (("__init__", __init__), ("__repr__", __repr__), ("__eq__", __eq__)):
        if name not in own:
            setattr(cls, name, fn)
    cls.__record_fields__ = names
    explicit_hash = "__hash__" in own and not (own["__hash__"] is None and "__eq__" in own)
    if frozen:
        def __setattr__(self, name, value):
            raise FrozenRecordError(f"cannot assign to field {name!r} of a frozen "
                                    f"{cls.__name__}")

        def __delattr__(self, name):
            raise FrozenRecordError(f"cannot delete field {name!r} of a frozen {cls.__name__}")

        def __hash__(self):
            return hash(tuple(getattr(self, n) for n in compared))
        cls.__setattr__, cls.__delattr__ = __setattr__, __delattr__
        if not explicit_hash:
            cls.__hash__ = __hash__
    elif not explicit_hash:
        cls.__hash__ = None
    for fn in (__init__, __eq__, __repr__):
        fn.__qualname__ = f"{cls.__qualname__}.{fn.__name__}"
