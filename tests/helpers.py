"""Module-level helpers for tests that ship work to other processes (they must pickle)."""

import time

import numpy as np


def slow_sphere(k):
    """A black-box cost that takes a little while per run."""
    time.sleep(0.002)
    return float(np.sum((np.asarray(k) - 0.25) ** 2))


def first_order_rhs(t, X, K):
    """dy/dt = -y + k (1 - y), vectorised over runs."""
    return -X + K[:, :1] * (1 - X)


def output_y(t, X):
    return X[:, 0]


def reference_one(t):
    return 1.0


def recorded_scene(page_html):
    """The scene recorded in a standalone viser replay: {node name: message type}, duration.

    Decodes what viser's client reads (``window.__VISER_EMBED_DATA__``: base64 of an 8-byte
    size, then zstd of an 8-byte length, msgpack metadata and binary buffers), independently
    of how udviz made it. ``page_html`` is the HTML itself or an ``iframe`` holding it in
    ``srcdoc``.
    """
    import base64
    import html
    import re

    import msgspec
    import zstandard

    frame = re.search(r'srcdoc="([^"]*)"', page_html)
    if frame is not None:
        page_html = html.unescape(frame.group(1))
    data = base64.b64decode(re.search(r'__VISER_EMBED_DATA__="([^"]+)"', page_html).group(1))
    size = int.from_bytes(data[:8], "little")
    inner = zstandard.ZstdDecompressor().decompress(data[8:], max_output_size=size)
    length = int.from_bytes(inner[:8], "little")
    payload = msgspec.msgpack.decode(inner[8:8 + length])
    nodes = {m["name"]: m.get("type") for _, m in payload["messages"]
             if isinstance(m, dict) and isinstance(m.get("name"), str)}
    return nodes, payload["durationSeconds"]
