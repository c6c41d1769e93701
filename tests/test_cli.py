import subprocess
import sys

import numpy as np
import pytest

from udviz import helicopter_pid, uniform_design
from udviz.cli import main
from udviz.search import read_report, ud_search


def test_design_prints_table_and_cd2(capsys):
    assert main(["design", "13", "4"]) == 0
    out = capsys.readouterr().out.splitlines()
    d = uniform_design(13, 4)
    table = np.array([[int(v) for v in line.split()] for line in out[:13]])
    np.testing.assert_array_equal(table, d.table)
    assert f"CD2 = {d.cd2:.8g}" in out[13] and f"CD2 squared = {d.cd2_squared:.8g}" in out[13]


def test_search_writes_the_report_and_prints_the_best(tmp_path):
    path = tmp_path / "report.csv"
    proc = subprocess.run([sys.executable, "-m", "udviz.cli", "search", "helicopter", "--n",
                           "101", "--csv", str(path), "--range", "k_ele_i=0:30",
                           "--constraint", "overshoot_pit<=5"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "101/101 runs" in proc.stderr  # the progress bar
    report = read_report(path)
    direct = ud_search(helicopter_pid(), 101, constraints=["overshoot_pit<=5"])
    assert report.best["cost"] == direct.best["cost"]
    assert f"{direct.best['k_ele_p']:.6g}" in proc.stdout
    assert "itae_ele" in proc.stdout and "overshoot_pit" in proc.stdout


@pytest.mark.parametrize("method", ["sequd", "ga", "random", "lhs", "sobol", "de"])
def test_every_method_runs(method, capsys):
    assert main(["search", "helicopter", "--method", method, "--budget", "60", "--quiet",
                 "--seed", "2"]) == 0
    assert f"method {method}, 60 runs of 60" in capsys.readouterr().out


@pytest.mark.parametrize(("argv", "message"), [
    (["search", "heli"], "unknown problem 'heli'"),
    (["search", "helicopter", "--range", "k_ele_i=0-30"], "--range must look like"),
    (["search", "helicopter", "--range", "k_x=0:1"], "unknown gains"),
    (["search", "helicopter", "--range", "k_ele_i=5:1"], "low < high"),
    (["search", "helicopter", "--n", "5"], "n must be >= 7 (gains + 1) for 6 gains, got 5"),
    (["search", "helicopter", "--method", "ga", "--budget", "3"],
     "budget must be >= 7 (gains + 1) for 6 gains"),
    (["search", "helicopter", "--index", "rms"], "index must be one of"),
    (["search", "helicopter", "--horizon", "-1"], "horizon must be > 0"),
    (["search", "helicopter", "--constraint", "overshoot<5%"], "constraint must look like"),
    (["search", "helicopter", "--method", "nope"], "invalid choice"),
    (["design", "1", "2"], "n must be >= 2"),
    (["search", "helicopter", "--constraint", "nope<=1", "--n", "31"], "unknown metric 'nope'"),
    (["search", "helicopter", "--seed", "-1"], "--seed must be >= 0"),
    (["search", "helicopter", "--method", "ga", "--budget", "10"],
     "the GA's population (50) must be <= its budget (10): give a budget of at least 50"),
    (["design", "12", "x"], "invalid int value"),
    (["search", "helicopter", "--uncertain", "Jx=0.8:1.2"],
     "uncertain names an unknown plant parameter 'Jx'; the parameters are Kf, La, Je"),
    (["search", "helicopter", "--uncertain", "Je=1.2:0.8"],
     "uncertain['Je'] must be (low, high) factors of the nominal value with 0 < low < high, "
     "got (1.2, 0.8)"),
    (["search", "helicopter", "--uncertain", "Je=1:1"], "0 < low < high, got (1, 1)"),
    (["search", "helicopter", "--uncertain", "Je"], "--uncertain must look like "
     "PARAM=LOW:HIGH (e.g. Je=0.8:1.2), got 'Je'"),
    (["search", "helicopter", "--uncertain", "Je=0.8:1.2", "--samples", "1"],
     "samples must be >= 2, got 1"),
    (["search", "helicopter", "--uncertain", "Je=0.8:1.2", "--aggregate", "median"],
     "aggregate must be 'mean', 'worst' or a quantile in (0, 1), got 'median'"),
    (["search", "helicopter", "--uncertain", "Je=0.8:1.2", "--aggregate", "1.5"],
     "a quantile in (0, 1), got 1.5"),
    (["search", "helicopter", "--samples", "8"],
     "--samples, --aggregate and --absolute need --uncertain"),
    (["search", "helicopter", "--uncertain", "Je=-1:2", "--absolute"],
     "uncertain['Je'] must be (low, high) values"),
])
def test_bad_input_is_one_line_and_exit_2(argv, message, capsys, tmp_path):
    target = tmp_path / "out.csv"
    assert main([*argv, "--csv", str(target)] if argv[0] == "search" else argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and "Traceback" not in err
    assert not target.exists()


def test_robust_search_from_the_command_line(tmp_path, capsys):
    path = tmp_path / "robust.csv"
    assert main(["search", "helicopter", "--budget", "30", "--uncertain", "Je=0.8:1.2",
                 "--uncertain", "Kf=0.85:1.15", "--samples", "5", "--aggregate", "0.9",
                 "--quiet", "--csv", str(path)]) == 0
    out = capsys.readouterr().out
    assert "robust: 5 plant variants of Je, Kf, cost = 0.9 over them" in out
    assert "cost_nominal" in out and "cost_worst" in out
    report = read_report(path)
    assert report.info["uncertain"] == {"Je": [0.8, 1.2], "Kf": [0.85, 1.15]}
    assert report.info["samples"] == 5 and report.info["aggregate"] == 0.9
    direct = helicopter_pid().robust({"Je": (0.8, 1.2), "Kf": (0.85, 1.15)}, samples=5,
                                     aggregate=0.9)
    best = report.best
    again = direct.evaluate(np.array([[best[g] for g in direct.space.names]]))
    assert again["cost"][0] == pytest.approx(best["cost"], rel=1e-12)


def test_unwritable_report_path(tmp_path, capsys):
    missing = tmp_path / "no" / "such" / "r.csv"
    assert main(["search", "helicopter", "--n", "31", "--csv", str(missing)]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not missing.exists()


def test_ctrl_c_stops_and_keeps_the_partial_report(tmp_path):
    import re
    import signal
    import time

    path = tmp_path / "partial.csv"
    total = 20000  # about 10 s of quadrotor runs: Ctrl-C lands mid-search
    proc = subprocess.Popen([sys.executable, "-m", "udviz.cli", "search", "quadrotor",
                             "--budget", str(total), "--csv", str(path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    buf, done = "", 0
    while done < 256 and time.monotonic() < deadline and proc.poll() is None:
        buf += proc.stderr.read(1)
        counts = re.findall(rf"(\d+)/{total} runs", buf)
        done = int(counts[-1]) if counts else 0
    assert done >= 256, buf[-200:]
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    report = read_report(path)
    assert report.info["cancelled"] is True
    assert 256 <= len(report.runs) < total


def _embedded_runs(html):
    """The recording inside a standalone replay, decoded far enough to see it is there."""
    import base64

    data = html.split('window.__VISER_EMBED_DATA__="')[1].split('"')[0]
    return len(base64.b64decode(data))


def test_scene_writes_the_replay_of_the_given_gains(tmp_path, capsys):
    path = tmp_path / "heli.html"
    assert main(["scene", "helicopter", "--html", str(path), "--horizon", "4",
                 "--gains", "55.8,37.8,22.5,38.8,14.4,0"]) == 0
    out = capsys.readouterr().out
    assert "given gains: k_ele_p=55.8" in out and str(path) in out
    html = path.read_text()
    assert html.startswith("<!doctype html>") and _embedded_runs(html) > 1000


def test_scene_without_gains_replays_the_best_of_a_ud_search(tmp_path, capsys):
    path = tmp_path / "quad.html"
    assert main(["scene", "quadrotor", "--html", str(path), "--n", "31",
                 "--horizon", "5"]) == 0
    out = capsys.readouterr().out
    from udviz import quadrotor_backstepping

    best = ud_search(quadrotor_backstepping(horizon=5.0), 31).best
    assert f"run {int(best['run'])}," in out and path.exists()


@pytest.mark.parametrize(("args", "message"), [
    (["--gains", "1,2,3"], "--gains needs 6 numbers"),
    (["--gains", "1,2,x,4,5,6"], "--gains must be 6 comma-separated numbers"),
    (["--gains=nan,1,1,1,1,1"], "--gains must be finite"),
    (["--n", "3"], "n must be >= 7 (gains + 1) for 6 gains, got 3"),
    (["--fps", "0"], "--fps must be > 0, got 0.0"),
    (["--fps", "1000"], "--fps must be at most 120, got 1000.0"),
])
def test_scene_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, args, message):
    path = tmp_path / "x.html"
    assert main(["scene", "helicopter", "--html", str(path), "--horizon", "2", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_scene_refuses_a_missing_folder(tmp_path, capsys):
    assert main(["scene", "helicopter", "--html", str(tmp_path / "no" / "x.html")]) == 2
    assert "does not exist" in capsys.readouterr().err


# ---------------------------------------------------------------- bad input, one line, exit 2


def _one_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err.strip()


@pytest.mark.parametrize("fps", ["5e-324", "1e-320", "1e-300", "4"])
def test_scene_fps_too_small_for_the_horizon_is_one_line(tmp_path, capsys, fps):
    path = tmp_path / "out.html"
    assert main(["scene", "helicopter", "--html", str(path), "--gains", "1,1,1,1,1,1",
                 "--horizon", "0.2", "--fps", fps]) == 2
    assert _one_line(capsys) == (
        f"udviz: error: --fps must be in [1 / 0.2 s = 5, 120] for runs of 0.2 s (one frame "
        f"interval, 1 / fps, at most the run's length), got {float(fps)!r}")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(("option", "command"), [
    ("--csv", ["search", "helicopter", "--n", "13", "--quiet"]),
    ("--html", ["scene", "helicopter", "--gains", "1,1,1,1,1,1", "--horizon", "0.2"])])
@pytest.mark.parametrize("name", ["nodir/", "sub/", "./"])
def test_a_path_ending_in_a_separator_names_a_folder(tmp_path, capsys, monkeypatch, option,
                                                     command, name):
    monkeypatch.chdir(tmp_path)
    if name == "sub/":
        (tmp_path / "sub").mkdir()
    assert main([*command, option, name]) == 2
    assert _one_line(capsys) == (f"udviz: error: {option} {name} ends with '/': it names a "
                                 "folder; name a file")
    assert sorted(p.name for p in tmp_path.iterdir()) == (["sub"] if name == "sub/" else [])


@pytest.mark.parametrize(("args", "message"), [
    (["--range", "k_ele_i=0:30", "--range", "k_ele_i=0:10"],
     "--range names k_ele_i twice; give each gain once"),
    (["--range", "k_ele_i=0:30", "--range", " k_ele_i=0:10"],
     "--range names k_ele_i twice; give each gain once"),
    (["--uncertain", "Je=0.8:1.2", "--uncertain", "Je=0.9:1.1"],
     "--uncertain names Je twice; give each parameter once"),
])
def test_a_gain_or_parameter_given_twice_is_refused(tmp_path, capsys, args, message):
    path = tmp_path / "r.csv"
    assert main(["search", "helicopter", "--n", "13", "--quiet", "--csv", str(path),
                 *args]) == 2
    assert _one_line(capsys) == f"udviz: error: {message}"
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("text", ["k_ele_i=0:3_0", "k_ele_i=1_0:30", "k_ele_i= 0:30",
                                  "k_ele_i=0:30 "])
def test_range_numbers_with_underscores_or_spaces_are_refused(capsys, text):
    assert main(["search", "helicopter", "--n", "13", "--quiet", "--range", text]) == 2
    assert _one_line(capsys) == (f"udviz: error: --range must look like GAIN=LOW:HIGH (e.g. "
                                 f"k_ele_i=0:30), got {text!r}")


def test_uncertain_numbers_with_underscores_are_refused(capsys):
    assert main(["search", "helicopter", "--n", "13", "--quiet", "--uncertain",
                 "Je=0.8:1_2"]) == 2
    assert _one_line(capsys) == ("udviz: error: --uncertain must look like PARAM=LOW:HIGH "
                                 "(e.g. Je=0.8:1.2), got 'Je=0.8:1_2'")


@pytest.mark.parametrize("gains", ["1_0,1,1,1,1,1", "1,1,1,1,1, 1", "1,1,1,1,1,1_0.5"])
def test_gains_with_underscores_or_spaces_are_refused(tmp_path, capsys, gains):
    path = tmp_path / "x.html"
    assert main(["scene", "helicopter", "--html", str(path), "--horizon", "0.2",
                 "--gains", gains]) == 2
    assert _one_line(capsys) == (
        "udviz: error: --gains must be 6 comma-separated numbers (k_ele_p, k_ele_d, "
        f"k_ele_i, k_pit_p, k_pit_d, k_pit_i), got {gains!r}")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(("args", "message"), [
    (["search", "helicopter", "--n", "1_3"],
     "argument --n: invalid int value: '1_3' (an integer must look like 12 or -3: no '_', "
     "no spaces)"),
    (["search", "helicopter", "--seed", " 1"],
     "argument --seed: invalid int value: ' 1' (an integer must look like 12 or -3: no "
     "'_', no spaces)"),
    (["design", "1_3", "4"],
     "argument n: invalid int value: '1_3' (an integer must look like 12 or -3: no '_', no "
     "spaces)"),
    (["search", "helicopter", "--horizon", "1_0"],
     "argument --horizon: invalid float value: '1_0' (a number must look like 2.5 or "
     "1e-3: no '_', no spaces)"),
    (["scene", "helicopter", "--html", "x.html", "--fps", "2_5"],
     "argument --fps: invalid float value: '2_5' (a number must look like 2.5 or 1e-3: no "
     "'_', no spaces)"),
    (["search", "helicopter", "--horizon", "x"], "argument --horizon: invalid float value: "
     "'x' (a number must look like 2.5 or 1e-3: no '_', no spaces)"),
])
def test_numeric_options_with_underscores_are_refused(tmp_path, capsys, monkeypatch, args,
                                                      message):
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    assert _one_line(capsys) == f"udviz: error: {message}"
    assert list(tmp_path.iterdir()) == []


def test_the_summary_says_when_the_best_gains_sit_on_a_bound(capsys):
    from udviz.problems import problem_spec
    from udviz.search import search

    argv = ["search", "helicopter", "--method", "sequd", "--budget", "101", "--quiet",
            "--range", "k_ele_p=0:2"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    # the same search in the library: its best gains on bounds, named in one note line
    ranges = {f.name: (f.low, f.high) for f in problem_spec("helicopter").space.factors}
    ranges["k_ele_p"] = (0.0, 2.0)
    r = search(problem_spec("helicopter").make(ranges=ranges), "sequd", 101, seed=0)
    on = r.best_on_bounds()
    assert on, "this search must end on a bound for the test to say anything"
    notes = [line for line in out.splitlines() if line.startswith("note: the best gains")]
    assert len(notes) == 1
    for g, side in on.items():
        bound = r.info["ranges"][g][0 if side == "low" else 1]
        assert f"{g} = {bound:g} ({'lower' if side == 'low' else 'upper'} bound)" in notes[0]


def test_ctrl_c_cancels_the_search_then_a_second_one_interrupts():
    import os
    import signal

    from udviz.cli import _CtrlC

    class Run:
        cancelled = 0

        def cancel(self):
            self.cancelled += 1

    def press():
        os.kill(os.getpid(), signal.SIGINT)  # handled in the main thread before kill returns

    run, before = Run(), signal.getsignal(signal.SIGINT)
    with _CtrlC() as ctrl_c:
        assert signal.getsignal(signal.SIGINT) is ctrl_c
        try:
            press()  # before the search is attached: it is cancelled when it is
        except KeyboardInterrupt:
            pytest.fail("the first Ctrl-C raised KeyboardInterrupt")
        assert run.cancelled == 0
        ctrl_c.attach(run)
        assert run.cancelled == 1
        with pytest.raises(KeyboardInterrupt):
            press()  # the second interrupts
    assert run.cancelled == 1
    assert signal.getsignal(signal.SIGINT) is before  # the handler is put back
    # where SIGINT is ignored (a background job), Ctrl-C stays ignored
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with _CtrlC() as ctrl_c:
            ctrl_c.attach(run)
            press()
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        assert run.cancelled == 1
    finally:
        signal.signal(signal.SIGINT, before)
