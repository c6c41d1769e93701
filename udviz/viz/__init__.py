"""3D replays of simulated runs with viser (see :mod:`udviz.viz.scene`)."""

from udviz.viz.scene import (
                             Helicopter,
                             Machine,
                             Quadrotor,
                             Replay,
                             machine_for,
                             machine_for_problem,
)
from udviz.viz.server import get_server, stop_server, viewer_url

__all__ = ["Helicopter", "Machine", "Quadrotor", "Replay", "get_server", "machine_for",
           "machine_for_problem", "stop_server", "viewer_url"]
