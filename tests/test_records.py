"""Records behave as the dataclasses they replace (treesynth_cas/records.py)."""

import dataclasses

import pytest

from treesynth_cas.records import FrozenRecordError, field, record


def _pair(frozen):
    """The same class as a dataclass and as a record."""
    def body(make_field):
        class C:
            """doc"""
            name: str
            kind: str = "R"
            items: list = make_field(default_factory=list)
            hidden: object = make_field(default=None, repr=False, compare=False)
        return C
    dc = dataclasses.dataclass(frozen=frozen)(body(dataclasses.field))
    rc = record(frozen=frozen)(body(field))
    return dc, rc


@pytest.mark.parametrize("frozen", [False, True])
@pytest.mark.parametrize("args, kwargs", [(("a",), {}), (("a", "P"), {"items": [1]}),
                                          ((), {"name": "b", "hidden": 3}),
                                          (("a", "R", [2], 5), {})])
def test_a_record_is_built_shown_and_compared_as_its_dataclass(frozen, args, kwargs):
    dc, rc = _pair(frozen)
    d, r = dc(*args, **kwargs), rc(*args, **kwargs)
    assert repr(r).replace(rc.__qualname__, "X") == repr(d).replace(dc.__qualname__, "X")
    assert r == rc(*args, **kwargs) and (d == dc(*args, **kwargs))
    other = rc("zz")
    assert (r == other) == (d == dc("zz"))
    assert r.__eq__(d) is NotImplemented          # another class: never equal
    assert vars(r) == vars(d)
    if frozen:
        def hashed(v):                # hashable where its compared fields are
            try:
                return hash(v)
            except TypeError:
                return TypeError
        assert (hashed(r) is TypeError) == (hashed(d) is TypeError)
        assert hashed(r) == hashed(rc(*args, **kwargs))
        with pytest.raises(FrozenRecordError):
            r.name = "c"
        with pytest.raises(AttributeError):
            del r.kind
    else:
        with pytest.raises(TypeError):
            hash(r)
        r.name = "c"
        assert r.name == "c"


def test_each_record_gets_its_own_default_list_and_the_class_keeps_plain_defaults():
    _, rc = _pair(False)
    a, b = rc("a"), rc("b")
    a.items.append(1)
    assert b.items == [] and rc.kind == "R" and not hasattr(rc, "name")


@pytest.mark.parametrize("call, message", [
    (lambda C: C(), "missing 'name'"),
    (lambda C: C("a", "R", [], None, 5), "takes 4 arguments"),
    (lambda C: C("a", name="b"), "'name' twice"),
    (lambda C: C("a", colour=1), "no field 'colour'"),
])
def test_wrong_arguments_say_which(call, message):
    _, rc = _pair(True)
    with pytest.raises(TypeError, match=message):
        call(rc)


def test_what_the_class_writes_itself_stays():
    @record(frozen=True)
    class Named:
        name: str

        def __repr__(self):
            return f"<{self.name}>"

        def __eq__(self, other):
            return isinstance(other, Named) and self.name.lower() == other.name.lower()

        __hash__ = object.__hash__
    assert repr(Named("A")) == "<A>" and Named("A") == Named("a")
    assert Named.__hash__ is object.__hash__
