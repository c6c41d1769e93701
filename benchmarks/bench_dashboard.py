"""The dashboard in a real browser: time from Run to the final results, and widget latency.

Run:  .venv/bin/python benchmarks/bench_dashboard.py [--repeats 3] [--before REV]

Serves ``apps/tune.py`` on 127.0.0.1 and drives Debian's Chromium with Playwright. With
``--before REV`` (a git revision), the same measurements run first on that revision's
dashboard (checked out in a temporary git worktree and served from it), then on this
one, so "before" and "after" come from one run on one machine.

1. **Run to results.** For the helicopter at n = 301 and 601 and the quadrotor at n = 301,
   with a tab open (Results, Design, and on this revision the new Gains, Trade-offs and
   Responses): the time from clicking Run until the status says done, the runs have
   reached that tab's figures (a data source of the page holds a ``run`` column of every
   run with a finite cost; on Responses, a drawn response) and, on Results, the table
   caption counts all n runs. The search's own time (from the status line) is printed
   beside it, so the page's overhead is the difference.
2. **Widget latency.** The time from typing a bad horizon (Enter) until the inline message
   shows, and from typing a good one back until it is gone: in the session that runs a long search
   (the quadrotor, sequential UD, budget 3000), in a second session at the same time, and
   with nothing running: 20 edits each (:data:`LATENCY_SAMPLES`), each edit timed on its
   own. The ratio to the idle figure is what the running search costs.
3. **Many users** (``--only load``, and after the others): 8 sessions, each with its own
   n (the helicopter, the paper's UD, n = 101 to 451), press Run at once; the time from
   each one's click to its own results (its table caption counts its own n), the widget
   latency meanwhile in a ninth, idle session, and the server's peak memory (VmHWM). Then
   the same with one of the eight running a 20,000-run sequential UD on the quadrotor,
   started first (the other seven press Run once it has 200 runs): the seven must still
   get their results while it runs. The eight sessions' browser runs in a CPU cgroup of
   the least weight (``--runners-compete``: on equal terms): on a lab's server each
   user's browser draws on the user's own machine, and the server and the measuring
   browser should not lose the cores to eight pages drawing on this one.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = os.environ.get("UDVIZ_CHROMIUM", "/usr/bin/chromium")
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]

# The first element matching a selector, searching through shadow roots (Panel uses them).
FIND = """(sel) => {
  const find = (root) => {
    const hit = root.querySelector(sel);
    if (hit) return hit;
    for (const el of root.querySelectorAll('*')) {
      if (el.shadowRoot) { const f = find(el.shadowRoot); if (f) return f; }
    }
    return null;
  };
  return find(document);
}"""
# Its text, without the style sheets.
DEEP_TEXT = f"""([sel]) => {{
  const el = ({FIND})(sel);
  if (!el) return '';
  const root = el.shadowRoot || el;
  return Array.from(root.children).filter(c => !['STYLE', 'LINK'].includes(c.tagName))
    .map(c => c.textContent).join(' ');
}}"""


def serve(root: Path = ROOT) -> tuple[subprocess.Popen, str]:
    """Serve ``root``'s dashboard (its own ``udviz`` first on the path)."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    env = {**os.environ, "PYTHONPATH": str(root)}
    extra = os.environ.get("UDVIZ_SERVE_ARGS", "").split()
    proc = subprocess.Popen([sys.executable, "-m", "panel", "serve",
                             str(root / "apps" / "tune.py"), "--address", "127.0.0.1",
                             "--port", str(port), f"--allow-websocket-origin=127.0.0.1:{port}",
                             # as `make run` serves it: a closed page's session ends soon
                             "--check-unused-sessions", "1000",
                             "--unused-session-lifetime", "1000", *extra],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=root,
                            env=env)
    url = f"http://127.0.0.1:{port}/tune"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            urllib.request.urlopen(url, timeout=5).close()
            return proc, url
        except OSError:
            time.sleep(0.3)
    proc.terminate()
    raise RuntimeError("panel serve did not answer within 60 s")


def text(page, selector: str) -> str:
    return page.evaluate(DEEP_TEXT, [selector]).strip()


def wait_js(page, condition: str, arg, timeout_ms: int = 120_000) -> float:
    """Wait for a JS condition on the page, polling every 5 ms; returns the time it held."""
    page.wait_for_function(condition, arg=arg, polling=5, timeout=timeout_ms)
    return time.perf_counter()


STATUS_IS = f"""([word, n]) => {{
  const t = ({DEEP_TEXT})(['.udviz-status']).trim();
  return t.startsWith(word) && (n === null || t.includes(n + '/' + n + ' runs'));
}}"""
RESULTS_SHOWN = f"""([n]) => {{
  const caption = ({DEEP_TEXT})(['.udviz-table-caption']);
  const status = ({DEEP_TEXT})(['.udviz-status']).trim();
  return status.startsWith('done') && caption.includes('Every run: ' + n + ' runs.')
         && ({FIND})('.bk-Canvas') !== null;
}}"""
RUNS_DONE = f"""([n]) => {{
  const m = ({DEEP_TEXT})(['.udviz-status']).match(/(\\d+)\\/\\d+ runs/);
  return m !== null && parseInt(m[1]) >= n;
}}"""
ALERT_HAS = f"""([needle, present]) => {{
  const t = ({DEEP_TEXT})(['.udviz-errors']);
  return present ? t.includes(needle) : !t.includes(needle);
}}"""


def open_page(browser, url):
    page = browser.new_page(viewport={"width": 1500, "height": 1100})
    page.goto(url)
    page.wait_for_selector("text=Gain ranges", timeout=60_000)
    return page


def set_number(page, label: str, value) -> float:
    box = page.get_by_label(label, exact=True)
    box.fill(str(value))
    t0 = time.perf_counter()
    box.press("Enter")
    return t0


# The runs have reached the figures: some data source in the page's Bokeh documents holds
# a ``run`` column of at least k entries (k: the runs with a finite cost).
# On the Responses tab: a response (a ``t`` column of many samples) is drawn.
DRAWN = """([column, k]) => {
  for (const d of Bokeh.documents) for (const m of d.all_models) {
    const r = m.data && m.data[column];
    if (r && r.length >= k) return true;
  }
  return false;
}"""


def finite_runs(problem: str, n: int) -> int:
    """How many runs of the UD search the page runs have a finite cost (what is drawn)."""
    import numpy as np

    from udviz.problems import problem_spec
    from udviz.search import search

    r = search(problem_spec(problem).make(), "ud", n, seed=0)
    return int(np.isfinite(r.runs["cost"]).sum())


def run_to_results(browser, url, problem: str, n: int, tab: str = "Results"
                   ) -> tuple[float, float]:
    """Seconds from clicking Run to the results shown on ``tab``, and the search's own."""
    page = open_page(browser, url)
    if problem != "helicopter":
        page.get_by_label("Problem", exact=True).select_option(problem)
        first = problem_gains(problem)[0]
        page.get_by_label(f"{first} min", exact=True).wait_for()
    # The one-shot UD search: its run count is n (the form opens on sequential UD).
    page.get_by_label("Method", exact=True).select_option(label="UD (the paper)")
    set_number(page, "n (UD runs)", n)
    page.locator(".bk-tab", has_text=tab).click()
    # The server has drawn the tab: it answers events in order, so once a bad horizon's
    # message has come and gone, the tab (asked for before) is drawn too.
    widget_latency(page, problem_horizon(problem))
    k = finite_runs(problem, n)
    t0 = time.perf_counter()
    page.get_by_role("button", name="Run", exact=True).click()
    wait_js(page, STATUS_IS, ["done", n])
    if tab == "Results":
        wait_js(page, RESULTS_SHOWN, [n])
    drawn = ["t", 100] if tab == "Responses" else ["run", k]
    page.wait_for_function(DRAWN, arg=drawn, polling=20, timeout=120_000)
    t1 = time.perf_counter()
    status = text(page, ".udviz-status")
    search_s = float(status.split(" runs in ")[1].split(" s")[0])
    page.close()
    return t1 - t0, search_s


def edit_latencies(page, horizon_ok: float) -> tuple[float, float]:
    """Seconds from Enter on a bad horizon to the message, and from Enter on a good one
    until it is gone."""
    t0 = set_number(page, "Horizon (s)", -1)
    t1 = wait_js(page, ALERT_HAS, ["horizon must be > 0", True], 10_000)
    t2 = set_number(page, "Horizon (s)", horizon_ok)
    t3 = wait_js(page, ALERT_HAS, ["horizon must be > 0", False], 10_000)
    return t1 - t0, t3 - t2


def widget_latency(page, horizon_ok: float) -> float:
    """The mean of :func:`edit_latencies`."""
    return sum(edit_latencies(page, horizon_ok)) / 2


def latencies(page, horizon_ok: float, count: int = 5) -> list[float]:
    """The latencies of ``count`` edits (a bad horizon, a good one, ...); one that takes
    over 10 s counts as inf (and ends it)."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    out: list[float] = []
    while len(out) < count:
        try:
            out.extend(edit_latencies(page, horizon_ok))
        except PlaywrightTimeout:
            out.append(float("inf"))
            break
    return out[:count]


def problem_horizon(problem: str) -> float:
    from udviz.problems import problem_spec

    return problem_spec(problem).horizon


def problem_gains(problem: str) -> list[str]:
    from udviz.problems import problem_spec

    return list(problem_spec(problem).space.names)


def measure(browser, url: str, repeats: int, tabs: list[str],
            only: str | None = None) -> tuple[list, list]:
    """Run-to-results rows and widget-latency rows of one served dashboard.

    ``tabs``: the views only this dashboard has, measured too (at n = 301 and 601).
    ``only``: "results" or "latency" to measure one of the two.
    """
    # warm the server's imports and both plants' compiled code (a worktree's first
    # quadrotor search compiles it for seconds: the latency runs would meet no update)
    run_to_results(browser, url, "helicopter", 61)
    run_to_results(browser, url, "quadrotor", 31)
    page = start_long_search(browser, url, 150)  # and the latency runs' search
    wait_js(page, STATUS_IS, ["done", 150])
    page.close()
    rows = []
    if only == "latency":
        return rows, latency_rows(browser, url)
    cases = [("helicopter", 301, "Results"), ("helicopter", 601, "Results"),
             ("quadrotor", 301, "Results"), ("helicopter", 301, "Design"),
             ("helicopter", 601, "Design")]
    cases += [("helicopter", n, tab) for tab in tabs for n in (301, 601)]
    for problem, n, tab in cases:
        times = [run_to_results(browser, url, problem, n, tab) for _ in range(repeats)]
        total = statistics.median(t for t, _ in times)
        search = statistics.median(s for _, s in times)
        rows.append((f"{problem}, n = {n}, {tab} tab", total, search))
    if only == "results":
        return rows, [("idle (nothing running)", [1.0]), ("status", "")]
    return rows, latency_rows(browser, url)


def start_long_search(browser, url: str, budget: int):
    """A new page running sequential UD on the quadrotor with ``budget`` runs."""
    a = open_page(browser, url)
    a.get_by_label("Problem", exact=True).select_option("quadrotor")
    a.get_by_label("k12 min", exact=True).wait_for()
    a.get_by_label("Method", exact=True).select_option(label="Sequential UD")
    set_number(a, "Budget (runs)", budget)
    a.get_by_role("button", name="Run", exact=True).click()
    return a


#: Edits timed in each case: a figure update of the running session's page blocks its
#: input for a moment about once a second, and an edit takes about a tenth of a second,
#: so 20 of them meet a few updates (5, as before, often met none).
LATENCY_SAMPLES = 20


def latency_rows(browser, url: str) -> list:
    """Widget latency idle, in the session running a long search, in another session."""
    b = open_page(browser, url)
    idle = latencies(b, 20, LATENCY_SAMPLES)
    a = start_long_search(browser, url, 3000)
    wait_js(a, STATUS_IS, ["running", None])
    # well into the run: some runs are in
    a.wait_for_function(f"""() => /running - [1-9]/.test(({DEEP_TEXT})(['.udviz-status']))""")
    same = latencies(a, 50, LATENCY_SAMPLES)
    other = latencies(b, 20, LATENCY_SAMPLES)
    still = text(a, ".udviz-status")
    a.get_by_role("button", name="Cancel").click()
    a.close()
    b.close()
    return [("idle (nothing running)", idle), ("the session running the search", same),
            ("another session, during the search", other), ("status", still)]


# ---------------------------------------------------------------------- many users

LOAD_SIZES = (101, 151, 201, 251, 301, 351, 401, 451)
LONG_BUDGET = 20_000
LONG_STARTED = 200  # runs of the long search done before the others press Run


def cpu_s(pid: int) -> float:
    """CPU seconds the process has used (user and system, all its threads)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def memory_mib(pid: int) -> dict[str, float]:
    """The process's resident memory now and at its peak, MiB (Linux's /proc)."""
    out = {}
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            key, _, value = line.partition(":")
            if key in ("VmRSS", "VmHWM"):
                out[key] = int(value.split()[0]) / 1024
    return out


async def _async_number(page, label: str, value) -> None:
    box = page.get_by_label(label, exact=True)
    await box.fill(str(value))
    await box.press("Enter")


async def _async_latency(page, horizon_ok: float, timeout_ms: int = 30_000) -> float:
    """As :func:`widget_latency`, on an async Playwright page (polling every 20 ms: each
    poll walks the page's shadow roots, and nine pages polling faster would take the
    machine's cores from the server they measure)."""
    t0 = time.perf_counter()
    await _async_number(page, "Horizon (s)", -1)
    await page.wait_for_function(ALERT_HAS, arg=["horizon must be > 0", True], polling=20,
                                 timeout=timeout_ms)
    t1 = time.perf_counter()
    await _async_number(page, "Horizon (s)", horizon_ok)
    await page.wait_for_function(ALERT_HAS, arg=["horizon must be > 0", False], polling=20,
                                 timeout=timeout_ms)
    return ((t1 - t0) + (time.perf_counter() - t1)) / 2


async def _async_page(browser, url):
    page = await browser.new_page(viewport={"width": 1500, "height": 1100})
    await page.goto(url, timeout=120_000)
    await page.wait_for_selector("text=Gain ranges", timeout=120_000)
    return page


@contextlib.contextmanager
def background_chromium():
    """A Chromium launcher whose processes all run in a CPU cgroup of the least weight.

    Yields the launcher's path, or None where no cgroup can be made (not root, no CPU
    controller): then the browser competes on equal terms. In the cgroup the browser
    gets a core only when the server and the measuring browser leave one. Niceness or
    SCHED_IDLE would not do: Chromium puts its processes in sessions of their own, and
    Linux's autogroups then give each session an equal share whatever its tasks' policy.
    """
    v2 = Path("/sys/fs/cgroup/cgroup.controllers")
    if v2.exists() and "cpu" in v2.read_text().split():
        group, knob, value = Path(f"/sys/fs/cgroup/udviz-bench-{os.getpid()}"), "cpu.weight", "1"
    else:
        group = Path(f"/sys/fs/cgroup/cpu/udviz-bench-{os.getpid()}")
        knob, value = "cpu.shares", "2"
    try:
        group.mkdir()
        (group / knob).write_text(value)
    except OSError:
        if group.exists():
            group.rmdir()
        yield None
        return
    launcher = Path(tempfile.mkdtemp(prefix="udviz-bg-")) / "chromium"
    launcher.write_text(f'#!/bin/sh\necho $$ > {group}/cgroup.procs\nexec {CHROMIUM} "$@"\n')
    launcher.chmod(0o755)
    try:
        yield str(launcher)
    finally:
        deadline = time.monotonic() + 30  # the browser's processes are ending
        while (group / "cgroup.procs").read_text().strip() and time.monotonic() < deadline:
            time.sleep(0.1)
        try:
            group.rmdir()
        except OSError:
            print(f"(could not remove the cgroup {group})", file=sys.stderr)


async def _load(url: str, pid: int, long_search: bool, launcher: str | None) -> dict:
    """One load run: 8 sessions press Run at once (one of them the long search).

    The eight sessions that run live in one Chromium (started by ``launcher``, None: the
    plain one), the idle session that measures the latency in another.
    """
    import asyncio

    from playwright.async_api import async_playwright

    async with async_playwright() as p:
        browser = await p.chromium.launch(executable_path=launcher or CHROMIUM,
                                          args=ARGS)
        watcher = await p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        # opened one after another (what is measured is pressing Run at once)
        runners = [await _async_page(browser, url) for _ in range(len(LOAD_SIZES))]
        idle = await _async_page(watcher, url)
        for k, (page, n) in enumerate(zip(runners, LOAD_SIZES, strict=True)):
            if long_search and k == 0:
                await page.get_by_label("Problem", exact=True).select_option("quadrotor")
                await page.get_by_label("k12 min", exact=True).wait_for()
                await page.get_by_label("Method", exact=True).select_option(
                    label="Sequential UD")
                await _async_number(page, "Budget (runs)", LONG_BUDGET)
            else:
                await page.get_by_label("Method", exact=True).select_option(
                    label="UD (the paper)")
                await _async_number(page, "n (UD runs)", n)
                await page.locator(".bk-tab", has_text="Results").click()
        # every form is in: the server has answered them (and the last case's sessions
        # have ended)
        await _async_latency(idle, 20, timeout_ms=300_000)
        before, cpu0, wall0 = memory_mib(pid), cpu_s(pid), time.perf_counter()
        starts = {}

        async def press(k: int) -> None:
            # (a browser in the background may take seconds to take a click)
            await runners[k].get_by_role("button", name="Run", exact=True).click(
                timeout=300_000)
            starts[k] = time.perf_counter()

        waited = [k for k in range(len(runners)) if not (long_search and k == 0)]
        if long_search:  # the long search runs first, then the seven press Run at once
            await press(0)
            await runners[0].wait_for_function(RUNS_DONE, arg=[LONG_STARTED], polling=500,
                                               timeout=300_000)
        await asyncio.gather(*(press(k) for k in waited))
        ends: dict[int, float] = {}

        async def results(k: int) -> None:
            # polled twice a second (the times are tens of seconds): see _async_latency
            await runners[k].wait_for_function(RESULTS_SHOWN, arg=[LOAD_SIZES[k]],
                                               polling=500, timeout=600_000)
            ends[k] = time.perf_counter()

        lat: list[float] = []

        async def idle_latency() -> None:
            from playwright.async_api import TimeoutError as PlaywrightTimeout

            while len(ends) < len(waited):
                try:
                    lat.append(await _async_latency(idle, 20))
                except PlaywrightTimeout:  # over 30 s: counted as such, and it goes on
                    lat.append(float("inf"))

        await asyncio.gather(idle_latency(), *(results(k) for k in waited))
        long_status = None
        if long_search:
            long_status = (await runners[0].evaluate(DEEP_TEXT, [".udviz-status"])).strip()
            await runners[0].get_by_role("button", name="Cancel").click()
        after, cpu1, wall1 = memory_mib(pid), cpu_s(pid), time.perf_counter()
        alive = True
        await browser.close()
        await watcher.close()
    return {"times": [ends[k] - starts[k] for k in waited], "latency": lat,
            "before": before, "after": after,
            "cpu": cpu1 - cpu0, "wall": wall1 - wall0, "long": long_status, "alive": alive}


def load_rows(url: str, proc: subprocess.Popen, background: bool = True
              ) -> list[tuple[str, dict]]:
    """The two load runs on one served dashboard.

    With ``background``, the eight sessions' browser runs in the background
    (:func:`background_chromium`): on a lab's server each user's browser draws on the
    user's own machine, and here it takes only what the server leaves.
    """
    import asyncio

    rows = []
    with contextlib.ExitStack() as stack:
        launcher = stack.enter_context(background_chromium()) if background else None
        if background and launcher is None:
            print("(no cgroup could be made: the eight sessions' browser competes with the "
                  "server for the cores)", file=sys.stderr)
        where = "in the background" if launcher else "competing with the server"
        for name, long_search in (("8 sessions press Run at once", False),
                                  ("7 of them, beside a 20,000-run quadrotor sequential UD",
                                   True)):
            out = asyncio.run(_load(url, proc.pid, long_search, launcher))
            out["alive"] = proc.poll() is None
            rows.append((f"{name} (their browser {where})", out))
    return rows


def print_load(rows: list[tuple[str, dict]]) -> None:
    print("\n## Many users: sessions with their own n press Run at once\n")
    print("| case | results shown | Run -> own results: median | slowest | idle session's "
          "widget latency: median | max | server memory: before -> peak | server CPU / "
          "wall |")
    print("|---|---|---|---|---|---|---|---|")
    for name, out in rows:
        times, lat = out["times"], out["latency"]
        print(f"| {name} | {len(times)} of {len(times)} | "
              f"{statistics.median(times):.1f} s | {max(times):.1f} s | "
              f"{statistics.median(lat) * 1e3:.0f} ms | {max(lat) * 1e3:.0f} ms | "
              f"{out['before']['VmRSS']:.0f} -> {out['after']['VmHWM']:.0f} MiB | "
              f"{out['cpu']:.0f} s / {out['wall']:.0f} s |")
    for name, out in rows:
        if out["long"] is not None:
            print(f"\n(the long search, as its page showed it when the others had their "
                  f"results: {out['long']!r})")
        print(f"({name}: the server {'stayed up' if out['alive'] else 'DIED'})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--before", default=None,
                    help="a git revision whose dashboard is measured first")
    ap.add_argument("--only", choices=["results", "latency", "load"], default=None,
                    help="measure only the run-to-results times, the widget latency or "
                         "many users at once")
    ap.add_argument("--runners-compete", action="store_true",
                    help="in the load runs, the browser of the eight sessions that run "
                         "competes for the cores on equal terms (by default it runs in a "
                         "CPU cgroup of the least weight: its drawing takes what the "
                         "server and the measuring browser leave, as if on the users' own "
                         "machines)")
    args = ap.parse_args()
    if args.only == "load":
        print_load(serve_load(not args.runners_compete))
        return
    from playwright.sync_api import sync_playwright

    new_tabs = ["Gains", "Trade-offs", "Responses"]
    roots = [("this revision", ROOT)]
    tmp = None
    if args.before:
        tmp = Path(tempfile.mkdtemp(prefix="udviz-before-"))
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tmp),
                        args.before], check=True, capture_output=True)
        roots.insert(0, (f"before ({args.before})", tmp))
    results = {}
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            for name, root in roots:
                proc, url = serve(root)
                try:
                    results[name] = measure(browser, url, args.repeats,
                                            new_tabs if root == ROOT else [], args.only)
                finally:
                    proc.terminate()
                    proc.wait(timeout=20)
            browser.close()
    finally:
        if tmp is not None:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                            str(tmp)], check=False)
    if args.only != "latency":
        print(f"## Run to final results (median of {args.repeats} runs; UD search, "
              "the tab open)\n")
        print("| dashboard | case | click Run -> results shown | the search itself | "
              "page overhead |")
        print("|---|---|---|---|---|")
        for name, (rows, _) in results.items():
            for case, total, search in rows:
                print(f"| {name} | {case} | {total:.2f} s | {search:.2f} s | "
                      f"{total - search:.2f} s |")
    if args.only == "results":
        return
    print("\n## Widget latency: bad horizon -> inline message and back\n")
    print("| dashboard | where | median | max | vs idle |")
    print("|---|---|---|---|---|")
    for name, (_, lat) in results.items():
        base = statistics.median(lat[0][1])
        for where, xs in lat[:3]:
            med = statistics.median(xs)
            print(f"| {name} | {where} | {med * 1e3:.0f} ms | {max(xs) * 1e3:.0f} ms | "
                  f"{med / base:.2f} x |")
    for name, (_, lat) in results.items():
        print(f"\n({name}: status when the latency runs ended: {lat[3][1]!r})")
    if args.only is None:
        print_load(serve_load(not args.runners_compete))


def serve_load(background: bool = True) -> list[tuple[str, dict]]:
    """The load runs on a fresh server of this revision (see :func:`load_rows`)."""
    proc, url = serve(ROOT)
    try:
        return load_rows(url, proc, background)
    finally:
        proc.terminate()
        proc.wait(timeout=20)


if __name__ == "__main__":
    main()
