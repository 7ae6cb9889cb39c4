"""The study report in a real browser (issue 17): headless Chromium through its ChromeDriver (Debian's
chromium and chromium-driver; `.ci/run` installs them). The page must work offline: the test blocks
every network request but the file itself. Skips, saying why, only where no browser is installed."""

from __future__ import annotations

import pytest

from browser import chromium, needs_chromium
from workbench import study

STUDY = """
name = "browser"
description = "two plants, two controllers, two scenarios"
duration = 10.0
window = 5.0
reference = "multi-dof"
scenarios = ["phase2-smooth", "phase2-stick-slip"]

[[plants]]
name = "two-dof"

[[plants]]
name = "multi-dof"
set = { n_dof = 10 }

[[controllers]]
name = "open-loop"

[[controllers]]
name = "soft-speed"
"""

pytestmark = needs_chromium


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    root = tmp_path_factory.mktemp("browser")
    (root / "browser.toml").write_text(STUDY)
    counts = study.run(study.load(root / "browser.toml"), root / "out", jobs=1, progress=False)
    assert counts["ok"] == 8
    driver = chromium(root / "profile")
    driver.get((root / "out" / "report.html").as_uri())
    yield driver
    driver.quit()


def _column(driver, table_id: str, header: str) -> list[float]:
    return driver.execute_script(
        """const t = document.getElementById(arguments[0]);
           const i = Array.from(t.tHead.rows[0].cells).findIndex(c => c.textContent.startsWith(arguments[1]));
           return Array.from(t.tBodies[0].rows).map(r => parseFloat(r.cells[i].getAttribute('data-v')));""",
        table_id, header)


@pytest.mark.timeout(240)
def test_first_screen_shows_the_matrix_and_the_findings(page):
    from selenium.webdriver.common.by import By

    matrix = page.find_element(By.ID, "verdict-matrix")
    findings = page.find_element(By.CSS_SELECTOR, "ul.findings")
    height = page.execute_script("return window.innerHeight")
    for element in (matrix, findings):
        box = page.execute_script("const r = arguments[0].getBoundingClientRect(); return [r.top, r.bottom];", element)
        assert 0 <= box[0] and box[1] <= height, box  # wholly on the first screen
    cells = page.find_elements(By.CSS_SELECTOR, "#verdict-matrix td.cell")
    assert len(cells) == 2 * 2 * 2  # controllers × scenarios × plants
    assert any("fail" in c.get_attribute("class") for c in cells)
    assert page.execute_script("return performance.getEntriesByType('resource').length") == 0  # nothing fetched


@pytest.mark.timeout(240)
def test_sorting_a_column_orders_its_rows(page):
    from selenium.webdriver.common.by import By

    header = next(h for h in page.find_elements(By.CSS_SELECTOR, "#cases th") if h.text.startswith("ssi"))
    before = _column(page, "cases", "ssi")
    header.click()
    ascending = _column(page, "cases", "ssi")
    assert ascending == sorted(before) and ascending != before
    header.click()
    assert _column(page, "cases", "ssi") == sorted(before, reverse=True)


@pytest.mark.timeout(240)
def test_filtering_keeps_matching_rows(page):
    from selenium.webdriver.common.by import By

    box = page.find_element(By.CSS_SELECTOR, 'input.filter[data-table="cases"]')
    box.send_keys("soft-speed phase2-stick-slip")
    shown = [r for r in page.find_elements(By.CSS_SELECTOR, "#cases tbody tr") if r.is_displayed()]
    assert len(shown) == 2 and all("soft-speed" in r.text and "phase2-stick-slip" in r.text for r in shown)
    box.clear()
    box.send_keys(" ")


@pytest.mark.timeout(240)
def test_a_matrix_cell_leads_to_its_cases_figure(page):
    from selenium.webdriver.common.by import By

    page.execute_script("window.scrollTo(0, 0)")
    link = page.find_element(By.CSS_SELECTOR, "#verdict-matrix td.cell a[href]")
    target = link.get_attribute("href").split("#", 1)[1]
    link.click()
    assert page.execute_script("return location.hash") == f"#{target}"
    figure = page.find_element(By.ID, target)
    assert "target" in figure.get_attribute("class")
    top = page.execute_script("return arguments[0].getBoundingClientRect().top", figure)
    assert abs(top) < 5  # scrolled to it
    assert figure.find_element(By.TAG_NAME, "img").get_attribute("naturalWidth") != "0"  # the embedded PNG decoded
