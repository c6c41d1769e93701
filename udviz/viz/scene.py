"""3D replays of simulated runs with viser: the lab helicopter and the quadrotor as they fly.

A :class:`Machine` knows how to draw a plant from viser primitives and how to pose its
moving parts from the simulated outputs; a :class:`Replay` puts one or more runs of a
:class:`~udviz.sim.Trajectories` on a viser server with playback controls in viser's own
panel, or records them into a standalone HTML file that plays with no server.

Geometry. Z is up, lengths are metres and to scale where the model has them:

* Helicopter: the elevation arm turns about a horizontal axis at the top of the post; the
  body sits at ``La`` from the pivot (``HelicopterParams.La``) and pitches about the arm,
  with its two rotors ``Lh`` either side of the pitch axis (``HelicopterParams.Lh``). The
  model has no travel axis, so the arm does not turn about the post. The post height
  (:data:`POST_HEIGHT`) and the counterweight's distance (:data:`COUNTERWEIGHT_ARM`, the
  Quanser rig's 0.47 m) are drawing choices: the model's equations do not use them.
  Elevation ``alpha`` lifts the body (its height above the pivot is ``La sin(alpha)``);
  positive pitch ``beta`` lifts the front rotor (at ``+y`` of the body), as a positive
  ``u2 = Vf - Vb`` does.
* Quadrotor: the body frame is at ``(x, y, z)`` with the rotation
  ``Rz(psi) Ry(theta) Rx(phi)`` (the model's Z-Y-X Euler angles), its four rotors at
  ``QuadrotorParams.l`` along the body's ``+-x`` and ``+-y`` axes. The reference path (the
  climbing circle) and the flown path are drawn as lines.
"""

from __future__ import annotations

import copy
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from udviz._validation import check_int, check_real
from udviz.plants import HelicopterParams, QuadrotorParams
from udviz.sim import Trajectories
from udviz.viz.server import quiet

if TYPE_CHECKING:
    import viser

__all__ = ["COUNTERWEIGHT_ARM", "POST_HEIGHT", "Embedded", "Helicopter", "Machine", "Quadrotor",
           "Replay", "compose", "machine_for", "machine_for_problem", "quat_from_axis_angle",
           "quat_from_euler_zyx", "quat_mul", "rotate"]

#: Height of the helicopter's pivot above the ground, m (a drawing choice).
POST_HEIGHT = 0.5
#: Distance from the pivot to the counterweight, m (the Quanser rig's; a drawing choice).
COUNTERWEIGHT_ARM = 0.47

#: Highest playback rate, frames per second.
MAX_FPS = 120.0
# Showing and closing replays on the shared server, one session at a time.
_SHOW_LOCK = threading.RLock()

_GREY = (90, 90, 90)
_DARK = (40, 40, 40)
_BODY = (31, 119, 180)
_GHOST = (255, 127, 14)
_ROTOR = (30, 30, 30)
_REF = (20, 20, 20)
_FLOWN = (214, 39, 40)


# --------------------------------------------------------------------------- quaternions


def quat_from_axis_angle(axis: Sequence[float], angle: np.ndarray | float) -> np.ndarray:
    """Unit quaternions ``(w, x, y, z)`` of rotations by ``angle`` about ``axis``.

    Parameters
    ----------
    axis : sequence of 3 floats
        The rotation axis (any length but zero).
    angle : float or numpy.ndarray
        Angles, rad.

    Returns
    -------
    numpy.ndarray, shape ``angle.shape + (4,)``
    """
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    half = np.asarray(angle, dtype=float)[..., None] / 2
    return np.concatenate([np.cos(half), np.sin(half) * a], axis=-1)


def quat_mul(q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Hamilton product ``q r`` of quaternions ``(w, x, y, z)``.

    Parameters
    ----------
    q, r : numpy.ndarray, shape (..., 4)
        Broadcast over the leading axes.

    Returns
    -------
    numpy.ndarray, shape (..., 4)
    """
    w1, x1, y1, z1 = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    w2, x2, y2, z2 = np.moveaxis(np.asarray(r, dtype=float), -1, 0)
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=-1)


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The vector(s) ``v`` rotated by the unit quaternion(s) ``q``.

    Parameters
    ----------
    q : numpy.ndarray, shape (..., 4)
        Unit quaternions ``(w, x, y, z)``.
    v : numpy.ndarray, shape (..., 3)

    Returns
    -------
    numpy.ndarray, shape (..., 3)
    """
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    u, w = q[..., 1:], q[..., :1]
    t = 2 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_from_euler_zyx(phi: np.ndarray, theta: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Quaternions of ``Rz(psi) Ry(theta) Rx(phi)``.

    Parameters
    ----------
    phi, theta, psi : float or numpy.ndarray
        Roll, pitch and yaw, rad (broadcast together).

    Returns
    -------
    numpy.ndarray, shape (..., 4)
        ``(w, x, y, z)``.
    """
    return quat_mul(quat_mul(quat_from_axis_angle((0, 0, 1), psi),
                             quat_from_axis_angle((0, 1, 0), theta)),
                    quat_from_axis_angle((1, 0, 0), phi))


def compose(*poses: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """World pose of a chain of ``(position, wxyz)`` poses, each relative to the one before.

    ``compose(parent, child)`` is where viser draws a node named ``parent/child``.

    Parameters
    ----------
    *poses : tuple of (array_like, array_like)
        Positions (3,) and unit quaternions ``(w, x, y, z)``, outermost first.

    Returns
    -------
    position, wxyz : numpy.ndarray
    """
    pos, q = (np.asarray(a, dtype=float) for a in poses[0])
    for p, r in poses[1:]:
        pos = pos + rotate(q, np.asarray(p, dtype=float))
        q = quat_mul(q, r)
    return pos, q


# --------------------------------------------------------------------------- machines


@dataclass(frozen=True)
class Machine:
    """How a plant is drawn and posed (see :class:`Helicopter` and :class:`Quadrotor`)."""

    outputs: tuple[str, ...] = ()

    def build(self, scene: viser.SceneApi, root: str, *, color: tuple[int, int, int] = _BODY,
              opacity: float | None = None) -> dict:
        """Add the machine's primitives under ``root``; returns the moving nodes' handles."""
        raise NotImplementedError

    def poses(self, outputs: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Pose over time of each moving node, relative to its parent.

        Parameters
        ----------
        outputs : numpy.ndarray, shape (samples, len(self.outputs))
            One run's simulated outputs.

        Returns
        -------
        dict
            node name (relative to the root) -> ``(positions (samples, 3), wxyz (samples,
            4))``.
        """
        raise NotImplementedError

    def paths(self, scene: viser.SceneApi, root: str, traj: Trajectories, run: int,
              color: tuple[int, int, int]) -> None:
        """Draw the path a run took, under ``root`` (nothing by default)."""

    def reference(self, scene: viser.SceneApi, traj: Trajectories) -> None:
        """Draw what the runs track (nothing by default)."""

    def camera(self, traj: Trajectories) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """A camera ``(position, look_at)`` that frames the machine."""
        return (2.0, -2.0, 1.5), (0.0, 0.0, 0.5)


def _columns(outputs: np.ndarray, names: Sequence[str], want: Sequence[str]) -> list:
    outputs = np.asarray(outputs, dtype=float)
    if outputs.ndim != 2 or outputs.shape[1] != len(names):
        raise ValueError(f"outputs must have shape (samples, {len(names)}) for the outputs "
                         f"{list(names)}, got {outputs.shape}")
    index = {n: j for j, n in enumerate(names)}
    missing = [w for w in want if w not in index]
    if missing:
        raise ValueError(f"trajectories lack the outputs {missing}; they have {list(names)}")
    return [_hold(outputs[:, index[w]]) for w in want]


def _hold(x: np.ndarray) -> np.ndarray:
    """A diverged run's outputs turn NaN: hold its last finite value (0 before any)."""
    ok = np.isfinite(x)
    if ok.all():
        return x
    last = np.maximum.accumulate(np.where(ok, np.arange(len(x)), -1))
    return np.where(last >= 0, x[np.maximum(last, 0)], 0.0)


@dataclass(frozen=True)
class Helicopter(Machine):
    """The 3-DOF lab helicopter, posed by elevation ``ele`` and pitch ``pit``."""

    params: HelicopterParams = field(default_factory=HelicopterParams)
    outputs: tuple[str, ...] = ("ele", "pit")

    def build(self, scene: viser.SceneApi, root: str, *, color: tuple[int, int, int] = _BODY,
              opacity: float | None = None) -> dict:
        """Base, post, arm with counterweight, and the pitching body with its two rotors."""
        p = self.params
        la, lh, lw = p.La, p.Lh, COUNTERWEIGHT_ARM
        kw = {"opacity": opacity} if opacity is not None else {}
        if opacity is None:  # the fixed stand is drawn once, with the main run
            scene.add_box(f"{root}/base", color=_GREY, dimensions=(0.4, 0.4, 0.04),
                          position=(0, 0, 0.02))
            scene.add_cylinder(f"{root}/post", radius=0.02, height=POST_HEIGHT, color=_GREY,
                               position=(0, 0, POST_HEIGHT / 2))
        pivot = scene.add_frame(f"{root}/pivot", show_axes=False,
                                position=(0, 0, POST_HEIGHT))
        along_x = quat_from_axis_angle((0, 1, 0), np.pi / 2)
        scene.add_cylinder(f"{root}/pivot/arm", radius=0.012, height=la + lw, color=_DARK,
                           position=((la - lw) / 2, 0, 0), wxyz=along_x, **kw)
        scene.add_icosphere(f"{root}/pivot/counterweight", radius=0.05, color=_DARK,
                            position=(-lw, 0, 0), **kw)
        body = scene.add_frame(f"{root}/pivot/body", show_axes=False, position=(la, 0, 0))
        scene.add_box(f"{root}/pivot/body/frame", color=color,
                      dimensions=(0.06, 2 * lh, 0.05), **kw)
        for side, y in (("front", lh), ("back", -lh)):
            scene.add_cylinder(f"{root}/pivot/body/rotor_{side}", radius=0.1, height=0.01,
                               color=_ROTOR, position=(0, y, 0.04), **kw)
        return {"pivot": pivot, "pivot/body": body}

    def poses(self, outputs: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """The arm turns about ``-y`` by the elevation; the body about the arm by the pitch."""
        alpha, beta = _columns(outputs, self.outputs, ("ele", "pit"))
        m = len(alpha)
        # Turning about -y lifts the arm's +x end: its height above the pivot is La sin(alpha).
        pivot = (np.tile([0.0, 0.0, POST_HEIGHT], (m, 1)),
                 quat_from_axis_angle((0, -1, 0), alpha))
        body = (np.tile([self.params.La, 0.0, 0.0], (m, 1)),
                quat_from_axis_angle((1, 0, 0), beta))
        return {"pivot": pivot, "pivot/body": body}

    def camera(self, traj: Trajectories) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Three-quarter view of the rig."""
        return (1.2, -1.6, 1.0), (0.2, 0.0, 0.45)


@dataclass(frozen=True)
class Quadrotor(Machine):
    """The quadrotor, posed by ``x, y, z`` and the Euler angles ``phi, theta, psi``."""

    params: QuadrotorParams = field(default_factory=QuadrotorParams)
    outputs: tuple[str, ...] = ("phi", "theta", "psi", "x", "y", "z")

    def build(self, scene: viser.SceneApi, root: str, *, color: tuple[int, int, int] = _BODY,
              opacity: float | None = None) -> dict:
        """Body, two crossed arms and four rotors, all in the body frame."""
        arm = self.params.l
        kw = {"opacity": opacity} if opacity is not None else {}
        body = scene.add_frame(f"{root}/body", show_axes=False)
        scene.add_box(f"{root}/body/hub", color=color, dimensions=(0.1, 0.1, 0.05), **kw)
        scene.add_box(f"{root}/body/arm_x", color=_DARK, dimensions=(2 * arm, 0.02, 0.02),
                      **kw)
        scene.add_box(f"{root}/body/arm_y", color=_DARK, dimensions=(0.02, 2 * arm, 0.02),
                      **kw)
        for k, (x, y) in enumerate(((arm, 0), (0, arm), (-arm, 0), (0, -arm)), start=1):
            scene.add_cylinder(f"{root}/body/rotor_{k}", radius=0.08, height=0.01,
                               color=(_FLOWN if k == 1 else _ROTOR), position=(x, y, 0.03),
                               **kw)
        return {"body": body}

    def poses(self, outputs: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """The body frame at ``(x, y, z)``, turned by ``Rz(psi) Ry(theta) Rx(phi)``."""
        phi, theta, psi, x, y, z = _columns(outputs, self.outputs,
                                            ("phi", "theta", "psi", "x", "y", "z"))
        return {"body": (np.stack([x, y, z], axis=1), quat_from_euler_zyx(phi, theta, psi))}

    def paths(self, scene: viser.SceneApi, root: str, traj: Trajectories, run: int,
              color: tuple[int, int, int]) -> None:
        """The path flown, under ``root``."""
        flown = _xyz(traj.outputs[run], traj.output_names)
        flown = flown[np.all(np.isfinite(flown), axis=1)]
        if len(flown) > 1:
            scene.add_line_segments(f"{root}/flown", _segments(_thin(flown)), colors=color,
                                    thickness=0.01)

    def reference(self, scene: viser.SceneApi, traj: Trajectories) -> None:
        """The reference path, the climbing circle (the same for every run)."""
        ref = np.nan_to_num(_xyz(traj.references[0], traj.output_names))
        scene.add_line_segments("/reference", _segments(_thin(ref)), colors=_REF,
                                thickness=0.006)

    def camera(self, traj: Trajectories) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """From outside the reference path, far enough to see all of it."""
        ref = np.nan_to_num(_xyz(traj.references[0], traj.output_names))
        low, high = ref.min(axis=0), ref.max(axis=0)
        centre = (low + high) / 2
        size = max(float(np.linalg.norm(high - low)), 1.0)
        eye = centre + size * np.array([0.9, -0.9, 0.6])
        return tuple(eye.tolist()), tuple(centre.tolist())


class Embedded:
    """A standalone replay shown inline in a notebook (an ``iframe`` holding the HTML)."""

    def __init__(self, html: str, height: int) -> None:
        self.html = html
        self.height = height

    def _repr_html_(self) -> str:
        import html as html_lib

        return (f'<iframe srcdoc="{html_lib.escape(self.html, quote=True)}" '
                f'style="width:100%;height:{self.height}px;border:0" '
                'title="udviz 3D replay"></iframe>')


def _segments(points: np.ndarray) -> np.ndarray:
    return np.stack([points[:-1], points[1:]], axis=1)


def _xyz(values: np.ndarray, names: Sequence[str]) -> np.ndarray:
    names = list(names)
    return values[:, [names.index(c) for c in ("x", "y", "z")]]


def _thin(points: np.ndarray, most: int = 400) -> np.ndarray:
    """At most about ``most`` points of a path, keeping its end (a smooth line all the same)."""
    step = max(1, len(points) // most)
    return np.concatenate([points[::step], points[-1:]])


def machine_for_problem(problem) -> Machine:
    """The machine of one of udviz's problems, drawn with that problem's plant parameters.

    Parameters
    ----------
    problem : udviz.problems.Problem
        From :func:`~udviz.problems.helicopter_pid` or
        :func:`~udviz.problems.quadrotor_backstepping` (their ``options["params"]``).

    Returns
    -------
    Machine
    """
    params = problem.options.get("params")
    if problem.name == "helicopter" and params is not None:
        return Helicopter(params=HelicopterParams(**params))
    if problem.name == "quadrotor" and params is not None:
        return Quadrotor(params=QuadrotorParams(**params))
    raise ValueError(f"no 3D model for the problem {problem.name!r}: udviz draws the "
                     "helicopter and the quadrotor problems")


def machine_for(traj: Trajectories) -> Machine:
    """The machine whose outputs the trajectories have (helicopter or quadrotor)."""
    names = set(traj.output_names)
    for machine in (Helicopter(), Quadrotor()):
        if set(machine.outputs) <= names:
            return machine
    raise ValueError(f"no 3D model for outputs {list(traj.output_names)}: udviz draws the "
                     "helicopter (ele, pit) and the quadrotor (phi, theta, psi, x, y, z)")


# --------------------------------------------------------------------------- replays


class Replay:
    """Runs of a simulation, shown in 3D with playback, or written as standalone HTML.

    Parameters
    ----------
    traj : Trajectories
        From ``Problem.simulate(K)``; each row of ``K`` is a run that can be shown.
    labels : sequence of str, optional
        A name for each run (default ``"run 1"``, ...). The first is shown first.
    machine : Machine, optional
        How to draw it; chosen from the output names by default.
    fps : float
        Frames per second of playback and of the HTML recording, ``0 < fps <= 120``. Every
        k-th sample is a frame, k = round(1 / (fps dt)) (at least 1), so the rate played is
        1 / (k dt): 33.3 for fps = 30 at dt = 0.01 s, and at most one frame per sample.
    """

    def __init__(self, traj: Trajectories, labels: Sequence[str] | None = None, *,
                 machine: Machine | None = None, fps: float = 25.0) -> None:
        if not isinstance(traj, Trajectories):
            raise TypeError(f"traj must be udviz.sim.Trajectories, got {type(traj).__name__}")
        runs = traj.outputs.shape[0]
        if runs < 1:
            raise ValueError("traj must hold at least one run")
        self.traj = traj
        self.labels = [str(x) for x in labels] if labels is not None else [
            f"run {k + 1}" for k in range(runs)]
        if len(self.labels) != runs or len(set(self.labels)) != runs:
            raise ValueError(f"labels must be {runs} distinct names, got {self.labels}")
        self.machine = machine if machine is not None else machine_for(traj)
        self.fps = check_real("fps", fps, positive=True)
        if self.fps > MAX_FPS:
            raise ValueError(f"fps must be at most {MAX_FPS:g}, got {fps!r}")
        dt = float(traj.t[1] - traj.t[0]) if len(traj.t) > 1 else 1.0
        self._stride = max(1, round(1.0 / (self.fps * dt)))
        self.frames = np.arange(0, len(traj.t), self._stride)
        self.times = traj.t[self.frames]
        self._poses = [self.machine.poses(traj.outputs[k][self.frames]) for k in range(runs)]
        self._handles: dict[str, dict] = {}
        self._roots: dict = {}
        self.playing = False
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self.server = None
        self.main, self.ghost = 0, None
        self.frame = 0

    @classmethod
    def from_problem(cls, problem, K: np.ndarray, labels: Sequence[str] | None = None, *,
                     fps: float = 25.0) -> Replay:
        """Simulate the gain vectors ``K`` (runs x gains) of ``problem`` and replay them.

        The machine is drawn with the problem's own plant parameters (its ``La``, ``Lh`` or
        arm length), so a modified plant is still to scale.
        """
        machine = machine_for_problem(problem)
        return cls(problem.simulate(np.atleast_2d(K)), labels, machine=machine, fps=fps)

    # ------------------------------------------------------------------ poses

    def poses(self, run: int, frame: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Pose of each moving node of ``run`` at ``frame``, relative to its parent."""
        return {name: (pos[frame], q[frame]) for name, (pos, q) in self._poses[run].items()}

    def _build(self, scene: viser.SceneApi, run: int, root: str, ghost: bool) -> None:
        self._roots[root] = scene.add_frame(root, show_axes=False)
        color = _GHOST if ghost else _BODY
        self._handles[root] = self.machine.build(scene, root, color=color,
                                                 opacity=0.45 if ghost else None)
        self.machine.paths(scene, root, self.traj, run, _GHOST if ghost else _FLOWN)

    def _unbuild(self, root: str) -> None:
        handle = self._roots.pop(root, None)
        if handle is not None:
            handle.remove()  # and everything under it
        self._handles.pop(root, None)

    def _draw(self, scene: viser.SceneApi) -> None:
        """The scene of the current main (and ghost) run at the current frame."""
        self.machine.reference(scene, self.traj)
        self._build(scene, self.main, "/main", ghost=False)
        if self.ghost is not None:
            self._build(scene, self.ghost, "/ghost", ghost=True)
        self._apply(self.frame)

    def _apply(self, frame: int) -> None:
        for root, run in (("/main", self.main), ("/ghost", self.ghost)):
            if run is None or root not in self._handles:
                continue
            for name, (pos, q) in self.poses(run, frame).items():
                handle = self._handles[root][name]
                handle.position = tuple(pos)
                handle.wxyz = tuple(q)

    # ------------------------------------------------------------------ live viewer

    def show(self, server: viser.ViserServer | None = None) -> int:
        """Put the replay on a viser server (default :func:`udviz.viz.get_server`).

        Replaces what the server showed, adds playback controls to viser's panel (play /
        pause, time, speed, which run and a ghosted second run) and returns the port.
        """
        from udviz.viz.server import get_server

        with _SHOW_LOCK:
            return self._show(server if server is not None else get_server())

    def _show(self, server: viser.ViserServer) -> int:
        self.close()
        previous = getattr(server, "_udviz_replay", None)
        if previous is not None and previous is not self:
            previous.close()  # one replay per server: the new one replaces it
        server._udviz_replay = self
        self.server = server
        server.scene.reset()
        server.gui.reset()
        position, look_at = self.machine.camera(self.traj)
        server.initial_camera.position = position
        server.initial_camera.look_at = look_at
        self._draw(server.scene)
        gui = server.gui
        with gui.add_folder("Replay"):
            self._play = gui.add_button("Play", icon=None)
            self._time = gui.add_slider("Time (s)", min=0.0, max=float(self.times[-1]),
                                        step=float(self.times[1] - self.times[0])
                                        if len(self.times) > 1 else 1.0,
                                        initial_value=0.0)
            self._speed = gui.add_dropdown("Speed", ("0.25x", "0.5x", "1x", "2x", "4x"),
                                           initial_value="1x")
            self._run_pick = gui.add_dropdown("Run", tuple(self.labels),
                                              initial_value=self.labels[self.main])
            self._ghost_pick = gui.add_dropdown("Ghost", ("none", *self.labels),
                                                initial_value="none")
            self._info = gui.add_markdown(self._caption())
        self._play.on_click(lambda _: self.toggle())
        self._time.on_update(lambda e: self._seek(e.target.value))
        self._run_pick.on_update(lambda e: self._pick(e.target.value, ghost=False))
        self._ghost_pick.on_update(lambda e: self._pick(e.target.value, ghost=True))
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name="udviz-replay", daemon=True)
        self._thread.start()
        return server.get_port()

    def _caption(self) -> str:
        ghost = f", ghost: {self.labels[self.ghost]}" if self.ghost is not None else ""
        return f"**{self.labels[self.main]}**{ghost}, {self.times[-1]:.1f} s"

    def _seek(self, t: float) -> None:
        with self._lock:
            self.frame = int(np.argmin(np.abs(self.times - t)))  # the nearest frame
            self._apply(self.frame)

    def _need_viewer(self) -> None:
        if self.server is None:
            raise RuntimeError("the replay is not on a viewer: call show() first")

    def _pick(self, label: str, ghost: bool) -> None:
        self._need_viewer()
        with self._lock:
            root = "/ghost" if ghost else "/main"
            self._unbuild(root)
            if ghost:
                self.ghost = None if label == "none" else self.labels.index(label)
            else:
                self.main = self.labels.index(label)
            run = self.ghost if ghost else self.main
            if run is not None:
                self._build(self.server.scene, run, root, ghost=ghost)
            self._apply(self.frame)
            self._info.content = self._caption()

    def toggle(self) -> None:
        """Play or pause (on the viewer :meth:`show` put it on)."""
        self._need_viewer()
        self.playing = not self.playing
        self._play.label = "Pause" if self.playing else "Play"

    def _loop(self) -> None:
        last = time.monotonic()
        while not self._stop.wait(1.0 / self.fps):
            now = time.monotonic()
            if self.playing:
                speed = float(self._speed.value.rstrip("x"))
                t = float(self._time.value) + speed * (now - last)
                self._time.value = t if t <= self.times[-1] else 0.0  # loops
            last = now

    def close(self) -> None:
        """Stop playback and take the replay off its server (the server keeps running)."""
        with _SHOW_LOCK:
            self._close()

    def _close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
            if not self._thread.is_alive():
                self._thread = None
        if self.server is not None:
            if getattr(self.server, "_udviz_replay", None) is self:
                self.server._udviz_replay = None
                self.server.scene.reset()
                self.server.gui.reset()
            self.server = None
        self._handles, self._roots = {}, {}
        self.playing = False

    # ------------------------------------------------------------------ standalone HTML

    def embed(self, *, runs: Sequence[int] | None = None, height: int = 480) -> Embedded:
        """The standalone replay (:meth:`to_html`) for a notebook cell to show inline."""
        height = check_int("height", height, minimum=100, maximum=4000)
        return Embedded(self.to_html(runs=runs), height)

    def to_html(self, path: str | Path | None = None, *, runs: Sequence[int] | None = None,
                dark_mode: bool = False) -> str:
        """A standalone HTML replay (viser's client with the recording inside).

        It plays, loops and scrubs in a browser opened from a file, with no server and no
        network. ``runs`` are the runs to draw (default: the first, and a second one as a
        ghost when there is one); the HTML is returned and, with ``path``, written there
        (whole or not at all).
        """
        import viser

        chosen = list(runs) if runs is not None else list(range(min(2, len(self.labels))))
        for r in chosen:
            check_int("runs", r, minimum=0, maximum=len(self.labels) - 1)
        if not 1 <= len(chosen) <= 2 or len(set(chosen)) != len(chosen):
            raise ValueError(f"runs must name one or two different runs, got {chosen}")
        with quiet():
            server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        try:
            position, look_at = self.machine.camera(self.traj)
            server.initial_camera.position = position
            server.initial_camera.look_at = look_at
            # A shallow copy shares the computed poses; it gets its own handles on the
            # recording server and leaves a live viewer of this replay alone.
            rec = copy.copy(self)
            rec._handles, rec._roots, rec.frame = {}, {}, 0
            rec.main, rec.ghost = chosen[0], (chosen[1] if len(chosen) > 1 else None)
            rec._draw(server.scene)
            serializer = server.get_scene_serializer()
            steps = np.diff(self.times, append=self.times[-1] + 1.0 / self.fps)
            for frame, step in enumerate(steps):  # played in simulated time
                rec._apply(frame)
                serializer.insert_sleep(float(step))
            html = serializer.as_html(dark_mode=dark_mode)
        finally:
            with quiet():
                server.stop()
        if path is not None:
            path = Path(path)
            tmp = path.with_name(path.name + ".part")
            try:
                tmp.write_text(html, encoding="utf-8")
                tmp.replace(path)
            finally:
                tmp.unlink(missing_ok=True)  # nothing half-written is left behind
        return html
