"""The dashboard in a real browser: Playwright driving Debian's Chromium.

Skipped where Chromium or Playwright is missing, except under CI=true, where that fails.
"""

import os
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from conftest import ROOT

CHROMIUM = Path(os.environ.get("UDVIZ_CHROMIUM", "/usr/bin/chromium"))
SHOTS = ROOT / "reports" / "screenshots"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]


def _need_browser():
    missing = []
    if not CHROMIUM.exists():
        missing.append(f"Chromium at {CHROMIUM}")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        missing.append("the playwright package")
    if missing:
        reason = "browser tests need " + " and ".join(missing)
        if os.environ.get("CI") == "true":
            pytest.fail(reason + " (CI=true: make test installs them)")
        pytest.skip(reason)


@pytest.fixture(scope="module")
def server():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    app = str(ROOT / "apps" / "tune.py")
    proc = subprocess.Popen([sys.executable, "-m", "panel", "serve", app,
                             "--address", "127.0.0.1", "--port", str(port),
                             f"--allow-websocket-origin=127.0.0.1:{port}"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}/tune"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            urllib.request.urlopen(url, timeout=5).close()
            break
        except OSError:
            time.sleep(0.3)
    yield url
    proc.terminate()
    proc.wait(timeout=20)


@pytest.fixture
def page(server):
    _need_browser()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        pg = browser.new_page(viewport={"width": 1500, "height": 1100}, accept_downloads=True)
        pg.goto(server)
        pg.wait_for_selector("text=Gain ranges", timeout=60_000)
        yield pg
        browser.close()


SHADOW_TEXT = """el => Array.from((el.shadowRoot || el).children)
    .filter(c => !["STYLE", "LINK"].includes(c.tagName)).map(c => c.textContent).join(" ")"""


def status_text(page):
    return page.locator(".udviz-status").first.evaluate(SHADOW_TEXT).strip()


def wait_status(page, word, timeout=120):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        text = status_text(page)
        if text.startswith(word):
            return text
        time.sleep(0.2)
    raise AssertionError(f"status never became {word!r}: {status_text(page)!r}")


def use_ud(page):
    """Pick the paper's one-shot UD (the form opens on sequential UD, the recommended one)."""
    page.get_by_label("Method", exact=True).select_option(label="UD (the paper)")


def set_number(page, label, value):
    box = page.get_by_label(label, exact=True)
    box.fill(str(value))
    box.press("Enter")


def test_run_plots_table_and_download(page, tmp_path):
    from udviz.search import read_report

    use_ud(page)
    set_number(page, "n (UD runs)", 61)
    page.get_by_role("button", name="Run").click()
    text = wait_status(page, "done")
    assert "61/61 runs" in text
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / "design.png"))
    page.locator(".bk-tab", has_text="Results").click()
    page.wait_for_timeout(1000)
    assert page.locator("canvas").count() > 0  # bokeh plots rendered
    page.get_by_text("Every run: 61 runs.").wait_for(timeout=10_000)
    assert page.locator(".tabulator-row").count() == 15  # the first page of 15
    page.screenshot(path=str(SHOTS / "results.png"), full_page=True)
    page.locator(".bk-tab", has_text="Export").click()
    with page.expect_download() as info:
        page.locator("a", has_text="Download the CSV report").click()
    path = tmp_path / "report.csv"
    info.value.save_as(path)
    report = read_report(path)
    assert len(report.runs) == 61 and report.info["n"] == 61


def test_cancel_a_long_run(page):
    page.get_by_label("Problem", exact=True).select_option("quadrotor")
    page.get_by_label("Method", exact=True).select_option(label="Sequential UD")
    set_number(page, "Budget (runs)", 3000)  # about 30 s of work: long enough to cancel
    page.get_by_role("button", name="Run").click()
    deadline = time.monotonic() + 60
    while not status_text(page).startswith("running") or " 0/" in status_text(page) \
            or "0/0" in status_text(page):
        assert time.monotonic() < deadline, status_text(page)
        time.sleep(0.1)
    page.get_by_role("button", name="Cancel").click()
    text = wait_status(page, "cancelled")
    done = int(text.split(" - ")[1].split("/")[0])
    assert 0 < done < 3000


def test_bad_input_shows_a_message_and_blocks_run(page):
    use_ud(page)
    set_number(page, "n (UD runs)", 3)
    page.locator(".udviz-errors", has_text="n must be >= 7").wait_for(timeout=10_000)
    assert page.get_by_role("button", name="Run").is_disabled()


def test_comparison_view(page):
    page.locator(".bk-tab", has_text="Comparison").click()
    page.locator("button", has_text="Compare at the budget").click()
    page.locator(".tabulator-cell", has_text="Adaptive GA").first.wait_for(timeout=120_000)
    page.locator(".tabulator-cell", has_text="Sequential UD").first.wait_for(timeout=60_000)
    page.wait_for_timeout(500)
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / "comparison.png"), full_page=True)
    assert page.locator("canvas").count() > 0


def test_widgets_answer_during_a_run_in_this_and_another_session(page, server):
    from playwright.sync_api import sync_playwright  # noqa: F401  (the fixture has a browser)

    other = page.context.browser.new_page()
    other.goto(server)
    other.wait_for_selector("text=Gain ranges", timeout=60_000)
    page.get_by_label("Problem", exact=True).select_option("quadrotor")
    page.get_by_label("Method", exact=True).select_option(label="Sequential UD")
    set_number(page, "Budget (runs)", 30000)  # long enough to be running throughout
    page.get_by_role("button", name="Run").click()
    deadline = time.monotonic() + 60
    while not status_text(page).startswith("running") or "0/0" in status_text(page):
        assert time.monotonic() < deadline, status_text(page)
        time.sleep(0.1)
    for pg in (other, page):  # another session, then the one running the search
        set_number(pg, "Horizon (s)", -1)
        pg.locator(".udviz-errors", has_text="horizon must be > 0").wait_for(timeout=10_000)
        running = status_text(page)
        done, total = (int(x) for x in running.split(" - ")[1].split(" runs")[0].split("/"))
        assert running.startswith("running") and done < total, running  # answered mid-run
        set_number(pg, "Horizon (s)", 50 if pg is page else 20)
    page.get_by_role("button", name="Cancel").click()
    page.locator(".udviz-status", has_text="cancel").wait_for(timeout=10_000)
    wait_status(page, "cancelled")
    other.close()


def test_tapping_a_bar_selects_that_run_in_the_table(page):
    use_ud(page)
    set_number(page, "n (UD runs)", 31)
    page.locator(".bk-tab", has_text="Results").click()
    page.get_by_role("button", name="Run").click()
    wait_status(page, "done")
    page.get_by_text("Every run: 31 runs.").wait_for(timeout=10_000)
    page.wait_for_timeout(1000)
    assert page.locator(".tabulator-row.tabulator-selected").count() == 0
    plot = max((c for c in page.locator("canvas").all() if c.is_visible()),
               key=lambda c: c.bounding_box()["width"])  # the cost bars, the widest plot
    box = plot.bounding_box()
    selected = page.locator(".tabulator-row.tabulator-selected")
    # Tap just above the bars' common base, moving right until a tap lands on a bar.
    for k in range(20):
        page.mouse.click(box["x"] + box["width"] * (0.4 + 0.01 * k),
                         box["y"] + box["height"] * 0.7)
        page.wait_for_timeout(400)
        if selected.count():
            break
    selected.first.wait_for(timeout=10_000)
    assert page.locator(".tabulator-row.tabulator-selected").count() == 1


def test_3d_tab_shows_the_viewer_connected_and_exports_the_replay(page, tmp_path):
    use_ud(page)
    set_number(page, "n (UD runs)", 31)
    page.get_by_role("button", name="Run").click()
    wait_status(page, "done")
    page.locator(".bk-tab", has_text="3D").click()
    note = page.locator(".udviz-3d-note", has_text="3D viewer on port")
    note.wait_for(timeout=30_000)
    viewer = page.frame_locator("iframe[title='udviz 3D viewer']")
    viewer.locator("canvas").first.wait_for(timeout=30_000)
    viewer.locator("svg.tabler-icon-cloud-check").wait_for(timeout=30_000)  # connected
    viewer.get_by_text("Replay", exact=True).first.wait_for(timeout=10_000)  # our controls
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / "3d.png"))
    with page.expect_download() as info:
        page.locator("a", has_text="Export 3D").click()
    path = tmp_path / "replay.html"
    info.value.save_as(path)
    assert "__VISER_EMBED_DATA__" in path.read_text()


def test_exported_3d_replay_plays_from_a_file_with_no_network(page, tmp_path):
    import numpy as np

    from udviz import quadrotor_backstepping
    from udviz.viz import Replay

    problem = quadrotor_backstepping(horizon=10.0)
    traj = problem.simulate(np.array([[24.0, 12.8, 20.8, 17.6, 7, 24.0, 7, 7, 7, 7, 7, 7]]))
    path = tmp_path / "quad.html"
    Replay(traj).to_html(path)
    requests = []
    pg = page.context.browser.new_page()
    pg.on("request", lambda r: requests.append(r.url))
    pg.goto(path.as_uri())
    pg.locator("canvas").first.wait_for(timeout=30_000)
    clock = pg.locator("input.mantine-NumberInput-input").first  # the playback time
    clock.wait_for(timeout=30_000)
    seen = set()
    deadline = time.monotonic() + 20
    while len(seen) < 3 and time.monotonic() < deadline:
        seen.add(clock.input_value())
        time.sleep(0.3)
    assert len(seen) >= 3, f"the replay does not play: time stayed at {seen}"
    outside = [u for u in requests if not u.startswith(("file:", "blob:", "data:"))]
    assert outside == [], outside
    pg.close()


def test_a_robust_search_shows_bands_and_ghosts_the_worst_variant(page):
    use_ud(page)
    set_number(page, "n (UD runs)", 31)
    page.get_by_label("Je", exact=True).check()
    page.get_by_label("Je high", exact=True).wait_for(timeout=10_000)
    set_number(page, "Plant variants (samples)", 1)  # bad input: a message, Run refused
    page.locator(".udviz-errors", has_text="samples must be >= 2, got 1").wait_for(
        timeout=10_000)
    assert page.get_by_role("button", name="Run").is_disabled()
    set_number(page, "Plant variants (samples)", 8)
    run = page.get_by_role("button", name="Run")
    deadline = time.monotonic() + 10
    while run.is_disabled():
        assert time.monotonic() < deadline, "Run stayed disabled"
        time.sleep(0.1)
    run.click()
    text = wait_status(page, "done")
    assert "each on 8 plant variants (Je uncertain, cost: worst)" in text
    page.locator(".bk-tab", has_text="Responses").click()
    page.locator("canvas").first.wait_for(timeout=30_000)
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / "robust-responses.png"))
    page.locator(".bk-tab", has_text="3D").click()
    page.locator(".udviz-3d-note", has_text="3D viewer on port").wait_for(timeout=30_000)
    page.locator(".udviz-ghost-worst input").check()
    page.locator(".udviz-3d-note", has_text="worst plant (variant").wait_for(timeout=30_000)
    viewer = page.frame_locator("iframe[title='udviz 3D viewer']")
    viewer.locator("canvas").first.wait_for(timeout=30_000)
    page.screenshot(path=str(SHOTS / "robust-3d.png"))
