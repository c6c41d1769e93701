"""The registry of named problems: what the CLI, the dashboard and the 3D view offer.

A problem is registered by its factory, a function that builds the :class:`Problem` from
keyword options. The factory states the problem's facts once (gains with ranges and
units, outputs, inputs, default horizon and step, the 3D machine); the registry reads them
from a default instance, so no consumer repeats them.

Every factory takes at least these keyword-only options (the dashboard and the CLI pass
them): ``ranges`` (mapping gain -> (low, high), or None for the defaults), ``horizon``
(s), ``index`` (one of the problem's :attr:`~Problem.indices`) and ``strict``.

Examples
--------
>>> from udviz.problems import problem_names, problem_spec
>>> problem_names()[:2]
['helicopter', 'quadrotor']
>>> problem_spec("helicopter").horizon
20.0
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType
from typing import Any

from udviz.problems.base import Problem, Signal
from udviz.space import ParameterSpace

__all__ = ["PROBLEMS", "ProblemSpec", "problem_names", "problem_spec", "register_problem",
           "unregister_problem"]

_REQUIRED = ("ranges", "horizon", "index", "strict")


@dataclass(frozen=True)
class ProblemSpec:
    """A registered problem: its name, label and factory, and the facts read from it.

    Attributes
    ----------
    name : str
        The name consumers use (``udviz search <name>``).
    label : str
        A human label (``"3-DOF helicopter, PID"``).
    factory : callable
        ``factory(**options) -> Problem``.
    description : str
        One line on what it is.
    """

    name: str
    label: str
    factory: Callable[..., Problem] = field(repr=False)
    description: str = ""

    @cached_property
    def default(self) -> Problem:
        """The problem at its default options (built once)."""
        return self.factory()

    def make(self, **options: Any) -> Problem:
        """The problem with the given options (see the factory's documentation)."""
        return self.factory(**options)

    @property
    def space(self) -> ParameterSpace:
        """The gains, with their default ranges and units."""
        return self.default.space

    @property
    def outputs(self) -> tuple[Signal, ...]:
        """The outputs, with units."""
        return self.default.outputs

    @property
    def inputs(self) -> tuple[Signal, ...]:
        """The plant inputs, with units."""
        return self.default.inputs

    @property
    def horizon(self) -> float | None:
        """Default simulated time, s."""
        return self.default.horizon

    @property
    def dt(self) -> float | None:
        """Default time step, s."""
        return self.default.dt

    @property
    def indices(self) -> tuple[str, ...]:
        """The indices its cost can be built from."""
        return self.default.indices

    @property
    def machine(self) -> str | None:
        """Key of the 3D machine that draws it (None: no 3D view)."""
        return self.default.machine


_registry: dict[str, ProblemSpec] = {}
#: Registered problems by name (read-only; use :func:`register_problem`).
PROBLEMS = MappingProxyType(_registry)


def register_problem(name: str, factory: Callable[..., Problem], *, label: str | None = None,
                     description: str = "", replace: bool = False) -> ProblemSpec:
    """Register a problem under ``name``; the CLI and the dashboard then offer it.

    Parameters
    ----------
    name : str
        A short name: letters, digits, ``_`` or ``-``.
    factory : callable
        ``factory(**options) -> Problem``, taking at least the keyword options
        ``ranges``, ``horizon``, ``index`` and ``strict`` (or ``**kwargs``).
    label : str, optional
        Human label (default ``name``).
    description : str
        One line on what it is.
    replace : bool
        Allow replacing a problem registered under the same name.

    Returns
    -------
    ProblemSpec
    """
    if not isinstance(name, str) or not name or not name.replace("_", "").replace(
            "-", "").isalnum():
        raise ValueError(f"name must be a non-empty string of letters, digits, '_' or '-', "
                         f"got {name!r}")
    if not callable(factory):
        raise ValueError(f"factory must be callable, got {factory!r}")
    params = inspect.signature(factory).parameters
    if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        missing = [k for k in _REQUIRED if k not in params]
        if missing:
            raise ValueError(f"factory of {name!r} must take the keyword options "
                             f"{list(_REQUIRED)}; missing {missing}")
    if name in _registry and not replace:
        raise ValueError(f"a problem named {name!r} is registered already (pass "
                         "replace=True to replace it)")
    spec = ProblemSpec(name, label or name, factory, description)
    _registry[name] = spec
    return spec


def unregister_problem(name: str) -> None:
    """Remove a registered problem."""
    problem_spec(name)
    del _registry[name]


def problem_spec(name: str) -> ProblemSpec:
    """The registered problem ``name``; a ValueError lists the names when unknown."""
    try:
        return _registry[name]
    except (KeyError, TypeError):
        raise ValueError(f"problem must be one of {', '.join(map(repr, _registry))}, "
                         f"got {name!r}") from None


def problem_names() -> list[str]:
    """Names of the registered problems, in registration order."""
    return list(_registry)
