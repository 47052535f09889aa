"""The ``treesynth`` command line: every subcommand, its options and their types."""

from __future__ import annotations

import argparse

from . import design, results
from . import solve as solve_command
from .common import EXAMPLE_TOPOLOGY, _nonempty, _Parser, _positive, _whole


# the orders of criteria.ORDERS (not imported: it brings numpy and the geometry to every
# command's parser; tests/test_criteria.py checks the two agree)
SORTS = ["compact", "travel", "singularity", "clearance", "size", "step", "speed"]

CON_HELP = ('a design constraint between joint axes, repeatable: the kind, the joints, then any numbers: "parallel R4 R5 R6", "perpendicular R1 R2", "intersect R1 R2", "concurrent R1 R2 R3", "direction R1 0 0 1", "through R2 0.5 0 0", "line R1 PX PY PZ VX VY VZ", "distance R3 R4 0.04", "angle R1 R2 30" (degrees)')


def build_parser(only: str = None) -> argparse.ArgumentParser:
    """The parser of every command, or of ``only`` that one (a run names its command
    first: building the ten commands' parsers took 8 ms of a warm ``treesynth solve``,
    most of it argparse's gettext lookups; docs/speed.md)."""
    from .. import __version__
    from ..parse import MAX_JOINTS
    from ..task import MAX_POSITIONS
    p = _Parser(
        prog="treesynth",
        description="Kinematic synthesis of tree-topology articulated systems "
                    "(Simo-Serra & Perez-Gracia), compiled to CasADi.",
        epilog="Exit status: 0 done; 1 a check failed, the output had to go elsewhere or was "
               "lost, or the run lost its workers or its Dask scheduler (what was found is "
               "kept); 2 bad input (one message says what and where); 128 + N stopped by signal "
               "N, SIGINT, SIGTERM or SIGHUP (what was found is kept). Put -- before a topology "
               "that starts with '-'. "
               f"Bounds: {MAX_JOINTS} joints, {MAX_POSITIONS} positions.")
    p.add_argument("--version", action="version", version=f"treesynth_cas {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, add in COMMANDS.items():
        if only is None or name == only:
            add(sub)
    return p


def _positions():
    from ..task import MAX_POSITIONS
    return _whole(2, MAX_POSITIONS, "positions")


# the argument types several commands share
_TYPES = {"positions": _positions, "seed": lambda: _whole(0, 2 ** 63 - 1, "a seed"),
          "output": lambda: _nonempty("the output name")}


def _parse(sub) -> None:
    sp = sub.add_parser("parse", help="parse a topology and show its rooted tree and matrices")
    sp.add_argument("topology", nargs="?", default=EXAMPLE_TOPOLOGY,
                    help=f"topology text, e.g. 'RR-(RR,R,R)' (default: the paper's hand "
                         f"{EXAMPLE_TOPOLOGY})")
    sp.add_argument("--root", metavar="EJ", type=_nonempty("--root"),
                    help="re-root the tree at end-effector EJ (Eq. 1)")
    sp.add_argument("--json", action="store_true", help="print a JSON object instead of text")
    sp.set_defaults(func=design.cmd_parse)


def _draw(sub) -> None:
    sd = sub.add_parser("draw", help="draw the contracted rooted tree (Fig. 4) as .png, .svg "
                                     "or .pdf (needs the [plot] extra)")
    sd.add_argument("topology")
    sd.add_argument("--root", metavar="EJ", type=_nonempty("--root"),
                    help="re-rooted at end-effector EJ (Eq. 1)")
    sd.add_argument("-o", "--output", type=_nonempty("the output name"), required=True,
                    help="picture to write: .png, .svg or .pdf")
    sd.set_defaults(func=design.cmd_draw)


def _analyze(sub) -> None:
    sa = sub.add_parser("analyze", help="counts, edge conditions and solvability (Sections 4-8)")
    sa.add_argument("topology", nargs="?", default=EXAMPLE_TOPOLOGY,
                    help=f"topology text (default: {EXAMPLE_TOPOLOGY})")
    sa.add_argument("--json", action="store_true", help="print a JSON object instead of text")
    sa.add_argument("--constraint", action="append", metavar="'KIND JOINT... [NUMBER...]'",
                    help=CON_HELP)
    sa.add_argument("--velocities", type=_whole(0, 100, "a number of velocities"), default=0,
                    metavar="V", help="a mixed task: V velocity specifications per end-effector "
                                      "(Section 6.1): how many positions remain")
    sa.add_argument("--accelerations", type=_whole(0, 100, "a number of accelerations"),
                    default=0, metavar="A", help="and A acceleration specifications (each at a "
                                                 "position with a velocity)")
    sa.set_defaults(func=design.cmd_analyze)


def _task(sub) -> None:
    positions = _TYPES["positions"]()
    seed = _TYPES["seed"]()
    output = _TYPES["output"]()
    st = sub.add_parser("task", help="a random feasible task: a random mechanism's poses")
    st.add_argument("topology")
    st.add_argument("-m", "--positions", dest="m", type=positions,
                    help="positions (default: the derived m, less the rate specifications)")
    st.add_argument("--velocities", type=_whole(0, 100, "a number of velocities"), default=0,
                    metavar="V", help="a mixed task: also each end-effector's velocity at V "
                                      "positions spread over the task, from random joint rates")
    st.add_argument("--accelerations", type=_whole(0, 100, "a number of accelerations"),
                    default=0, metavar="A",
                    help="and its acceleration at the first A of those positions")
    st.add_argument("--seed", type=seed, default=0)
    st.add_argument("--scale", type=_positive(1e4, "a scale"), default=1.0,
                    help="size of the box the joint axes and poses are drawn in (default 1)")
    st.add_argument("--smooth", action="store_true",
                    help="the joint values move smoothly through the positions (a ramp and a "
                         "half sine each), as a recorded motion does, instead of at random")
    st.add_argument("--grasp", action="store_true",
                    help="instead of a mechanism of the topology: a human hand (cm; wrist, then "
                         "index, middle, ring, little and the thumb last, as many as the tree "
                         "has branches) closing a grasp through the -m frames, its fingertip "
                         "frames with --noise; the hand written beside the task")
    st.add_argument("--noise", type=_positive(10.0, "a noise", zero=True), metavar="CM",
                    help="--grasp: each recorded position's noise, cm a coordinate (default "
                         "0.02; orientations noise/5 rad)")
    st.add_argument("-o", "--output", type=output, required=True, help="task file to write")
    st.add_argument("--constraint", action="append", metavar="'KIND JOINT... [NUMBER...]'",
                    help=CON_HELP + "; written into the task file")
    st.set_defaults(func=design.cmd_task)


def _compile(sub) -> None:
    positions = _TYPES["positions"]()
    output = _TYPES["output"]()
    sc = sub.add_parser("compile", help="generate and build C for the design equations")
    sc.add_argument("topology")
    sc.add_argument("-m", type=positions, help="positions (default: the derived m)")
    sc.add_argument("-o", "--output", type=output, required=True, help="directory to write")
    sc.add_argument("--cflags", help="compiler flags (default: -O1, the fastest code by measurement)")
    sc.add_argument("--force", action="store_true", help="regenerate even if up to date")
    sc.add_argument("--constraint", action="append", metavar="'KIND JOINT... [NUMBER...]'",
                    help=CON_HELP + "; recorded in the manifest")
    sc.add_argument("--velocities", type=_whole(0, 100, "a number of velocities"), default=0,
                    metavar="V", help="a mixed task's equations: velocity rows at V positions "
                                      "spread over the task, as `treesynth task --velocities` "
                                      "places them (default -m: the derived m less V + A)")
    sc.add_argument("--accelerations", type=_whole(0, 100, "a number of accelerations"),
                    default=0, metavar="A",
                    help="and acceleration rows at the first A of those positions")
    sc.set_defaults(func=design.cmd_compile)


def _solve(sub) -> None:
    seed = _TYPES["seed"]()
    output = _TYPES["output"]()
    so = sub.add_parser("solve", help="find every mechanism that reaches a task exactly "
                                      "(default: the paper's Table 5 task)")
    so.add_argument("topology", nargs="?", help="topology (default: the task file's)")
    so.add_argument("task", nargs="?", help="task file (default: the paper's Table 5 task)")
    so.add_argument("--constraint", action="append", metavar="'KIND JOINT... [NUMBER...]'",
                    help=CON_HELP + "; added to the task file's own")
    so.add_argument("--starts", type=_whole(1, 10 ** 9, "starts"), default=256,
                    help="random starts (default 256)")
    so.add_argument("--time-limit", type=_positive(1e7, "a time limit"), metavar="S",
                    help="stop after S seconds (also inside a start)")
    so.add_argument("--until-distinct", type=_whole(1, 10 ** 6, "a number of solutions"),
                    metavar="K", help="stop once K distinct solutions are known")
    so.add_argument("--jobs", type=_whole(1, 256, "processes"),
                    help="processes (default: every core; 1 runs in this process); with --dask "
                         "the local cluster's workers")
    where = so.add_mutually_exclusive_group()
    where.add_argument("--dask", action="store_true",
                       help="run the starts on a local Dask cluster of --jobs worker processes "
                            '(pip install "treesynth_cas[dask]")')
    where.add_argument("--scheduler", metavar="ADDRESS", type=_nonempty("the scheduler address"),
                       help="run the starts on the Dask cluster of this scheduler "
                            "(tcp://HOST:PORT, as `dask scheduler` prints it)")
    where.add_argument("--scheduler-file", metavar="FILE", type=_nonempty("the scheduler file"),
                       help="the same, the scheduler named in the file `dask scheduler "
                            "--scheduler-file FILE` wrote")
    so.add_argument("--seed", type=seed, default=0)
    so.add_argument("--method", choices=["auto", "oriented", "lm", "ipopt", "continuation", "staged",
                                         "fit", "fit-continued"],
                    default="auto",
                    help="local method (default auto: oriented -- LM on the rotations first, then "
                         "on everything -- up to 400 unknowns, staged -- position by position "
                         "through underdetermined systems -- above; each measured best there; "
                         "more positions than m: fit -- Ipopt's least squares with every line "
                         "a line and the joint ranges and steps held; fit-continued: the same "
                         "from fewer positions to all)")
    so.add_argument("--no-combine", dest="combine", action="store_false",
                    help="do not combine solutions that move a body alike (by default the "
                         "branches below such a body are exchanged between them, and each "
                         "mechanism so made is verified like a start's)")
    so.add_argument("--no-partners", dest="partners", action="store_false",
                    help="do not solve a root's parts again with the rest held (by default, "
                         "for oriented and lm, each part of two or more joints is re-solved "
                         "from a few random draws of its joints, and its other roots are "
                         "the start's solutions too)")
    so.add_argument("--sort", choices=SORTS,
                    default=None, help="order of the solutions (default compact: the "
                    "smallest max |s0| first; below m with --optimize, its criterion; size: "
                    "the longest link, whatever the origin; step: the "
                    "largest joint step between neighbouring positions; speed, a mixed "
                    "task: the fastest joint rate); another order also writes --criteria")
    cond = so.add_argument_group(
        "motion conditions", "what a design must do to be built and driven; at the topology's "
        "m the designs meeting them are listed first, each other one with what it fails and by "
        "how much (also a task file's \"conditions\"; docs/conditions.md)")
    cond.add_argument("--joint-range", nargs=3, action="append", metavar=("JOINT", "LO", "HI"),
                      help="JOINT (or all) stays within [LO, HI] of its value at position 1 "
                           "along the motion: degrees for R and H, length for P; repeatable")
    cond.add_argument("--max-step", type=_positive(1e3, "a step"), metavar="RAD",
                      help="no joint steps by more than RAD between neighbouring positions "
                           "(rotations on the shortest turn; slides over the task's size)")
    cond.add_argument("--min-sigma", type=_positive(1e3, "a singular value"), metavar="S",
                      help="the smallest singular value of every end-effector's Jacobian along "
                           "the motion (twists at the end-effector, moments over the task's size) "
                           "is at least S")
    cond.add_argument("--max-rate", type=_positive(1e6, "a rate"), metavar="W",
                      help="a mixed task: no joint moves faster than W at a velocity position "
                           "(rad per the task's time unit; slides: the task's size per unit)")
    cond.add_argument("--max-acceleration", type=_positive(1e6, "an acceleration"), metavar="A",
                      help="a mixed task: no joint accelerates by more than A at an acceleration "
                           "position (rad per time unit squared; slides over the task's size)")
    cond.add_argument("--link-length", nargs=2, metavar=("MIN", "MAX"),
                      help="every link (common normal between neighbouring axes) is MIN to MAX long")
    cond.add_argument("--link-radius", type=_positive(1e6, "a radius"), metavar="R",
                      help="links as capsules of radius R do not cross along the motion")
    cond.add_argument("--tolerance", type=_positive(1e6, "a distance"), metavar="D",
                      help="more positions than m: every pose reached within D (a design's "
                           "worst position error, task units)")
    cond.add_argument("--optimize", choices=["error", "travel", "sigma", "size"],
                      help="more positions than m: what the fit minimises within the conditions "
                           "(default error, the poses'; travel: the squared steps' sum, sigma: "
                           "the smallest singular value along the motion, maximised, size: the "
                           "links' squared lengths' sum (revolute trees), each with the RMS "
                           "position error at most --tolerance)")
    so.add_argument("--criteria", action="store_true",
                    help="write every solution's criteria (link lengths, joint travel, smallest "
                         "singular value and clearance along the motion) into the file")
    so.add_argument("-o", "--output", type=output,
                    help="solutions file to write (written whole or not at all; checked before "
                         "the run, rewritten as solutions are found)")
    so.add_argument("--report", type=output, metavar="PAGE",
                    help="also write the designs found as an HTML page (as `treesynth report`)")
    so.set_defaults(func=solve_command.cmd_solve)


def _export(sub) -> None:
    se = sub.add_parser("export", help="a solution as URDF, MJCF or Denavit-Hartenberg tables")
    se.add_argument("solutions", help="solutions file (it carries its task; else --task)")
    se.add_argument("--solution", type=_whole(1, 10 ** 6, "a solution number"), default=1,
                    help="which solution, 1 = the first listed (default)")
    se.add_argument("--task", help="the task file (default: the one the solutions file carries)")
    se.add_argument("--format", choices=["urdf", "mjcf", "dh"], required=True,
                    help="urdf (ROS), mjcf (MuJoCo): one body per rigid body, joints named as in "
                         "the topology; dh: modified (Craig) convention, per path, with base "
                         "and tip transforms")
    from ..export.units import UNITS
    se.add_argument("--units", choices=list(UNITS),
                    help="urdf, mjcf: the task's length unit, scaled to metres in the file "
                         "(default: the task file's \"units\"; where it names none, its numbers "
                         "are written as metres)")
    se.add_argument("--link-radius", type=_positive(1e6, "a radius"), metavar="R",
                    help="urdf, mjcf: the links' capsules' radius, task units (default 2.5 %% "
                         "of the mechanism's extent)")
    se.add_argument("--density", type=_positive(1e6, "a density"), default=1200.0,
                    metavar="KG_M3", help="urdf, mjcf: of the bodies, for their masses and "
                                          "inertias (default 1200 kg/m^3, printed plastic)")
    se.add_argument("--contacts", choices=["task", "apart", "none"], default="task",
                    help="mjcf: which of the mechanism's bodies collide. task (default): all "
                         "but those joined by a joint or touching at a task position (every "
                         "keyframe holds); apart: all but those joined or touching at position "
                         "1; none: not with one another")
    se.add_argument("-o", "--output", type=_nonempty("the output name"), required=True)
    se.set_defaults(func=results.cmd_export)


def _report(sub) -> None:
    sp = sub.add_parser("report", help="every design of a solutions file on one HTML page: a "
                                       "sortable table, a 3D view of the motion, two side by "
                                       "side (self-contained, offline)")
    sp.add_argument("solutions", help="solutions file (it carries its task; else --task)")
    sp.add_argument("--task", help="the task file (default: the one the solutions file carries)")
    sp.add_argument("-o", "--output", type=_nonempty("the output name"), required=True,
                    help="the page to write (self-contained: it works offline)")
    sp.set_defaults(func=results.cmd_report)


def _positions(text: str) -> list:
    try:
        ks = [int(t) for t in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"task positions as K,K,.. (1-based), not {text!r}") from None
    if not 1 <= len(ks) <= 12:
        raise argparse.ArgumentTypeError(f"1 to 12 positions, not {len(ks)}")
    return ks


def _plot(sub) -> None:
    sl = sub.add_parser("plot", help="a solution in 3D at every task position, and its motion "
                                     "(needs the [plot] extra)")
    sl.add_argument("solutions", help="solutions file (it carries its task; else --task)")
    sl.add_argument("--solution", type=_whole(1, 10 ** 6, "a solution number"), default=1,
                    help="which solution, 1 = the first listed (default)")
    sl.add_argument("--task", help="the task file (default: the one the solutions file carries)")
    sl.add_argument("-o", "--output", type=_nonempty("the output name"), required=True,
                    help="picture to write: .png, .svg or .pdf")
    sl.add_argument("--positions", type=_positions, metavar="K,K,..",
                    help="the task positions to draw, a panel each (default: all, or 6 spread "
                         "over the task where it has more)")
    sl.add_argument("--animate", metavar="GIF", type=_nonempty("the motion's name"),
                    help="also the motion from position 1 through m, as a GIF")
    sl.add_argument("--frames-per-step", type=_whole(1, 240, "frames between two positions"),
                    default=12, help="frames of the motion between two positions (default 12)")
    sl.set_defaults(func=results.cmd_plot)


def _rank(sub) -> None:
    sr = sub.add_parser("rank", help="order a solutions file by a criterion and print them all")
    sr.add_argument("solutions", help="solutions file (it carries its task; else --task)")
    sr.add_argument("--by", choices=SORTS,
                    required=True)
    sr.add_argument("--task", help="the task file (default: the one the solutions file carries)")
    where = sr.add_mutually_exclusive_group()
    where.add_argument("-o", "--output", type=_nonempty("the output name"),
                       help="write the ordered file here (default: print only, the file and "
                            "its solution numbers untouched)")
    where.add_argument("--in-place", action="store_true",
                       help="rewrite SOLUTIONS itself in the new order")
    sr.set_defaults(func=results.cmd_rank)


def _check(sub) -> None:
    ck = sub.add_parser("check", help="verify a solutions file against a task")
    ck.add_argument("topology")
    ck.add_argument("task")
    ck.add_argument("solutions")
    ck.set_defaults(func=results.cmd_check)


# each command's parser, in the order `treesynth --help` lists them
COMMANDS = {"parse": _parse, "draw": _draw, "analyze": _analyze, "task": _task,
            "compile": _compile, "solve": _solve, "export": _export, "plot": _plot,
            "report": _report, "rank": _rank, "check": _check}
