"""The rooted-tree picture: real files, read back by real parsers."""

import xml.etree.ElementTree as ET

import pytest

from treesynth_cas import parse
from treesynth_cas.cli import main

pytest.importorskip("matplotlib")

from treesynth_cas.draw import tree_layout  # noqa: E402


@pytest.mark.parametrize("topology", ["RR-(RR,R,R)", "3R-(4R,4R,5R,5R,5R)", "(RR,R-(P,C))", "R"])
def test_layout_puts_leaves_in_order_and_parents_above_their_children(topology):
    t = parse(topology)
    pos = tree_layout(t)
    assert [pos[ee.vertex][0] for ee in t.end_effectors] == list(range(t.b))
    for e in t.edges:
        assert pos[e.head][1] == pos[e.tail][1] - 1
    assert pos[t.root] == (pos[t.root][0], 0)


def test_png_is_a_picture(tmp_path, capsys):
    out = tmp_path / "tree.png"
    assert main(["draw", "3R-(4R,4R,5R,5R,5R)", "-o", str(out)]) == 0
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert 600 <= width <= 3000 and 300 <= height <= 2000
    assert "7 vertices, 6 edges, 5 end-effectors" in capsys.readouterr().out


def test_svg_names_every_vertex_edge_and_end_effector(tmp_path):
    import matplotlib
    out = tmp_path / "tree.svg"
    with matplotlib.rc_context({"svg.fonttype": "none"}):      # text kept as text
        assert main(["draw", "RR-(RR,R,R)", "--root", "E2", "-o", str(out)]) == 0
    text = " ".join(el.text or "" for el in ET.parse(out).iter() if el.tag.endswith("text"))
    for word in ["V1", "V5", "e1: R", "e4: R", "E1", "E3", "root (E2)", "R-(RR,RR,R)"]:
        assert word in text, word


@pytest.mark.parametrize("argv,words", [
    (["draw", "RR", "-o", "tree.gif"], "a picture is written as .png, .svg, .pdf"),
    (["draw", "RR-(X)", "-o", "tree.png"], "column 5"),
    (["draw", "RR", "--root", "E7", "-o", "tree.png"], "--root E7"),
    (["draw", "RR", "-o", "/dev/null/x.png"], "is not a directory"),
])
def test_bad_draw_input(argv, words, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert words in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
