"""Make the pictures the README and docs/pictures.md show:

    python docs/make_pictures.py

The tree of the Table 5 topology and of the hand; the first Table 5 mechanism found from
the shipped task (seed 0) at its three task positions; a 12-joint hand designed for a
6-frame human grasp (`treesynth task --grasp --seed 1`, the ranges and steps held) at its
positions; the report of the Table 5 designs in headless Chromium (with a second design
beside the first); and that hand exported as MJCF, rendered offscreen by MuJoCo (EGL) at
its last keyframe.  Needs the [plot] and [test] extras, Debian's chromium and its driver.
"""

import os
import shutil
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from treesynth_cas import compile, parse  # noqa: E402
from treesynth_cas.draw import draw_tree  # noqa: E402
from treesynth_cas.export.mjcf import mjcf_text  # noqa: E402
from treesynth_cas.grasp import grasp_task  # noqa: E402
from treesynth_cas.plot import plot_mechanism  # noqa: E402
from treesynth_cas.report import write_report  # noqa: E402
from treesynth_cas.solver import solve  # noqa: E402
from treesynth_cas.task import Task, builtin_task, task_size  # noqa: E402

HERE = Path(__file__).resolve().parent


def hand_design():
    """A design of 3R-(3R,3R,3R) for a 6-frame grasp, within +-120 deg and 0.3 rad steps."""
    from treesynth_cas.conditions import from_dict
    t = parse("3R-(3R,3R,3R)")
    poses, _, _ = grasp_task(t, 6, seed=1)
    system = compile("3R-(3R,3R,3R)", 6)
    cond = from_dict({"joint_ranges": [["all", -120, 120]], "max_step": 0.3},
                     [j.name for j in t.joints])
    out = solve(system, Task(str(t), poses, units="cm"), starts=4, jobs=2, seed=1,
                method="fit", conditions=cond)
    return system, poses, system.mechanism(out.solutions[0].x)


def report_screenshot(page: Path, png: Path) -> None:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    o = webdriver.ChromeOptions()
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
              "--disable-background-networking", "--no-first-run", "--window-size=1400,1050"):
        o.add_argument(a)
    o.binary_location = shutil.which("chromium")
    d = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=o)
    try:
        d.get(page.as_uri())
        while d.execute_script("return document.body.dataset.ready") != "1":
            time.sleep(0.05)
        d.execute_script("window.treesynthReport.show('B', 2);")
        d.execute_script("window.treesynthReport.setFrame(20);")
        time.sleep(1.0)
        d.save_screenshot(str(png))
    finally:
        d.quit()


def mujoco_render(text: str, png: Path) -> None:
    import mujoco
    from PIL import Image
    model = mujoco.MjModel.from_xml_string(text)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.nkey - 1)
    mujoco.mj_forward(model, data)
    cam = mujoco.MjvCamera()
    mujoco.mjv_defaultFreeCamera(model, cam)
    cam.azimuth, cam.elevation, cam.distance = 135, -25, 1.6 * model.stat.extent
    with mujoco.Renderer(model, 480, 640) as r:
        r.update_scene(data, cam)
        Image.fromarray(r.render()).save(png)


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
    page = HERE / "report_table5.html"
    write_report(page, system.topology, system.m, task.poses,
                 [({"residual": s.residual}, system.mechanism(s.x)) for s in out.solutions],
                 f"{system.topology}: {len(out)} designs of the Table 5 task", task.source)
    report_screenshot(page, HERE / "report.png")
    page.unlink()
    print("wrote docs/report.png")
    hand, poses, joints = hand_design()
    plot_mechanism(hand.topology, joints, poses, HERE / "hand_mechanism.png",
                   "3R-(3R,3R,3R) for a 6-frame grasp (cm), within ±120° and 0.3 rad steps")
    print("wrote docs/hand_mechanism.png")
    mujoco_render(mjcf_text(hand.topology, joints, {ee: p[0] for ee, p in poses.items()},
                            reach=task_size(poses), units="cm"), HERE / "mujoco_hand.png")
    print("wrote docs/mujoco_hand.png")
