"""The tuning app (issue 16): `make app` serves tune_soft_speed.ipynb as a page without code cells
(voila); headless Chromium opens it, moves the k = K_p/Z slider with the keyboard, and the figure and
the metrics under it change to those of the new gain. Skips, saying why, only where no browser is
installed."""

from __future__ import annotations

import os
import re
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
        yield url, log
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=30)


#: The k slider (null where there is none), the start of both scripts below.
_FIND_K = """
const k = Array.from(document.querySelectorAll('.widget-slider'))
    .find(s => (s.querySelector('.widget-label')?.textContent || '').startsWith('k ='));
"""
#: What the test reads, in one script: voila's widget manager can replace a view's nodes after the page shows
#: it (fresh-clone CI: the figure's ``img``, found by one WebDriver call, was gone by the next, a stale element),
#: so no element is kept between calls.
_STATE = _FIND_K + """
const image = document.querySelector('.jp-OutputArea-output img');
return {k: k ? k.querySelector('.widget-readout')?.textContent.trim() : null, image: image ? image.src : null,
        metrics: Array.from(document.querySelectorAll('.jp-OutputArea-output pre')).map(p => p.textContent)};
"""
#: Focuses the k slider's handle (the keys the test sends then go to it); false where there is none.
_FOCUS_K = _FIND_K + """
const handle = k && k.querySelector('.noUi-handle');
if (!handle) return false;
handle.focus();
return document.activeElement === handle;
"""


def _state(driver) -> dict:
    """The k slider's readout, the first figure's ``src`` and the texts under the figures, read at once."""
    return driver.execute_script(_STATE)


def _settled(driver, seconds: float) -> dict:
    """The page's state once two looks a second apart agree and it shows the k readout, a figure and its
    metrics (the widget views may be drawn again just after they first appear); fails after ``seconds``."""
    deadline, last = time.monotonic() + seconds, None
    while time.monotonic() < deadline:
        state = _state(driver)
        if state == last and state["k"] and state["image"] and state["metrics"]:
            return state
        last = state
        time.sleep(1.0)
    pytest.fail(f"the app's page did not settle in {seconds} s: last state {last}")


def _wait(predicate, seconds: float, what: str):
    """``predicate()`` once it is truthy, polled every 0.5 s; after ``seconds``, fail saying ``what``."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.5)
    pytest.fail(f"timed out after {seconds} s waiting for {what}")


def _page_state(driver, log: Path) -> str:
    """What the page and the server show: for a failure's message."""
    state = driver.execute_script(
        "return {ready: document.readyState, sliders: document.querySelectorAll('.widget-slider').length, "
        "images: document.querySelectorAll('.jp-OutputArea-output img').length, "
        "text: document.body ? document.body.innerText.slice(-1500) : ''}")
    return f"page: {state}\nmake app's log (end):\n{log.read_text()[-2000:]}"


#: Voila runs the notebook's cells in the server before it sends their outputs; its page says which one.
_PROGRESS = re.compile(r"Executing (\d+) of (\d+)")
#: A cell that makes no progress for this long is the known freeze of voila's kernel client (below): the
#: whole page takes 22-32 s here once numba's cache is warm (the test warms it first), the longest cell less.
#: Freezes came in 3 of 10 loads here, so 5 retries leave a failure chance of about 0.3^6, 0.07 %.
_STALL_S = 60.0
_FREEZE_RETRIES = 5


def _open_app(driver, url: str, log: Path) -> None:
    """Open the app's page and wait (up to 600 s in all) until it shows the four sliders and the two
    figures (the slider's output, the fidelity comparison).

    Voila executes the cells with nbclient, whose kernel client intermittently misses a reply the kernel
    has sent (jupyter/nbclient#312: seen here in 3 of 10 loads, the page stuck at "Executing 3 of
    6" with the kernel idle and cell 3's names defined in it; the docs build retries the same freeze). A
    page whose progress line stays the same for ``_STALL_S`` is loaded again from a fresh kernel, at most
    ``_FREEZE_RETRIES`` times, each retry printed, so a real hang still fails.
    """
    deadline = time.monotonic() + 600
    for attempt in range(_FREEZE_RETRIES + 1):
        driver.get(url)
        last, since = None, time.monotonic()
        while time.monotonic() < deadline:
            state = driver.execute_script(
                "return [document.querySelectorAll('.widget-slider').length == 4 && "
                "document.querySelectorAll('.jp-OutputArea-output img').length >= 2, "
                "document.body ? document.body.innerText.slice(0, 200) : '']")
            if state[0]:
                return
            progress = _PROGRESS.search(state[1])
            progress = progress.group(0) if progress else None
            if progress != last:
                last, since = progress, time.monotonic()
            elif progress and time.monotonic() - since > _STALL_S:
                break
            time.sleep(0.5)
        else:
            pytest.fail(f"timed out after 600 s waiting for the app's widgets and figures\n{_page_state(driver, log)}")
        if attempt == _FREEZE_RETRIES:
            pytest.fail(f"the page stayed at {last!r} for {_STALL_S:g} s in {_FREEZE_RETRIES + 1} loads\n"
                        f"{_page_state(driver, log)}")
        print(f"the app's page stayed at {last!r} for {_STALL_S:g} s (voila's kernel client freeze, "
              f"jupyter/nbclient#312): loading it again (retry {attempt + 1} of {_FREEZE_RETRIES})")


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_a_slider_change_redraws_the_plot_and_the_metrics(app, tmp_path):
    app, log = app
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    # The numbers the page must show.
    expected_before = tuning.closed_loop("two-dof", "soft-speed", {"k": 4.0, "f_t": 0.214}, "phase2-stick-slip",
                                         100.0, 124.0, 20.0, poles=False).metrics["ssi"]
    expected = tuning.closed_loop("two-dof", "soft-speed", {"k": 2 ** 2.25, "f_t": 0.214}, "phase2-stick-slip",
                                  100.0, 124.0, 20.0, poles=False).metrics["ssi"]
    assert f"{expected:.3f}" != f"{expected_before:.3f}"  # the gain change changes the number shown
    # No request blocked: voila's page template links Font Awesome's stylesheet from a CDN (icons only; the
    # page works without it), and a request blocked through the DevTools protocol stalled the page's load in
    # Chromium 150 instead of failing it. The browser resolves no outside host (tests/browser.py), so that
    # render-blocking link fails at once even where the network would let a connection hang.
    # Voila sends the page only once the notebook's first cells have run (the default gains on every
    # fidelity): on a fresh clone of this loaded machine 107 s and more, past the browser driver's 120 s
    # for a page load, so the test does not wait for the load event but for the page's content.
    driver = chromium(tmp_path / "profile", size="1400,1000", blocked=(), wait_for_load=False)
    try:
        _open_app(driver, f"{app}/voila/render/tune_soft_speed.ipynb", log)
        assert not driver.find_elements(By.CSS_SELECTOR, ".jp-CodeCell .jp-InputArea-editor"), "code cells shown"
        before = _settled(driver, 60)
        assert before["k"] == "4.00", before["k"]
        assert f"two-dof: ssi {expected_before:.3f}" in before["metrics"][0], before["metrics"]
        assert "k = 4, f_t = 0.214 Hz" in before["metrics"][0], before["metrics"]

        assert driver.execute_script(_FOCUS_K), "the k slider's handle could not take the keyboard"
        driver.switch_to.active_element.send_keys(Keys.ARROW_RIGHT)  # one step: 2**2 -> 2**2.25
        _wait(lambda: _state(driver)["k"] == "4.76", 30, "the slider to move")
        after = _wait(lambda: (state := _state(driver))["metrics"] and f"k = {2 ** 2.25:g}," in state["metrics"][0]
                      and state, 120, "the figure and metrics of k = 2**2.25")
        assert after["image"] and after["image"] != before["image"], "the figure was not redrawn"
        assert f"two-dof: ssi {expected:.3f}" in after["metrics"][0], (after["metrics"], expected)
        driver.save_screenshot(str(tmp_path / "after.png"))
    finally:
        driver.quit()
