"""DH tables reproduce every task pose from the table alone."""

import json

import numpy as np
import pytest

from treesynth_cas import compile
from treesynth_cas.export.dh import dh_chains, dh_text, matrix_of
from treesynth_cas.task import feasible_task


@pytest.mark.parametrize("topology", ["RR-(RR,R,R)", "RR", "PR-(R,P)", "RC", "TS", "HR", "ER",
                                      "3R-(4R,4R,5R,5R,5R)"])
def test_dh_tables_reproduce_the_task(topology):
    s = compile(topology, 3)
    for seed in range(3):
        x, poses = feasible_task(s, seed=seed)
        chains = dh_chains(s.topology, s.mechanism(x), {ee: p[0] for ee, p in poses.items()})
        assert [c.end_effector for c in chains] == s.layout.end_effectors
        for ch in chains:
            for k in range(1, s.m + 1):
                assert np.allclose(ch.pose(k), matrix_of(poses[ch.end_effector][k - 1]),
                                   atol=1e-9), (topology, seed, ch.end_effector, k)


def test_the_text_has_full_precision():
    s = compile("RR")
    x, poses = feasible_task(s, seed=1)
    (ch,) = dh_chains(s.topology, s.mechanism(x), {"E1": poses["E1"][0]})
    text = dh_text([ch], "RR")
    assert "modified (Craig) convention" in text and "path E1" in text
    row = [ln for ln in text.splitlines() if ln.startswith("R2 ")][0].split()
    assert float(row[2]) == ch.rows[1].a and float(row[3]) == ch.rows[1].alpha


def _fk_from_text(text):
    """An independent reader of the exported tables: path -> function k -> 4x4."""
    def rx(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])

    def rz(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])

    def tr(x, z):
        T = np.eye(4)
        T[0, 3], T[2, 3] = x, z
        return T
    paths, cur = {}, None
    for line in text.splitlines():
        w = line.split()
        if not w or w[0].startswith("#") or w[0] == "joint":
            continue
        if w[0] == "path":
            cur = paths[w[1]] = {"rows": []}
        elif w[0] in ("base", "tip"):
            cur[w[0]] = np.array([float(v) for v in w[1:]]).reshape(4, 4)
        else:
            a, al, d, th = map(float, w[2:6])
            dth, dd = (json.loads(v) for v in w[6:8])
            cur["rows"].append((a, al, d, th, dth, dd))

    def pose(p, k):
        T = paths[p]["base"]
        for a, al, d, th, dth, dd in paths[p]["rows"]:
            T = T @ rx(al) @ tr(a, 0) @ rz(th + (dth[k - 2] if k > 1 else 0)) @ tr(
                0, d + (dd[k - 2] if k > 1 else 0))
        return T @ paths[p]["tip"]
    return paths, pose


def test_export_command_writes_tables_that_reach_the_task(tmp_path, capsys):
    from treesynth_cas.cli import main
    sols = tmp_path / "s.json"
    assert main(["solve", "--starts", "48", "--jobs", "1", "-o", str(sols)]) == 0
    data = json.loads(sols.read_text())
    out = tmp_path / "mech.dh"
    assert main(["export", str(sols), "--solution", "3", "--format", "dh", "-o", str(out)]) == 0
    paths, pose = _fk_from_text(out.read_text())
    assert sorted(paths) == ["E1", "E2", "E3"]
    for ee, ps in data["task"]["end_effectors"].items():
        for k, P in enumerate(ps, start=1):
            w, x, y, z = P[:4]
            R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                          [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                          [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
            d = np.array(P[4:])     # t = 2 d conj(r): its vector part
            rq = np.array([w, -x, -y, -z])
            t = 2 * np.array([d[0] * rq[1] + d[1] * rq[0] + d[2] * rq[3] - d[3] * rq[2],
                              d[0] * rq[2] - d[1] * rq[3] + d[2] * rq[0] + d[3] * rq[1],
                              d[0] * rq[3] + d[1] * rq[2] - d[2] * rq[1] + d[3] * rq[0]])
            T = pose(ee, k)
            assert np.allclose(T[:3, :3], R, atol=1e-9) and np.allclose(T[:3, 3], t, atol=1e-9)


@pytest.mark.parametrize("make,argv,words", [
    (None, ["--solution", "99"], "--solution 99: "),
    ("task", [], "not a solutions file"),
    ("no task", [], "does not carry its task; give the task with --task"),
    (None, ["--format", "step"], "invalid choice: 'step'"),
])
def test_export_errors(make, argv, words, tmp_path, capsys):
    from treesynth_cas.cli import main
    sols = tmp_path / "s.json"
    assert main(["solve", "--starts", "8", "--jobs", "1", "-o", str(sols)]) == 0
    if make == "task":
        assert main(["task", "RR", "-o", str(tmp_path / "t.json")]) == 0
        sols = tmp_path / "t.json"
    elif make == "no task":
        d = json.loads(sols.read_text())
        del d["task"]
        sols.write_text(json.dumps(d))
    capsys.readouterr()
    out = tmp_path / "x.dh"
    try:
        fmt = [] if "--format" in argv else ["--format", "dh"]
        code = main(["export", str(sols), *fmt, *argv, "-o", str(out)])
    except SystemExit as e:
        code = e.code
    assert code == 2 and words in capsys.readouterr().err and not out.exists()
