"""From a slider move to the redrawn figure, measured in the browser (issue 40).

Serves ``forcectrl explore SCENARIO`` on a free port, opens it in the system chromium
(Playwright, ``executable_path``; nothing is downloaded), and times, on the page's own
clock (``performance.now``), a keyboard step of the stiffness slider (after one warm-up
step, printed apart) until the force figure's data have changed and two animation frames
have been drawn. Prints the median
and the worst of ten moves, beside the server-side CPU time of the run itself (a repeated
``simulate()`` with that override). Targets: 150 ms on paper_adaptive, 1 s on
panda_adaptive.

Run from the repository top: ``python -m benchmarks.explore [scenario ...]``.
"""

from __future__ import annotations

import shutil
import statistics
import subprocess
import sys
import time
import warnings

from forcectrl import load_scenario, simulate
from forcectrl.explore import free_port

ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--disable-dev-shm-usage"]
#: before a keyboard step: remember the force data, and the page's clock at the key's press
ARM = """() => {
  const src = Bokeh.documents[0].get_model_by_name('force_source');
  window.__fc_before = src.data.f_n;  // replaced by the redraw
  window.__fc_t0 = null;
  document.addEventListener('keydown', () => { window.__fc_t0 = performance.now(); },
                            {capture: true, once: true});
}"""
#: after it: wait until the force data change and two frames are drawn; the elapsed ms
WAIT = """async () => {
  const src = Bokeh.documents[0].get_model_by_name('force_source');
  while (window.__fc_t0 === null
         || src.data.f_n === window.__fc_before) {
    await new Promise(r => setTimeout(r, 1));
  }
  await new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)));
  return performance.now() - window.__fc_t0;
}"""


def _cpu(fn) -> float:
    t0 = time.thread_time()
    fn()
    return time.thread_time() - t0


def measure(name: str, moves: int = 10) -> None:
    from playwright.sync_api import sync_playwright

    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "forcectrl.cli", "explore", name,
                             "--no-browser", "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        proc.stdout.readline()
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=shutil.which("chromium")
                                        or "/usr/bin/chromium", args=ARGS)
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            page.goto(f"http://127.0.0.1:{port}/")
            page.wait_for_selector("[role=slider]", timeout=120_000)
            handle = page.locator(".fc-environment-stiffness [role=slider]").first
            handle.focus()
            times = []
            for i in range(moves + 1):  # the first warms the page's renderer: not counted
                page.evaluate(ARM)
                page.keyboard.press("ArrowRight" if i % 2 == 0 else "ArrowLeft")
                times.append(page.evaluate(WAIT))
            print(f"  first move (warm-up) {times[0]:.0f} ms; then "
                  f"{', '.join(f'{t:.0f}' for t in times[1:])} ms")
            times = times[1:]
            browser.close()
    finally:
        proc.terminate()
        proc.wait(10)
    sc = load_scenario(name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate(sc)
        k = sc.environment.stiffness
        run = min(_cpu(lambda: simulate(sc, stiffness=k * 1.02)) for _ in range(3))
    print(f"{name}: slider move to redrawn figure in the browser, median "
          f"{statistics.median(times):.0f} ms, worst {max(times):.0f} ms over {moves} moves; "
          f"the run itself {run * 1e3:.1f} ms CPU")


if __name__ == "__main__":
    for scenario in sys.argv[1:] or ["paper_adaptive", "panda_adaptive"]:
        measure(scenario)
