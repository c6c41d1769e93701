"""The udviz dashboard, served by ``panel serve apps/tune.py`` (or ``make run``).

The interactive dashboard is not built yet; until it is, this page says so and shows the
uniform design the helicopter example will start from.
"""

import panel as pn

from udviz import __version__, uniform_design

design = uniform_design(301, 6)

pn.Column(
    pn.pane.Markdown(
        f"""
# udviz {__version__}: controller gains by uniform design

**The dashboard is under construction.** This placeholder page will become the tuning
dashboard, opening on the 3-DOF helicopter example (PID on elevation and pitch, 6 gains,
n = 301 runs).

The design it will start from: U<sub>301</sub>(301<sup>6</sup>), {design.method} table,
CD2 squared = {design.cd2_squared:.6g}.

Until then, use the library: `from udviz import uniform_design`.
"""
    ),
    sizing_mode="stretch_width",
).servable(title="udviz: tune")
