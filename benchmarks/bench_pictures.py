"""What a designer waits for to see the designs (issue 31): `treesynth plot --animate`, the
old code path against the new in the same script, and `treesynth report` with the page's
load time in headless Chromium, each as a whole process next to the floor of starting
Python with matplotlib and the package.

    python benchmarks/bench_pictures.py [OLD_REV] [REPEATS]

OLD_REV (default ba2d85a, before issue 31) is exported from git beside the working tree.
The hand is a 6-frame human grasp of 3R-(3R,3R,3R) (`treesynth task --grasp --seed 1`),
animated at 6 frames a step (31 frames); Table 5 at the default 12 (25 frames).  The
report's hand is the exact 9-frame grasp (`--seed 1`, 256 starts): every design found.
Writes benchmarks/results/pictures.json.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import CLI, children_cpu, header, two_versions, write_results  # noqa: E402

OLD = sys.argv[1] if len(sys.argv) > 1 else "ba2d85a"
REPEATS = int(sys.argv[2]) if len(sys.argv) > 2 else 3


def timed(args, env, cwd) -> tuple:
    c0, t0 = children_cpu(), time.perf_counter()
    p = subprocess.run(args, env=env, cwd=cwd, capture_output=True, text=True)
    if p.returncode:
        raise SystemExit(f"{' '.join(map(str, args))}: {p.stderr[-600:]}")
    return time.perf_counter() - t0, children_cpu() - c0


def spread(values) -> dict:
    return {"median": round(statistics.median(values), 2), "min": round(min(values), 2),
            "max": round(max(values), 2), "runs": len(values)}


def load_seconds(page: Path, repeats: int) -> list:
    """Seconds from the request to the page's first drawn view, in a fresh headless
    Chromium each time (cold: nothing cached), or [] where there is no Chromium."""
    import shutil
    if not (shutil.which("chromium") and shutil.which("chromedriver")):
        return []
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    out = []
    for _ in range(repeats):
        o = webdriver.ChromeOptions()
        for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
                  "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--no-first-run", "--disable-quic", "--window-size=1400,1000"):
            o.add_argument(a)
        o.binary_location = shutil.which("chromium")
        d = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=o)
        try:
            t = time.perf_counter()
            d.get(page.as_uri())
            while d.execute_script("return document.body.dataset.ready") != "1":
                time.sleep(0.01)
            out.append(time.perf_counter() - t)
        finally:
            d.quit()
    return out


def main() -> None:
    versions, env, run = two_versions(OLD, "HEAD", "bench_pictures_", [["parse", "RR"]])
    new = env["new"]
    for args in (["solve", "--starts", "64", "--jobs", "1", "--seed", "1", "-o", "t5.json"],
                 ["task", "3R-(3R,3R,3R)", "-m", "6", "--grasp", "--seed", "1", "-o", "g6.json"],
                 ["solve", "g6.json", "--starts", "4", "--jobs", "2", "--seed", "1",
                  "--joint-range", "all", "-120", "120", "--max-step", "0.3", "-o", "hand.json"],
                 ["task", "3R-(3R,3R,3R)", "-m", "9", "--grasp", "--seed", "1", "-o", "g9.json"],
                 ["solve", "g9.json", "--starts", "256", "--jobs", "2", "--seed", "1",
                  "-o", "hand9.json"]):
        timed(CLI + args, new, run)
    floor = [timed([sys.executable, "-c", "import matplotlib.pyplot, treesynth_cas.plot"],
                   new, run)[0] for _ in range(REPEATS)]
    result = header("pictures and the report, whole processes")
    result.update({"old": versions["old"], "floor_python_matplotlib_s": spread(floor)})
    cases = {"table5": ["plot", "t5.json", "-o", "a.png", "--animate", "a.gif"],
             "hand_12_joints": ["plot", "hand.json", "-o", "h.png", "--animate", "h.gif",
                                "--frames-per-step", "6"]}
    for name, args in cases.items():
        row = {}
        for which in ("old", "new"):
            runs = [timed(CLI + args, env[which], run) for _ in range(1 if which == "old" else REPEATS)]
            row[which] = {"wall_s": spread([w for w, _ in runs]), "cpu_s": spread([c for _, c in runs])}
        row["old_over_new"] = round(row["old"]["wall_s"]["median"] / row["new"]["wall_s"]["median"], 1)
        result[f"plot_animate_{name}"] = row
        print(name, row, flush=True)
    import json
    for name, sols in (("table5", "t5.json"), ("hand_9_frames", "hand9.json")):
        page = run / f"{name}.html"
        runs = [timed(CLI + ["report", sols, "-o", page.name], new, run) for _ in range(REPEATS)]
        designs = len(json.loads((run / sols).read_text())["solutions"])
        loads = load_seconds(page, REPEATS)
        result[f"report_{name}"] = {
            "designs": designs, "megabytes": round(page.stat().st_size / 1e6, 2),
            "write_wall_s": spread([w for w, _ in runs]),
            "browser_load_s": spread(loads) if loads else None}
        print(name, result[f"report_{name}"], flush=True)
    write_results("pictures", result)


if __name__ == "__main__":
    main()
