"""The dashboard in a real browser: Playwright driving Debian's Chromium.

Skipped where Chromium or Playwright is missing, except under CI=true, where that fails.
No fixed sleeps: every wait polls a condition until a deadline (:func:`wait_until`, or
Playwright's own waits).
"""

import os
import re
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
#: The cockpit's tabs whose figures follow the runs, and the css class of each one's figure.
COCKPIT = {"Design": "udviz-design", "Gains": "udviz-gains", "Results": "udviz-bars",
           "Trade-offs": "udviz-pareto", "Responses": "udviz-responses"}


def wait_until(condition, timeout=30.0, message="condition", interval=0.15):
    """Poll ``condition()`` every ``interval`` s until it is truthy; return its value.

    Past ``timeout`` s an AssertionError says ``message`` (a string, or a callable giving
    one, evaluated then).
    """
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() >= deadline:
            raise AssertionError(f"after {timeout} s: "
                                 + (message() if callable(message) else message))
        time.sleep(interval)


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


def _answers(url):
    try:
        urllib.request.urlopen(url, timeout=5).close()
        return True
    except OSError:
        return False


@pytest.fixture(scope="module")
def served():
    """The served dashboard: ``(url, process)``."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    app = str(ROOT / "apps" / "tune.py")
    proc = subprocess.Popen([sys.executable, "-m", "panel", "serve", app,
                             "--address", "127.0.0.1", "--port", str(port),
                             f"--allow-websocket-origin=127.0.0.1:{port}",
                             # the same server under another host name (the 3D test)
                             f"--allow-websocket-origin=localhost:{port}",
                             # a closed page's session (and its search) ends within 2 s
                             "--check-unused-sessions", "1000",
                             "--unused-session-lifetime", "1000"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}/tune"
    try:
        wait_until(lambda: proc.poll() is not None or _answers(url), timeout=60,
                   message=f"panel serve did not answer at {url}", interval=0.3)
        assert proc.poll() is None, f"panel serve exited with {proc.returncode}"
        yield url, proc
    finally:
        proc.terminate()
        proc.wait(timeout=20)


@pytest.fixture(scope="module")
def server(served):
    return served[0]


@pytest.fixture
def browser(server):
    _need_browser()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        yield b
        b.close()


def open_page(browser, url, width=1500, height=1100):
    """A new page on ``url`` with a ``width`` x ``height`` viewport, once the form shows."""
    pg = browser.new_page(viewport={"width": width, "height": height}, accept_downloads=True)
    pg.goto(url)
    pg.wait_for_selector("text=Gain ranges", timeout=60_000)
    return pg


@pytest.fixture
def page(browser, server):
    return open_page(browser, server)


SHADOW_TEXT = """el => Array.from((el.shadowRoot || el).children)
    .filter(c => !["STYLE", "LINK"].includes(c.tagName)).map(c => c.textContent).join(" ")"""


def shadow_text(page, selector):
    """The text of the first ``selector`` (a Panel pane: its shadow root's, less styles)."""
    return page.locator(selector).first.evaluate(SHADOW_TEXT).strip()


def status_text(page):
    return shadow_text(page, ".udviz-status")


def wait_status(page, word, timeout=120):
    """Until the status line starts with ``word``; its text then."""
    def status():
        text = status_text(page)
        return text if text.startswith(word) else None

    return wait_until(status, timeout=timeout,
                      message=lambda: f"status never became {word!r}: {status_text(page)!r}")


def progress(text):
    """Runs done and in all of a status line (``running - 117/3000 runs, ...``)."""
    found = re.search(r" - (\d+)/(\d+) runs", text)
    assert found, text
    return int(found.group(1)), int(found.group(2))


def wait_running(page, timeout=60):
    """Until the search runs and some (not all) of its runs are in; the status line then.

    (Just after Run the status can say ``0/N`` and then ``0/0`` before the first runs.)
    """
    def running():
        text = status_text(page)
        done, total = progress(text)
        return text if text.startswith("running") and 0 < done < total else None

    return wait_until(running, timeout=timeout, interval=0.1,
                      message=lambda: status_text(page))


def use_ud(page):
    """Pick the paper's one-shot UD (the form opens on sequential UD, the recommended one)."""
    page.get_by_label("Method", exact=True).select_option(label="UD (the paper)")


def pick_problem(page, name, last_gain):
    """Select problem ``name`` and wait until its form shows (its gain ``last_gain``'s row).

    The new problem's gain rows move the buttons below them: a click sent before they are
    drawn can land beside its button.
    """
    page.get_by_label("Problem", exact=True).select_option(name)
    page.get_by_label(f"{last_gain} min", exact=True).wait_for(timeout=30_000)


def set_number(page, label, value):
    box = page.get_by_label(label, exact=True)
    box.fill(str(value))
    box.press("Enter")


def wait_enabled(page, name="Run", timeout=10):
    button = page.get_by_role("button", name=name, exact=True)
    wait_until(button.is_enabled, timeout=timeout, interval=0.1,
               message=f"the {name} button stayed disabled")
    return button


def click_run(page, timeout=15):
    """Click Run once it is enabled; until the search has started (the status leaves
    "ready"), clicking again where the click found the button disabled.

    The page enables Run as soon as its form is valid, but the server may still be
    validating the form's last edit: a click that lands while that edit disables and
    enables Run again is refused by the disabled button (as it should be), and the
    status stays "ready". A refused run says why in the status line instead.
    """
    def started():
        text = status_text(page)
        return not text.startswith("ready") or "fix the form" in text

    for _ in range(3):
        wait_enabled(page).click()
        try:
            wait_until(started, timeout=timeout, interval=0.1)
            return
        except AssertionError:
            continue
    raise AssertionError(f"Run never started a search: {status_text(page)!r}")


def run_ud(page, n):
    """Run the paper's UD with ``n`` runs; the status line's text once it is done."""
    use_ud(page)
    set_number(page, "n (UD runs)", n)
    click_run(page)
    text = wait_status(page, "done")
    assert f"{n}/{n} runs" in text, text
    return text


def open_tab(page, name):
    """Click the tab ``name`` and wait until it is the active one."""
    from playwright.sync_api import expect

    page.locator(".bk-tab", has_text=name).click()
    expect(page.locator(".bk-tab.bk-active")).to_have_text(name, timeout=10_000)


# Every element matching a selector under root, searching through shadow roots (Panel and
# Bokeh use them), root's own included.
DEEP_ALL = """(root, sel) => {
  const out = [];
  const walk = (r) => {
    if (r.shadowRoot) walk(r.shadowRoot);
    out.push(...r.querySelectorAll(sel));
    for (const el of r.querySelectorAll('*')) if (el.shadowRoot) walk(el.shadowRoot);
  };
  walk(root);
  return out;
}"""
# A signature of what the open tab's canvases show, or null while there is nothing to show:
# the server busy (the template's busy indicator spins), the figure with css class ``cls``
# (any figure when null) not in the visible tab panel yet, no canvas or a blank one.
TAB_DRAWN = f"""([cls]) => {{
  const all = {DEEP_ALL};
  const busy = document.querySelector('#busy-container');
  if (busy && all(busy, '.loader.spin').length) return null;
  const main = document.querySelector('#main') || document.body;
  const tabs = all(main, '.bk-panel-models-tabs-Tabs')[0];
  if (!tabs) return null;
  // the tab panels follow the header, in the tabs' order; the active one is shown
  const heads = Array.from(tabs.shadowRoot.querySelectorAll('.bk-tab'));
  const active = heads.findIndex(h => h.classList.contains('bk-active'));
  const panel = Array.from(tabs.shadowRoot.children).filter(c =>
    !['STYLE', 'LINK'].includes(c.tagName) && !c.classList.contains('bk-header'))[active];
  const shown = {{visibilityProperty: true}};
  if (!panel || !panel.checkVisibility(shown)) return null;
  const pane = cls === null ? panel : all(panel, '.' + cls).find(e => e.checkVisibility(shown));
  if (!pane) return null;
  const canvases = all(pane, 'canvas').filter(c => c.checkVisibility(shown));
  if (!canvases.length || canvases.some(c => !c.width || !c.height)) return null;
  let ink = 0;
  const sig = canvases.map(c => {{
    const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    let h = 0;
    for (let i = 0; i < d.length; i += 61) h = (h * 31 + d[i]) % 1000000007;
    for (let i = 3; i < d.length; i += 4 * 97) ink += d[i];
    return c.width + 'x' + c.height + ':' + h;
  }}).join(',');
  return ink > 0 ? sig : null;
}}"""


def wait_drawn(page, cls=None, timeout=60, stable=5):
    """Until the visible tab's figure (css class ``cls``; any when None) is drawn and still.

    Drawn: the server is idle and the figure has canvases with something on them. Still:
    the same pixels ``stable`` polls (0.15 s apart) in a row. Returns the canvas count.
    """
    seen = []

    def still():
        seen.append(page.evaluate(TAB_DRAWN, [cls]))
        last = seen[-stable:]
        return len(last) == stable and last[0] is not None and len(set(last)) == 1

    wait_until(still, timeout=timeout,
               message=lambda: f"the figure {cls or '(any)'} was not drawn and still: the "
                               f"last signatures {[s and s[:60] for s in seen[-stable:]]}")
    return seen[-1].count(",") + 1


DESCRIBE = """(el) => el.tagName.toLowerCase() + (el.id ? '#' + el.id : '')
  + (typeof el.className === 'string' && el.className.trim()
     ? '.' + el.className.trim().split(/\\s+/).join('.') : '')"""
# What scrolls horizontally: the page itself, the template's main area, and every element
# in it (through shadow roots) that scrolls in x (overflow-x auto or scroll) and is wider
# inside than its box.
H_SCROLL = f"""() => {{
  const all = {DEEP_ALL};
  const describe = {DESCRIBE};
  const bad = [];
  const de = document.documentElement;
  if (de.scrollWidth > window.innerWidth)
    bad.push(`the page (html): scrollWidth ${{de.scrollWidth}}`
             + ` > innerWidth ${{window.innerWidth}}`);
  const main = document.querySelector('#main');
  if (!main) return [...bad, 'no #main: not the template page'];
  for (const el of [main, ...all(main, '*')]) {{
    const ox = getComputedStyle(el).overflowX;
    if ((el === main || ox === 'auto' || ox === 'scroll') && el.scrollWidth > el.clientWidth + 1)
      bad.push(`${{describe(el)}} (overflow-x ${{ox}}): scrollWidth ${{el.scrollWidth}}`
               + ` > clientWidth ${{el.clientWidth}} + 1`);
  }}
  return bad;
}}"""


def test_run_plots_table_and_download(page, tmp_path):
    from udviz.search import read_report

    run_ud(page, 61)
    SHOTS.mkdir(parents=True, exist_ok=True)
    wait_drawn(page, "udviz-design")
    page.screenshot(path=str(SHOTS / "design.png"))
    open_tab(page, "Results")
    assert wait_drawn(page, "udviz-bars") > 0  # bokeh plots rendered
    page.get_by_text("Every run: 61 runs.").wait_for(timeout=10_000)
    assert page.locator(".tabulator-row").count() == 15  # the first page of 15
    page.screenshot(path=str(SHOTS / "results.png"), full_page=True)
    open_tab(page, "Export")
    with page.expect_download() as info:
        page.locator("a", has_text="Download the CSV report").click()
    path = tmp_path / "report.csv"
    info.value.save_as(path)
    report = read_report(path)
    assert len(report.runs) == 61 and report.info["n"] == 61


def test_cancel_a_long_run(page):
    pick_problem(page, "quadrotor", "k12")
    page.get_by_label("Method", exact=True).select_option(label="Sequential UD")
    set_number(page, "Budget (runs)", 3000)  # about 30 s of work: long enough to cancel
    click_run(page)
    wait_running(page)
    page.get_by_role("button", name="Cancel").click()
    text = wait_status(page, "cancelled")
    done, _ = progress(text)
    assert 0 < done < 3000, text


def test_bad_input_shows_a_message_and_blocks_run(page):
    use_ud(page)
    set_number(page, "n (UD runs)", 3)
    page.locator(".udviz-errors", has_text="n must be >= 7").wait_for(timeout=10_000)
    assert page.get_by_role("button", name="Run", exact=True).is_disabled()


def test_comparison_view(page):
    open_tab(page, "Comparison")
    page.locator("button", has_text="Compare at the budget").click()
    page.locator(".tabulator-cell", has_text="Adaptive GA").first.wait_for(timeout=120_000)
    page.locator(".tabulator-cell", has_text="Sequential UD").first.wait_for(timeout=60_000)
    assert wait_drawn(page) > 0  # the best-so-far curves, drawn
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / "comparison.png"), full_page=True)


def test_widgets_answer_during_a_run_in_this_and_another_session(page, server):
    other = open_page(page.context.browser, server)
    pick_problem(page, "quadrotor", "k12")
    page.get_by_label("Method", exact=True).select_option(label="Sequential UD")
    set_number(page, "Budget (runs)", 30000)  # long enough to be running throughout
    click_run(page)
    wait_running(page)
    for pg in (other, page):  # another session, then the one running the search
        set_number(pg, "Horizon (s)", -1)
        pg.locator(".udviz-errors", has_text="horizon must be > 0").wait_for(timeout=10_000)
        running = status_text(page)
        done, total = progress(running)
        assert running.startswith("running") and done < total, running  # answered mid-run
        set_number(pg, "Horizon (s)", 50 if pg is page else 20)
    page.get_by_role("button", name="Cancel").click()
    page.locator(".udviz-status", has_text="cancel").wait_for(timeout=30_000)
    wait_status(page, "cancelled")
    other.close()


def tap_a_cost_bar(page):
    """Tap a bar of the cost figure (Results tab, drawn); the ticked table row's run number.

    Taps just above the bars' common base, moving right from 40 % of the figure (the bars
    run lowest cost first, so not the best run's) until a tap ticks a row.
    """
    plot = max((c for c in page.locator(".udviz-bars canvas").all() if c.is_visible()),
               key=lambda c: c.bounding_box()["width"])  # the cost bars, the first plot
    box = plot.bounding_box()
    selected = page.locator(".tabulator-row.tabulator-selected")
    for k in range(20):
        page.mouse.click(box["x"] + box["width"] * (0.4 + 0.01 * k),
                         box["y"] + box["height"] * 0.7)
        try:  # a tap beside the bars ticks nothing: the next one, a little to the right
            wait_until(selected.count, timeout=3, interval=0.1)
            break
        except AssertionError:
            continue
    selected.first.wait_for(timeout=10_000)
    assert selected.count() == 1
    return int(selected.first.locator(".tabulator-cell[tabulator-field='run']").inner_text())


def test_tapping_a_bar_selects_that_run_in_the_table(page):
    use_ud(page)
    set_number(page, "n (UD runs)", 31)
    open_tab(page, "Results")
    click_run(page)
    wait_status(page, "done")
    page.get_by_text("Every run: 31 runs.").wait_for(timeout=10_000)
    wait_drawn(page, "udviz-bars")
    assert page.locator(".tabulator-row.tabulator-selected").count() == 0
    assert 1 <= tap_a_cost_bar(page) <= 31


VIEWER = "iframe[title='udviz 3D viewer']"


def wait_plays(frame, timeout=30):
    """Until the replay in ``frame`` (a frame locator) has shown three playback times."""
    frame.locator("canvas").first.wait_for(timeout=timeout * 1000)
    clock = frame.locator("input.mantine-NumberInput-input").first  # the playback time
    clock.wait_for(timeout=timeout * 1000)
    seen = set()

    def plays():
        seen.add(clock.input_value())
        return len(seen) >= 3

    wait_until(plays, timeout=timeout, interval=0.2,
               message=lambda: f"the replay does not play: time stayed at {seen}")


def test_3d_tab_each_session_its_own_machine_through_the_pages_origin(browser, server):
    """Two sessions, the helicopter through 127.0.0.1 and the quadrotor through another
    host name (localhost) on the same non-default port: each 3D view plays its own
    machine, and the view asks nothing of any other origin (viser's port included)."""
    from helpers import recorded_scene

    origins = {"helicopter": server.split("/tune")[0],
               "quadrotor": server.replace("127.0.0.1", "localhost").split("/tune")[0]}
    pages, asked = {}, {}
    for machine, origin in origins.items():
        pg = browser.new_page(viewport={"width": 1500, "height": 1100})
        asked[machine] = []
        pg.on("request", lambda r, m=machine: asked[m].append((r.url, r.frame.url)))
        pg.goto(origin + "/tune")
        pg.wait_for_selector("text=Gain ranges", timeout=60_000)
        if machine == "quadrotor":
            pick_problem(pg, "quadrotor", "k12")
        pages[machine] = pg
    for machine, pg in pages.items():
        run_ud(pg, 31)
        if machine == "helicopter":  # a ticked run besides the best, to ghost
            open_tab(pg, "Results")
            wait_drawn(pg, "udviz-bars")
            ticked = tap_a_cost_bar(pg)
        open_tab(pg, "3D")
    for machine, pg in pages.items():
        pg.locator(".udviz-3d-note", has_text=f"3D replay ({machine}): run").wait_for(
            timeout=60_000)
        wait_plays(pg.frame_locator(VIEWER))
        nodes, _ = recorded_scene(pg.locator(VIEWER).evaluate("f => f.outerHTML"))
        own = {"helicopter": "/main/pivot/body/rotor_front", "quadrotor": "/main/body/hub"}
        assert own[machine] in nodes, sorted(nodes)
        assert not {v for k, v in own.items() if k != machine} & set(nodes)
        assert pg.locator(VIEWER).get_attribute("data-machine") == machine
    # the pickers: a ghost, recorded and played again
    heli = pages["helicopter"]
    heli.locator(".udviz-3d-ghost select").select_option(label=f"run {ticked}")
    heli.locator(".udviz-3d-note", has_text=f"ghost: run {ticked}").wait_for(timeout=30_000)
    wait_plays(heli.frame_locator(VIEWER))
    assert "/ghost/pivot/arm" in recorded_scene(
        heli.locator(VIEWER).evaluate("f => f.outerHTML"))[0]
    SHOTS.mkdir(parents=True, exist_ok=True)
    heli.screenshot(path=str(SHOTS / "3d.png"))
    for machine, origin in origins.items():
        # the 3D view's frame asks only the page's origin, blobs and data; nothing on the
        # page asks for another port of this host (viser's, say). (The page's own
        # stylesheets and font are Panel's: its CDN or this server, as Panel decides.)
        viewer_frame = [u for u, f in asked[machine] if f.startswith("about:")]
        assert viewer_frame, "the 3D view's frame asked for nothing (blob: workers at least)"
        outside = [u for u in viewer_frame
                   if not u.startswith((origin + "/", "blob:", "data:", "about:"))]
        host = origin.rsplit(":", 1)[0]
        outside += [u for u, _ in asked[machine]
                    if u.startswith(host + ":") and not u.startswith(origin + "/")]
        assert outside == [], outside
    with heli.expect_download() as info:
        heli.locator("a", has_text="Export 3D").click()
    exported = Path(info.value.path()).read_text()
    assert "/ghost/pivot/arm" in recorded_scene(exported)[0]  # what the tab shows
    for pg in pages.values():
        pg.close()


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
    wait_plays(pg)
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
    assert page.get_by_role("button", name="Run", exact=True).is_disabled()
    set_number(page, "Plant variants (samples)", 8)
    click_run(page)
    text = wait_status(page, "done")
    assert "each on 8 plant variants (Je uncertain, cost: worst)" in text
    open_tab(page, "Responses")
    wait_drawn(page, "udviz-responses")
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / "robust-responses.png"))
    open_tab(page, "3D")
    page.locator(".udviz-3d-note", has_text="3D replay (helicopter)").wait_for(
        timeout=30_000)
    page.locator(".udviz-ghost-worst input").check()
    page.locator(".udviz-3d-note", has_text="worst plant (variant").wait_for(timeout=30_000)
    wait_plays(page.frame_locator(VIEWER))
    page.screenshot(path=str(SHOTS / "robust-3d.png"))


# ---------------------------------------------------------------------- the cockpit


@pytest.mark.parametrize("size", [(1280, 800), (1920, 1080)],
                         ids=lambda s: f"{s[0]}x{s[1]}")
def test_cockpit_views_render_and_fit_without_horizontal_scrolling(browser, server, size):
    width, height = size
    pg = open_page(browser, server, width, height)
    run_ud(pg, 61)
    SHOTS.mkdir(parents=True, exist_ok=True)
    scrolls = {}
    for tab, cls in COCKPIT.items():
        open_tab(pg, tab)
        assert wait_drawn(pg, cls) > 0, tab
        pg.screenshot(path=str(SHOTS / f"cockpit-{tab.lower()}-{width}x{height}.png"))
        bad = pg.evaluate(H_SCROLL)
        if bad:
            scrolls[tab] = bad
    pg.close()
    assert not scrolls, f"horizontal scrolling at {width}x{height}: " + "; ".join(
        f"{tab} tab: " + ", ".join(bad) for tab, bad in scrolls.items())


def _luminance(css_colour):
    """Relative luminance (WCAG) of a computed ``rgb(...)`` / ``rgba(...)`` colour; its alpha."""
    parts = [float(x) for x in css_colour[css_colour.index("(") + 1:-1].split(",")]
    r, g, b = (c / 255 for c in parts[:3])
    lin = [c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4 for c in (r, g, b)]
    return 0.2126 * lin[0] + 0.7152 * lin[1] + 0.0722 * lin[2], (
        parts[3] if len(parts) == 4 else 1.0)


def test_dark_theme_page(browser, server):
    pg = open_page(browser, server + "?theme=dark")
    run_ud(pg, 61)
    open_tab(pg, "Design")
    wait_drawn(pg, "udviz-design")
    body, html = pg.evaluate("""() => [getComputedStyle(document.body).backgroundColor,
        getComputedStyle(document.documentElement).backgroundColor]""")
    lum, alpha = _luminance(body)
    if alpha == 0:  # a transparent body shows the page's own background
        lum, alpha = _luminance(html)
    assert alpha > 0 and lum < 0.05, f"the dark page's background is {body} (html: {html})"
    SHOTS.mkdir(parents=True, exist_ok=True)
    pg.screenshot(path=str(SHOTS / "cockpit-dark.png"))
    pg.close()


# The run numbers each glyph's bokeh ColumnDataSource with a ``run`` column and the
# ``columns`` marks as ticked: the rows whose ``mark`` is "ticked" where there is a ``mark``
# column, else every row (a source of 50 rows or more holds every run, not marks: left out).
TICKED_SOURCES = """([columns]) => {
  const out = [];
  const sources = new Set();
  for (const doc of Bokeh.documents) for (const m of doc.all_models)
    if (m.type === 'GlyphRenderer' && m.data_source) sources.add(m.data_source);
  for (const m of sources) {
    const d = m.data;
    if (!d || typeof d !== 'object' || Array.isArray(d)) continue;
    const keys = d instanceof Map ? [...d.keys()] : Object.keys(d);
    const col = k => Array.from(d instanceof Map ? d.get(k) : d[k]);
    if (!keys.includes('run') || !columns.every(c => keys.includes(c))) continue;
    let runs = col('run').map(Number);
    if (keys.includes('mark')) {
      const mark = col('mark');
      runs = runs.filter((r, i) => mark[i] === 'ticked');
    } else if (runs.length >= 50) continue;
    out.push({id: m.id, columns: keys.join(','), runs: [...new Set(runs)]});
  }
  return out;
}"""
SOURCES_WITH = """([columns]) => {
  const out = [];
  for (const doc of Bokeh.documents) for (const m of doc.all_models) {
    const d = m.data;
    if (!d || typeof d !== 'object' || Array.isArray(d)) continue;
    const keys = d instanceof Map ? [...d.keys()] : Object.keys(d);
    if (columns.every(c => keys.includes(c))) out.push(m.id + ': ' + keys.join(','));
  }
  return out;
}"""
LEGEND_LABELS = """() => {
  const out = [];
  for (const doc of Bokeh.documents) for (const m of doc.all_models)
    if (m.type === 'LegendItem' && m.label && typeof m.label.value === 'string')
      out.push(m.label.value);
  return out;
}"""


def wait_marked(page, view, columns, run):
    """Until some ColumnDataSource of ``view`` (its ``columns``) marks exactly ``run``."""
    def marked():
        return any(s["runs"] == [run] for s in page.evaluate(TICKED_SOURCES, [columns]))

    wait_until(marked, timeout=30, message=lambda: (
        f"no source of the {view} view (columns {columns}) marks exactly run {run}: marks "
        f"{page.evaluate(TICKED_SOURCES, [columns])}; every source with those columns: "
        f"{page.evaluate(SOURCES_WITH, [columns])}"))


def best_note(page, timeout=10):
    """The note on the best run above the tabs, once it is there (after a run)."""
    def note():
        text = shadow_text(page, ".udviz-best")
        return text if text.startswith("Best: run") else None

    return wait_until(note, timeout=timeout, message=lambda: (
        f"the best note says {shadow_text(page, '.udviz-best')!r}, not 'Best: run ...'"))


def best_run(page):
    """The best run's number, from the best note."""
    return int(re.match(r"Best: run (\d+)", best_note(page)).group(1))


def test_selecting_runs_in_one_view_marks_them_in_the_others(page):
    run_ud(page, 61)
    best = best_run(page)
    open_tab(page, "Results")
    wait_drawn(page, "udviz-bars")
    run = tap_a_cost_bar(page)  # ticked by a tap on the cost figure, read off the table
    assert run != best, "the tap ticked the best run: marks and the best's star coincide"
    open_tab(page, "Trade-offs")
    x = page.get_by_label("x metric").input_value()  # the metrics the trade-off shows
    y = page.get_by_label("y metric").input_value()
    wait_marked(page, "Trade-offs", [x, y], run)
    open_tab(page, "Design")
    wait_marked(page, "Design", ["X", "Y"], run)
    open_tab(page, "Responses")
    want = {f"run {run}", f"run {best}"}  # the ticked run's curve beside the best run's
    wait_until(lambda: want <= set(page.evaluate(LEGEND_LABELS)), timeout=60,
               message=lambda: f"the responses' legends {page.evaluate(LEGEND_LABELS)} "
                               f"lack {want}")
    wait_drawn(page, "udviz-responses")


def test_the_best_note_and_the_header(page):
    from playwright.sync_api import expect

    from udviz import __version__

    status = run_ud(page, 31)
    text = best_note(page)
    assert text.startswith("Best: run"), text
    assert page.locator(".udviz-best").is_visible()
    best_cost = re.search(r"best cost ([-+.0-9eE]+)", status).group(1)
    assert f"cost {best_cost} " in text, (text, status)  # the status line's best cost
    header = page.locator("#header")
    expect(header).to_contain_text("udviz")
    expect(header.locator(".udviz-version")).to_have_text(f"udviz {__version__}")


# ---------------------------------------------------------------------- many sessions


def held(pid):
    """Threads of process ``pid`` and the TCP sockets it listens on (Linux's /proc)."""
    threads = len(os.listdir(f"/proc/{pid}/task"))
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:  # closed meanwhile
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    listening = 0
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(table) as f:
            for line in f.readlines()[1:]:
                fields = line.split()
                listening += fields[3] == "0A" and fields[9] in inodes  # 0A: LISTEN
    return threads, listening


def rss_mib(pid):
    with open(f"/proc/{pid}/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS")) / 1024


def open_run_replay_close(browser, url, sizes):
    """Sessions' lives, side by side: open a page for each n in ``sizes``, run a UD of n
    runs in each, replay it in 3D, close them."""
    pages = []
    for n in sizes:
        pg = browser.new_page(viewport={"width": 1500, "height": 1100})
        pg.goto(url, wait_until="commit")
        pages.append((pg, n))
    for pg, n in pages:
        pg.wait_for_selector("text=Gain ranges", timeout=60_000)
        use_ud(pg)
        set_number(pg, "n (UD runs)", n)
        wait_enabled(pg).click()
    for pg, n in pages:
        assert f"{n}/{n} runs" in wait_status(pg, "done")
        pg.locator(".bk-tab", has_text="3D").click()
    for pg, _ in pages:
        pg.locator(".udviz-3d-note", has_text="3D replay (helicopter): run").wait_for(
            timeout=60_000)
        pg.close()


def test_twenty_sessions_opened_and_closed_leave_no_threads_or_servers(browser, served):
    url, proc = served
    open_run_replay_close(browser, url, [11])  # first use: imports, the recording thread
    before, rss = held(proc.pid), rss_mib(proc.pid)
    peak = before
    for _ in range(4):  # 20 sessions, 5 at a time
        open_run_replay_close(browser, url, [11, 13, 15, 17, 19])
        now = held(proc.pid)
        peak = tuple(max(a, b) for a, b in zip(peak, now, strict=True))

    def freed():
        now = held(proc.pid)
        return now[0] <= before[0] and now[1] <= before[1]

    wait_until(freed, timeout=30, message=lambda: (
        f"after 20 sessions closed the server holds (threads, listening sockets) "
        f"{held(proc.pid)}, before {before}"))
    print(f"\n20 sessions: (threads, listening sockets) before {before}, at most {peak} "
          f"between sessions, after {held(proc.pid)}; RSS {rss:.0f} -> "
          f"{rss_mib(proc.pid):.0f} MiB")
