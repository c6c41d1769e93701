import os
import re
import sys
import threading
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pandas as pd
import pytest

from helpers import slow_sphere
from udviz import Factor, ParameterSpace, Problem, helicopter_pid, quadrotor_backstepping
from udviz.search import sequential_ud, start, ud_search


def sphere_problem():
    space = ParameterSpace([Factor("a", -1, 1), Factor("b", -1, 1), Factor("c", -1, 1)])
    return Problem.from_function(slow_sphere, space, name="sphere")


def test_background_run_delivers_progress_chunks_and_result():
    p = helicopter_pid()
    events = []
    run = start(ud_search, p, 301, chunk=50, on_progress=lambda *a: events.append(a))
    result = run.result(timeout=120)
    assert run.status == "done" and run.done()
    assert [e[0] for e in events] == [50, 100, 150, 200, 250, 300, 301]
    assert run.progress == (301, 301, pytest.approx(result.best["cost"]))
    chunks = run.chunks()
    assert sum(len(c) for c in chunks) == 301
    direct = ud_search(p, 301)
    pd.testing.assert_frame_equal(result.runs, direct.runs)


def test_cancel_returns_the_partial_result():
    p = quadrotor_backstepping()
    started = threading.Event()
    run = start(ud_search, p, 601, chunk=20, on_progress=lambda *a: started.set())
    assert started.wait(120)
    run.cancel()
    result = run.result(timeout=120)
    assert run.status == "cancelled"
    assert result.info["cancelled"] is True
    assert 20 <= len(result.runs) < 601
    assert len(result.runs) % 20 == 0
    full = ud_search(p, 601)
    np.testing.assert_allclose(result.runs["cost"], full.runs["cost"][: len(result.runs)])


def test_two_runs_at_once_do_not_mix():
    h, q = helicopter_pid(), quadrotor_backstepping(horizon=10.0)
    a = start(sequential_ud, h, 200, n_per_stage=40, chunk=16)
    b = start(ud_search, q, 150, chunk=16)
    ra, rb = a.result(timeout=300), b.result(timeout=300)
    pd.testing.assert_frame_equal(ra.runs, sequential_ud(h, 200, n_per_stage=40).runs)
    pd.testing.assert_frame_equal(rb.runs, ud_search(q, 150).runs)
    assert ra.info["problem"] == "helicopter" and rb.info["problem"] == "quadrotor"


def test_failed_run_reports_its_error():
    space = ParameterSpace([Factor("a", 0, 1)])

    def broken(k):
        raise RuntimeError("model blew up")

    run = start(ud_search, Problem.from_function(broken, space), 10)
    with pytest.raises(RuntimeError, match="model blew up"):
        run.result(timeout=60)
    assert run.status == "failed" and isinstance(run.error, RuntimeError)
    with pytest.raises(ValueError, match="supplied by start"):
        start(ud_search, helicopter_pid(), 10, cancel=threading.Event())


def test_process_pool_gives_the_in_process_results():
    p = sphere_problem()
    local = ud_search(p, 40)
    with ProcessPoolExecutor(2) as ex:
        remote = ud_search(p, 40, executor=ex, chunk=5)
    pd.testing.assert_frame_equal(local.runs, remote.runs)


def test_dask_local_cluster_gives_the_in_process_results():
    distributed = pytest.importorskip("distributed")
    p = sphere_problem()
    local = sequential_ud(p, 60, n_per_stage=20)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, host="127.0.0.1") as cluster, \
            distributed.Client(cluster) as client:
        assert len(client.scheduler_info()["workers"]) == 2
        remote = sequential_ud(p, 60, n_per_stage=20, executor=client, chunk=4)
    pd.testing.assert_frame_equal(local.runs, remote.runs)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="per-thread niceness: Linux")
def test_nice_lowers_the_worker_thread_priority_alone():
    seen = []

    def progress(*_):  # called in the worker thread
        seen.append((threading.get_native_id(),
                     os.getpriority(os.PRIO_PROCESS, threading.get_native_id())))

    main = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
    result = start(sphere_problem(), "ud", 11, on_progress=progress, nice=7).result(60)
    assert len(result.runs) == 11
    assert seen and {tid for tid, _ in seen} != {threading.get_native_id()}
    assert {prio for _, prio in seen} == {min(main + 7, 19)}  # raised by 7, at most 19
    # the calling thread keeps its priority, and a run without nice runs at it
    assert os.getpriority(os.PRIO_PROCESS, threading.get_native_id()) == main
    seen.clear()
    start(sphere_problem(), "ud", 11, on_progress=progress).result(60)
    assert {prio for _, prio in seen} == {main}


@pytest.mark.parametrize(("nice", "message"), [
    (-1, "nice must be >= 0, got -1"),
    (20, "nice must be <= 19, got 20"),
    (2.0, "nice must be an integer, got 2.0 (float)"),
    (True, "nice must be an integer, got True (bool)"),
])
def test_bad_nice_is_refused(nice, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        start(sphere_problem(), "ud", 11, nice=nice)
