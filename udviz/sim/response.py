"""Simulated responses as objects that carry their own names, units and plots.

In the manner of python-control's time responses: :class:`Trajectories` holds the
outputs, references and inputs of a few runs, turns them into a pandas frame
(:meth:`Trajectories.to_pandas`) and draws them with HoloViews (:meth:`Trajectories.plot`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import holoviews as hv
    import pandas as pd

__all__ = ["Trajectories"]


@dataclass(frozen=True)
class Trajectories:
    """Full trajectories of a few runs.

    Attributes
    ----------
    t : numpy.ndarray, shape (m,)
        Sample times, s.
    outputs, references : numpy.ndarray, shape (runs, m, outputs)
        Outputs and their references (NaN after a run diverged).
    inputs : numpy.ndarray, shape (runs, m, inputs)
        Plant inputs at each sample.
    output_names, input_names : tuple of str
    diverged : numpy.ndarray of bool, shape (runs,)
    output_units, input_units : tuple of str
        Units of each output and input (``""`` where unknown).
    """

    t: np.ndarray
    outputs: np.ndarray
    references: np.ndarray
    inputs: np.ndarray
    output_names: tuple[str, ...]
    input_names: tuple[str, ...]
    diverged: np.ndarray
    output_units: tuple[str, ...] | None = field(default=None)
    input_units: tuple[str, ...] | None = field(default=None)

    def __post_init__(self) -> None:
        for attr, names in (("output_units", self.output_names),
                            ("input_units", self.input_names)):
            units = getattr(self, attr)
            units = ("",) * len(names) if units is None else tuple(units)
            if len(units) != len(names):
                raise ValueError(f"{attr} must give one unit per name ({len(names)}), got "
                                 f"{len(units)}")
            object.__setattr__(self, attr, units)

    @property
    def runs(self) -> int:
        """Number of runs."""
        return self.outputs.shape[0]

    def _run(self, run: int) -> int:
        if isinstance(run, bool) or not isinstance(run, int | np.integer) or \
                not -self.runs <= run < self.runs:
            raise ValueError(f"run must be an integer in [0, {self.runs}), got {run!r}")
        return int(run) % self.runs

    def to_pandas(self, run: int | None = None) -> pd.DataFrame:
        """The samples as a DataFrame: outputs, ``<name>_ref`` and inputs.

        Parameters
        ----------
        run : int, optional
            One run (0-based), indexed by time ``t``; by default every run, stacked, with
            a ``run`` column and ``t`` as columns.

        Returns
        -------
        pandas.DataFrame
        """
        import pandas as pd

        def one(k: int) -> dict[str, np.ndarray]:
            data = {}
            for j, name in enumerate(self.output_names):
                data[name] = self.outputs[k, :, j]
                data[f"{name}_ref"] = self.references[k, :, j]
            for j, name in enumerate(self.input_names):
                data[name] = self.inputs[k, :, j]
            return data

        if run is not None:
            return pd.DataFrame(one(self._run(run)), index=pd.Index(self.t, name="t"))
        frames = [pd.DataFrame({"run": k, "t": self.t, **one(k)}) for k in range(self.runs)]
        return pd.concat(frames, ignore_index=True)

    def frame(self, run: int = 0) -> pd.DataFrame:
        """One run as a DataFrame indexed by time (``to_pandas(run)``)."""
        return self.to_pandas(run)

    def _label(self, name: str, unit: str) -> str:
        return f"{name} ({unit})" if unit else name

    def plot(self, runs: Sequence[int] | None = None, *, labels: Sequence[str] | None = None,
             width: int = 460, height: int = 220, cols: int = 2) -> hv.Layout:
        """Outputs against their references, then the plant inputs, as a HoloViews layout.

        Parameters
        ----------
        runs : sequence of int, optional
            Which runs (0-based); default all.
        labels : sequence of str, optional
            Legend label of each of those runs (default ``run k``).
        width, height : int
            Size of each panel, pixels.
        cols : int
            Panels per row.

        Returns
        -------
        holoviews.Layout
            One panel per output (the reference of the first run dashed in black), one
            per input; axes labelled with units.
        """
        import holoviews as hv

        if not hv.Store.renderers:  # options need a backend; bokeh is the dashboard's
            import holoviews.plotting.bokeh

        runs = list(range(self.runs)) if runs is None else [self._run(r) for r in runs]
        labels = [f"run {r}" for r in runs] if labels is None else [str(v) for v in labels]
        if len(labels) != len(runs):
            raise ValueError(f"labels must give one label per run ({len(runs)}), got "
                             f"{len(labels)}")
        tdim = hv.Dimension("t", label="t", unit="s")
        plots = []
        for j, (name, unit) in enumerate(zip(self.output_names, self.output_units,
                                             strict=True)):
            ydim = hv.Dimension(name, label=self._label(name, unit))
            ref = self.references[runs[0] if runs else 0, :, j]
            curves = [hv.Curve((self.t, ref), tdim, ydim, label="reference").opts(
                color="black", line_dash="dashed")]
            curves += [hv.Curve((self.t, self.outputs[r, :, j]), tdim, ydim, label=lab)
                       for r, lab in zip(runs, labels, strict=True)]
            plots.append(hv.Overlay(curves).opts(title=name, width=width, height=height,
                                                 legend_position="right"))
        for j, (name, unit) in enumerate(zip(self.input_names, self.input_units,
                                             strict=True)):
            ydim = hv.Dimension(name, label=self._label(name, unit))
            curves = [hv.Curve((self.t, self.inputs[r, :, j]), tdim, ydim, label=lab)
                      for r, lab in zip(runs, labels, strict=True)]
            plots.append(hv.Overlay(curves).opts(title=f"input {name}", width=width,
                                                 height=height - 20))
        return hv.Layout(plots).cols(cols)
