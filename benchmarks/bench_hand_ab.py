"""The hand's staged starts, two versions of the code side by side (issue 13, goal 4).

Both versions are exported from git into a temporary folder, each with its own cache and
bytecode; for each task seed, `treesynth task` writes a seeded random feasible hand task and
each version runs `treesynth solve TASK --starts N --jobs 2 --seed 1` on it, one after the
other: the process's CPU seconds and wall seconds, the solutions and starts.

    python benchmarks/bench_hand_ab.py OLD_REV NEW_REV SEEDS STARTS   # e.g. 0d14e65 0cc5cac 1,2 4

Writes benchmarks/results/hand_ab.json (and prints each run as it ends).
"""
import json, os, resource, subprocess, sys, time, tempfile
from pathlib import Path
REPO = Path("/work/main")
tmp = Path(tempfile.mkdtemp(prefix="ab-hand-"))
versions = {"old": sys.argv[1], "new": sys.argv[2]}
seeds = [int(v) for v in sys.argv[3].split(",")]
starts = sys.argv[4]
dirs = {}
for name, rev in versions.items():
    d = tmp / name; d.mkdir()
    arch = subprocess.run(["git", "-C", str(REPO), "archive", rev], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(d)], input=arch, check=True)
    dirs[name] = d
py = sys.executable
base = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
env = {n: dict(base, PYTHONPATH=str(d), TREESYNTH_CACHE=str(tmp / f"c-{n}"), PYTHONPYCACHEPREFIX=str(tmp / f"pyc-{n}")) for n, d in dirs.items()}
run = tmp / "run"; run.mkdir()
def cpu():
    u = resource.getrusage(resource.RUSAGE_CHILDREN); return u.ru_utime + u.ru_stime
for n in dirs:   # warm each cache
    subprocess.run([py, "-m", "treesynth_cas.cli", "solve", "--starts", "1", "--time-limit", "5"], env=env[n], cwd=run, capture_output=True)
rows = []
for seed in seeds:
    task = run / f"hand{seed}.json"
    subprocess.run([py, "-m", "treesynth_cas.cli", "task", "3R-(4R,4R,5R,5R,5R)", "--seed", str(seed), "-o", str(task)], env=env["new"], cwd=run, check=True, capture_output=True)
    for n in dirs:
        out = run / f"out-{n}-{seed}.json"
        c0, t0 = cpu(), time.perf_counter()
        p = subprocess.run([py, "-m", "treesynth_cas.cli", "solve", str(task), "--starts", starts, "--jobs", "2", "--seed", "1", "--time-limit", "1500", "-o", str(out)], env=env[n], cwd=run, capture_output=True, text=True)
        c, w = cpu() - c0, time.perf_counter() - t0
        data = json.loads(out.read_text()) if out.exists() else {}
        srch = data.get("search", {})
        row = {"version": n, "task_seed": seed, "process_cpu": round(c, 1), "wall": round(w, 1), "solutions": len(data.get("solutions", [])), "starts": srch.get("starts"), "stopped": srch.get("stopped"), "rc": p.returncode}
        rows.append(row); print(json.dumps(row), flush=True)
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import header, write_results  # noqa: E402
result = header(f"the hand, treesynth solve --starts {starts} --jobs 2, {versions['old']} against {versions['new']}")
result["versions"], result["runs"] = versions, rows
write_results("hand_ab", result)
