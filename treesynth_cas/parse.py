"""Topology text -> nested branches, with positioned errors (DESIGN.md section 2).

The grammar is the data file ``grammar/topology.lark``; this module loads it
with Lark (LALR), turns the parse tree into :class:`Branch` objects with a
Transformer, and turns every Lark error into a :class:`TopologyError` that
names the column, shows the text with a caret under the fault and says what
was expected there.  Which joint letters exist is read from the joint registry.

A text that parsed once is remembered in the cache folder (``parsed-<hash>.json``,
the hash of the package version, the grammar and this module and the joint
registry): a warm ``treesynth solve`` then imports no Lark at all, whose modules
cost 60 ms of a 0.8 s run (docs/speed.md).  Only texts that parsed are kept, so
every error still comes from the parser.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

from .joints import JOINTS, LETTERS
from .records import record


# Bounds (README, "Interruptions, bad input and bounds"): a longer text, more joints or
# deeper forks than any articulated system needs would only exhaust the rank engine or
# the recursion.
MAX_TEXT = 1000
MAX_JOINTS = 64
MAX_DEPTH = 16
_SHOWN = 72          # characters of the text shown around the fault


def _escaped(text: str) -> str:
    return "".join(c if c.isprintable() else json.dumps(c)[1:-1] for c in text)


class TopologyError(ValueError):
    """A topology string that does not parse, with the 1-based column of the fault
    (characters from the start of the text, newlines included).  The text is shown
    with control characters escaped and a caret under the fault."""

    def __init__(self, reason: str, text: str, column: int):
        self.reason = reason
        self.text = text
        self.column = column
        shown, before = _escaped(text), len(_escaped(text[:max(column, 1) - 1]))
        if len(shown) > _SHOWN:
            lo = max(0, min(before - _SHOWN // 2, len(shown) - _SHOWN))
            head = "..." if lo else ""
            tail = "..." if lo + _SHOWN < len(shown) else ""
            shown, before = head + shown[lo:lo + _SHOWN] + tail, before - lo + len(head)
        super().__init__(f"invalid topology at column {column}: {reason}\n  {shown}\n"
                         f"  {' ' * before}^")


@record(frozen=True)
class Loop:
    """A kinematic loop written where a chain may stand (``[3R|3R]``, Section 5.1): its
    two paths between the same two bodies, each a chain of joint letters, and the column
    of its ``[``."""

    paths: tuple
    column: int = 0


def has_loops(branch) -> bool:
    """Does a parsed text hold a kinematic loop anywhere?"""
    return any(isinstance(c, Loop) for c in branch.chain) or \
        any(has_loops(b) for b in branch.children)


class _Letters(tuple):
    """A chain's letters and the column of its first one (for a loop's messages)."""

    column = 0


@record(frozen=True)
class Branch:
    """A serial chain of joint letters followed by the branches that fork from its end.

    ``origins`` optionally names, for each letter, the joint it came from when
    a tree is re-rooted or cut into subgraphs: ``(original name, reversed)``,
    and ``leaf`` the end-effector (or ``base``) that a leaf stands for.
    """

    chain: tuple
    children: tuple = ()
    origins: tuple = ()
    leaf: str = None


def grammar_path():
    """Where the grammar is read from: inside the installed package, or (running
    from a source checkout) ``grammar/topology.lark`` at the top of the repository."""
    installed = Path(__file__).resolve().parent / "grammar" / "topology.lark"
    if installed.is_file():
        return installed
    return Path(__file__).resolve().parent.parent / "grammar" / "topology.lark"


def _grammar_text() -> str:
    return grammar_path().read_text()


@lru_cache(maxsize=1)
def _parser():
    """The LALR parser, its tables kept in the cache folder: building them takes
    75 ms, loading them 2 ms (docs/speed.md); a missing, stale or
    unreadable table file is built again."""
    import lark

    from .files import cache_root, sha256, write_bytes
    text = _grammar_text()
    key = sha256(f"{lark.__version__}\n{text}".encode()).hexdigest()[:16]
    path = cache_root() / f"parser-{key}.lark"
    try:
        import io
        from .files import read_regular
        return lark.Lark.load(io.BytesIO(read_regular(path, "parser table")))
    except Exception:           # not there yet, or damaged: build it (pickle raises anything)
        pass
    parser = lark.Lark(text, parser="lalr", start="start")
    try:
        import io
        buf = io.BytesIO()
        parser.save(buf)
        write_bytes(path, buf.getvalue())
    except Exception:           # a read-only cache costs 75 ms a run, nothing else
        pass
    return parser


_JOINT_LIST = ", ".join(f"{j.letter} ({j.name})" for j in JOINTS.values())

_TERMINALS = {
    "JOINT": f"a joint letter ({' '.join(LETTERS)})",
    "COUNT": "a count",
    "MINUS": "'-'",
    "LPAR": "'('",
    "RPAR": "')'",
    "COMMA": "','",
    "LSQB": "'['",
    "RSQB": "']'",
    "VBAR": "'|'",
    "$END": "the end of the text",
}


def _describe(expected) -> str:
    names = sorted({_TERMINALS.get(e, e) for e in expected},
                   key=lambda n: list(_TERMINALS.values()).index(n) if n in _TERMINALS.values() else 99)
    if len(names) == 1:
        return names[0]
    return ", ".join(names[:-1]) + " or " + names[-1]


@lru_cache(maxsize=1)
def _transformer():
    """The Transformer class, made on first use (it needs Lark)."""
    import lark

    class ToBranches(_ToBranches, lark.Transformer):
        pass
    return ToBranches


class _ToBranches:
    def __init__(self, text: str):
        super().__init__()
        self.text = text
        self.joints = 0

    def item(self, children):
        *count, letter = children
        n = 1
        if count:
            where = count[0].start_pos + 1
            digits = str(count[0]).lstrip("0")
            if len(digits) > 3 or int(digits or 0) > MAX_JOINTS:
                raise TopologyError(f"a joint count of at most {MAX_JOINTS}", self.text, where)
            n = int(digits or 0)
            if n == 0:
                raise TopologyError("a joint count must be at least 1", self.text, where)
        self.joints += n
        if self.joints > MAX_JOINTS:
            raise TopologyError(f"more than {MAX_JOINTS} joints", self.text,
                                (count[0] if count else letter).start_pos + 1)
        if letter not in JOINTS:
            if letter.upper() in JOINTS:
                reason = f"joint letters are upper case: '{letter}' should be '{letter.upper()}'"
            else:
                reason = f"unknown joint letter '{letter}'; the joints are {_JOINT_LIST}"
            raise TopologyError(reason, self.text, letter.start_pos + 1)
        out = _Letters((str(letter),) * n)
        out.column = (count[0] if count else letter).start_pos + 1
        return out

    def chain(self, items):
        out = _Letters(letter for item in items for letter in item)
        out.column = items[0].column
        return out

    def loop(self, paths):
        at = max(paths[0].column - 1, 1)
        if len(paths) != 2:
            where = paths[2].column if len(paths) > 2 else at
            raise TopologyError(f"a loop has two paths between the same two bodies, "
                                f"'[A|B]'; this one has {len(paths)}"
                                + ("" if len(paths) > 1 else ": write its second path after '|'"),
                                self.text, where)
        return Loop(tuple(tuple(p) for p in paths), at)

    def part(self, children):
        return children[0]

    def fork(self, trees):
        return tuple(trees)

    def tree(self, children):
        *parts, last = children
        fork = ()
        if not isinstance(last, (_Letters, Loop)):
            fork = last
        else:
            parts.append(last)
        chain = []
        for p in parts:
            chain += [p] if isinstance(p, Loop) else list(p)
        return Branch(tuple(chain), fork)

    def start(self, children):
        return children[0]

    def base_fork(self, children):
        return Branch((), children[0])


def _column_of_end(text: str) -> int:
    return len(text.rstrip()) + 1


def _syntax_error(err, text: str) -> TopologyError:
    """A :class:`TopologyError` for Lark's ``UnexpectedInput`` ``err``."""
    import lark
    if isinstance(err, lark.exceptions.UnexpectedCharacters):
        ch = _escaped(text[err.pos_in_stream])
        return TopologyError(f"unexpected character '{ch}': expected {_describe(err.allowed)}",
                             text, err.pos_in_stream + 1)
    if isinstance(err, lark.exceptions.UnexpectedToken):
        tok = err.token
        expected = set(err.expected)
        if tok.type == "$END":
            column = _column_of_end(text)
            if not text.strip():
                return TopologyError("empty topology: expected a joint letter or '('", text, 1)
            if "RSQB" in expected or "VBAR" in expected:
                return TopologyError("unbalanced brackets: a loop's '[' is not closed "
                                     f"(expected {_describe(expected)})", text, column)
            if "RPAR" in expected and text.count("(") > text.count(")"):
                return TopologyError("unbalanced parentheses: a '(' is not closed "
                                     f"(expected {_describe(expected)})", text, column)
            return TopologyError(f"the text ends too early: expected {_describe(expected)}",
                                 text, column)
        column = tok.start_pos + 1
        before = text[:tok.start_pos].rstrip()
        if before.endswith(")") and tok.type in ("MINUS", "JOINT", "COUNT", "LPAR"):
            return TopologyError("nothing may follow a fork's ')' except ',' or ')': "
                                 "a fork ends the chain it follows", text, column)
        if tok.type == "RPAR" and "RPAR" not in expected and text[:tok.start_pos].count("(") == 0:
            return TopologyError("')' without a matching '('", text, column)
        if tok.type in ("VBAR", "RSQB") and before.endswith(("[", "|")):
            return TopologyError("an empty path in a loop: each path is a chain of joints",
                                 text, column)
        if tok.type == "VBAR" and "VBAR" not in expected or \
                tok.type == "VBAR" and text[:tok.start_pos].count("[") <= \
                text[:tok.start_pos].count("]"):
            return TopologyError("'|' outside a loop: a loop's two paths are written in "
                                 "brackets, '[A|B]'", text, column)
        if tok.type == "RSQB" and "RSQB" not in expected:
            return TopologyError("']' without a matching '['", text, column)
        if tok.type == "LSQB" and "MINUS" in expected:
            return TopologyError("a loop is joined to the chain before it by '-': "
                                 "'R-[RR|RR]'", text, column)
        if tok.type == "LPAR" and before.endswith("("):
            return TopologyError("a branch must start with a joint, not with another fork", text, column)
        if tok.type in ("COMMA", "RPAR") and before.endswith(("(", ",")):
            what = "empty parentheses" if before.endswith("(") and tok.type == "RPAR" else "an empty branch"
            return TopologyError(f"{what}: expected {_describe(expected)}", text, column)
        if tok.type == "LPAR" and "MINUS" in expected:
            return TopologyError("a fork must be introduced by '-' after the chain it follows: "
                                 f"expected {_describe(expected)}", text, column)
        if tok.type == "COMMA" and "COMMA" not in expected:
            return TopologyError("',' outside a fork: branches are listed inside '-( ... )'",
                                 text, column)
        return TopologyError(f"unexpected '{tok}': expected {_describe(expected)}", text, column)
    return TopologyError(str(err), text, (getattr(err, "pos_in_stream", 0) or 0) + 1)


def _check_size(text: str) -> None:
    """Refuse, before parsing, what the bounds exclude: the text's length and the depth
    of its forks (the tree is built recursively)."""
    if len(text) > MAX_TEXT:
        raise TopologyError(f"the text is longer than {MAX_TEXT} characters", text, MAX_TEXT + 1)
    depth = 0
    for i, ch in enumerate(text):
        depth += (ch == "(") - (ch == ")")
        if depth > MAX_DEPTH:
            raise TopologyError(f"forks nest more than {MAX_DEPTH} deep", text, i + 1)


MEMO_ENTRIES = 256      # texts remembered; the oldest go first


@lru_cache(maxsize=1)
def _memo_key() -> str:
    from . import __version__
    from .files import sha256
    here = Path(__file__).resolve().parent
    h = sha256(__version__.encode())
    for part in (_grammar_text().encode(), (here / "parse.py").read_bytes(),
                 (here / "joints.py").read_bytes()):
        h.update(sha256(part).digest())
    return h.hexdigest()[:16]


def _memo_path() -> Path:
    from .files import cache_root
    return cache_root() / f"parsed-{_memo_key()}.json"


def _to_json(b: Branch) -> list:
    return [list(b.chain), [_to_json(c) for c in b.children]]


def _from_json(v) -> Branch:
    chain, children = v
    if not (isinstance(chain, list) and all(isinstance(c, str) and c in JOINTS for c in chain)):
        raise ValueError("not a chain of joint letters")
    return Branch(tuple(chain), tuple(_from_json(c) for c in children))


def _branch_text(b: Branch) -> str:
    inner = ",".join(_branch_text(c) for c in b.children)
    return "".join(b.chain) + (("-(" if b.chain else "(") + inner + ")" if b.children else "")


def _expanded(text: str):
    """The text with its counts written out (``3R`` -> ``RRR``), or None if it has
    anything but letters, digits and ``-(),``: what a remembered tree must print as."""
    import re
    if not re.fullmatch(r"[A-Z0-9(),\-]+", text):
        return None
    return re.sub(r"(\d+)([A-Z])", lambda mt: mt.group(2) * int(mt.group(1)), text)


def _memo() -> dict:
    from .files import read_regular
    try:
        memo = json.loads(read_regular(_memo_path(), "remembered topologies"))
        return memo if isinstance(memo, dict) else {}
    except (OSError, ValueError):       # (FileError is a ValueError)
        return {}


def _remember(text: str, branch: Branch, memo: dict) -> None:
    """Add the text to the memo file, whole or not at all but without the fsync of the
    files the user keeps (a lost memo costs one parse)."""
    from .files import FileError, write_bytes
    memo.pop(text, None)
    memo[text] = _to_json(branch)
    while len(memo) > MEMO_ENTRIES:
        memo.pop(next(iter(memo)))
    try:
        write_bytes(_memo_path(), json.dumps(memo, separators=(",", ":")).encode(), durable=False)
    except FileError:           # a read-only cache costs Lark's import, nothing else
        pass


def parse_branches(text: str) -> Branch:
    """Parse topology text into nested :class:`Branch` objects (not yet contracted)."""
    if not isinstance(text, str):
        raise TypeError(f"a topology is a string, not {type(text).__name__}")
    if not text.strip():
        raise TopologyError("empty topology: expected a joint letter or '('", text, 1)
    _check_size(text)
    memo = _memo()
    if text in memo:
        try:
            branch = _from_json(memo[text])
            if _branch_text(branch) == _expanded(text):      # else damaged: parse again
                return branch
        except (TypeError, ValueError, RecursionError):
            pass
    import lark
    try:
        tree = _parser().parse(text)
    except lark.exceptions.UnexpectedInput as err:
        raise _syntax_error(err, text) from None
    try:
        branch = _transformer()(text).transform(tree)
    except lark.exceptions.VisitError as err:
        if isinstance(err.orig_exc, TopologyError):
            raise err.orig_exc from None
        raise
    if not has_loops(branch):           # (the memo holds trees only)
        _remember(text, branch, memo)
    return branch
