"""3D replays of simulated runs with viser: the lab helicopter and the quadrotor as they fly.

* :mod:`udviz.viz.geometry`: quaternions, poses and paths.
* :mod:`udviz.viz.machines`: :class:`Machine` (how a plant is drawn and posed),
  :class:`Helicopter`, :class:`Quadrotor`, and the registry :data:`MACHINES` by key
  (:func:`register_machine`, :func:`machine_for_problem`, :func:`machine_for`).
* :mod:`udviz.viz.replay`: :class:`Replay`, runs shown live (:mod:`udviz.viz.player`) or
  recorded as standalone HTML (:mod:`udviz.viz.recorder`).
* :mod:`udviz.viz.server`: the process's one viser server.
"""

from udviz.viz.machines import (
    MACHINES,
    Helicopter,
    Machine,
    Quadrotor,
    machine_for,
    machine_for_problem,
    register_machine,
)
from udviz.viz.replay import MAX_FPS, Replay
from udviz.viz.server import get_server, stop_server, viewer_url

__all__ = ["MACHINES", "MAX_FPS", "Helicopter", "Machine", "Quadrotor", "Replay", "get_server",
           "machine_for", "machine_for_problem", "register_machine", "stop_server",
           "viewer_url"]
