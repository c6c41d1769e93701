"""The 3D replays: poses against the simulated states, the viewer's server, the HTML export."""

import re
import socket
import types
from dataclasses import dataclass

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from udviz import helicopter_pid, quadrotor_backstepping
from udviz.plants import HelicopterParams, QuadrotorParams
from udviz.viz import (
    MACHINES,
    Machine,
    Quadrotor,
    Replay,
    get_server,
    machine_for_problem,
    register_machine,
    stop_server,
    viewer_url,
)
from udviz.viz import server as viz_server
from udviz.viz.geometry import compose, quat_from_euler_zyx, rotate
from udviz.viz.machines import POST_HEIGHT, Helicopter

HELI_GAINS = [[55.8, 37.8, 22.5, 38.8, 14.4, 0.0], [30.0, 20.0, 10.0, 30.0, 10.0, 1.0]]
QUAD_GAINS = [[24.0, 12.8, 20.8, 17.6, 7, 24.0, 7, 7, 7, 7, 7, 7]]


@pytest.fixture
def heli():
    traj = helicopter_pid().simulate(np.array(HELI_GAINS))
    return Replay(traj, ["case 1", "other"])


@pytest.fixture
def quad():
    return Replay(quadrotor_backstepping().simulate(np.array(QUAD_GAINS)))


@pytest.fixture
def server():
    import viser

    from udviz.viz.server import quiet

    with quiet():
        srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield srv
    with quiet():
        srv.stop()


def test_helicopter_arm_tip_and_rotors_follow_elevation_and_pitch(heli):
    p = HelicopterParams()
    traj = heli.traj
    ele = traj.outputs[0, heli.frames, 0]
    pit = traj.outputs[0, heli.frames, 1]
    assert np.ptp(ele) > 0.2 and np.ptp(pit) > 0.015  # the run moves: the test can fail
    for k in np.linspace(0, len(heli.frames) - 1, 25).astype(int):
        poses = heli.poses(0, k)
        pos, q = compose(poses["pivot"], poses["pivot/body"])
        a, b = ele[k], pit[k]
        # The body sits La from the pivot, La sin(alpha) above it.
        np.testing.assert_allclose(pos, [p.La * np.cos(a), 0, POST_HEIGHT + p.La * np.sin(a)],
                                   atol=1e-12)
        front, back = rotate(q, [0, p.Lh, 0]), rotate(q, [0, -p.Lh, 0])
        # Pitch tilts the rotor line about the arm: the front rotor rises 2 Lh sin(beta)
        # cos(alpha) above the back one, and positive pitch lifts the front.
        np.testing.assert_allclose(front[2] - back[2], 2 * p.Lh * np.sin(b) * np.cos(a),
                                   atol=1e-12)
        assert np.linalg.norm(front - back) == pytest.approx(2 * p.Lh)


def test_quadrotor_body_frame_is_the_simulated_position_and_attitude(quad):
    traj = quad.traj
    names = list(traj.output_names)
    out = traj.outputs[0][quad.frames]
    arm = QuadrotorParams().l
    assert np.ptp(out[:, names.index("z")]) > 0.5
    for k in np.linspace(0, len(quad.frames) - 1, 25).astype(int):
        pos, q = quad.poses(0, k)["body"]
        x, y, z, phi, theta, psi = (out[k, names.index(c)]
                                    for c in ("x", "y", "z", "phi", "theta", "psi"))
        np.testing.assert_allclose(pos, [x, y, z], atol=1e-12)
        # scipy's intrinsic Z-Y-X rotation is Rz(psi) Ry(theta) Rx(phi).
        expected = Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()
        got = Rotation.from_quat(np.roll(q, -1)).as_matrix()  # scipy takes (x, y, z, w)
        np.testing.assert_allclose(got, expected, atol=1e-12)
        np.testing.assert_allclose(compose((pos, q), ([arm, 0, 0], [1, 0, 0, 0]))[0],
                                   [x, y, z] + expected @ [arm, 0, 0], atol=1e-12)


def test_euler_quaternion_matches_scipy_for_random_angles():
    rng = np.random.default_rng(3)
    angles = rng.uniform(-3, 3, size=(50, 3))
    q = quat_from_euler_zyx(angles[:, 0], angles[:, 1], angles[:, 2])
    ref = Rotation.from_euler("ZYX", angles[:, ::-1]).as_quat()  # (x, y, z, w)
    dots = np.abs(np.sum(np.roll(q, -1, axis=1) * ref, axis=1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-12)  # the same rotation (q or -q)


def test_viewer_handles_carry_the_poses_of_the_chosen_frame(heli, server):
    port = heli.show(server)
    try:
        assert port == server.get_port()
        for t in (0.0, 2.5, 9.0):
            heli._seek(t)
            k = heli.frame
            assert heli.times[k] == pytest.approx(t, abs=heli.times[1] / 2 + 1e-9)
            for name, (pos, q) in heli.poses(heli.main, k).items():
                handle = heli._handles["/main"][name]
                np.testing.assert_allclose(handle.position, pos, atol=1e-12)
                np.testing.assert_allclose(handle.wxyz, q, atol=1e-12)
        heli._pick("other", ghost=True)  # a ghost of the second run, posed at the same time
        pos, q = heli.poses(1, heli.frame)["pivot"]
        np.testing.assert_allclose(heli._handles["/ghost"]["pivot"].wxyz, q, atol=1e-12)
        heli._pick("none", ghost=True)
        assert "/ghost" not in heli._handles
    finally:
        heli.close()


def test_one_replay_per_server_the_new_one_replaces_the_old(heli, quad, server):
    heli.show(server)
    thread = heli._thread
    quad.show(server)
    assert not thread.is_alive()  # the old replay's playback thread has ended
    try:
        assert heli.server is None and heli._stop.is_set()  # stopped, off the server
        assert quad.server is server and quad._thread.is_alive()
    finally:
        quad.close()


@pytest.fixture
def taken_port(monkeypatch):
    """A port some other program holds, made the viewer's first choice."""
    stop_server()
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
        monkeypatch.setattr(viz_server, "DEFAULT_PORT", port)
        yield port
        stop_server()


def test_a_taken_port_moves_the_viewer_to_another_and_the_url_says_which(taken_port):
    port = get_server().get_port()
    assert port != taken_port
    assert viewer_url() == f"http://127.0.0.1:{port}/"
    assert get_server() is get_server()  # one per process
    stop_server()
    assert viewer_url() is None


def test_the_dashboard_3d_view_starts_no_viewer_server(taken_port):
    from udviz.app.dashboard import TuneApp
    from udviz.app.state import TuneState

    app = TuneApp(state=TuneState(method="ud", n=31))
    try:
        assert not app.show_3d()  # nothing to show yet: a note, no viewer
        assert "Run a search first" in app._viewer_note.object
        app.run()
        app.state.wait(120)
        app._refresh()
        assert app.show_3d()
        assert viewer_url() is None  # recorded into the page: no server, no port
        assert "<iframe srcdoc=" in app._viewer.object and "http://" not in \
            app._viewer.object.split("srcdoc=")[0]
        assert "(best)" in app._viewer_note.object
        html = app._export_3d().read().decode()
        assert html.startswith("<!doctype html>") and "__VISER_EMBED_DATA__" in html
    finally:
        app.close()


def test_html_export_is_whole_and_validated(heli, tmp_path):
    path = tmp_path / "replay.html"
    html = heli.to_html(path, runs=[1])
    assert path.read_text() == html and not list(tmp_path.glob("*.part"))
    with pytest.raises(ValueError, match="runs"):
        heli.to_html(runs=[0, 1, 0])
    with pytest.raises(ValueError, match="different"):
        heli.to_html(runs=[1, 1])
    with pytest.raises(ValueError, match="runs"):
        heli.to_html(runs=[5])


def test_bad_replays_are_refused(heli):
    with pytest.raises(ValueError, match="labels"):
        Replay(heli.traj, ["only one"])
    with pytest.raises(ValueError, match="fps"):
        Replay(heli.traj, fps=0)
    with pytest.raises(ValueError, match="at most 120"):
        Replay(heli.traj, fps=500)
    with pytest.raises(TypeError, match="Trajectories"):
        Replay(np.zeros((1, 3, 2)))
    with pytest.raises(ValueError, match="outputs"):
        Helicopter().poses(np.zeros((3, 1)))


def test_a_diverged_run_holds_its_last_pose_instead_of_jumping():
    out = np.array([[0.1, 0.01], [0.2, 0.02], [np.nan, np.nan], [np.nan, np.nan]])
    alpha = Helicopter().poses(out)["pivot"][1]
    np.testing.assert_allclose(alpha[2], alpha[1])
    np.testing.assert_allclose(alpha[3], alpha[1])


def test_playback_advances_at_the_chosen_speed_and_loops(heli, server):
    import time

    heli.show(server)
    try:
        heli._speed.value = "4x"
        heli.toggle()
        assert heli.playing and heli._play.label == "Pause"
        t0, w0 = heli._time.value, time.monotonic()
        time.sleep(1.0)
        t1, w1 = heli._time.value, time.monotonic()
        assert 2.0 < (t1 - t0) / (w1 - w0) < 4.5  # about 4 s of simulation a second
        heli.toggle()  # pause, then the viewer shows exactly the frame it stopped on
        _, q = heli.poses(heli.main, heli.frame)["pivot"]
        np.testing.assert_allclose(heli._handles["/main"]["pivot"].wxyz, q, atol=1e-12)
        heli.toggle()
        near = heli.times[-1] - 0.05
        heli._time.value = near  # near the end: it wraps to the start (only time goes back)
        deadline = time.monotonic() + 10
        while heli._time.value >= near and time.monotonic() < deadline:
            time.sleep(0.02)
        assert heli._time.value < near, "playback did not wrap to the start"
        heli.toggle()
        paused = heli._time.value
        time.sleep(0.3)
        assert heli._time.value == paused and heli._play.label == "Play"
    finally:
        heli.close()
    with pytest.raises(RuntimeError, match="show"):
        heli.toggle()  # off the viewer: a clear error


def test_a_modified_plant_is_drawn_to_its_own_scale():
    p = HelicopterParams(La=0.9, Lh=0.25)
    problem = helicopter_pid(params=p, horizon=5.0)
    replay = Replay.from_problem(problem, HELI_GAINS[0])
    assert replay.machine.params == p
    ele = replay.traj.outputs[0, replay.frames, 0]
    k = len(replay.frames) - 1
    poses = replay.poses(0, k)
    pos, _ = compose(poses["pivot"], poses["pivot/body"])
    np.testing.assert_allclose(pos[2], POST_HEIGHT + 0.9 * np.sin(ele[k]), atol=1e-12)
    quad = quadrotor_backstepping(params=QuadrotorParams(l=0.4), horizon=2.0)
    assert machine_for_problem(quad).params.l == 0.4
    from udviz import Factor, ParameterSpace
    from udviz.problems import Problem

    own = Problem.from_function(lambda k: k[0], ParameterSpace([Factor("a", 0, 1)]))
    with pytest.raises(ValueError, match="no 3D model"):
        machine_for_problem(own)


@dataclass(frozen=True)
class Crane(Machine):
    """A machine a user adds: no plant parameters, posed by nothing."""

    outputs: tuple[str, ...] = ("ele",)


@pytest.fixture
def registry():
    """The machine registry, restored after the test."""
    saved = dict(MACHINES)
    yield MACHINES
    MACHINES.clear()
    MACHINES.update(saved)


def test_the_machine_comes_from_the_problems_machine_key_and_params():
    p = QuadrotorParams(l=0.3)
    stub = types.SimpleNamespace(name="x", machine="quadrotor", params=p)
    machine = machine_for_problem(stub)
    assert type(machine) is Quadrotor and machine.params == p
    # The key wins over the name, and no params draws the default plant.
    stub = types.SimpleNamespace(name="quadrotor", machine="helicopter", params=None)
    assert machine_for_problem(stub) == Helicopter()
    # A replay of such a problem is drawn to its scale.
    stub = types.SimpleNamespace(name="x", machine="quadrotor", params=QuadrotorParams(l=0.4),
                                 simulate=quadrotor_backstepping(horizon=1.0).simulate)
    assert Replay.from_problem(stub, QUAD_GAINS[0]).machine.params.l == 0.4


@pytest.mark.parametrize("key", [None, "crane"])
def test_a_problem_with_no_known_machine_is_refused_by_name(key):
    stub = types.SimpleNamespace(name="mine", machine=key, params=None)
    with pytest.raises(ValueError, match="no 3D model for the problem 'mine'") as err:
        machine_for_problem(stub)
    assert "'helicopter', 'quadrotor'" in str(err.value)  # the keys known
    if key is not None:
        assert "'crane'" in str(err.value)


def test_params_of_another_plant_are_refused():
    stub = types.SimpleNamespace(name="x", machine="quadrotor", params=HelicopterParams())
    with pytest.raises(TypeError, match="QuadrotorParams"):
        machine_for_problem(stub)


def test_a_registered_machine_is_found_by_its_key(registry):
    assert register_machine("crane", Crane) is Crane
    assert registry["crane"] is Crane
    assert register_machine("crane", Crane) is Crane  # the same again: no change
    stub = types.SimpleNamespace(name="lift", machine="crane", params=None)
    assert machine_for_problem(stub) == Crane()
    with pytest.raises(TypeError, match="no plant parameters"):
        machine_for_problem(types.SimpleNamespace(name="lift", machine="crane",
                                                  params=HelicopterParams()))
    # The built-ins keep their keys and their order (machine_for looks in that order).
    assert list(registry)[:2] == ["helicopter", "quadrotor"]
    with pytest.raises(ValueError, match="already names Helicopter"):
        register_machine("helicopter", Crane)
    register_machine("helicopter", Crane, replace=True)
    assert registry["helicopter"] is Crane
    with pytest.raises(TypeError, match="Machine"):
        register_machine("thing", dict)
    with pytest.raises(ValueError, match="non-empty"):
        register_machine("", Crane)


# ---------------------------------------------------------------- bad arguments, by name


@pytest.fixture
def short():
    """Two helicopter runs of 0.2 s (t = 0, 0.01, ..., 0.2)."""
    return helicopter_pid(horizon=0.2).simulate(np.array(HELI_GAINS))


@pytest.mark.parametrize(("fps", "shown"), [(5e-324, "5e-324"), (1e-320, "1e-320"),
                                            (1e-300, "1e-300"), (4.9, "4.9")])
def test_an_fps_too_small_for_the_runs_is_refused(short, fps, shown):
    message = (f"fps must be in [1 / 0.2 s = 5, 120] for runs of 0.2 s (one frame "
               f"interval, 1 / fps, at most the run's length), got {shown}")
    with pytest.raises(ValueError, match=re.escape(message)):
        Replay(short, fps=fps)
    with pytest.raises(ValueError, match=re.escape(message)):
        Replay.from_problem(helicopter_pid(horizon=0.2), np.array(HELI_GAINS), fps=fps)


def test_the_smallest_fps_gives_a_first_and_a_last_frame(short):
    replay = Replay(short, fps=5.0)
    assert replay.frames.tolist() == [0, 20]
    np.testing.assert_allclose(replay.times, [0.0, 0.2])


@pytest.mark.parametrize("machine", ["x", "helicopter", Helicopter, 3])
def test_a_machine_that_is_not_a_machine_is_refused_listing_them(short, machine):
    message = (f"machine must be a udviz.viz.Machine such as Helicopter() ('helicopter'), "
               f"Quadrotor() ('quadrotor'), or None to choose one from the outputs, got "
               f"{machine!r} ({type(machine).__name__})")
    with pytest.raises(ValueError, match=re.escape(message)):
        Replay(short, machine=machine)


@pytest.mark.parametrize(("labels", "message"), [
    (5, "labels must be a sequence of 2 distinct strings, one per run, got 5 (int)"),
    ("ab", "labels must be a sequence of 2 distinct strings, one per run, got 'ab' (str)"),
    (b"ab", "labels must be a sequence of 2 distinct strings, one per run, got b'ab' "
            "(bytes)"),
    ({"a": 1, "b": 2}, "labels must be a sequence of 2 distinct strings, one per run, got "
                       "{'a': 1, 'b': 2} (dict)"),
    ([1, 2], "labels must be a sequence of 2 distinct strings, one per run, got [1, 2]: 1 "
             "is a int"),
    (["a", None], "labels must be a sequence of 2 distinct strings, one per run, got "
                  "['a', None]: None is a NoneType"),
    (["a"], "labels must be 2 distinct names, one per run, got ['a']"),
    (["a", "a"], "labels must be 2 distinct names, one per run, got ['a', 'a']"),
])
def test_labels_must_be_one_string_per_run(short, labels, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        Replay(short, labels)


def test_labels_as_a_tuple_or_an_array_of_strings_are_kept(short):
    assert Replay(short, ("a", "b")).labels == ["a", "b"]
    assert Replay(short, np.array(["a", "b"])).labels == ["a", "b"]


@pytest.mark.parametrize(("runs", "message"), [
    (5, "runs must be a sequence of one or two different run indices in 0..1, got 5 (int)"),
    ({0: 1}, "runs must be a sequence of one or two different run indices in 0..1, got "
             "{0: 1} (dict)"),
    ("01", "runs must be a sequence of one or two different run indices in 0..1, got '01' "
           "(str)"),
    ({0, 1}, "runs must be a sequence of one or two different run indices in 0..1, got "
             "{0, 1} (set)"),
    ([2], "runs must be <= 1, got 2"),
    ([0.0], "runs must be an integer, got 0.0 (float)"),
])
def test_to_html_runs_must_be_a_sequence_of_run_indices(short, runs, message):
    replay = Replay(short)
    with pytest.raises(ValueError, match=re.escape(message)):
        replay.to_html(runs=runs)
    with pytest.raises(ValueError, match=re.escape(message)):
        replay.embed(runs=runs)


@pytest.mark.parametrize("value", ["no", 1, 0, None, "False"])
def test_to_html_dark_mode_must_be_a_bool(short, tmp_path, value):
    path = tmp_path / "r.html"
    with pytest.raises(ValueError, match=re.escape(
            f"dark_mode must be True or False, got {value!r}")):
        Replay(short).to_html(path, dark_mode=value)
    assert list(tmp_path.iterdir()) == []
