"""Make the pictures the README shows (needs the [plot] extra):

    python docs/make_pictures.py
"""

from pathlib import Path

from treesynth_cas import parse
from treesynth_cas.draw import draw_tree

HERE = Path(__file__).resolve().parent

if __name__ == "__main__":
    for name, topology in (("table5_tree.png", "RR-(RR,R,R)"),
                           ("hand_tree.png", "3R-(4R,4R,5R,5R,5R)")):
        draw_tree(parse(topology), HERE / name)
        print(f"wrote docs/{name}")
