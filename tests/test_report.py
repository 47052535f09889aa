"""`treesynth report` (issue 31): the page's data against the kinematics it draws, the page
self-contained, and the page as a person uses it, in a real headless Chromium (Debian's
chromium and chromium-driver, which .ci/run installs): it loads with no console error,
sorting reorders the rows, a click changes the 3D scene, the slider moves it, a screenshot
is not blank, and a 100-design hand report opens in under 5 s."""

import base64
import io
import json
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from treesynth_cas import compile
from treesynth_cas.cli import main
from treesynth_cas.motion import PosedPaths, values_at
from treesynth_cas.report.scene import frames, scene
from treesynth_cas.task import feasible_task, task_size

CHROMIUM, DRIVER = shutil.which("chromium"), shutil.which("chromedriver")


def _decode(text, scale):
    return np.frombuffer(base64.b64decode(text), dtype="<i2").astype(float) * scale / 32767


@pytest.mark.parametrize("m, count", [(2, 49), (3, 49), (9, 49), (33, 65), (60, 60)])
def test_the_motion_is_sampled_at_every_position_and_between(m, count):
    ks = frames(m)
    assert len(ks) == count and ks[0] == 1 and ks[-1] == m
    assert set(range(1, m + 1)) <= set(ks) and ks == sorted(ks)


@pytest.mark.parametrize("topology", ["RR-(RR,R,R)", "PR-(R,P)", "3R-(3R,3R,3R)"])
def test_the_page_data_puts_every_point_where_the_kinematics_does(topology):
    """Decoded as the page decodes it (int16 over a scale), R p + t of every segment end
    at every sample is PosedPaths' own point to 1e-4 of the mechanism's size."""
    s = compile(topology, 3)
    x, poses = feasible_task(s, seed=2)
    joints = s.mechanism(x)
    ks = frames(s.m)
    d = scene(s.topology, joints, poses, ks)
    ref = _decode(d["ref"], d["ref_scale"]).reshape(-1, 3)
    T = _decode(d["T"], 1.0).reshape(len(ks), d["K"], 3, 4)
    T[..., 3] *= d["t_scale"]
    posed = PosedPaths(s.topology, joints, {ee: p[0] for ee, p in poses.items()},
                       reach=task_size(poses))
    size = float(np.ptp(posed.reference, axis=0).max())
    for f in (0, len(ks) // 3, len(ks) - 1):
        Ts = T[f][d["on"]]
        got = np.einsum("nij,nj->ni", Ts[:, :, :3], ref) + Ts[:, :, 3]
        assert np.allclose(got, posed.points(values_at(joints, ks[f])), atol=1e-4 * size)
    assert {e for _, _, e in d["links"]} <= set(range(-1, len(s.layout.end_effectors)))
    assert sorted(e for _, e in d["tips"]) == list(range(len(s.layout.end_effectors)))
    assert d["thumb"].startswith("<svg") and "<line" in d["thumb"]


def test_an_approximate_design_shows_its_errors():
    from treesynth_cas.report.page import COLUMNS, values_of
    entry = {"residual": 0.01, "errors": {"all": {"position_rms": 0.02, "position_worst": 0.05,
                                                  "position_rms_percent": 0.15,
                                                  "orientation_rms_degrees": 0.3}},
             "criteria": {"joint_travel": 2.0, "clearance": None}, "meets": False}
    v = values_of(entry)
    assert v["position_rms"] == 0.02 and v["meets"] == 0 and v["clearance"] is None
    assert {"position_rms", "position_worst", "orientation_rms_degrees"} <= {c[0] for c in COLUMNS}


@pytest.fixture(scope="module")
def table5_report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("report")
    sols = folder / "s.json"
    assert main(["solve", "--starts", "48", "--jobs", "1", "-o", str(sols),
                 "--report", str(folder / "from_solve.html")]) == 0
    page = folder / "r.html"
    assert main(["report", str(sols), "-o", str(page)]) == 0
    return sols, page, folder


def test_the_page_is_whole_and_works_offline(table5_report, capsys):
    sols, page, folder = table5_report
    text = page.read_text()
    assert "<script src" not in text and "<link" not in text and "@import" not in text
    assert "plotly.js (gl3d - minified) v4.1.1" in text      # the vendored bundle, inside
    data = json.loads(text.split('<script type="application/json" id="data">')[1]
                      .split("</script>")[0])
    n = len(json.loads(sols.read_text())["solutions"])
    assert len(data["designs"]) == n > 1 and data["m"] == 3
    assert {c["key"] for c in data["columns"]} >= {"joint_travel", "clearance", "residual"}
    assert (folder / "from_solve.html").stat().st_size > 1e6


def test_report_errors(tmp_path, capsys):
    assert main(["report", str(tmp_path / "none.json"), "-o", str(tmp_path / "r.html")]) == 2
    assert "none.json" in capsys.readouterr().err
    (tmp_path / "t.json").write_text("{}")
    assert main(["report", str(tmp_path / "t.json"), "-o", str(tmp_path / "r.html")]) == 2
    assert "not a solutions file" in capsys.readouterr().err
    assert not (tmp_path / "r.html").exists()


@pytest.fixture(scope="module")
def browser():
    if not (CHROMIUM and DRIVER):
        pytest.skip("Debian's chromium and chromium-driver are not installed (.ci/run installs them)")
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service
    options = webdriver.ChromeOptions()
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
              "--disable-background-networking", "--disable-component-update", "--disable-sync",
              "--no-first-run", "--disable-quic", "--window-size=1400,1000"):
        options.add_argument(a)
    options.binary_location = CHROMIUM
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(DRIVER), options=options)
    yield driver
    driver.quit()


def _open(driver, page: Path, limit: float = 30.0) -> float:
    t = time.perf_counter()
    driver.get(page.as_uri())
    while driver.execute_script("return document.body.dataset.ready") != "1":
        assert time.perf_counter() - t < limit, "the page did not get ready"
        time.sleep(0.02)
    return time.perf_counter() - t


def _scene(driver, view="viewA"):
    return driver.execute_script(f"return document.getElementById('{view}').data.map(t => t.x)")


def _errors(driver):
    return [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]


def test_the_page_in_a_browser(browser, table5_report, tmp_path):
    from PIL import Image
    from selenium.webdriver.common.by import By
    _, page, _ = table5_report
    _open(browser, page)
    assert _errors(browser) == []
    rows = lambda: [int(tr.find_element(By.TAG_NAME, "td").text)            # noqa: E731
                    for tr in browser.find_elements(By.CSS_SELECTOR, "#designs tbody tr")]
    travel = {n: browser.execute_script(
        f"return window.treesynthReport.data.designs[{n - 1}].values.joint_travel")
        for n in rows()}
    header = browser.find_element(By.CSS_SELECTOR, "th[data-key='clearance']")
    before = rows()
    header.click()
    clear = [browser.execute_script(
        f"return window.treesynthReport.data.designs[{n - 1}].values.clearance") for n in rows()]
    assert clear == sorted(clear)
    header.click()                                   # and back: largest first
    clear = [browser.execute_script(
        f"return window.treesynthReport.data.designs[{n - 1}].values.clearance") for n in rows()]
    assert clear == sorted(clear, reverse=True)
    assert travel                                      # every row has its criteria

    first = _scene(browser)
    row = browser.find_elements(By.CSS_SELECTOR, "#designs tbody tr")[1]
    shown = int(row.find_element(By.TAG_NAME, "td").text)
    row.click()
    time.sleep(0.3)
    assert _scene(browser) != first
    assert browser.find_element(By.ID, "captionA").text.startswith(f"design {shown}")

    at_start = _scene(browser)
    browser.execute_script("const s = document.getElementById('slider'); s.value = 20;"
                           "s.dispatchEvent(new Event('input'));")
    time.sleep(0.3)
    assert _scene(browser) != at_start
    assert "position 1.83 of 3" in browser.find_element(By.ID, "where").text

    browser.find_elements(By.CSS_SELECTOR, "#designs tbody td.pick")[2].click()
    time.sleep(0.5)
    assert browser.find_element(By.ID, "figureB").is_displayed() and _scene(browser, "viewB")

    browser.find_element(By.ID, "filter").send_keys("clearance > 0.5")
    count = browser.find_element(By.ID, "count").text
    visible = len([r for r in browser.find_elements(By.CSS_SELECTOR, "#designs tbody tr")
                   if r.is_displayed()])
    assert count == f"{visible} of {len(before)} designs"
    assert _errors(browser) == []

    shot = Image.open(io.BytesIO(browser.find_element(By.ID, "viewA").screenshot_as_png))
    px = np.asarray(shot.convert("RGB"), dtype=float)
    coloured = (px.max(axis=2) - px.min(axis=2)) > 60            # the paths' colours
    assert px.std() > 10 and coloured.mean() > 0.002, (px.std(), coloured.mean())


def test_a_100_design_hand_report_opens_in_under_5_seconds(browser, tmp_path):
    from treesynth_cas.report import write_report
    s = compile("3R-(3R,3R,3R)", 9)
    made = [feasible_task(s, seed=seed) for seed in range(4)]
    sols = [({"residual": 0.0, "criteria": {"joint_travel": float(n)}},
             s.mechanism(made[n % 4][0])) for n in range(100)]
    poses = made[0][1]
    page = tmp_path / "hand.html"
    write_report(page, s.topology, s.m, poses, sols, "100 designs")
    seconds = _open(browser, page)
    assert _errors(browser) == []
    assert seconds < 5.0, seconds
    assert len(browser.execute_script("return document.querySelectorAll('#designs tbody tr')")) == 100


def test_a_report_of_designs_with_loops(browser, tmp_path, capsys):
    """`report` of a Sarrus solutions file: every design with its closing branch as a path
    of its own (L1.closing), task frames at E1 and E2 only, and no console error in the
    browser; the screenshot has the closing path's colour."""
    from PIL import Image
    from treesynth_cas.palette import path_colour
    t, s, page = tmp_path / "t.json", tmp_path / "s.json", tmp_path / "loops.html"
    assert main(["task", "R-[3R|3R]-(RR,R)", "-m", "3", "--seed", "7", "-o", str(t),
                 "--constraint", "parallel R2 R3 R4", "--constraint", "parallel R5 R6 R7"]) == 0
    assert main(["solve", str(t), "--starts", "4", "--jobs", "1", "-o", str(s)]) == 0
    assert main(["report", str(s), "-o", str(page)]) == 0
    capsys.readouterr()
    _open(browser, page)
    assert _errors(browser) == []
    data = browser.execute_script("return window.treesynthReport.data")
    assert data["ees"] == ["E1", "E2", "L1.closing"] and data["framed"] == [0, 1]
    assert data["topology"] == "R-[3R|3R]-(RR,R)"
    assert len(data["targets"][0]) == 2 and len(data["designs"]) >= 1
    shot = tmp_path / "loops.png"
    browser.save_screenshot(str(shot))
    px = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    import matplotlib.colors as mc
    want = np.array(mc.to_rgb(path_colour(2))) * 255
    assert (np.abs(px - want).max(axis=2) < 20).sum() > 30
