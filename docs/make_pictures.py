"""Make the pictures the README shows (needs the [plot] extra):

    python docs/make_pictures.py

The tree of the Table 5 topology and of the hand; the first Table 5 mechanism found from
the shipped task (seed 0), at its three task positions.
"""

from pathlib import Path

from treesynth_cas import compile, parse
from treesynth_cas.draw import draw_tree
from treesynth_cas.solver import solve
from treesynth_cas.plot import plot_mechanism
from treesynth_cas.task import builtin_task

HERE = Path(__file__).resolve().parent

if __name__ == "__main__":
    for name, topology in (("table5_tree.png", "RR-(RR,R,R)"),
                           ("hand_tree.png", "3R-(4R,4R,5R,5R,5R)")):
        draw_tree(parse(topology), HERE / name)
        print(f"wrote docs/{name}")
    task = builtin_task()
    system = compile(task.topology)
    out = solve(system, task, starts=64, jobs=1, seed=0)
    plot_mechanism(system.topology, system.mechanism(out.solutions[0].x), task.poses,
                   HERE / "table5_mechanism.png", f"{system.topology}, solution 1 of the Table 5 task")
    print("wrote docs/table5_mechanism.png")
