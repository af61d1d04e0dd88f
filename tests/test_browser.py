"""The report and its viewer in a real browser: Playwright driving Debian's chromium
(issue 33).  Skipped, with the reason, where no browser can be started."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest
import tomli_w
from helpers import box_example, run_dict

from millsim.cli import main

pytestmark = pytest.mark.usefixtures("millsim_cache")

CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def chromium_path() -> str | None:
    for name in ("chromium", "chromium-browser"):
        found = shutil.which(name)
        if found:
            return found
    return None


@pytest.fixture(scope="module")
def browser():
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("playwright is not installed (pip install -e '.[test]')")
    path = chromium_path()
    if path is None:
        pytest.skip("no chromium on this machine (apt install chromium; .ci/run does)")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=path, args=CHROMIUM_ARGS)
        yield b
        b.close()


def open_page(browser, path: Path):
    """The page at ``path`` and the list its console errors go to."""
    page = browser.new_page(viewport={"width": 1100, "height": 1300})
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(path.resolve().as_uri())
    page.wait_for_selector("#mv-canvas")
    return page, errors


@pytest.fixture(scope="module")
def box_report(tmp_path_factory):
    """The box example (a steel ball set and a liner material, 12 frames) and its report."""
    d = box_example(0.12)
    d["output"]["frame_interval"] = 0.01
    run = run_dict(d, tmp_path_factory.mktemp("box_report"))
    assert main(["report", str(run), "--no-animation"]) == 0
    return run / "report.html"


def canvas_pixels(page) -> str:
    return page.evaluate("document.getElementById('mv-canvas').toDataURL()")


def test_the_report_loads_without_console_errors_and_names_no_machine_path(browser, box_report):
    page, errors = open_page(browser, box_report)
    assert errors == []
    assert page.locator("h1").inner_text().startswith("millsim run")
    assert "frame 1 of" in page.locator("#mv-time").inner_text()
    text = box_report.read_text()
    assert str(Path.home()) not in text and str(box_report.parent) not in text
    assert not re.search(r"/tmp/|/home/|/root/", text)
    page.close()


def test_the_slider_moves_the_frame_and_play_plays(browser, box_report):
    page, errors = open_page(browser, box_report)
    first = canvas_pixels(page)
    slider = page.locator("#mv-frame")
    slider.focus()
    page.keyboard.press("End")  # (as a user would: the last frame)
    assert canvas_pixels(page) != first
    assert re.search(r"frame (\d+) of \1,", page.locator("#mv-time").inner_text())
    page.keyboard.press("Home")
    assert canvas_pixels(page) == first
    page.locator("#mv-play").click()
    assert page.locator("#mv-play").inner_text() == "pause"
    # (playing moves the slider on; polled, since 13 frames at 30 a second wrap around)
    page.wait_for_function("document.getElementById('mv-frame').value !== '0'", timeout=5000)
    page.locator("#mv-play").click()
    assert page.locator("#mv-play").inner_text() == "play"
    assert errors == []
    page.close()


def test_the_colour_choice_changes_the_legend_and_the_picture(browser, box_report):
    page, errors = open_page(browser, box_report)
    assert "speed [m/s]" in page.locator("#mv-legend").inner_text()
    before = canvas_pixels(page)
    page.locator("#mv-color").select_option("material")
    legend = page.locator("#mv-legend").inner_text()
    assert "steel" in legend and "m/s" not in legend
    assert "liner" not in legend  # (the walls' material: no particle of it)
    assert canvas_pixels(page) != before
    page.locator("#mv-color").select_option("size")
    assert "size [m]" in page.locator("#mv-legend").inner_text()
    assert errors == []
    page.close()


def test_a_sweep_report_sorts_and_its_links_open_the_cases_reports(browser, tmp_path):
    d = {"base": box_example(0.02), "grid": {"walls.0.angular_velocity": [0.5, 1.0, 2.0]}}
    path = tmp_path / "sweep.toml"
    path.write_text(tomli_w.dumps(d))
    out = tmp_path / "sweep"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    assert main(["report", str(out)]) == 0
    page = browser.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto((out / "report.html").resolve().as_uri())
    rows = page.locator("#sweep-table tr")
    assert rows.count() == 4
    col = page.locator("#sweep-table th", has_text="walls.0.angular_velocity")
    col.click()
    col.click()  # (descending)
    first = page.locator("#sweep-table tr").nth(1).inner_text()
    assert (
        "2"
        in first.split("\t")[
            [t.strip() for t in page.locator("#sweep-table th").all_inner_texts()].index(
                "walls.0.angular_velocity"
            )
        ]
    )
    page.locator("#sweep-table a").first.click()
    page.wait_for_selector("#mv-canvas")
    assert page.locator("h1").inner_text().startswith("millsim run: case-")
    assert errors == []
    page.close()
