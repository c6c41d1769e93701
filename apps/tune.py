"""The udviz dashboard: ``panel serve apps/tune.py`` (or ``make run``).

Builds the app and serves its page; everything else lives in ``udviz.app``. Each browser
session gets its own state, opening on the helicopter with the paper's (corrected) ranges.
"""

import panel as pn

from udviz.app.dashboard import TuneApp

pn.extension("tabulator", sizing_mode="stretch_width")

TuneApp().page().servable(title="udviz: tune")
