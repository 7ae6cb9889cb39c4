"""The tuning app (issue 16): `make app` serves tune_soft_speed.ipynb as a page without code cells
(voila); headless Chromium opens it, moves the k = K_p/Z slider with the keyboard, and the figure and
the metrics under it change to those of the new gain. Skips, saying why, only where no browser is
installed."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
import urllib.request
from pathlib import Path

import pytest

from browser import chromium, needs_chromium
from workbench import tuning

ROOT = Path(__file__).resolve().parent.parent
pytestmark = needs_chromium


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    """`make app` on a free port with short runs (20 s simulated), until its home page answers."""
    port = _free_port()
    log = tmp_path_factory.mktemp("app") / "app.log"
    # the kernel draws with matplotlib's inline backend (a non-interactive MPLBACKEND would draw nothing)
    env = {key: value for key, value in os.environ.items() if key != "MPLBACKEND"} | {"WORKBENCH_NOTEBOOK_SHORT": "1"}
    with open(log, "w") as out:
        server = subprocess.Popen(["make", "--no-print-directory", "app", f"APP_PORT={port}"], cwd=ROOT, env=env,
                                  stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 180  # the first call installs the app's extra (voila is in the lock)
        while True:
            try:
                urllib.request.urlopen(url, timeout=5).close()
                break
            except OSError:
                if server.poll() is not None or time.monotonic() > deadline:
                    pytest.fail(f"make app did not serve {url}:\n{log.read_text()[-2000:]}")
                time.sleep(1)
        yield url
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=30)


def _metrics_texts(driver) -> list[str]:
    return driver.execute_script(
        "return Array.from(document.querySelectorAll('.jp-OutputArea-output pre')).map(p => p.textContent)")


def _wait(predicate, seconds: float, what: str):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.5)
    pytest.fail(f"timed out after {seconds} s waiting for {what}")


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_a_slider_change_redraws_the_plot_and_the_metrics(app, tmp_path):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    # The numbers the page must show.
    expected_before = tuning.closed_loop("two-dof", "soft-speed", {"k": 4.0, "f_t": 0.214}, "phase2-stick-slip",
                                         100.0, 124.0, 20.0, poles=False).metrics["ssi"]
    expected = tuning.closed_loop("two-dof", "soft-speed", {"k": 2 ** 2.25, "f_t": 0.214}, "phase2-stick-slip",
                                  100.0, 124.0, 20.0, poles=False).metrics["ssi"]
    assert f"{expected:.3f}" != f"{expected_before:.3f}"  # the gain change changes the number shown
    # Nothing blocked: voila's page template links Font Awesome's stylesheet from a CDN (icons only; the
    # page works without it, as on this machine, which has no route out), and a request blocked through
    # the DevTools protocol stalled the page's load in Chromium 150 instead of failing it.
    # Voila sends the page only once the notebook's first cells have run (the default gains on every
    # fidelity): on a fresh clone of this loaded machine 107 s and more, past the browser driver's 120 s
    # for a page load, so the test does not wait for the load event but for the page's content.
    driver = chromium(tmp_path / "profile", size="1400,1000", blocked=(), wait_for_load=False)
    try:
        driver.get(f"{app}/voila/render/tune_soft_speed.ipynb")
        # loaded: the four sliders and the two figures (the slider's output, the fidelity comparison)
        _wait(lambda: driver.execute_script(
            "return document.querySelectorAll('.widget-slider').length == 4 && "
            "document.querySelectorAll('.jp-OutputArea-output img').length >= 2"), 600, "the app's widgets and figures")
        assert not driver.find_elements(By.CSS_SELECTOR, ".jp-CodeCell .jp-InputArea-editor"), "code cells shown"
        sliders = driver.find_elements(By.CSS_SELECTOR, ".widget-slider")
        k = next(s for s in sliders if s.find_element(By.CSS_SELECTOR, ".widget-label").text.startswith("k ="))
        assert k.find_element(By.CSS_SELECTOR, ".widget-readout").text == "4.00"
        image = driver.find_element(By.CSS_SELECTOR, ".jp-OutputArea-output img").get_attribute("src")
        before = _metrics_texts(driver)[0]
        assert f"two-dof: ssi {expected_before:.3f}" in before and "k = 4, f_t = 0.214 Hz" in before, before

        k.find_element(By.CSS_SELECTOR, ".noUi-handle").send_keys(Keys.ARROW_RIGHT)  # one step: 2**2 -> 2**2.25
        _wait(lambda: k.find_element(By.CSS_SELECTOR, ".widget-readout").text == "4.76", 30, "the slider to move")
        after = _wait(lambda: (t := _metrics_texts(driver)) and f"k = {2 ** 2.25:g}," in t[0] and t[0], 120,
                      "the figure and metrics of k = 2**2.25")
        assert driver.find_element(By.CSS_SELECTOR, ".jp-OutputArea-output img").get_attribute("src") != image
        assert f"two-dof: ssi {expected:.3f}" in after, (after, expected)
        driver.save_screenshot(str(tmp_path / "after.png"))
    finally:
        driver.quit()
