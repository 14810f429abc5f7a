"""The explorer in a real browser (issue 40): Playwright drives the system chromium
(``executable_path``; nothing is downloaded) against ``forcectrl explore`` served on
127.0.0.1. The page loads, the stiffness slider moves with the keyboard, the plotted data
read back from the page equal ``simulate()`` under the same override to 1e-12, an invalid
value shows the validation's message, Save writes a scenario the CLI runs to the same
metrics, and a screenshot is kept (``$FORCECTRL_TEST_ARTIFACTS``, else the test's folder).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

import forcectrl
from forcectrl.cli.commands import main
from forcectrl.explore import free_port, tilted

pytestmark = [pytest.mark.needs_browser, pytest.mark.slow]

#: chromium's flags on a closed network, as root, headless
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--disable-dev-shm-usage"]
READ = """(name) => {
  const s = Bokeh.documents[0].get_model_by_name(name);
  const out = {};
  for (const k of Object.keys(s.data)) out[k] = Array.from(s.data[k]);
  return out;
}"""


def chromium() -> str:
    return shutil.which("chromium") or "/usr/bin/chromium"


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """``forcectrl explore paper_adaptive`` on a free port, with a --save file."""
    tmp = tmp_path_factory.mktemp("explore")
    port = free_port()
    save = tmp / "explored.yaml"
    proc = subprocess.Popen([sys.executable, "-m", "forcectrl.cli", "explore", "paper_adaptive",
                             "--no-browser", "--port", str(port), "--save", str(save)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    line = proc.stdout.readline()
    assert f"http://127.0.0.1:{port}/" in line, line
    yield f"http://127.0.0.1:{port}/", save, tmp
    proc.terminate()
    proc.wait(10)


@pytest.fixture(scope="module")
def page(served):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium(), args=ARGS)
        pg = browser.new_page(viewport={"width": 1400, "height": 1000})
        pg.goto(served[0])
        pg.wait_for_selector("[role=slider]", timeout=120_000)
        yield pg
        browser.close()


def _wait_for(page, fn, what: str, timeout: float = 60.0):
    t0 = time.time()
    while time.time() - t0 < timeout:
        got = fn()
        if got:
            return got
        page.wait_for_timeout(100)
    raise AssertionError(f"timed out waiting for {what}")


def test_the_page_loads_with_keyboard_sliders(page):
    sliders = page.get_by_role("slider")
    assert sliders.count() >= 10
    data = page.evaluate(READ, "force_source")
    assert len(data["t"]) == 10000


def test_the_stiffness_slider_moves_by_keyboard_and_the_plot_is_simulate(page, served):
    handle = page.locator(".fc-environment-stiffness [role=slider]").first
    assert float(handle.get_attribute("aria-valuenow")) == 5000
    before = page.evaluate(READ, "force_source")["f_n"]
    handle.focus()
    page.keyboard.press("ArrowRight")  # one step: +100 N/m
    _wait_for(page, lambda: page.evaluate(READ, "force_source")["f_n"] != before,
              "the redrawn force")
    assert float(handle.get_attribute("aria-valuenow")) == 5100
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = forcectrl.simulate("paper_adaptive", **{"environment.stiffness": 5100})
    n = np.array(r.scenario.environment.normal)
    shown = page.evaluate(READ, "force_source")
    np.testing.assert_allclose(shown["t"], r.t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(shown["f_n"], r.f @ n, rtol=0, atol=1e-12)
    np.testing.assert_allclose(shown["f_d"], r.f_d @ n, rtol=0, atol=1e-12)
    q = page.evaluate(READ, "joints_source")
    np.testing.assert_allclose(np.array([q["q1"], q["q2"], q["q3"]]).T, r.q, rtol=0, atol=1e-12)


def test_an_invalid_value_shows_the_message(page):
    field = page.locator(".fc-environment-stiffness.fc-exact input").first
    field.fill("-5")
    field.press("Enter")
    msg = page.locator(".fc-message.fc-environment-stiffness p")  # in the pane's shadow root
    _wait_for(page, lambda: msg.count() and "environment.stiffness" in msg.first.inner_text(),
              "the validation's message")
    assert "> 0" in msg.first.inner_text()


def test_save_runs_from_the_cli_to_the_same_metrics(page, served, tmp_path):
    _, save, _ = served
    field = page.locator(".fc-environment-stiffness.fc-exact input").first
    field.fill("5100")
    field.press("Enter")
    page.locator(".fc-save button").first.click()
    _wait_for(page, lambda: save.is_file(), "the saved scenario")
    assert main(["simulate", str(save), "--out", str(tmp_path / "run"), "--quiet",
                 "--no-figure"]) == 0
    ran = json.loads((tmp_path / "run" / "metrics.json").read_text())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        want = forcectrl.simulate("paper_adaptive", **{"environment.stiffness": 5100}).metrics
    for key, value in want.items():
        if isinstance(value, float) and np.isfinite(value):
            assert ran[key] == pytest.approx(value, rel=1e-12, abs=1e-15), key


def test_the_tilt_slider_pin_sweep_and_scrubber_work_in_the_page(page, served):
    """The plane's tilt moves by keyboard and the force redrawn is simulate()'s with the
    tilted normal; Pin keeps the run before as the overlay; Run sweep fills the sweep's
    figure with the table's metric, run after run; the time scrubber moves the arm."""
    before = page.evaluate(READ, "force_source")
    page.locator(".fc-pin button").first.click()
    _wait_for(page, lambda: len(page.evaluate(READ, "force_source_pin")["t"]) == 10000,
              "the pinned run")
    handle = page.locator(".fc-environment-normal-tilt-x [role=slider]").first
    handle.focus()
    page.keyboard.press("ArrowRight")  # one step: 0.5 deg about x
    _wait_for(page, lambda: page.evaluate(READ, "force_source")["f_n"] != before["f_n"],
              "the force on the tilted plane")
    assert float(handle.get_attribute("aria-valuenow")) == 0.5
    pinned = page.evaluate(READ, "force_source_pin")
    assert pinned["f_n"] == before["f_n"]
    stiffness = float(page.locator(".fc-environment-stiffness [role=slider]").first
                      .get_attribute("aria-valuenow"))  # as the tests before left it
    normal = tilted([0, 0, 1], 0.5, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = forcectrl.simulate("paper_adaptive", **{"environment.normal": normal,
                                                    "environment.stiffness": stiffness})
    shown = page.evaluate(READ, "force_source")
    np.testing.assert_allclose(shown["f_n"], r.f @ np.array(normal), rtol=0, atol=1e-12)
    page.locator(".fc-sweep-run button").first.click()
    _wait_for(page, lambda: len(page.evaluate(READ, "sweep_source")["x"]) == 9,
              "the sweep's points", timeout=120)
    points = page.evaluate(READ, "sweep_source")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        table = forcectrl.sweep(r.scenario, {"environment.stiffness": points["x"]},
                                progress=False)
    np.testing.assert_allclose(points["y"], table["force_rms_error"], rtol=1e-12, atol=0)
    arm = page.evaluate(READ, "scene_arm")
    scrub = page.locator(".fc-scene-time [role=slider]").first
    scrub.focus()
    page.keyboard.press("Home")  # the scrubber to t = 0: the arm at its start
    _wait_for(page, lambda: page.evaluate(READ, "scene_arm")["x"] != arm["x"],
              "the arm at t = 0")


def test_a_closed_tab_draws_its_panel_when_opened(page):
    """The torques' panel is in a tab drawn when opened: its data are then the run's."""
    has = """(name) => Bokeh.documents[0].get_model_by_name(name) !== null"""
    assert not page.evaluate(has, "torques_source")  # not sent while closed
    page.locator(".bk-tab", has_text="torques").first.click()
    _wait_for(page, lambda: page.evaluate(has, "torques_source"), "the torques' panel")
    u = page.evaluate(READ, "torques_source")
    q = page.evaluate(READ, "joints_source")
    assert len(u["u1"]) == len(q["q1"]) == 10000 and np.all(np.isfinite(u["u1"]))


def test_a_screenshot_is_kept(page, served):
    folder = Path(os.environ.get("FORCECTRL_TEST_ARTIFACTS") or served[2])
    folder.mkdir(parents=True, exist_ok=True)
    shot = folder / "explore.png"
    page.screenshot(path=str(shot), full_page=True)
    assert shot.stat().st_size > 10_000
    print(f"screenshot: {shot}")
