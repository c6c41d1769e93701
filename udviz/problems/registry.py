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

from udviz._validation import check_bool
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
        """The problem at its default options (built once).

        Raises
        ------
        ValueError
            If the factory does not return a :class:`Problem`.
        """
        return self._checked(self.factory())

    def make(self, **options: Any) -> Problem:
        """The problem with the given options (see the factory's documentation).

        Raises
        ------
        ValueError
            If the factory does not return a :class:`Problem` (or refuses an option).
        """
        return self._checked(self.factory(**options))

    def _checked(self, problem: object) -> Problem:
        """``problem`` after checking the factory made a :class:`Problem`."""
        if not isinstance(problem, Problem):
            raise ValueError(f"the factory {_factory_name(self.factory)} of problem "
                             f"{self.name!r} must return a udviz Problem, got {problem!r:.80} "
                             f"({type(problem).__name__})")
        return problem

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
        Human label, a non-empty string (default ``name``).
    description : str
        One line on what it is (a string; empty for none).
    replace : bool
        Allow replacing a problem registered under the same name.

    Returns
    -------
    ProblemSpec

    Raises
    ------
    ValueError
        For a malformed name, a factory that is not a function (or class) whose
        signature takes the options above, a label that is not a non-empty string, a
        description that is not a string, ``replace`` not a bool, or a name already
        taken without ``replace``. What the factory returns is checked when it is
        called (:meth:`ProblemSpec.make`).
    """
    if not isinstance(name, str) or not name or not name.replace("_", "").replace(
            "-", "").isalnum():
        raise ValueError(f"name must be a non-empty string of letters, digits, '_' or '-', "
                         f"got {name!r}")
    if not callable(factory):
        raise ValueError(f"factory must be callable, got {factory!r}")
    try:
        params = inspect.signature(factory).parameters
    except (TypeError, ValueError):
        raise ValueError(f"factory must be a function factory(**options) -> Problem whose "
                         f"signature can be read, got {_factory_name(factory)} (no signature "
                         "found)") from None
    if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        missing = [k for k in _REQUIRED if k not in params]
        if missing:
            raise ValueError(f"factory of {name!r} must take the keyword options "
                             f"{list(_REQUIRED)}; missing {missing}")
    if label is None:
        label = name
    if not isinstance(label, str) or not label.strip():
        raise ValueError(f"label must be a non-empty string (or None for the name), got "
                         f"{label!r}")
    if not isinstance(description, str):
        raise ValueError(f"description must be a string, got {description!r} "
                         f"({type(description).__name__})")
    replace = check_bool("replace", replace)
    if name in _registry and not replace:
        raise ValueError(f"a problem named {name!r} is registered already (pass "
                         "replace=True to replace it)")
    spec = ProblemSpec(name, label, factory, description)
    _registry[name] = spec
    return spec


def _factory_name(factory: object) -> str:
    """How a factory is called in messages: its qualified name, else its repr."""
    name = getattr(factory, "__qualname__", None)
    return repr(name) if isinstance(name, str) else repr(factory)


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
