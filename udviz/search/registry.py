"""The registry of search methods: name -> :class:`MethodSpec` (label, size kind, factory).

The CLI and the dashboard read it (:func:`method_names`, :func:`method_spec`) rather than
listing methods themselves; :func:`register_method` adds one.
"""

from __future__ import annotations

import functools
import inspect
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from udviz._validation import check_bool, check_choice
from udviz.search.protocol import SearchMethod, SizeKind, check_size

if TYPE_CHECKING:
    from udviz.problems import Problem
    from udviz.search.evaluation import Constraint
    from udviz.search.result import SearchResult
    from udviz.space import ParameterSpace

__all__ = ["METHODS", "MethodSpec", "method_names", "method_spec", "register_method",
           "unregister_method"]

_NAME = re.compile(r"^[a-z][a-z0-9_-]*$")


@dataclass(frozen=True)
class MethodSpec:
    """A registered search method.

    Calling the spec runs the search: ``METHODS["sequd"](problem, 601, seed=1)`` is
    ``search(problem, "sequd", 601, seed=1)``, so a spec also works with :func:`start`.

    Attributes
    ----------
    name : str
        Registered name (``"ud"``, ``"sequd"``, ...).
    label : str
        Human label (``"Sequential UD"``).
    size : {"n", "budget"}
        Whether the run count is the UD's ``n`` or a budget.
    factory : callable
        ``factory(**options) -> SearchMethod``.
    options : tuple of str
        Option names the factory takes.
    """

    name: str
    label: str
    size: SizeKind
    factory: Callable[..., SearchMethod]
    options: tuple[str, ...]

    def create(self, **options: Any) -> SearchMethod:
        """A new method instance with ``options``.

        Raises
        ------
        ValueError
            For an option the method does not take (the message lists those it does), or
            a factory that does not make a :class:`SearchMethod`.
        """
        unknown = sorted(set(options) - set(self.options))
        if unknown:
            allowed = ", ".join(self.options) if self.options else "none"
            raise ValueError(f"method {self.name!r} has no option {unknown[0]!r}; its "
                             f"options are: {allowed}")
        method = self.factory(**options)
        if not isinstance(method, SearchMethod):
            raise ValueError(f"the factory {_factory_name(self.factory)} of method "
                             f"{self.name!r} must make a SearchMethod, got {method!r:.80} "
                             f"({type(method).__name__})")
        method.name, method.size = self.name, self.size  # as registered (the report says so)
        return method

    def check(self, space: ParameterSpace, size: int, **options: Any) -> int:
        """Check a run count and options for ``space`` without running anything.

        What the CLI and the dashboard call before they start a search: the count must be
        at least gains + 1 (:func:`~udviz.search.protocol.check_size`), and the method's
        own checks (its options, and how they fit the count) must pass.

        Returns
        -------
        int
            The run count.

        Raises
        ------
        ValueError
            Naming the argument and what is allowed.
        """
        size = check_size(self.size, size, space.s)
        method = self.create(**options)
        try:
            method.start(space, size, 0)
        finally:
            method.close()
        return size

    def __call__(self, problem: Problem, size: int, *, seed: int = 0,
                 constraints: Sequence[str | Constraint] | None = None, **kwargs: Any,
                 ) -> SearchResult:
        """``search(problem, self, size, seed=seed, constraints=constraints, **kwargs)``."""
        from udviz.search.orchestrate import search

        return search(problem, self, size, seed=seed, constraints=constraints, **kwargs)


_registry: dict[str, MethodSpec] = {}
#: Registered methods by name, in registration order (read-only; add to it with
#: :func:`register_method`).
METHODS = MappingProxyType(_registry)


def _factory_name(factory: object) -> str:
    """How a factory is called in messages: its qualified name, else its repr."""
    name = getattr(factory, "__qualname__", None)
    return repr(name) if isinstance(name, str) else repr(factory)


def _options(factory: Callable[..., Any]) -> tuple[str, ...]:
    bound = set(factory.keywords) if isinstance(factory, functools.partial) else set()
    try:
        params = inspect.signature(factory).parameters.values()
    except (TypeError, ValueError):
        raise ValueError(f"factory must be a SearchMethod subclass or a callable "
                         f"factory(**options) -> SearchMethod whose signature can be read, "
                         f"got {_factory_name(factory)} (no signature found)") from None
    kinds = (inspect.Parameter.KEYWORD_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    return tuple(p.name for p in params if p.kind in kinds and p.name not in bound)


def register_method(factory: type[SearchMethod] | Callable[..., SearchMethod], *,
                    name: str | None = None, label: str | None = None,
                    size: SizeKind | None = None, replace: bool = False) -> MethodSpec:
    """Register a search method under a name.

    Parameters
    ----------
    factory : SearchMethod subclass or callable
        ``factory(**options)`` makes an instance; a class's keyword arguments are the
        method's options.
    name, label, size : optional
        Default: the factory's ``name``, ``label`` and ``size`` class attributes. ``name``
        is lower case letters, digits, ``_`` and ``-``; ``size`` is ``"n"`` or
        ``"budget"``.
    replace : bool
        Allow replacing a method already registered under ``name``.

    Returns
    -------
    MethodSpec

    Raises
    ------
    ValueError
        For a factory that is neither a SearchMethod subclass nor a callable whose
        signature can be read, a missing or malformed name, label or size, ``replace``
        not a bool, or a name already taken. What a callable factory makes is checked
        when it is called (:meth:`MethodSpec.create`).
    """
    if not callable(factory):
        raise ValueError(f"factory must be a SearchMethod subclass or a callable, got "
                         f"{type(factory).__name__}")
    if isinstance(factory, type) and not issubclass(factory, SearchMethod):
        raise ValueError(f"factory must be a SearchMethod subclass or a callable, got the "
                         f"class {factory.__qualname__!r}, which does not subclass "
                         "SearchMethod")
    replace = check_bool("replace", replace)
    name = getattr(factory, "name", None) if name is None else name
    label = getattr(factory, "label", None) if label is None else label
    size = getattr(factory, "size", None) if size is None else size
    if not isinstance(name, str) or not _NAME.match(name):
        raise ValueError(f"name must be lower case letters, digits, '_' or '-' (starting "
                         f"with a letter), got {name!r}")
    if not isinstance(label, str) or not label.strip():
        raise ValueError(f"label must be a non-empty string, got {label!r}")
    size = check_choice("size", size, ("n", "budget"))  # type: ignore[assignment]
    spec = MethodSpec(name, label, size, factory, _options(factory))  # type: ignore[arg-type]
    if name in _registry and not replace:
        raise ValueError(f"method {name!r} is already registered (pass replace=True "
                         "to replace it)")
    _registry[name] = spec
    return spec


def unregister_method(name: str) -> MethodSpec:
    """Remove a registered method and return its spec (``ValueError`` if unknown)."""
    spec = method_spec(name)
    del _registry[name]
    return spec


def method_names() -> tuple[str, ...]:
    """Registered method names, in registration order."""
    return tuple(METHODS)


def method_spec(name: str) -> MethodSpec:
    """The spec registered under ``name``.

    Raises
    ------
    ValueError
        If no method has that name; the message lists the registered ones.
    """
    check_choice("method", name, tuple(METHODS))
    return METHODS[name]


def _register_builtins() -> None:
    from udviz.search.cmaes import CMAES
    from udviz.search.cobyqa import COBYQA
    from udviz.search.de import DifferentialEvolution
    from udviz.search.ga import AdaptiveGA
    from udviz.search.neldermead import NelderMead
    from udviz.search.optuna_samplers import OptunaCmaEs, OptunaTPE
    from udviz.search.sampling import QuasiRandom
    from udviz.search.ud import SequentialUD, UniformDesignSearch

    register_method(UniformDesignSearch)
    register_method(SequentialUD)
    register_method(AdaptiveGA)
    for engine, label in QuasiRandom.ENGINES.items():
        register_method(functools.partial(QuasiRandom, engine=engine), name=engine,
                        label=label, size="budget")
    register_method(DifferentialEvolution)
    register_method(CMAES)
    register_method(NelderMead)
    register_method(OptunaTPE)  # need optuna (an optional dependency) only when they run
    register_method(OptunaCmaEs)
    register_method(COBYQA)


_register_builtins()
