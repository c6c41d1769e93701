"""The udviz dashboard: ``panel serve apps/tune.py`` (or ``make run``).

Builds the app and serves it; everything else lives in ``udviz.app``. Each browser session
gets its own state, opening on the helicopter with the paper's (corrected) ranges and n = 301.
"""

import panel as pn

from udviz.app.dashboard import TuneApp

pn.extension("tabulator", sizing_mode="stretch_width")

TuneApp().servable(title="udviz: tune")
