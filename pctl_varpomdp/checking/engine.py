"""One interface for the engines of partially observable models (docs/pomdp-engine.md).

An :class:`Engine` brackets an until (``model, partition, horizon, maximize, options, rng``) and
an X (``model, b0, Sat(phi), maximize``) at the model's initial belief, over observation-based
policies, and returns an :class:`EngineResult`: one bracket type whose :class:`Details` are a
frozen dataclass per engine.  Which fields are probabilities of the until is marked on the
field itself (:func:`probability`, :func:`count_of`), so :meth:`EngineResult.complement` (the
G / W / R dual) flips every one of them, a new one included.  The VAR engine (``pomdp.ENGINE``)
and the belief search for discrete observations (``discrete_pomdp.ENGINE``) take the same
:class:`~.options.CheckOptions`; the checker picks the engine by the class of the model's observations.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Callable

from pctl_varpomdp.checking.bracket import Bracket
from pctl_varpomdp.checking.notes import for_negation
from pctl_varpomdp.errors import CheckError

_COMPLEMENT = "complement"   # field metadata: value, details -> the value for 1 - p


def probability(default: float | None = None):
    """A details field holding a probability of the until: the complement is ``1 - value``."""
    return field(default=default, metadata={_COMPLEMENT: lambda value, details: 1.0 - float(value)})


def count_of(total: str, default: int = 0):
    """A details field counting successes out of the field ``total``: the complement counts failures."""
    return field(default=default, metadata={_COMPLEMENT: lambda value, details: int(getattr(details, total)) - int(value)})


@dataclass(frozen=True)
class Details:
    """Base of an engine's typed details; subclasses are frozen dataclasses whose fields are the
    JSON keys (docs/results.md), in order."""

    def complement(self) -> "Details":
        """The details of ``1 - value``: every field marked by :func:`probability` / :func:`count_of`
        flipped (None stays None), the others unchanged."""
        flips = {f.name: f.metadata[_COMPLEMENT](getattr(self, f.name), self)
                 for f in dataclasses.fields(self) if _COMPLEMENT in f.metadata and getattr(self, f.name) is not None}
        return dataclasses.replace(self, **flips)

    def to_json(self) -> dict[str, Any]:
        """The JSON details: one key per field (tuples as lists)."""
        return {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}


def _plain(value):
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


@dataclass(frozen=True, eq=False)
class EngineResult:
    """A bracket of ``Pmax`` / ``Pmin`` at b0, with what the result reports besides it.

    ``method`` the result's method name, ``notes`` lines for the user, ``details`` the engine's
    typed details (None: none); ``eps_B``, ``error_bound``, ``pbvi_value``, ``policy``: the VAR
    engine's statistical side, None when there is none.
    """

    bracket: Bracket
    method: str
    notes: tuple[str, ...] = ()
    details: Details | None = None
    eps_B: float | None = None
    error_bound: float | None = None
    pbvi_value: float | None = None
    policy: Any = None

    def complement(self) -> "EngineResult":
        """The result for ``1 - value``: bracket, planner value and details flipped, notes in their
        wording for the negated formula (:mod:`.notes`)."""
        return dataclasses.replace(
            self, bracket=self.bracket.complement(),
            pbvi_value=None if self.pbvi_value is None else 1.0 - self.pbvi_value,
            details=None if self.details is None else self.details.complement(), notes=for_negation(self.notes))


@dataclass(frozen=True)
class Engine:
    """An engine for the partially observable models whose observations are ``observations``
    instances (the observation model's class), with

    * ``until(model, part, horizon, *, maximize, options, rng) -> EngineResult``: the until with
      partition ``part`` (Prob0/Prob1 done) within ``horizon`` steps (None: unbounded);
    * ``next(model, b0, sat, *, maximize) -> EngineResult``: ``X phi`` with ``sat = Sat(phi)``.
    """

    name: str
    observations: type
    until: Callable[..., EngineResult]
    next: Callable[..., EngineResult]


def engine_for(observations, engines: tuple[Engine, ...]) -> Engine:
    """The first of ``engines`` for a model with this observation model."""
    for e in engines:
        if isinstance(observations, e.observations):
            return e
    raise CheckError(f"no engine for observations of type {type(observations).__name__}; "
                     f"there are engines for {', '.join(e.observations.__name__ for e in engines)}")
