"""Colours of the 3D scenes (RGB, 0-255), shared by the machines and the replays."""

GREY = (90, 90, 90)
DARK = (40, 40, 40)
BODY = (31, 119, 180)
GHOST = (255, 127, 14)
ROTOR = (30, 30, 30)
REF = (20, 20, 20)
FLOWN = (214, 39, 40)
