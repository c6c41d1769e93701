"""The udviz dashboard: ``panel serve apps/tune.py`` (or ``make run``).

Builds the app and serves its page; everything else lives in ``udviz.app``. Each browser
session gets its own state, opening on the helicopter with the paper's (corrected) ranges.
"""

import panel as pn

from udviz.app.dashboard import TuneApp, freeze_imports

pn.extension("tabulator", sizing_mode="stretch_width")
freeze_imports()  # once per server: the imports out of the collector's full passes

TuneApp().page().servable(title="udviz: tune")
