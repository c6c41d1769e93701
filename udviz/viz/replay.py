"""Replays of simulated runs: the frames and poses a :class:`Replay` shows or records.

A :class:`Replay` puts one or more runs of a :class:`~udviz.sim.Trajectories` on a viser
server with playback controls in viser's own panel (:class:`~udviz.viz.player.Player`), or
records them into a standalone HTML file that plays with no server
(:class:`~udviz.viz.recorder.Recorder`); a :class:`~udviz.viz.machines.Machine` draws
them.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from udviz._validation import check_int, check_labels, check_real
from udviz.sim import Trajectories
from udviz.viz import _palette as palette
from udviz.viz.machines import MACHINES, Machine, machine_for, machine_for_problem
from udviz.viz.player import Player
from udviz.viz.recorder import Recorder

if TYPE_CHECKING:
    import viser

__all__ = ["MAX_FPS", "Replay"]

#: Highest playback rate, frames per second.
MAX_FPS = 120.0


def check_fps(fps: object, span: float) -> float:
    """``fps`` as a float in ``[1 / span, MAX_FPS]`` for runs lasting ``span`` seconds.

    One frame interval, ``1 / fps``, is at most the run's length (two frames at the
    least). The one owner of this rule: :class:`Replay` and the command line (before it
    simulates anything) call it.

    Parameters
    ----------
    fps : float
        Frames per second.
    span : float
        Length of the runs, s (0 or less: only the upper limit applies).

    Returns
    -------
    float

    Raises
    ------
    ValueError
        For a non-real, non-positive or out-of-range ``fps``.
    """
    value = check_real("fps", fps, positive=True)
    if value > MAX_FPS:
        raise ValueError(f"fps must be at most {MAX_FPS:g}, got {fps!r}")
    # tested as fps * span < 1 so that a tiny fps never divides by zero or overflows
    if span > 0 and value * span < 1.0 - 1e-9:
        raise ValueError(f"fps must be in [1 / {span:g} s = {1.0 / span:.6g}, "
                         f"{MAX_FPS:g}] for runs of {span:g} s (one frame interval, "
                         f"1 / fps, at most the run's length), got {fps!r}")
    return value


def _check_labels(labels: object, runs: int) -> list[str]:
    """``labels`` as a list of ``runs`` distinct strings (the default when None)."""
    if labels is None:
        return [f"run {k + 1}" for k in range(runs)]
    return check_labels(labels, runs)


class Replay(Player, Recorder):
    """Runs of a simulation, shown in 3D with playback, or written as standalone HTML.

    Parameters
    ----------
    traj : Trajectories
        From ``Problem.simulate(K)``; each row of ``K`` is a run that can be shown.
    labels : sequence of str, optional
        A distinct name for each run, one per run (default ``"run 1"``, ...); a single
        string and non-string names are refused. The first is shown first.
    machine : Machine, optional
        How to draw it (a :class:`~udviz.viz.machines.Machine` instance); chosen from the
        output names by default.
    fps : float
        Frames per second of playback and of the HTML recording, ``1 / T <= fps <= 120``
        for runs lasting T s (a frame interval no longer than the runs). Every
        k-th sample is a frame, k = round(1 / (fps dt)) (at least 1), so the rate played is
        1 / (k dt): 33.3 for fps = 30 at dt = 0.01 s, and at most one frame per sample.
    ghost : int, optional
        A run (0-based, not the first) shown ghosted beside the first from the start (by
        default none; the viewer's panel picks one).
    """

    def __init__(self, traj: Trajectories, labels: Sequence[str] | None = None, *,
                 machine: Machine | None = None, fps: float = 25.0,
                 ghost: int | None = None) -> None:
        if not isinstance(traj, Trajectories):
            raise TypeError(f"traj must be udviz.sim.Trajectories, got {type(traj).__name__}")
        runs = traj.outputs.shape[0]
        if runs < 1:
            raise ValueError("traj must hold at least one run")
        self.traj = traj
        self.labels = _check_labels(labels, runs)
        if machine is not None and not isinstance(machine, Machine):
            known = ", ".join(f"{cls.__name__}() ({key!r})" for key, cls in MACHINES.items())
            raise ValueError(f"machine must be a udviz.viz.Machine such as {known}, or None "
                             f"to choose one from the outputs, got {machine!r} "
                             f"({type(machine).__name__})")
        self.machine = machine if machine is not None else machine_for(traj)
        dt = float(traj.t[1] - traj.t[0]) if len(traj.t) > 1 else 1.0
        self.fps = check_fps(fps, float(traj.t[-1] - traj.t[0]))
        stride = max(1, round(1.0 / (self.fps * dt)))
        self.frames = np.arange(0, len(traj.t), stride)
        self.times = traj.t[self.frames]
        self._poses = [self.machine.poses(traj.outputs[k][self.frames]) for k in range(runs)]
        self._handles: dict[str, dict] = {}
        self._roots: dict = {}
        self._init_player()
        if ghost is not None:
            if runs < 2:
                raise ValueError(f"ghost needs a second run to show, got {runs} run")
            ghost = check_int("ghost", ghost, minimum=1, maximum=runs - 1)
        self.main, self.ghost = 0, ghost
        self.frame = 0

    @classmethod
    def from_problem(cls, problem: Any, K: np.ndarray, labels: Sequence[str] | None = None,
                     *, fps: float = 25.0) -> Replay:
        """Simulate the gain vectors ``K`` (runs x gains) of ``problem`` and replay them.

        The machine is :func:`~udviz.viz.machines.machine_for_problem`'s, drawn with the
        problem's own plant parameters (its ``La``, ``Lh`` or arm length), so a modified
        plant is still to scale.

        Parameters
        ----------
        problem : udviz.problems.Problem
            A problem with trajectories and a machine that draws it.
        K : numpy.ndarray, shape (runs, gains) or (gains,)
            The gain vectors to simulate.
        labels : sequence of str, optional
            A name for each run.
        fps : float
            Frames per second.

        Returns
        -------
        Replay
        """
        machine = machine_for_problem(problem)
        return cls(problem.simulate(np.atleast_2d(K)), labels, machine=machine, fps=fps)

    # ------------------------------------------------------------------ poses

    def poses(self, run: int, frame: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Pose of each moving node of ``run`` at ``frame``, relative to its parent."""
        return {name: (pos[frame], q[frame]) for name, (pos, q) in self._poses[run].items()}

    # ------------------------------------------------------------------ drawing

    def _build(self, scene: viser.SceneApi, run: int, root: str, ghost: bool) -> None:
        self._roots[root] = scene.add_frame(root, show_axes=False)
        color = palette.GHOST if ghost else palette.BODY
        self._handles[root] = self.machine.build(scene, root, color=color,
                                                 opacity=0.45 if ghost else None)
        self.machine.paths(scene, root, self.traj, run,
                           palette.GHOST if ghost else palette.FLOWN)

    def _unbuild(self, root: str) -> None:
        handle = self._roots.pop(root, None)
        if handle is not None:
            handle.remove()  # and everything under it
        self._handles.pop(root, None)

    def _view(self, main: int, ghost: int | None) -> Replay:
        """A copy showing ``main`` (and ``ghost``) from frame 0, with handles of its own.

        It shares the computed poses, so drawing it elsewhere (a recording) leaves a live
        viewer of this replay alone.
        """
        view = copy.copy(self)
        view._handles, view._roots, view.frame = {}, {}, 0
        view.main, view.ghost = main, ghost
        return view

    def _draw(self, server: viser.ViserServer) -> None:
        """Camera and scene of the current main (and ghost) run at the current frame."""
        position, look_at = self.machine.camera(self.traj)
        server.initial_camera.position = position
        server.initial_camera.look_at = look_at
        scene = server.scene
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
