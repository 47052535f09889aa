import pytest
from hypothesis import given, settings, strategies as st

from treesynth_cas import TopologyError, parse
from treesynth_cas.joints import LETTERS
from treesynth_cas.parse import MAX_JOINTS
from treesynth_cas.topology import format_topology

DESIGN_EXAMPLES = ["R", "RR", "2R", "PR-(R,P)", "RR-(RR,R,R)", "2R-(2R,R,R)",
                   "3R-(4R,4R,5R,5R,5R)", "R-(R-(R,R),PR)"]


@pytest.mark.parametrize("text", DESIGN_EXAMPLES + ["(RR,R)", "HCTES", "10P", "E-(S,T)"])
def test_examples_parse_and_round_trip(text):
    t = parse(text)
    assert parse(format_topology(t)) == t
    assert format_topology(parse(format_topology(t))) == format_topology(t)


@pytest.mark.parametrize("a,b", [
    ("RR-(RR,R,R)", "2R-(2R,R,R)"),
    ("3R-(4R,4R,5R,5R,5R)", "RRR-(RRRR,4R,5R,RRRRR,5R)"),
    (" R R - ( R R , R , R ) ", "RR-(RR,R,R)"),
    ("R-(R)", "RR"),
    ("(RR)", "RR"),
    ("R-(R-(R,R))", "RR-(R,R)"),
    ("3 R", "RRR"),
])
def test_same_tree(a, b):
    assert parse(a) == parse(b)
    assert format_topology(parse(a)) == format_topology(parse(b))


def test_different_trees_differ():
    assert parse("RR-(RR,R,R)") != parse("RR-(R,RR,R)")  # branch order names the end-effectors
    assert parse("PR") != parse("RP")


def test_canonical_text():
    assert format_topology(parse("2R-(2R,R,R)")) == "RR-(RR,R,R)"
    assert format_topology(parse("RRR-(RRRR,R)")) == "3R-(4R,R)"


def test_joint_names_and_paths_follow_the_paper():
    t = parse("RR-(RR,R,R)")
    assert [j.name for j in t.joints] == ["R1", "R2", "R3", "R4", "R5", "R6"]
    paths = {ee.name: [j.name for j in ee.joints] for ee in t.end_effectors}
    assert paths == {"E1": ["R1", "R2", "R3", "R4"], "E2": ["R1", "R2", "R5"],
                     "E3": ["R1", "R2", "R6"]}
    mixed = parse("PR-(R,P)")
    assert [j.name for j in mixed.joints] == ["P1", "R2", "R3", "P4"]


@pytest.mark.parametrize("text,column,words", [
    ("", 1, "empty topology"),
    ("   ", 1, "empty topology"),
    ("X", 1, "unknown joint letter 'X'"),
    ("RR-(RX,R)", 6, "unknown joint letter 'X'"),
    ("rR", 1, "upper case: 'r' should be 'R'"),
    ("R0R", 2, "count must be at least 1"),
    ("R-()", 4, "empty parentheses"),
    ("R-(R,)", 6, "empty branch"),
    ("R-(,R)", 4, "empty branch"),
    ("R-(R,,R)", 6, "empty branch"),
    ("R-(R,R", 7, "unbalanced parentheses"),
    ("R-(R,R))", 8, "unexpected ')'"),
    ("R)", 2, "without a matching '('"),
    ("R-(R,R)-R", 8, "nothing may follow a fork"),
    ("R-(R,R)R", 8, "nothing may follow a fork"),
    ("R(R)", 2, "introduced by '-'"),
    ("R,R", 2, "',' outside a fork"),
    ("R-((R,R),R)", 4, "must start with a joint"),
    ("R3", 3, "ends too early"),
    ("R-", 3, "ends too early: expected a joint letter (R P H C T E S), a count, '(' or '['"),
    ("R*", 2, "unexpected character '*'"),
])
def test_errors_name_the_column(text, column, words):
    with pytest.raises(TopologyError) as info:
        parse(text)
    err = info.value
    assert err.column == column
    assert words in str(err)
    lines = str(err).splitlines()
    assert lines[0].startswith(f"invalid topology at column {column}:")
    assert lines[1] == "  " + text
    assert lines[2] == "  " + " " * (column - 1) + "^"


def test_not_a_string():
    with pytest.raises(TypeError):
        parse(None)


# -- property-based ---------------------------------------------------------------

chains = st.lists(st.sampled_from(list(LETTERS)), min_size=1, max_size=4).map("".join)


def _trees(depth):
    if depth == 0:
        return chains
    sub = _trees(depth - 1)
    return st.one_of(chains, st.tuples(chains, st.lists(sub, min_size=2, max_size=3)).map(
        lambda cf: f"{cf[0]}-({','.join(cf[1])})"))


trees = st.one_of(_trees(3), st.lists(_trees(2), min_size=2, max_size=3).map(
    lambda bs: f"({','.join(bs)})"))


@given(trees)
@settings(max_examples=200, deadline=None)
def test_random_trees_round_trip(text):
    joints = sum(c.isalpha() for c in text)
    if joints > MAX_JOINTS:     # the bound is a clean error, never a deep failure
        with pytest.raises(TopologyError, match=f"more than {MAX_JOINTS} joints"):
            parse(text)
        return
    t = parse(text)
    again = parse(format_topology(t))
    assert again == t
    assert [j.type for j in again.joints] == [j.type for j in t.joints]
    assert len(t.edges) == len(t.vertices) - 1          # Section 2.3, relation 1
    degrees = dict(t.graph.to_undirected().degree())
    assert all(d != 2 for v, d in degrees.items() if v != t.root)  # relation 4 (contracted)


@given(st.text(alphabet="RPHCTESrx0123-(), \t*", max_size=20))
@settings(max_examples=500, deadline=None)
def test_random_strings_raise_only_topology_error(text):
    try:
        t = parse(text)
    except TopologyError as err:
        assert 1 <= err.column <= len(text) + 1
    else:
        assert parse(format_topology(t)) == t


def test_the_parser_tables_are_cached_and_rebuilt_when_damaged(tmp_path, monkeypatch):
    import sys
    parse_module = sys.modules["treesynth_cas.parse"]      # (the package's `parse` is a function)
    monkeypatch.setenv("TREESYNTH_CACHE", str(tmp_path))
    parse_module._parser.cache_clear()
    try:
        # three texts: a text parsed once is remembered and would not reach the parser
        first = parse_module.parse_branches("RR-(RR,R,R)")
        (table,) = tmp_path.glob("parser-*.lark")
        parse_module._parser.cache_clear()
        assert parse_module.parse_branches("RR-(RR,R)") == parse_module.Branch(
            ("R", "R"), (parse_module.Branch(("R", "R")), parse_module.Branch(("R",))))
        table.write_bytes(b"not a pickle")
        parse_module._parser.cache_clear()
        assert parse_module.parse_branches("RR-(RR, R,R)") == first       # built again
        assert table.read_bytes() != b"not a pickle"
        with pytest.raises(TopologyError, match="column 7"):
            parse_module.parse_branches("RR-(RX")
    finally:
        parse_module._parser.cache_clear()


def test_a_text_parsed_once_is_remembered_and_errors_are_not(tmp_path, monkeypatch):
    """The second parse of a text reads the cache folder (no Lark import: see
    test_codegen's warm solve); a damaged memo is parsed again, an error is never kept."""
    import json
    import sys
    parse_module = sys.modules["treesynth_cas.parse"]
    monkeypatch.setenv("TREESYNTH_CACHE", str(tmp_path))
    first = parse_module.parse_branches("3R-(4R,4R,5R)")
    (memo,) = tmp_path.glob("parsed-*.json")
    assert list(json.loads(memo.read_text())) == ["3R-(4R,4R,5R)"]
    monkeypatch.setattr(parse_module, "_parser", None)       # the parser is not called
    assert parse_module.parse_branches("3R-(4R,4R,5R)") == first
    monkeypatch.undo()
    monkeypatch.setenv("TREESYNTH_CACHE", str(tmp_path))
    memo.write_text(json.dumps({"3R-(4R,4R,5R)": [["Q"], []], "RR-(RX": [["R"], []]}))
    assert parse_module.parse_branches("3R-(4R,4R,5R)") == first          # parsed again
    with pytest.raises(TopologyError, match="column 7"):
        parse_module.parse_branches("RR-(RX")          # what the memo says is never an error's
