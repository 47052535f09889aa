"""The mechanism drawn where it is: at every task position its tips stand on the task's
frames; the pictures and the motion are real image files."""

import numpy as np
import pytest

from treesynth_cas import compile
from treesynth_cas import dualquat as dq
from treesynth_cas.cli import main
from treesynth_cas.task import feasible_task

pytest.importorskip("matplotlib")

from treesynth_cas.motion import posed_segments, values_at  # noqa: E402


@pytest.mark.parametrize("topology", ["RR-(RR,R,R)", "PR-(R,P)", "CT", "SR", "ER", "HR"])
def test_the_posed_mechanism_reaches_the_task(topology):
    s = compile(topology, 3)
    x, poses = feasible_task(s, seed=4)
    joints = s.mechanism(x)
    tips = {ee: p[0] for ee, p in poses.items()}
    for k in range(1, s.m + 1):
        for ee, axes, links, tip, _ in posed_segments(s.topology, joints, tips, values_at(joints, k)):
            assert np.allclose(tip[1], dq.translation(poses[ee][k - 1]), atol=1e-9), (ee, k)
            # consecutive links meet, and the last one the tip line: drawn in one piece
            for (p, q), (r, _) in zip(links, links[1:] + [tip]):
                assert np.allclose(q, r, atol=1e-9)


def test_values_between_positions_are_interpolated():
    joints = [{"name": "R1", "screws": [{"kind": "R", "values": [1.0, 3.0]}]}]
    assert values_at(joints, 1)[("R1", 0)] == 0.0
    assert values_at(joints, 1.5)[("R1", 0)] == pytest.approx(0.5)
    assert values_at(joints, 2.5)[("R1", 0)] == pytest.approx(2.0)
    assert values_at(joints, 3)[("R1", 0)] == 3.0


def test_plot_and_animate_write_real_images(tmp_path, capsys):
    from PIL import Image
    sols = tmp_path / "s.json"
    assert main(["solve", "--starts", "32", "--jobs", "1", "-o", str(sols)]) == 0
    png, gif = tmp_path / "mech.png", tmp_path / "motion.gif"
    assert main(["plot", str(sols), "--solution", "2", "-o", str(png), "--animate", str(gif),
                 "--frames-per-step", "2"]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with Image.open(png) as im:
        assert im.size[0] >= 500 and im.size[1] >= 400
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames == 2 * 2 + 1      # m - 1 = 2 steps of 2, and the end
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mech.png", "motion.gif", "s.json"]


@pytest.mark.parametrize("argv,words", [
    (["--solution", "99", "-o", "m.png"], "--solution 99"),
    (["-o", "m.gif"], "a picture is written as"),
    (["-o", "m.png", "--animate", "m.mp4"], "the motion is written as .gif"),
])
def test_bad_plot_input(argv, words, tmp_path, capsys):
    sols = tmp_path / "s.json"
    assert main(["solve", "--starts", "8", "--jobs", "1", "-o", str(sols)]) == 0
    capsys.readouterr()
    argv = [a if not a.startswith("m.") else str(tmp_path / a) for a in argv]
    assert main(["plot", str(sols), *argv]) == 2
    assert words in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.json"]


@pytest.mark.parametrize("m, asked, panels", [(3, None, [1, 2, 3]), (6, None, [1, 2, 3, 4, 5, 6]),
                                              (33, None, [1, 7, 14, 20, 27, 33]),
                                              (9, [9, 1, 9], [9, 1])])
def test_the_panels_are_the_positions_asked_or_spread(m, asked, panels):
    from treesynth_cas.plot import panel_positions
    assert panel_positions(m, asked) == panels


def test_a_picture_a_person_can_read():
    """A panel per position, each path in its own colour (found in the pixels), every
    joint, tip and the base labelled, the palm drawn as a plate."""
    import matplotlib.colors as mc
    from matplotlib.collections import PolyCollection
    from treesynth_cas.palette import path_colour
    from treesynth_cas.plot import mechanism_figure
    s = compile("RR-(RR,R,R)", 3)
    x, poses = feasible_task(s, seed=4)
    fig = mechanism_figure(s.topology, s.mechanism(x), poses, "t")
    panels = [ax for ax in fig.axes if ax.name == "3d"]
    assert [ax.get_title() for ax in panels] == [f"position {k} of 3" for k in (1, 2, 3)]
    for ax in panels:
        texts = {t.get_text().strip() for t in ax.texts}
        assert {f"R{i}" for i in range(1, 7)} | {"E1", "E2", "E3", "base"} <= texts
        assert any(isinstance(c, PolyCollection) for c in ax.collections)     # the palm
    fig.canvas.draw()
    px = np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(int)
    for i in range(3):
        want = np.array(mc.to_rgb(path_colour(i))) * 255
        assert (np.abs(px - want).max(axis=2) < 12).sum() > 50, i


def test_the_hand_s_motion_has_a_frame_for_every_sample(tmp_path):
    """30 steps of a 12-joint hand, the artists made once and moved (the time it takes:
    benchmarks/bench_pictures.py)."""
    from PIL import Image
    from treesynth_cas.plot import animate_mechanism
    s = compile("3R-(3R,3R,3R)", 6)
    x, poses = feasible_task(s, seed=1)
    n = animate_mechanism(s.topology, s.mechanism(x), poses, tmp_path / "m.gif",
                          frames_per_step=6)
    with Image.open(tmp_path / "m.gif") as im:
        assert im.n_frames == n == 31 and im.size[0] >= 600
