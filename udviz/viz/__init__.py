"""3D replays of simulated runs with viser (see :mod:`udviz.viz.scene`)."""

from udviz.viz.scene import Helicopter, Machine, Quadrotor, Replay, machine_for
from udviz.viz.server import get_server, stop_server, viewer_url

__all__ = ["Helicopter", "Machine", "Quadrotor", "Replay", "get_server", "machine_for",
           "stop_server", "viewer_url"]
