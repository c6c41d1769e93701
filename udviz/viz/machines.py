"""The machines udviz draws in 3D, the lab helicopter and the quadrotor, and their registry.

A :class:`Machine` knows how to draw a plant from viser primitives and how to pose its
moving parts from the simulated outputs. :data:`MACHINES` maps a key (what
``Problem.machine`` names) to a machine class; :func:`register_machine` adds one, and
:func:`machine_for_problem` and :func:`machine_for` look one up.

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

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from udviz.plants import HelicopterParams, QuadrotorParams
from udviz.sim import Trajectories
from udviz.viz import _palette as palette
from udviz.viz.geometry import quat_from_axis_angle, quat_from_euler_zyx, segments, thin

if TYPE_CHECKING:
    import viser

__all__ = ["COUNTERWEIGHT_ARM", "MACHINES", "POST_HEIGHT", "Helicopter", "Machine",
           "Quadrotor", "machine_for", "machine_for_problem", "register_machine"]

#: Height of the helicopter's pivot above the ground, m (a drawing choice).
POST_HEIGHT = 0.5
#: Distance from the pivot to the counterweight, m (the Quanser rig's; a drawing choice).
COUNTERWEIGHT_ARM = 0.47


@dataclass(frozen=True)
class Machine:
    """How a plant is drawn and posed (see :class:`Helicopter` and :class:`Quadrotor`).

    A machine drawn to a plant's own scale has a ``params`` field holding that plant's
    parameters, of the class :attr:`params_class`; :meth:`from_params` builds it.
    """

    #: The plant-parameters dataclass a machine is drawn from (None: it takes none).
    params_class: ClassVar[type | None] = None

    outputs: tuple[str, ...] = ()

    @classmethod
    def from_params(cls, params: Any = None) -> Machine:
        """The machine drawn with the plant parameters ``params``.

        Parameters
        ----------
        params : object, optional
            An instance of :attr:`params_class` (e.g. a
            :class:`~udviz.plants.HelicopterParams`, a problem's ``params``); None draws
            the default plant.

        Returns
        -------
        Machine

        Raises
        ------
        TypeError
            If ``params`` is not of the machine's :attr:`params_class`.
        """
        if params is None:
            return cls()
        if cls.params_class is None:
            raise TypeError(f"{cls.__name__} takes no plant parameters, got "
                            f"{type(params).__name__}")
        if not isinstance(params, cls.params_class):
            raise TypeError(f"{cls.__name__} is drawn from {cls.params_class.__name__}, "
                            f"got {type(params).__name__}")
        return cls(params=params)

    def build(self, scene: viser.SceneApi, root: str, *,
              color: tuple[int, int, int] = palette.BODY,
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


def _xyz(values: np.ndarray, names: Sequence[str]) -> np.ndarray:
    names = list(names)
    return values[:, [names.index(c) for c in ("x", "y", "z")]]


@dataclass(frozen=True)
class Helicopter(Machine):
    """The 3-DOF lab helicopter, posed by elevation ``ele`` and pitch ``pit``."""

    params_class: ClassVar[type | None] = HelicopterParams

    params: HelicopterParams = field(default_factory=HelicopterParams)
    outputs: tuple[str, ...] = ("ele", "pit")

    def build(self, scene: viser.SceneApi, root: str, *,
              color: tuple[int, int, int] = palette.BODY,
              opacity: float | None = None) -> dict:
        """Base, post, arm with counterweight, and the pitching body with its two rotors."""
        p = self.params
        la, lh, lw = p.La, p.Lh, COUNTERWEIGHT_ARM
        kw = {"opacity": opacity} if opacity is not None else {}
        if opacity is None:  # the fixed stand is drawn once, with the main run
            scene.add_box(f"{root}/base", color=palette.GREY, dimensions=(0.4, 0.4, 0.04),
                          position=(0, 0, 0.02))
            scene.add_cylinder(f"{root}/post", radius=0.02, height=POST_HEIGHT,
                               color=palette.GREY, position=(0, 0, POST_HEIGHT / 2))
        pivot = scene.add_frame(f"{root}/pivot", show_axes=False,
                                position=(0, 0, POST_HEIGHT))
        along_x = quat_from_axis_angle((0, 1, 0), np.pi / 2)
        scene.add_cylinder(f"{root}/pivot/arm", radius=0.012, height=la + lw,
                           color=palette.DARK, position=((la - lw) / 2, 0, 0), wxyz=along_x,
                           **kw)
        scene.add_icosphere(f"{root}/pivot/counterweight", radius=0.05, color=palette.DARK,
                            position=(-lw, 0, 0), **kw)
        body = scene.add_frame(f"{root}/pivot/body", show_axes=False, position=(la, 0, 0))
        scene.add_box(f"{root}/pivot/body/frame", color=color,
                      dimensions=(0.06, 2 * lh, 0.05), **kw)
        for side, y in (("front", lh), ("back", -lh)):
            scene.add_cylinder(f"{root}/pivot/body/rotor_{side}", radius=0.1, height=0.01,
                               color=palette.ROTOR, position=(0, y, 0.04), **kw)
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

    params_class: ClassVar[type | None] = QuadrotorParams

    params: QuadrotorParams = field(default_factory=QuadrotorParams)
    outputs: tuple[str, ...] = ("phi", "theta", "psi", "x", "y", "z")

    def build(self, scene: viser.SceneApi, root: str, *,
              color: tuple[int, int, int] = palette.BODY,
              opacity: float | None = None) -> dict:
        """Body, two crossed arms and four rotors, all in the body frame."""
        arm = self.params.l
        kw = {"opacity": opacity} if opacity is not None else {}
        body = scene.add_frame(f"{root}/body", show_axes=False)
        scene.add_box(f"{root}/body/hub", color=color, dimensions=(0.1, 0.1, 0.05), **kw)
        scene.add_box(f"{root}/body/arm_x", color=palette.DARK,
                      dimensions=(2 * arm, 0.02, 0.02), **kw)
        scene.add_box(f"{root}/body/arm_y", color=palette.DARK,
                      dimensions=(0.02, 2 * arm, 0.02), **kw)
        for k, (x, y) in enumerate(((arm, 0), (0, arm), (-arm, 0), (0, -arm)), start=1):
            scene.add_cylinder(f"{root}/body/rotor_{k}", radius=0.08, height=0.01,
                               color=(palette.FLOWN if k == 1 else palette.ROTOR),
                               position=(x, y, 0.03), **kw)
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
            scene.add_line_segments(f"{root}/flown", segments(thin(flown)), colors=color,
                                    thickness=0.01)

    def reference(self, scene: viser.SceneApi, traj: Trajectories) -> None:
        """The reference path, the climbing circle (the same for every run)."""
        ref = np.nan_to_num(_xyz(traj.references[0], traj.output_names))
        scene.add_line_segments("/reference", segments(thin(ref)), colors=palette.REF,
                                thickness=0.006)

    def camera(self, traj: Trajectories) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """From outside the reference path, far enough to see all of it."""
        ref = np.nan_to_num(_xyz(traj.references[0], traj.output_names))
        low, high = ref.min(axis=0), ref.max(axis=0)
        centre = (low + high) / 2
        size = max(float(np.linalg.norm(high - low)), 1.0)
        eye = centre + size * np.array([0.9, -0.9, 0.6])
        return tuple(eye.tolist()), tuple(centre.tolist())


# --------------------------------------------------------------------------- registry

#: The machines by key, the value of ``Problem.machine`` that names them (in lookup order).
MACHINES: dict[str, type[Machine]] = {"helicopter": Helicopter, "quadrotor": Quadrotor}


def register_machine(key: str, cls: type[Machine], *,
                     replace: bool = False) -> type[Machine]:
    """Add a machine class to :data:`MACHINES`, for problems whose ``machine`` is ``key``.

    Parameters
    ----------
    key : str
        The name problems give the machine (``Problem.machine``).
    cls : type
        A :class:`Machine` subclass, constructible with no arguments (its default plant)
        and, if it has a :attr:`~Machine.params_class`, with ``params=`` one of those.
    replace : bool
        Let ``key`` name a different class than the one it names now.

    Returns
    -------
    type
        ``cls``.

    Raises
    ------
    ValueError
        If ``key`` is empty or already names another class (without ``replace``).
    TypeError
        If ``cls`` is not a :class:`Machine` subclass constructible with no arguments.
    """
    if not isinstance(key, str) or not key:
        raise ValueError(f"a machine key must be a non-empty string, got {key!r}")
    if not (isinstance(cls, type) and issubclass(cls, Machine)):
        raise TypeError(f"cls must be a subclass of udviz.viz.Machine, got {cls!r}")
    try:
        cls()
    except TypeError as exc:
        raise TypeError(f"{cls.__name__} must be constructible with no arguments (its "
                        f"default plant): {exc}") from None
    if not replace and MACHINES.get(key, cls) is not cls:
        raise ValueError(f"the machine key {key!r} already names {MACHINES[key].__name__}; "
                         "pass replace=True to replace it")
    MACHINES[key] = cls
    return cls


def _known() -> str:
    return ", ".join(repr(k) for k in MACHINES)


def machine_for_problem(problem: Any) -> Machine:
    """The machine that draws a problem, with that problem's plant parameters.

    Parameters
    ----------
    problem : udviz.problems.Problem
        Its ``machine`` (a key of :data:`MACHINES`, or None) says which machine draws it
        and its ``params`` (a plant-parameters dataclass, or None for the defaults) to
        what scale.

    Returns
    -------
    Machine

    Raises
    ------
    ValueError
        If the problem names no machine, or one that is not in :data:`MACHINES`.
    """
    name = getattr(problem, "name", None)
    key, params = getattr(problem, "machine", None), getattr(problem, "params", None)
    if key is None:
        raise ValueError(f"no 3D model for the problem {name!r}: it names no machine; the "
                         f"machines known are {_known()}")
    cls = MACHINES.get(key)
    if cls is None:
        raise ValueError(f"no 3D model for the problem {name!r}: its machine {key!r} is not "
                         f"one of the machines known, {_known()} (see "
                         "udviz.viz.register_machine)")
    return cls.from_params(params)


def machine_for(traj: Trajectories) -> Machine:
    """The first machine of :data:`MACHINES` whose outputs the trajectories have.

    Parameters
    ----------
    traj : Trajectories
        Simulated runs; their ``output_names`` choose the machine.

    Returns
    -------
    Machine
        Drawn with its default plant parameters.

    Raises
    ------
    ValueError
        If no known machine is posed by those outputs.
    """
    names = set(traj.output_names)
    machines = {key: cls() for key, cls in MACHINES.items()}
    for machine in machines.values():
        if set(machine.outputs) <= names:
            return machine
    known = ", ".join(f"{key!r} ({', '.join(m.outputs)})" for key, m in machines.items())
    raise ValueError(f"no 3D model for outputs {list(traj.output_names)}: the machines known "
                     f"are {known}")
